"""Derived textures: what both APIs derive from a scene's files (mip chains, maps), kept on disk."""
