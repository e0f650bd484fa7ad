"""Supplied control policies and demonstrator stand-ins (Smart 2002, 5.3.2, 7.3, 7.4)."""
