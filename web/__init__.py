"""Static files of the studio's browser page, shipped as package data."""
