"""One router per resource: the catalogue of worlds and learners, and the sessions."""
