"""Procedural generation of everything in data/, and loading of image files with one-line errors."""
