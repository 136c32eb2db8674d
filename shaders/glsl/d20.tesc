#version 450
// Tessellation control: pass the patch through and set the levels (lab 3.4, "how much to tessellate").
//
// Fixed (the lab's): one inner and one outer level from the scene, the same for every edge.
// ADAPTIVE (displacement.levels = "adaptive"): each edge's level from that edge alone -- its length in
// pixels were it facing the camera at its distance, over displacement.pixels_per_segment (not its
// foreshortened projection: at a grazing view the engraving's walls are what one sees, and they need the
// surface sampled as finely as face-on), or 1 where the map is zero all along it (a
// per-edge flag computed at load, the same for both patches sharing the edge) -- so neighbours always
// agree and no crack can open; the inner level from the patch's content: 1 where the map is flat inside
// the patch's UV footprint, else the largest of its edges' on-screen levels. A patch that cannot be seen
// gets outer level 0, which discards it: wholly outside one plane of the view frustum (its corners and
// the same corners displaced by the full scale), or, for an engraving, facing away from the camera (its
// surface lies behind its own face, which faces away; the rasteriser would cull it anyway).
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(vertices = 3) out;

layout(location = 0) in vec3 vPosition[];
layout(location = 1) in vec3 vNormal[];
layout(location = 2) in vec2 vTexCoord[];
#ifdef TANGENTS
layout(location = 3) in vec4 vTangent[];
#endif
#ifdef ADAPTIVE
layout(location = 4) in vec4 vPatch[];    // x, y, z: the map is non-zero along edge 0, 1, 2; w: inside
#endif

layout(location = 0) out vec3 tcPosition[];
layout(location = 1) out vec3 tcNormal[];
layout(location = 2) out vec2 tcTexCoord[];
#ifdef TANGENTS
layout(location = 3) out vec4 tcTangent[];
#endif

#ifdef ADAPTIVE
// A specialization constant, not `u.tess.z <= 0.0`: lavapipe recompiles shaders whose branches depend on
// uniforms at every descriptor bind (see d20.tese), which leaked 0.5 MB per frame here.
layout(constant_id = 0) const bool ENGRAVED = true;      // displacement.scale <= 0

// Segments for the edge a-b: pixels per world unit at the edge's middle (0.5 * height * proj[1][1] / z)
// times its length, over the target, within [1, maxTessellationLevel]. Symmetric in a and b.
float screen_level(vec3 a, vec3 b) {
    vec3 mid = (a + b) * 0.5;
    float z = max(-(u.view * (u.model * vec4(mid, 1.0))).z, u.depth_range.x);
    float pixels = distance(a, b) * (0.5 * u.viewport.y * abs(u.proj[1][1])) / z;   // [1][1] < 0: y down
    return clamp(pixels / u.viewport.z, 1.0, u.viewport.w);
}

bool invisible() {
    // Engraved relief lies below the surface: hidden where the surface faces away (a flat patch: its
    // normal at one corner; a smooth one: at all three). vkd20/relief/adaptive.py mirrors this test.
    vec3 eye = (inverse(u.model) * vec4(u.eye.xyz, 1.0)).xyz;
    bool flat_patch = vNormal[0] == vNormal[1] && vNormal[0] == vNormal[2];
    bool away = dot(normalize(vNormal[0]), eye - vPosition[0]) < 0.0;
    if (!flat_patch) {
        away = away && dot(normalize(vNormal[1]), eye - vPosition[1]) < 0.0
                    && dot(normalize(vNormal[2]), eye - vPosition[2]) < 0.0;
    }
    if (ENGRAVED && away) {
        return true;
    }
    bvec4 all_lo = bvec4(true);     // every point beyond x = -w, y = -w, x = w, y = w
    bool all_near = true;           // every point in front of the near plane (z < 0)
    bool all_far = true;
    for (int i = 0; i < 6; ++i) {
        vec3 p = vPosition[i % 3] + (i < 3 ? vec3(0.0) : normalize(vNormal[i % 3]) * u.tess.z);
        vec4 c = u.proj * u.view * u.model * vec4(p, 1.0);
        all_lo = bvec4(all_lo.x && c.x < -c.w, all_lo.y && c.y < -c.w, all_lo.z && c.x > c.w, all_lo.w && c.y > c.w);
        all_near = all_near && c.z < 0.0;
        all_far = all_far && c.z > c.w;
    }
    return any(all_lo) || all_near || all_far;
}
#endif

void main() {
    tcPosition[gl_InvocationID] = vPosition[gl_InvocationID];
    tcNormal[gl_InvocationID] = vNormal[gl_InvocationID];
    tcTexCoord[gl_InvocationID] = vTexCoord[gl_InvocationID];
#ifdef TANGENTS
    tcTangent[gl_InvocationID] = vTangent[gl_InvocationID];
#endif
    if (gl_InvocationID == 0) {
#ifdef ADAPTIVE
        if (invisible()) {
            gl_TessLevelOuter[0] = 0.0;
            gl_TessLevelOuter[1] = 0.0;
            gl_TessLevelOuter[2] = 0.0;
            gl_TessLevelInner[0] = 0.0;
            return;
        }
        // Outer level i belongs to the edge opposite vertex i (where gl_TessCoord[i] == 0).
        float s0 = screen_level(vPosition[1], vPosition[2]);
        float s1 = screen_level(vPosition[2], vPosition[0]);
        float s2 = screen_level(vPosition[0], vPosition[1]);
        gl_TessLevelOuter[0] = vPatch[0].x > 0.0 ? s0 : 1.0;
        gl_TessLevelOuter[1] = vPatch[0].y > 0.0 ? s1 : 1.0;
        gl_TessLevelOuter[2] = vPatch[0].z > 0.0 ? s2 : 1.0;
        gl_TessLevelInner[0] = vPatch[0].w > 0.0 ? max(s0, max(s1, s2)) : 1.0;
#else
        gl_TessLevelInner[0] = u.tess.x;
        gl_TessLevelOuter[0] = u.tess.y;
        gl_TessLevelOuter[1] = u.tess.y;
        gl_TessLevelOuter[2] = u.tess.y;
#endif
    }
}
