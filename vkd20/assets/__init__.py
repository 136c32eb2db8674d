"""Procedural generation of everything in data/, loading of image files with one-line errors, and files'
stamps for the caches' keys."""
