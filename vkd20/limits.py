"""The limits both back ends keep (the Vulkan renderer and its GL twin read the same numbers).

What a long-lived renderer keeps, least recently used first out (vkd20/frame/cache.py): a new texture file,
output size or mesh per frame holds memory flat instead of growing. And what a frame may ask for, refused
before any work."""

TEXTURE_BUDGET = 256 << 20        # bytes of uploaded texels (the albedo with mips is 28 MiB)
MESH_BUDGET = 256 << 20           # bytes of vertex data (a million-triangle OBJ with tangents is 144 MiB)
MAX_TARGETS = 4                   # render targets (output size x samples x format)
MAX_PIPELINES = 32
MAX_SAMPLERS = 16
MAX_SETS = 32                     # descriptor sets (Vulkan only: GL binds texture units per draw)

MAX_CPU_MESHES = 8                # parsed, refined, patch info and patch geometry: two scenes' worth
CPU_MESH_BUDGET = 256 << 20       # bytes of them (a relief mesh per view of a moving camera is tens of MB)

# A frame's tessellated triangles (4 M take about 10 s on lavapipe at 2 cores) and patches after
# subdivision (displacement.subdivide; vertex data about 6 MiB).
MAX_TESS_TRIANGLES = 4_000_000
MAX_PATCHES = 65_536
