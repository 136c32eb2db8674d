#version 450
// Tessellation evaluation (lab 3.4): interpolate, displace along the original surface normal, then
// apply model/view/projection. Shading normals come from one of two places:
//   default (displacement.normals = "vertex"): the lab's method, rebuilt here from two neighbouring
//     displaced points and interpolated over the triangle grid;
//   PIXEL_NORMALS ("pixel"): the fragment stage computes them from the map's gradient through the
//     base surface's UV -> position Jacobian, which this stage passes on (no triangle grid in shading).
//
// Winding: Vulkan's tessellation domain origin is upper-left, GL's lower-left, which mirrors the domain.
// A GL shader's `ccw` therefore emits clockwise triangles here; `cw` restores the patch's own
// (counter-clockwise, outward) winding, so back-face culling keeps working. Tested in test_displacement.
// SPACING is one of equal_spacing, fractional_even_spacing, fractional_odd_spacing (a SPIR-V variant).
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(triangles, SPACING, cw) in;

layout(set = 0, binding = 4) uniform sampler2D displacement_map;

// How the map is read is fixed per pipeline by a specialization constant (vkd20/effects/displacement.py),
// not read from the uniform block: lavapipe (Mesa 22.3) "inlines" uniforms that steer branches by
// compiling a new TES at every descriptor bind, which cost about 9 ms and leaked 0.34 MB per frame.
// The Gaussian is paid once, at load: the uploaded map is already filtered, so it is one bilinear tap.
// GL has no specialization constants: a GL port would pass these as #defines.
layout(constant_id = 0) const int SAMPLING = 1;        // 0 nearest texel, 1 bilinear (of the filtered map)

layout(location = 0) in vec3 tcPosition[];
layout(location = 1) in vec3 tcNormal[];
layout(location = 2) in vec2 tcTexCoord[];
#ifdef TANGENTS
layout(location = 3) in vec4 tcTangent[];
#endif

layout(location = 0) out vec3 teWorldPos;
layout(location = 1) out vec3 teNormal;
layout(location = 2) out vec2 teTexCoord;
#ifdef TANGENTS
layout(location = 3) out vec4 teTangent;
#endif
#ifdef PIXEL_NORMALS
layout(location = 4) out vec3 teJacU;     // d(world position)/du of the base surface
layout(location = 5) out vec3 teJacV;     // d(world position)/dv
#endif

float displacement(vec2 uv) {
    if (SAMPLING == 0) {   // the lab's single texel (Figure 4b)
        ivec2 size = textureSize(displacement_map, 0);
        ivec2 texel = clamp(ivec2(floor(uv * vec2(size))), ivec2(0), size - 1);
        return texelFetch(displacement_map, texel, 0).r;
    }
    return textureLod(displacement_map, uv, 0.0).r;
}

// Position and texture coordinate of the tessellated vertex. On a patch edge both are computed from the
// two edge end points alone, ordered the same way in both patches that share the edge, so both produce
// bit-identical vertices and displacements (no cracks); `precise` stops the compiler from fusing or
// reordering that arithmetic.
// The normal is interpolated the same way (a smooth mesh's corners differ; shared corners are equal, so
// the displaced points on a shared edge are too).
void patch_point(vec3 b, out vec3 p, out vec2 uv, out vec3 nrm) {
    precise vec3 pp;
    precise vec2 tt;
    precise vec3 nn;
    if (b.x == 0.0 || b.y == 0.0 || b.z == 0.0) {
        int ia; int ib; float wa; float wb;
        if (b.x == 0.0) { ia = 1; ib = 2; wa = b.y; wb = b.z; }
        else if (b.y == 0.0) { ia = 2; ib = 0; wa = b.z; wb = b.x; }
        else { ia = 0; ib = 1; wa = b.x; wb = b.y; }
        vec3 pa = tcPosition[ia]; vec3 pb = tcPosition[ib];
        vec2 ua = tcTexCoord[ia]; vec2 ub = tcTexCoord[ib];
        vec3 na = tcNormal[ia]; vec3 nb = tcNormal[ib];
        // Canonical order: lexicographically smaller end point first.
        bool swap_ends = pb.x < pa.x || (pb.x == pa.x && (pb.y < pa.y || (pb.y == pa.y && pb.z < pa.z)));
        if (swap_ends) {
            vec3 tp = pa; pa = pb; pb = tp; vec2 tu = ua; ua = ub; ub = tu; float tw = wa; wa = wb; wb = tw;
            vec3 tn = na; na = nb; nb = tn;
        }
        pp = pa * wa + pb * wb;
        tt = ua * wa + ub * wb;
        nn = na * wa + nb * wb;
    } else {
        pp = tcPosition[0] * b.x + tcPosition[1] * b.y + tcPosition[2] * b.z;
        tt = tcTexCoord[0] * b.x + tcTexCoord[1] * b.y + tcTexCoord[2] * b.z;
        nn = tcNormal[0] * b.x + tcNormal[1] * b.y + tcNormal[2] * b.z;
    }
    p = pp;
    uv = tt;
    nrm = nn;
}

void main() {
    vec3 e1 = tcPosition[1] - tcPosition[0];
    vec3 e2 = tcPosition[2] - tcPosition[0];
    vec2 t1 = tcTexCoord[1] - tcTexCoord[0];
    vec2 t2 = tcTexCoord[2] - tcTexCoord[0];
    // A flat patch's normal is the original surface's (the parent triangle's, for a refined mesh), the same
    // in every sub-patch: the displacement direction never depends on how finely the mesh was split. A
    // smooth mesh's is interpolated from its corners.
    vec3 v;
    vec2 uv;
    vec3 nv;
    patch_point(gl_TessCoord, v, uv, nv);
    bool flat_patch = tcNormal[0] == tcNormal[1] && tcNormal[0] == tcNormal[2];
    vec3 n = normalize(flat_patch ? tcNormal[0] : nv);
    float scale = u.tess.z;
    precise vec3 p = v + n * (scale * displacement(uv));

    vec4 world = u.model * vec4(p, 1.0);
    teWorldPos = world.xyz;
    teTexCoord = uv;
#ifdef PIXEL_NORMALS
    // [e1 e2] = [Pu Pv] [[du1 du2], [dv1 dv2]] solved for Pu, Pv (the lab's (5)-(7) without its erratum).
    float det = t1.x * t2.y - t1.y * t2.x;
    vec3 pu = det != 0.0 ? (t2.y * e1 - t1.y * e2) / det : vec3(0.0);
    vec3 pv = det != 0.0 ? (t1.x * e2 - t2.x * e1) / det : vec3(0.0);
    teJacU = mat3(u.model) * pu;
    teJacV = mat3(u.model) * pv;
    teNormal = mat3(u.normal_matrix) * n;
#else
    // Lab eq. (13) steps by 0.02*|e1|*e1, which has units of length squared and so changes with the
    // size of the die. A fixed fraction h of the edge vector (and of the UV edge) is scale-invariant.
    float h = u.tess.w;
    vec3 p1 = v + h * e1 + n * (scale * displacement(uv + h * t1));
    vec3 p2 = v + h * e2 + n * (scale * displacement(uv + h * t2));
    vec3 dn = cross(p1 - p, p2 - p);
    vec3 normal = dot(dn, dn) > 0.0 ? normalize(dn) : n;
    teNormal = mat3(u.normal_matrix) * normal;
#endif
#ifdef TANGENTS
    teTangent = vec4(mat3(u.model) * tcTangent[0].xyz, tcTangent[0].w);
#endif
    gl_Position = u.proj * u.view * world;
}
