#version 450
// Tessellation evaluation (lab 3.4): interpolate, displace along the patch normal, rebuild the normal
// from two neighbouring displaced points, then apply model/view/projection.
//
// Winding: Vulkan's tessellation domain origin is upper-left, GL's lower-left, which mirrors the domain.
// A GL shader's `ccw` therefore emits clockwise triangles here; `cw` restores the patch's own
// (counter-clockwise, outward) winding, so back-face culling keeps working. Tested in test_displacement.
// SPACING is one of equal_spacing, fractional_even_spacing, fractional_odd_spacing (a SPIR-V variant).
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(triangles, SPACING, cw) in;

layout(set = 0, binding = 4) uniform sampler2D displacement_map;

// How the map is read is fixed per pipeline by specialization constants (vkd20/effects/displacement.py),
// not read from the uniform block: with a radius known at compile time the Gaussian loop unrolls and its
// weights fold to constants, and lavapipe (Mesa 22.3) no longer "inlines" these uniforms by compiling a
// new TES at every descriptor bind, which cost about 9 ms a frame and leaked about 0.34 MB per frame.
// GL has no specialization constants: the GL twin would pass them as #defines.
layout(constant_id = 0) const int SAMPLING = 2;        // 0 nearest texel, 1 bilinear, 2 Gaussian
layout(constant_id = 1) const int KERNEL_RADIUS = 2;   // Gaussian taps (2r+1)^2
layout(constant_id = 2) const float SIGMA = 1.0;       // Gaussian sigma in texels

layout(location = 0) in vec3 tcPosition[];
layout(location = 1) in vec3 tcNormal[];
layout(location = 2) in vec2 tcTexCoord[];
#ifdef NORMALMAP
layout(location = 3) in vec4 tcTangent[];
#endif

layout(location = 0) out vec3 teWorldPos;
layout(location = 1) out vec3 teNormal;
layout(location = 2) out vec2 teTexCoord;
#ifdef NORMALMAP
layout(location = 3) out vec4 teTangent;
#endif

// One value of the displacement map: a single texel (the lab's jagged Figure 4b), one bilinear tap,
// or a normalised Gaussian over (2r+1)^2 bilinear taps (Figure 4a).
float displacement(vec2 uv) {
    if (SAMPLING == 0) {
        ivec2 size = textureSize(displacement_map, 0);
        ivec2 texel = clamp(ivec2(floor(uv * vec2(size))), ivec2(0), size - 1);
        return texelFetch(displacement_map, texel, 0).r;
    }
    if (SAMPLING == 1) {
        return textureLod(displacement_map, uv, 0.0).r;
    }
    const int radius = KERNEL_RADIUS;
    const float sigma = SIGMA;
    vec2 texel = 1.0 / vec2(textureSize(displacement_map, 0));
    float sum = 0.0;
    float weights = 0.0;
    for (int j = -radius; j <= radius; ++j) {
        for (int i = -radius; i <= radius; ++i) {
            float w = exp(-float(i * i + j * j) / (2.0 * sigma * sigma));
            sum += w * textureLod(displacement_map, uv + vec2(i, j) * texel, 0.0).r;
            weights += w;
        }
    }
    return sum / weights;
}

// Position of the tessellated vertex. On a patch edge it is computed from the two edge end points
// alone, ordered the same way in both patches that share the edge, so both produce bit-identical
// vertices (no cracks); `precise` stops the compiler from fusing or reordering that arithmetic.
precise vec3 patch_point(vec3 b) {
    precise vec3 p;
    if (b.x == 0.0 || b.y == 0.0 || b.z == 0.0) {
        vec3 pa; vec3 pb; float ta; float tb;
        if (b.x == 0.0) { pa = tcPosition[1]; pb = tcPosition[2]; ta = b.y; tb = b.z; }
        else if (b.y == 0.0) { pa = tcPosition[2]; pb = tcPosition[0]; ta = b.z; tb = b.x; }
        else { pa = tcPosition[0]; pb = tcPosition[1]; ta = b.x; tb = b.y; }
        // Canonical order: lexicographically smaller end point first.
        bool swap_ends = pb.x < pa.x || (pb.x == pa.x && (pb.y < pa.y || (pb.y == pa.y && pb.z < pa.z)));
        if (swap_ends) { vec3 tp = pa; pa = pb; pb = tp; float tt = ta; ta = tb; tb = tt; }
        p = pa * ta + pb * tb;
    } else {
        p = tcPosition[0] * b.x + tcPosition[1] * b.y + tcPosition[2] * b.z;
    }
    return p;
}

void main() {
    vec3 b = gl_TessCoord;
    vec3 e1 = tcPosition[1] - tcPosition[0];
    vec3 e2 = tcPosition[2] - tcPosition[0];
    vec2 t1 = tcTexCoord[1] - tcTexCoord[0];
    vec2 t2 = tcTexCoord[2] - tcTexCoord[0];
    vec3 n = normalize(cross(e1, e2));

    precise vec3 v = patch_point(b);
    vec2 uv = tcTexCoord[0] * b.x + tcTexCoord[1] * b.y + tcTexCoord[2] * b.z;
    float scale = u.tess.z;
    precise vec3 p = v + n * (scale * displacement(uv));

    // Lab eq. (13) steps by 0.02*|e1|*e1, which has units of length squared and so changes with the
    // size of the die. A fixed fraction h of the edge vector (and of the UV edge) is scale-invariant.
    float h = u.tess.w;
    vec3 p1 = v + h * e1 + n * (scale * displacement(uv + h * t1));
    vec3 p2 = v + h * e2 + n * (scale * displacement(uv + h * t2));
    vec3 dn = cross(p1 - p, p2 - p);
    vec3 normal = dot(dn, dn) > 0.0 ? normalize(dn) : n;

    vec4 world = u.model * vec4(p, 1.0);
    teWorldPos = world.xyz;
    teNormal = mat3(u.normal_matrix) * normal;
    teTexCoord = uv;
#ifdef NORMALMAP
    teTangent = vec4(mat3(u.model) * tcTangent[0].xyz, tcTangent[0].w);
#endif
    gl_Position = u.proj * u.view * world;
}
