"""Planar synchronous-drive robot with a laser rangefinder (Smart 2002, appendices B and C)."""
