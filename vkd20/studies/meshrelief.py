"""`bench --study meshrelief`: what the relief mesh (vkd20/reliefmesh.py) costs to build and hold, per
sub-patch grid and level of detail, for the default map: the sub-patches and their flags once per mesh and
map, then each level of detail (built once, cached). Bytes are the CPU arrays (float32 positions, normals,
uvs and the per-vertex Jacobian); the vertex buffer holds the same."""

from __future__ import annotations

import time

from vkd20.effects.meshrelief import height_texels
from vkd20.mesh import d20
from vkd20.reliefmesh import ReliefPatches
from vkd20.scene import load_scene
from vkd20.studies.common import StudyRun, markdown_table

COLUMNS = ["case", "subdivide", "lod", "triangles", "build_ms", "mb", "patches_ms"]


def build_costs(subdivides=(8, 16), lods=(1, 2, 4, 8, 16)) -> list[dict]:
    texels = height_texels(load_scene("meshrelief"))
    rows = []
    for k in subdivides:
        t = time.perf_counter()
        patches = ReliefPatches(d20(), texels, k)
        patches_ms = (time.perf_counter() - t) * 1e3
        for lod in lods:
            t = time.perf_counter()
            mesh = patches.build(texels, -0.1, lod)
            build_ms = (time.perf_counter() - t) * 1e3
            mb = sum(a.nbytes for a in (mesh.positions, mesh.normals, mesh.uvs, mesh.jacobian)) / 2**20
            rows.append({"case": f"subdivide {k}, lod {lod}", "subdivide": k, "lod": lod,
                         "triangles": mesh.face_count, "build_ms": build_ms, "mb": mb, "patches_ms": patches_ms})
    return rows


def run(ctx: StudyRun) -> None:
    rows = build_costs(lods=(1, 2, 4) if ctx.quick else (1, 2, 4, 8, 16))
    ctx.write("meshrelief", rows, COLUMNS, f"Building the relief mesh on {ctx.device}'s CPU (one thread of numpy).\n\n"
              + markdown_table(rows, COLUMNS))
