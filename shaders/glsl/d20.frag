#version 450
// Fragment stage of the die: Blinn-Phong with one point light plus ambient (the lab's Lab-2 BRDF), in
// linear space. Each lab technique is compiled in only when its effect is on:
//   TEXTURE   (3.1) albedo from the number atlas            binding 1
//   ENVMAP    (3.2) mirror reflection from a cube image     binding 2
//   NORMALMAP (3.3) tangent-space normal map                binding 3
//   PIXEL_NORMALS (3.4, displacement.normals = "pixel") shading normals of the displaced surface from
//                 the displacement map's gradient                                              binding 4
// (DISPLACEMENT itself lives in d20.tesc/d20.tese and only changes what arrives here.)
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(location = 0) in vec3 fWorldPos;
layout(location = 1) in vec3 fNormal;
layout(location = 2) in vec2 fTexCoord;
#ifdef NORMALMAP
layout(location = 3) in vec4 fTangent;
#endif
#ifdef PIXEL_NORMALS
layout(location = 4) in vec3 fJacU;
layout(location = 5) in vec3 fJacV;
// RGBA16_UNORM: r height (Gaussian-filtered at load), g and b its gradient per texel, encoded at load
// (vkd20/effects/displacement.py with_gradient: 0.5 + 4 dh).
layout(set = 0, binding = 4) uniform sampler2D displacement_map;

// The displaced surface is S(u, v) = P(u, v) + s h(u, v) N, so dS/du = Pu + s h_u N and dS/dv = Pv + s h_v N:
// its normal, per pixel, from the map's gradient (central differences one texel apart, bilinearly read).
vec3 displaced_normal(vec3 n, vec2 uv) {
    vec2 size = vec2(textureSize(displacement_map, 0));
    vec2 g = (textureLod(displacement_map, uv, 0.0).gb - 0.5) * 0.25;   // dh per texel
    float hu = g.x * size.x;                                            // dh per unit of u
    float hv = g.y * size.y;
    float s = u.tess.z;    // the model is rigid (identity here), so object units are world units
    vec3 du = fJacU + s * hu * n;
    vec3 dv = fJacV + s * hv * n;
    vec3 m = cross(du, dv);
    float len2 = dot(m, m);
    if (!(len2 > 0.0)) return n;
    m *= inversesqrt(len2);
    return dot(m, n) < 0.0 ? -m : m;     // a mirrored UV map flips the cross product, not the surface
}
#endif

#ifdef TEXTURE
layout(set = 0, binding = 1) uniform sampler2D albedo_map;     // sRGB format: decoded to linear
#endif
#ifdef ENVMAP
layout(set = 0, binding = 2) uniform samplerCube environment;  // sRGB cube, seamless by definition
#endif
#ifdef NORMALMAP
layout(set = 0, binding = 3) uniform sampler2D normal_map;     // UNORM: data, never sRGB-decoded
#endif

layout(location = 0) out vec4 outColor;

void main() {
    vec3 n = normalize(fNormal);
#ifdef PIXEL_NORMALS
    n = displaced_normal(n, fTexCoord);
#endif
    vec3 tangent = vec3(0.0);
#ifdef NORMALMAP
    // Re-orthonormalise the interpolated frame (Gram-Schmidt), then rotate the sampled normal out of
    // tangent space: TBN in the fragment stage, since the frame is per face and only the fragment stage
    // sees the per-texel normal.
    vec3 t = normalize(fTangent.xyz - n * dot(n, fTangent.xyz));
    vec3 bt = cross(n, t) * fTangent.w;
    vec3 m = texture(normal_map, fTexCoord).xyz * 2.0 - 1.0;
    if (u.modes.y != 0) m.xy = -m.xy;                 // bumps = "in": cavities instead of bumps
    float len2 = dot(m, m);
    m = len2 > 1e-8 ? m * inversesqrt(len2) : vec3(0.0, 0.0, 1.0);
    n = normalize(mat3(t, bt, n) * m);
    tangent = t;
#endif

    vec3 albedo = u.base_color.rgb;
    float shininess = u.material.y;
#ifdef TEXTURE
    vec4 tex = texture(albedo_map, fTexCoord);
    albedo *= tex.rgb;
    if (u.material.w > 0.5) shininess = 1.0 + tex.r * 100.0;  // the lab's variant
#endif

    int view = u.modes.x;
    if (view == 1) { outColor = vec4(albedo, 1.0); return; }
    if (view == 2) { outColor = vec4(n * 0.5 + 0.5, 1.0); return; }
    if (view == 3) { outColor = vec4(fTexCoord, 0.0, 1.0); return; }
    if (view == 4) {
        float z = -(u.view * vec4(fWorldPos, 1.0)).z;
        float d = (z - u.depth_range.x) / (u.depth_range.y - u.depth_range.x);
        outColor = vec4(d, d, d, 1.0);
        return;
    }
    if (view == 5) { outColor = vec4(tangent * 0.5 + 0.5, 1.0); return; }

    vec3 v = normalize(u.eye.xyz - fWorldPos);
    vec3 l = normalize(u.light_pos.xyz - fWorldPos);
    vec3 h = normalize(l + v);
    float ndl = max(dot(n, l), 0.0);
    float spec = ndl > 0.0 ? u.material.x * pow(max(dot(n, h), 0.0), shininess) : 0.0;
    vec3 color = u.ambient.rgb * albedo + u.light_color.rgb * (albedo * ndl + spec);

#ifdef ENVMAP
    // World-space reflection of the view ray: the environment stays put while the camera orbits.
    vec3 r = reflect(-v, n);
    color = mix(color, texture(environment, r).rgb, u.material.z);
#endif
    outColor = vec4(color, 1.0);
}
