"""Issue 12: a catalogue of hard and bad input through the real CLI, each case in its own process and folder.

For every case: the exit code, exactly one line on stderr for a failure (none for a success), no
traceback or numpy warning, no file left behind but the expected outputs, and finite pixels on success.
The cases run in a pool of processes (2 at a time, one per core), about 30 s in all.
"""

from __future__ import annotations

import os
import resource
import signal
import struct
import subprocess
import sys
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from vkd20.model.mesh import d20, subdivide

ROOT = Path(__file__).resolve().parent.parent


def _png_header_only(path: Path, width: int, height: int) -> None:
    """A 'decompression bomb': a valid PNG header announcing width x height, a few bytes on disk."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))


def _obj(path: Path, scale: float = 1.0, uv=None, comment: bytes = b"", mesh=None) -> None:
    m = mesh or d20()
    lines = [b"# " + comment] if comment else []
    with np.errstate(invalid="ignore"):          # 0 * inf on purpose for the non-finite case
        pos = m.positions * scale
    lines += [f"v {float(x)!r} {float(y)!r} {float(z)!r}".encode() for x, y, z in pos]
    uvs = m.uvs if uv is None else np.broadcast_to(uv, m.uvs.shape)
    lines += [f"vt {float(u)!r} {float(w)!r}".encode() for u, w in uvs]
    lines += [f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}".encode() for i in range(1, len(m.positions), 3)]
    path.write_bytes(b"\n".join(lines) + b"\n")


@dataclass
class Case:
    name: str
    argv: list[str]
    code: int
    expect: str = ""                       # a substring of the one error line (failures)
    outputs: tuple[str, ...] = ()          # files a success writes
    setup: object = None                   # fn(folder) -> None, run before the case
    env: dict = field(default_factory=dict)
    fsize: int | None = None               # RLIMIT_FSIZE in bytes (`ulimit -f`)


SMALL = ["--size", "32x32", "--samples", "1"]

CASES = [
    # --- valid but hard: render finite output, exit 0 -------------------------------------------
    Case("latin1-comment-obj", ["--scene", "lab3-1-texture", "--set", "mesh='die.obj'", *SMALL, "-o", "o.npy"], 0,
         outputs=("o.npy", "o.npy.json"),
         setup=lambda d: _obj(d / "die.obj", comment="caf\xe9 \xff".encode("latin-1"))),
    Case("grazing-camera", ["--camera", "0,89.9,3", *SMALL, "-o", "o.npy"], 0, outputs=("o.npy", "o.npy.json")),
    Case("bright-light", ["--scene", "lab3-3-normalmap", "--set", "light.intensity=1e6", "--set",
                          "material.specular=1e6", *SMALL, "-o", "o.npy"], 0, outputs=("o.npy", "o.npy.json")),
    Case("huge-but-allowed-mesh", ["--scene", "full", "--effects", "texture", "--set", "mesh='big.obj'",
                                   "--camera", "20,20,4e5",
                                   "--set", "camera.far=1e6", "--set", "camera.near=1", *SMALL, "-o", "o.npy"], 0,
         outputs=("o.npy", "o.npy.json"), setup=lambda d: _obj(d / "big.obj", scale=1e5)),
    Case("tiny-die", ["--scene", "full", "--effects", "texture", "--set", "mesh='tiny.obj'", "--camera", "20,20,4e-5",
                      "--set", "camera.near=1e-6", "--set", "camera.far=1", *SMALL, "-o", "o.png"], 0,
         outputs=("o.png", "o.png.json"), setup=lambda d: _obj(d / "tiny.obj", scale=1e-5)),
    # issue 23: scales, depth ranges and fields of view that used to be refused
    Case("near-1e-30", ["--set", "camera.near=1e-30", *SMALL, "-o", "o.png"], 0, outputs=("o.png", "o.png.json")),
    Case("infinite-far", ["--set", "camera.far=inf", *SMALL, "-o", "o.png"], 0, outputs=("o.png", "o.png.json")),
    Case("fov-1e-3", ["--set", "camera.fov_y=1e-3", "--camera", "0,0,2e5", "--set", "camera.near=1e5", "--set",
                      "camera.far=inf", *SMALL,
                      "-o", "o.png"], 0, outputs=("o.png", "o.png.json")),
    Case("mesh-1e20", ["--scene", "full", "--effects", "texture", "--set", "mesh='m.obj'", "--camera",
                       "20,20,4.6e20", "--set",
                       "camera.near=1e19", "--set", "camera.far=1e21", *SMALL, "-o", "o.png"], 0,
         outputs=("o.png", "o.png.json"), setup=lambda d: _obj(d / "m.obj", scale=1.38e20)),
    # issue 35: a model of the user's own (the `model` scene) is framed at any scale, in world units none given
    Case("model-fitted-1e20", ["--set", "mesh='m.obj'", *SMALL, "-o", "o.npy"], 0,
         outputs=("o.npy", "o.npy.json"), setup=lambda d: _obj(d / "m.obj", scale=1.38e20)),
    Case("model-fitted-1e-39", ["--set", "mesh='m.obj'", *SMALL, "-o", "o.npy"], 0,
         outputs=("o.npy", "o.npy.json"), setup=lambda d: _obj(d / "m.obj", scale=1e-39)),
    Case("mesh-1e-39", ["--scene", "full", "--effects", "texture", "--set", "mesh='m.obj'", "--camera",
                        "20,20,4e-39", "--set",
                        "camera.near=1e-40", "--set", "camera.far=1e-38", *SMALL, "-o", "o.png"], 0,
         outputs=("o.png", "o.png.json"), setup=lambda d: _obj(d / "m.obj", scale=1e-39)),
    # --- bad input: one line, exit 2, nothing written ------------------------------------------
    Case("decompression-bomb", ["--scene", "lab3-1-texture", "--set", "textures.albedo='bomb.png'", *SMALL,
                                "-o", "o.png"], 2, "at most 16384", setup=lambda d: _png_header_only(d / "bomb.png",
                                                                                                     40000, 40000)),
    Case("bomb-as-displacement", ["--scene", "tessellated", "--set", "textures.displacement='bomb.png'", *SMALL,
                                  "-o", "o.png"], 2, "is 40000x40000",
         setup=lambda d: _png_header_only(d / "bomb.png", 40000, 40000)),
    Case("nested-toml", ["--scene", "deep.toml", "-o", "o.png"], 2, "nested too deeply",
         setup=lambda d: (d / "deep.toml").write_text("a = " + "[" * 50000 + "]" * 50000 + "\n")),
    Case("huge-output", ["--size", "16384x16384", "--samples", "1", "-o", "o.png"], 2, "GiB budget"),
    Case("camera-at-1e151", ["--camera", "0,0,1e151", "-o", "o.png"], 2, "within +-1e+150"),
    Case("camera-1e30-from-the-die", ["--camera", "0,0,1e30", "-o", "o.png"], 2, "covers less than a pixel"),
    Case("near-1e-31", ["--set", "camera.near=1e-31", "-o", "o.png"], 2, "float32 depth underflows"),
    Case("standard-depth-1e8", ["--set", "camera.near=1e-7", "--set", "camera.depth='standard'", "-o", "o.png"], 2,
         "standard depth cannot resolve"),
    Case("fov-1e-10", ["--set", "camera.fov_y=1e-10", "-o", "o.png"], 2, "camera.fov_y: must be >= 0.001"),
    Case("intensity-1e39", ["--set", "light.intensity=1e39", "-o", "o.png"], 2, "light.intensity: must lie within"),
    Case("specular-1e39", ["--set", "material.specular=1e39", "-o", "o.png"], 2, "material.specular"),
    Case("mesh-1e151", ["--effects", "texture", "--set", "mesh='m.obj'", "-o", "o.png"], 2,
         "vertex position 8.51e+150 is beyond", setup=lambda d: _obj(d / "m.obj", scale=1e151)),
    Case("mesh-no-size", ["--effects", "texture", "--set", "mesh='m.obj'", "-o", "o.png"], 2,
         "the mesh has no size", setup=lambda d: _obj(d / "m.obj", scale=1e-160)),
    Case("mesh-inf", ["--effects", "texture", "--set", "mesh='m.obj'", "-o", "o.png"], 2, "non-finite vertex",
         setup=lambda d: _obj(d / "m.obj", scale=float("inf"))),
    Case("uv-nan", ["--effects", "texture", "--view", "uv", "--set", "mesh='m.obj'", "-o", "o.npy"], 2,
         "non-finite texture coordinate", setup=lambda d: _obj(d / "m.obj", uv=(float("nan"), 0.5))),
    Case("uv-inf", ["--effects", "none", "--view", "uv", "--set", "mesh='m.obj'", "-o", "o.npy"], 2,
         "non-finite texture coordinate", setup=lambda d: _obj(d / "m.obj", uv=(float("inf"), 0.5))),
    Case("uv-1e30", ["--effects", "none", "--view", "uv", "--set", "mesh='m.obj'", "-o", "o.npy"], 2,
         "texture coordinate 1e+30 is beyond", setup=lambda d: _obj(d / "m.obj", uv=(1e30, 0.5))),
    # a Gaussian below the floor is no filter (issue 23: rendered, not refused); a negative one is refused
    Case("sigma-1e-30", ["--scene", "tessellated", "--set", "displacement.sigma=1e-30", *SMALL, "-o", "o.png"], 0,
         outputs=("o.png", "o.png.json")),
    Case("sigma-negative", ["--set", "displacement.sigma=-1", "-o", "o.png"], 2, "displacement.sigma: must be >="),
    Case("top-down-camera", ["--camera", "30,90,3", *SMALL, "-o", "o.png"], 0, outputs=("o.png", "o.png.json")),
    Case("samples-true", ["--scene", "s.toml", "-o", "o.png"], 2, "samples: must be 1 or 4",
         setup=lambda d: (d / "s.toml").write_text("samples = true\n")),
    Case("five-million-chars", ["--scene", "s.toml", "-o", "o.png"], 2, "chars)",
         setup=lambda d: (d / "s.toml").write_text("[light]\ncolor = [" + "1," * 2_500_000 + "1]\n")),
    Case("dot-output", ["-o", "."], 2, "is a directory"),
    Case("dotfile-output", ["-o", ".png"], 2, "must end in .png or .npy"),
    Case("directory-output", ["-o", "d.png"], 2, "is a directory", setup=lambda d: (d / "d.png").mkdir()),
    Case("output-is-an-input", ["--scene", "lab3-1-texture", "--set", "textures.albedo='a.png'", "-o", "a.png"], 2,
         "is one of the scene's input files",
         setup=lambda d: (d / "a.png").write_bytes((ROOT / "data" / "numberline_hires.png").read_bytes())),
    Case("tessellation-budget", ["--scene", "lab3-4-as-written", "--set", "mesh='split.obj'", *SMALL,
                                 "-o", "o.png"], 2,
         "above the budget of 4,000,000: lower displacement.inner",
         setup=lambda d: _obj(d / "split.obj", mesh=subdivide(subdivide(subdivide(d20()))))),
    # --- failures while rendering or writing: one line, exit 1, nothing left ---------------------
    Case("ulimit-f-image", ["--scene", "lab3-1-texture", *SMALL, "-o", "o.npy"], 1,
         "cannot write o.npy: File too large", fsize=4096),
    Case("ulimit-f-sidecar", ["--scene", "lab3-1-texture", "--size", "4x4", "--samples", "1", "-o", "o.png"], 1,
         "cannot write o.png: File too large", fsize=1024),
    Case("gpu-timeout", ["--size", "400x400", "-o", "o.png"], 1, "did not finish within 0.001 s",
         env={"VKD20_FENCE_TIMEOUT_S": "0.001"}),
]


def _run(case: Case, folder: Path) -> subprocess.CompletedProcess:
    def limit():
        if case.fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (case.fsize, case.fsize))
    env = {**os.environ, "PYTHONWARNINGS": "default", **case.env}   # any numpy warning would reach stderr
    env.pop("VKD20_TRACEBACK", None)
    return subprocess.run([sys.executable, "-m", "vkd20", "render", *case.argv], capture_output=True, text=True,
                          cwd=folder, env=env, timeout=120, preexec_fn=limit)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    runs = {}
    for case in CASES:
        folder = tmp_path_factory.mktemp(case.name)
        if case.setup:
            case.setup(folder)
        runs[case.name] = (folder, set(os.listdir(folder)))
    with ThreadPoolExecutor(max_workers=2) as pool:
        done = dict(zip(runs, pool.map(lambda c: _run(c, runs[c.name][0]), CASES), strict=True))
    return {name: (*runs[name], done[name]) for name in runs}


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_hard_case(results, case):
    folder, before, p = results[case.name]
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert "Traceback" not in p.stderr and "Warning" not in p.stderr, p.stderr
    assert p.returncode == case.code, p.stderr
    if case.code == 0:
        assert lines == [], p.stderr
    else:
        assert len(lines) == 1 and lines[0].startswith("error:") and len(lines[0]) < 500, p.stderr[:2000]
        assert case.expect in lines[0], lines[0]
    left = set(os.listdir(folder)) - before
    assert left == set(case.outputs), f"left behind: {sorted(left)}"
    for name in case.outputs:
        if name.endswith(".npy"):
            img = np.load(folder / name)
            assert np.isfinite(img).all() and img[..., 3].max() > 0      # finite, and the die is there


# ---- the same promises in-process, where a failure can be injected at one exact step --------------
@pytest.mark.parametrize("errno_name", ["ENOSPC", "EROFS", "EACCES"])
@pytest.mark.parametrize("failing", ["image", "sidecar", "rename"])
def test_write_failures_leave_the_old_files_and_no_temporaries(tmp_path, capsys, monkeypatch, errno_name, failing):
    import errno

    from tests.test_cli import run_cli
    from vkd20.output import images

    out = tmp_path / "o.png"
    out.write_bytes(b"old image")
    (tmp_path / "o.png.json").write_text("old sidecar")
    real_write, real_replace = images.write_file, images.os.replace
    err = OSError(getattr(errno, errno_name), os.strerror(getattr(errno, errno_name)))

    def write(path, data):
        if (failing == "image" and path.name.startswith(".o.png.tmp")) or (
                failing == "sidecar" and path.name.startswith(".o.png.json.tmp")):
            real_write(path, data[: len(data) // 2])      # a partial temporary, then the failure
            raise err
        real_write(path, data)

    def replace(src, dst):
        if failing == "rename" and str(dst).endswith(".json"):
            raise err
        real_replace(src, dst)

    monkeypatch.setattr(images, "write_file", write)
    monkeypatch.setattr(images.os, "replace", replace)
    code, _, stderr = run_cli(capsys, "render", "--scene", "lab3-1-texture", "--size", "16x16", "-o", str(out))
    assert code == 1 and stderr.strip() == f"error: cannot write {out}: {os.strerror(err.errno)}"
    assert sorted(os.listdir(tmp_path)) == ["o.png", "o.png.json"]        # no temporaries, no backups
    assert out.read_bytes() == b"old image" and (tmp_path / "o.png.json").read_text() == "old sidecar"


def test_sigterm_during_the_write_leaves_no_temporary(tmp_path, capsys, monkeypatch):
    from tests.test_cli import run_cli
    from vkd20.output import images

    real_write = images.write_file

    def write(path, data):
        real_write(path, data[:10])
        os.kill(os.getpid(), signal.SIGTERM)     # arrives mid-write; the handler raises in this thread

    monkeypatch.setattr(images, "write_file", write)
    code, _, stderr = run_cli(capsys, "render", "--scene", "lab3-1-texture", "--size", "16x16",
                              "-o", str(tmp_path / "o.npy"))
    assert code == 143 and stderr.strip() == "terminated"
    assert os.listdir(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) is not None       # main() restored the previous handler


def test_a_read_only_output_folder_is_one_line_error(tmp_path, capsys, monkeypatch):
    """On a read-only file system creating the temporary fails with EROFS, and so does unlinking a name
    that is not there (Linux checks the mount before the name): both must end in the write's one-line
    error, with no file left. Simulated, since a test cannot mount a read-only file system."""
    import errno
    import os as os_module
    from pathlib import Path as PathType

    from tests.test_cli import assert_one_line_error, run_cli

    out_dir = tmp_path / "ro"
    out_dir.mkdir()
    real_open, real_unlink = open, PathType.unlink

    def ro_open(file, mode="r", *a, **k):
        if "w" in mode and str(file).startswith(str(out_dir)):
            raise OSError(errno.EROFS, os_module.strerror(errno.EROFS), str(file))
        return real_open(file, mode, *a, **k)

    def ro_unlink(self, missing_ok=False):
        if str(self).startswith(str(out_dir)):
            raise OSError(errno.EROFS, os_module.strerror(errno.EROFS), str(self))
        return real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr("builtins.open", ro_open)
    monkeypatch.setattr(PathType, "unlink", ro_unlink)
    code, _, err = run_cli(capsys, "render", "--effects", "none", "--size", "16x16", "-o", str(out_dir / "x.png"))
    monkeypatch.undo()
    assert_one_line_error(code, err, "Read-only file system", want_code=1)
    assert "internal failure" not in err and list(out_dir.iterdir()) == []
