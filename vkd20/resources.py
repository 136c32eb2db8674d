"""Where the shipped files live: a repository checkout or an installed wheel, never the working directory.

In a checkout (or an editable install) the files are the repository's own top-level `data/` and `shaders/`.
A wheel carries the same trees as package data (`vkd20/_data`, `vkd20/_shaders`, mapped in at build time by
pyproject.toml's force-include), so `python -m vkd20 render` works from any directory.
Standard library only: `python3 -m vkd20.frame.spirv` imports this before any virtual environment exists.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
_SHIPPED = PACKAGE_DIR / "_data"

INSTALLED = _SHIPPED.is_dir()          # True in an installed wheel: the shipped files are read-only there
ROOT = PACKAGE_DIR if INSTALLED else PACKAGE_DIR.parent
DATA_DIR = _SHIPPED if INSTALLED else ROOT / "data"
SHADER_DIR = PACKAGE_DIR / "_shaders" if INSTALLED else ROOT / "shaders"
GLSL_DIR = SHADER_DIR / "glsl"
SPV_DIR = SHADER_DIR / "spv"
PRESET_DIR = DATA_DIR / "scenes"

# What to tell a user whose SPIR-V is stale or missing: a developer rebuilds, a pip user reinstalls.
SPV_FIX = "reinstall vkd20 (the installed SPIR-V does not match its shipped GLSL)" if INSTALLED else "run `make spv`"


# Where relative input paths were looked for and not found (vkd20.scene.schema.Scene.resolve), so that a
# "not found" error can list every place tried. Bounded: the last few misses only.
_SEARCHED: dict[str, tuple[str, ...]] = {}
_MAX_SEARCHED = 64


def record_search(result: Path, tried: list[Path]) -> None:
    _SEARCHED.pop(str(result), None)
    _SEARCHED[str(result)] = tuple(str(p) for p in tried)
    while len(_SEARCHED) > _MAX_SEARCHED:
        _SEARCHED.pop(next(iter(_SEARCHED)))


def searched(path: Path) -> str:
    """' (looked for it in: a, b, c)' for a path Scene.resolve could not find anywhere, else ''. A cube
    face (NAME_posx.png, or DIR/posx.png) is looked up by its prefix or folder."""
    path = Path(path)
    tried = next((_SEARCHED[k] for k in (str(path), str(path.parent / path.stem.rpartition("_")[0]),
                                         str(path.parent)) if k in _SEARCHED), None)
    return f" (looked for it in: {', '.join(tried)})" if tried and len(tried) > 1 else ""
