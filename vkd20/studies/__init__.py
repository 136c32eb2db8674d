"""The studies behind `python -m vkd20 bench --study NAME`: one module each (vkd20/studies/NAME.py), every
one with a `run(StudyRun)` that measures and writes NAME.csv (and NAME.md) into the output folder. What
they share (the converged reference, FLIP, the timing loop, tables) is vkd20/studies/common.py.

This file only names them (and the accuracy study's knobs), so that building the command line imports no
study: `load(name)` imports one when it runs."""

from __future__ import annotations

import importlib
from types import ModuleType

# In the order `--study all` runs them.
STUDIES = ("accuracy", "relief", "effects", "draws", "memory", "mesh", "convergence", "overhead", "search", "gl",
           "profile", "hybrid", "turntable", "models", "meshrelief", "pixelrelief", "pushconstants", "pbr", "light",
           "batch")
KNOBS = ("relief", "levels", "subdivide", "pps", "normals", "normal_step", "inner", "outer", "spacing", "sampling",
         "msaa", "filtering", "resolution", "grid-tess", "grid-aa")
DEFAULT_LEVELS = (1, 2, 4, 8, 16, 24, 32, 48, 64)
QUICK_LEVELS = (1, 4, 16, 64)


def load(name: str) -> ModuleType:
    """The module of one study (name from STUDIES)."""
    return importlib.import_module(f"vkd20.studies.{name}")
