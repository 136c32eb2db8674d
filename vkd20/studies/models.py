"""`bench --study models`: what a user's own model costs to load. A UV sphere of about 100 k triangles as an
indexed OBJ without normals (smooth normals computed), the same with vn, as .glb and as .gltf with its
buffer embedded (base64), each rendered texture-only at 256x256 by the CLI in a fresh process, alternated
with the d20; the whole process timed and the frame's mesh phase (parse, normals, tangents) from its
sidecar. And the first image a user gets of the sphere as a textured .glb (the atlas embedded) with
`vkd20 render MODEL` (its own scene, 800x800, 4x MSAA), beside the d20's default render, with each
process's peak RSS (`--profile`)."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from vkd20.assets.samples import sphere
from vkd20.model.gltf import write_gltf
from vkd20.model.normals import shading_normals
from vkd20.resources import DATA_DIR
from vkd20.scene.schema import Scene
from vkd20.studies.common import StudyRun, markdown_table, write_indexed_obj

COLUMNS = ["case", "triangles", "file_mb", "process_s_median", "mesh_ms_median", "peak_rss_mb_median", "runs"]
OWN_SCENE = "textured .glb, render MODEL (800x800, 4x MSAA)"
DEFAULT = "the d20's default render (800x800, 4x MSAA)"


def models_study(workdir: Path, repeats: int) -> list[dict]:
    mesh = sphere(224, 224)
    smooth = shading_normals(mesh, "smooth", 30.0)
    files = {"OBJ, no vn (smooth normals computed)": workdir / "sphere.obj",
             "OBJ with vn": workdir / "sphere-vn.obj", "glTF binary (.glb)": workdir / "sphere.glb",
             "glTF, embedded base64 buffer (.gltf)": workdir / "sphere.gltf"}
    write_indexed_obj(files["OBJ, no vn (smooth normals computed)"], mesh, normals=False)
    write_indexed_obj(files["OBJ with vn"], smooth, normals=True)
    write_gltf(smooth, files["glTF binary (.glb)"])
    write_gltf(smooth, files["glTF, embedded base64 buffer (.gltf)"])
    textured = workdir / "textured.glb"
    write_gltf(smooth, textured, albedo=DATA_DIR / Scene().textures.albedo)
    textured_mb = textured.stat().st_size / 1e6
    cases = {"the d20 (baseline)": None, **files}
    sizes = {c: 0.0 if p is None else p.stat().st_size / 1e6 for c, p in cases.items()}
    times: dict[str, list[float]] = {c: [] for c in cases}
    mesh_ms: dict[str, list[float]] = {c: [] for c in cases}
    out = workdir / "model.png"
    try:
        for _ in range(repeats):
            for case, path in cases.items():         # alternated, so drift hits every case alike
                argv = [sys.executable, "-m", "vkd20", "render", "--effects", "texture", "--size", "256x256",
                        "-o", str(out), *(["--set", f"mesh='{path}'", "--camera", "20,20,3.4"] if path else [])]
                t = time.perf_counter()
                res = subprocess.run(argv, capture_output=True, text=True, timeout=600)
                times[case].append(time.perf_counter() - t)
                if res.returncode != 0:
                    raise RuntimeError(f"{case}: {res.stderr.strip()}")
                side = json.loads(Path(f"{out}.json").read_text())
                mesh_ms[case].append(side["timings"].get("mesh_ms", 0.0))
        own = _first_images(textured, out, repeats)
    finally:
        for p in (*files.values(), textured, out, Path(f"{out}.json")):
            p.unlink(missing_ok=True)
    rows = [{"case": c, "triangles": 20 if p is None else mesh.face_count,
             "file_mb": round(sizes[c], 1), "process_s_median": statistics.median(times[c]),
             "mesh_ms_median": statistics.median(mesh_ms[c]), "peak_rss_mb_median": "", "runs": repeats}
            for c, p in cases.items()]
    for case, (secs, rss, mesh_phase) in own.items():
        rows.append({"case": case, "triangles": mesh.face_count if case == OWN_SCENE else 20,
                     "file_mb": round(textured_mb, 1) if case == OWN_SCENE else 0.0,
                     "process_s_median": statistics.median(secs),
                     "mesh_ms_median": statistics.median(mesh_phase), "peak_rss_mb_median": statistics.median(rss),
                     "runs": repeats})
    return rows


def _first_images(textured: Path, out: Path, repeats: int) -> dict[str, tuple[list, list, list]]:
    """Whole processes, alternated: the d20's default render and `render MODEL` of the textured .glb, each
    with --profile for its peak RSS: (seconds, MB, mesh ms) per case."""
    found: dict[str, tuple[list, list, list]] = {DEFAULT: ([], [], []), OWN_SCENE: ([], [], [])}
    for _ in range(repeats):
        for case, model in ((DEFAULT, []), (OWN_SCENE, [str(textured)])):
            argv = [sys.executable, "-m", "vkd20", "render", *model, "-o", str(out), "--profile"]
            t = time.perf_counter()
            res = subprocess.run(argv, capture_output=True, text=True, timeout=600)
            found[case][0].append(time.perf_counter() - t)
            if res.returncode != 0:
                raise RuntimeError(f"{case}: {res.stderr.strip()}")
            rss = [line.split()[-1] for line in res.stderr.splitlines() if line.startswith("peak RSS of the process")]
            found[case][1].append(float(rss[0]))
            found[case][2].append(json.loads(Path(f"{out}.json").read_text())["timings"].get("mesh_ms", 0.0))
    return found


def run(ctx: StudyRun) -> None:
    rows = models_study(ctx.out, 1 if ctx.quick else 3)
    ctx.write("models", rows, COLUMNS, f"Whole `python -m vkd20 render --effects texture` processes on {ctx.device}, "
              "alternated; `mesh_ms` is the frame's mesh phase (parse, normals, tangents) from its sidecar.\n\n"
              + markdown_table(rows, COLUMNS))
