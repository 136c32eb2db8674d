"""SPIR-V variants: which are built, where they live, and whether they are current.

The variants are derived from the effects' declarations (vkd20/effects/), so `make spv` runs in the
project's virtual environment. Each variant is one GLSL source compiled with a set of defines; the manifest
records a digest of the source and everything it includes, so a run can tell when `make spv` is due.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

from vkd20.errors import UserError
from vkd20.gpu.spec import ShaderCode
from vkd20.resources import GLSL_DIR, INSTALLED, SPV_DIR, SPV_FIX

MANIFEST = SPV_DIR / "manifest.json"
PUSH_MVP = "PUSH_MVP"       # d20.vert's define: model and view-projection from push constants

def variants() -> list[tuple[str, dict[str, str]]]:
    """Every (source, defines) pair the renderer can ask for: derived from the effects' declared modes
    (vkd20.effects.all_combinations), plus the wireframe overlay (the fragment stage's vertex-stream
    defines only: it shares d20.frag's inputs), each vertex stage with the MVP in push constants, and the
    environment background."""
    from vkd20.effects import SOURCES, STREAM, all_combinations

    stream = {name for name, _ in STREAM.values()}
    seen: dict[tuple[str, tuple[tuple[str, str], ...]], None] = {}
    for stages, defines in all_combinations():
        for stage in stages:
            seen[(SOURCES[stage], defines[stage])] = None
        seen[("wire.frag", tuple(d for d in defines["fragment"] if d[0] in stream))] = None
    for src, defines in list(seen):      # the MVP in push constants (Renderer(mvp="push"))
        if src == SOURCES["vertex"]:
            seen[(src, tuple(sorted((*defines, (PUSH_MVP, "1")))))] = None
    seen[("background.vert", ())] = None
    seen[("background.frag", ())] = None
    return [(src, dict(d)) for src, d in seen]


def variant_name(source: str, defines: dict[str, str]) -> str:
    parts = [k if v == "1" else f"{k}-{v}" for k, v in sorted(defines.items())]
    return ".".join([source, *parts]) + ".spv"


_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)


def source_digest(source: str) -> str:
    """sha256 over the source and, recursively, every file it includes."""
    h = hashlib.sha256()
    seen: set[str] = set()

    def add(name: str) -> None:
        if name in seen:
            return
        seen.add(name)
        text = (GLSL_DIR / name).read_bytes()
        h.update(name.encode() + b"\0" + text + b"\0")
        for inc in _INCLUDE.findall(text.decode()):
            add(inc)

    add(source)
    return h.hexdigest()


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class ShaderLibrary:
    """Reads the manifest once; hands out current SPIR-V or a one-line error saying `make spv`."""

    def __init__(self, manifest: Path | None = None):
        if manifest is None:   # VKD20_SPV_DIR points at another compiled set (tests use it)
            override = os.environ.get("VKD20_SPV_DIR")
            manifest = Path(override) / "manifest.json" if override else MANIFEST
        if not manifest.is_file():
            raise UserError(f"missing SPIR-V manifest {manifest}: {SPV_FIX}")
        try:
            self._entries = json.loads(manifest.read_text())["variants"]
        except (ValueError, KeyError) as exc:
            raise UserError(f"corrupt SPIR-V manifest {manifest}: {SPV_FIX}") from exc
        self._dir = manifest.parent
        self._digests: dict[str, str] = {}

    def get(self, source: str, defines: dict[str, str]) -> ShaderCode:
        name = variant_name(source, defines)
        entry = self._entries.get(name)
        spv = self._dir / name
        if entry is None or not spv.is_file():
            raise UserError(f"missing SPIR-V variant {name}: {SPV_FIX}")
        if source not in self._digests:
            self._digests[source] = source_digest(source)
        if entry["source_sha256"] != self._digests[source]:
            raise UserError(f"stale SPIR-V: shaders/glsl/{source} changed since it was compiled; {SPV_FIX}")
        code = spv.read_bytes()
        if hashlib.sha256(code).hexdigest() != entry["spv_sha256"]:
            raise UserError(f"SPIR-V file {name} does not match its manifest: {SPV_FIX}")
        return ShaderCode(name, code)


def stale_variants(manifest: Path = MANIFEST) -> list[str]:
    """Names of variants whose committed SPIR-V does not match the current sources (for tests)."""
    try:
        entries = json.loads(manifest.read_text())["variants"]
    except (OSError, ValueError, KeyError):
        return ["manifest"]
    bad = []
    for source, defines in variants():
        name = variant_name(source, defines)
        e = entries.get(name)
        spv = manifest.parent / name
        if (e is None or not spv.is_file() or e["source_sha256"] != source_digest(source)
                or e["spv_sha256"] != _file_digest(spv)):
            bad.append(name)
    return bad


def build(glslang: str = "glslangValidator", spirv_val: str = "spirv-val", out_dir: Path = SPV_DIR,
          reflection: bool = False) -> int:
    """Compile and spirv-val every variant into out_dir, one glslangValidator per core at a time, and write
    the manifest (the same bytes whatever the order the jobs finish in). reflection: also write glslang's
    reflection of each (`-q`, which leaves the SPIR-V's bytes alone) as NAME.reflection beside it (the tests
    check the shader interface from one build)."""
    import concurrent.futures

    if INSTALLED and out_dir == SPV_DIR:
        print("error: this is an installed vkd20: its SPIR-V is shipped, not built here", file=sys.stderr)
        return 1
    out_dir.mkdir(parents=True, exist_ok=True)

    def compile_one(source: str, defines: dict[str, str]):
        """(name, manifest entry) or (name, the failed step's output and command)."""
        name = variant_name(source, defines)
        out = out_dir / name
        cmd = [glslang, "-V", *(["-q"] if reflection else []), "--target-env", "vulkan1.1",
               *[f"-D{k}={v}" for k, v in sorted(defines.items())], "-o", str(out), str(GLSL_DIR / source)]
        for step in (cmd, [spirv_val, "--target-env", "vulkan1.1", str(out)]):
            res = subprocess.run(step, capture_output=True, text=True)
            if res.returncode != 0:
                return name, (res.stdout + res.stderr, " ".join(step))
            if reflection and step is cmd:
                (out_dir / f"{name}.reflection").write_text(res.stdout)
        return name, {"source": source, "defines": defines, "source_sha256": source_digest(source),
                      "spv_sha256": _file_digest(out)}

    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        done = list(pool.map(lambda v: compile_one(*v), variants()))
    for _, entry in done:
        if isinstance(entry, tuple):
            sys.stderr.write(entry[0])
            print(f"error: {entry[1]} failed", file=sys.stderr)
            return 1
    entries = dict(sorted(done))
    for old in out_dir.glob("*.spv"):
        if old.name not in entries:
            old.unlink()
    (out_dir / "manifest.json").write_text(json.dumps({"variants": entries}, indent=1, sort_keys=True) + "\n")
    print(f"compiled and validated {len(entries)} SPIR-V variants into {out_dir}")
    return 0


if __name__ == "__main__":
    if "--check" in sys.argv[1:]:
        stale = stale_variants()
        if stale:
            print(f"error: {len(stale)} committed SPIR-V variant(s) are stale or missing "
                  f"(e.g. {stale[0]}): run `make spv` and commit shaders/spv", file=sys.stderr)
            sys.exit(1)
        print("SPIR-V is current")
        sys.exit(0)
    if "--if-stale" in sys.argv[1:]:
        stale = stale_variants()
        if not stale:
            print("SPIR-V is current")
            sys.exit(0)
        print(f"{len(stale)} SPIR-V variant(s) stale, rebuilding")
    sys.exit(build())
