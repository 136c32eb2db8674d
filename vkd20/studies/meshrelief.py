"""`bench --study meshrelief`: what the relief mesh (vkd20/relief/displaced.py) costs to build and hold, per
sub-patch grid and level, for the default map: the sub-patches and their flags once per mesh and map, then
a mesh per view (here every sub-patch drawn, every relief one at one level: the most a view at that level
can cost; a view's own mesh holds only its visible sub-patches, each at its own level). Bytes are the CPU
arrays (float32 positions, normals, uvs and the per-vertex Jacobian); the vertex buffer holds the same."""

from __future__ import annotations

import time

from vkd20.effects.meshrelief import height_texels
from vkd20.frame.description import FramePlanner, cpu_bytes
from vkd20.model.mesh import d20
from vkd20.relief.displaced import ReliefPatches
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import StudyRun, markdown_table

COLUMNS = ["case", "map", "subdivide", "lod", "triangles", "build_ms", "mb", "patches_ms"]


def build_costs(subdivides=(8, 16), lods=(1, 2, 4, 8, 16), shrinks=(1, 2, 4)) -> list[dict]:
    """Every sub-patch at one level, per grid of sub-patches and per size of the map (the default map, then
    its means over 2x2 and 4x4 texels: the flags' cost follows the texels, the build's the triangles)."""
    full = height_texels(load_scene("meshrelief"))
    rows = []
    for shrink in shrinks:
        h, w = full.shape[0] // shrink, full.shape[1] // shrink
        texels = full[:h * shrink, :w * shrink].reshape(h, shrink, w, shrink).mean(axis=(1, 3)).round().astype(
            full.dtype) if shrink > 1 else full
        for k in subdivides if shrink == 1 else subdivides[-1:]:
            t = time.perf_counter()
            patches = ReliefPatches(d20(), texels, k)
            patches_ms = (time.perf_counter() - t) * 1e3
            for lod in lods if shrink == 1 else lods[2:4]:
                t = time.perf_counter()
                mesh = patches.build(texels, -0.1, patches.uniform(lod))
                build_ms = (time.perf_counter() - t) * 1e3
                mb = cpu_bytes(mesh) / 2**20
                rows.append({"case": f"map {w}x{h}, subdivide {k}, lod {lod}", "map": f"{w}x{h}", "subdivide": k,
                             "lod": lod, "triangles": mesh.face_count, "build_ms": build_ms, "mb": mb,
                             "patches_ms": patches_ms})
    return rows


def view_costs(cameras) -> list[dict]:
    """A view's own mesh (its visible sub-patches, each at its own levels), built as a frame builds it:
    (name, size, [camera] table or None) per row."""
    scene0 = load_scene("meshrelief")
    texels = height_texels(scene0)
    t = time.perf_counter()
    patches = ReliefPatches(d20(), texels, scene0.meshrelief.subdivide)
    patches_ms = (time.perf_counter() - t) * 1e3
    rows = []
    for name, size, camera in cameras:
        scene = with_overrides(scene0, size=[size, size], **({"camera": camera} if camera else {}))
        gpu = FramePlanner().prepare(scene, max_level=64.0).gpu
        m = gpu.scene.meshrelief
        t = time.perf_counter()
        lv = patches.view(gpu.matrices, scene.size, m.pixels_per_segment, gpu.scene.camera.eye, m.scale,
                          gpu.scene.camera.near, m.max_lod)
        mesh = patches.build(texels, m.scale, lv)
        build_ms = (time.perf_counter() - t) * 1e3
        mb = cpu_bytes(mesh) / 2**20
        rows.append({"case": f"view: {name}, {size}x{size}", "map": f"{texels.shape[1]}x{texels.shape[0]}",
                     "subdivide": scene0.meshrelief.subdivide,
                     "lod": f"up to {int(lv.level.max())}", "triangles": mesh.face_count, "build_ms": build_ms,
                     "mb": mb, "patches_ms": patches_ms})
    return rows


def run(ctx: StudyRun) -> None:
    from vkd20.studies.convergence import close_up_camera

    rows = build_costs(lods=(1, 2, 4) if ctx.quick else (1, 2, 4, 8, 16))
    rows += view_costs([("default camera", 512, None), ("default camera", 800, None),
                        *((f"close-up {a:g} deg", 800, close_up_camera(a, 1.2)) for a in (0.0, 60.0, 80.0))])
    ctx.write("meshrelief", rows, COLUMNS, f"Building the relief mesh on {ctx.device}'s CPU (one thread of numpy): "
              "every sub-patch at one level (the most a view at that level can cost), then the views of the "
              "relief study, each its own visible sub-patches at their own levels (what a frame builds when "
              "its levels change; a still camera reuses it).\n\n" + markdown_table(rows, COLUMNS))
