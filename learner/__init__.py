"""Learners of Smart 2002: HEDGER and JAQL (chapters 4 and 5), baselines and experiments."""
