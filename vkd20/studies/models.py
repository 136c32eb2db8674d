"""`bench --study models`: what a user's own model costs to load. A UV sphere of about 100 k triangles as an
indexed OBJ without normals (smooth normals computed), the same with vn, as .glb and as .gltf with its
buffer embedded (base64), each rendered texture-only at 256x256 by the CLI in a fresh process, alternated
with the d20; the whole process timed and the frame's mesh phase (parse, normals, tangents) from its
sidecar."""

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
from vkd20.studies.common import StudyRun, markdown_table, write_indexed_obj

COLUMNS = ["case", "triangles", "file_mb", "process_s_median", "mesh_ms_median", "runs"]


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
    finally:
        for p in (*files.values(), out, Path(f"{out}.json")):
            p.unlink(missing_ok=True)
    return [{"case": c, "triangles": 20 if p is None else mesh.face_count,
             "file_mb": round(sizes[c], 1), "process_s_median": statistics.median(times[c]),
             "mesh_ms_median": statistics.median(mesh_ms[c]), "runs": repeats} for c, p in cases.items()]


def run(ctx: StudyRun) -> None:
    rows = models_study(ctx.out, 1 if ctx.quick else 3)
    ctx.write("models", rows, COLUMNS, f"Whole `python -m vkd20 render --effects texture` processes on {ctx.device}, "
              "alternated; `mesh_ms` is the frame's mesh phase (parse, normals, tangents) from its sidecar.\n\n"
              + markdown_table(rows, COLUMNS))
