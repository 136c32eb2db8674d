#version 450
// Fragment stage of the die: Blinn-Phong with one point light plus ambient (the lab's Lab-2 BRDF), in
// linear space. Each lab technique is compiled in only when its effect is on:
//   TEXTURE   (3.1) albedo from the number atlas            binding 1
//   ENVMAP    (3.2) mirror reflection from a cube image     binding 2
//   NORMALMAP (3.3) tangent-space normal map                binding 3
//   PIXEL_NORMALS (3.4, displacement.normals = "pixel") shading normals of the displaced surface from
//                 the displacement map's gradient                                              binding 4
//   PARALLAX  (beyond the lab) parallax occlusion mapping: the view ray marched through the height
//             field; texture and normal lookups at the point it hits                          binding 5
//   PIXELRELIEF (beyond the lab) the view ray cast through a min-depth quadtree of the height field
//             to the bilinear surface; shading and gl_FragDepth at the hit (pixelrelief.glsl)  binding 6
// TANGENTS (the tangent attribute) follows from what the effects need (vkd20/effects/__init__.py).
// (DISPLACEMENT itself lives in d20.tesc/d20.tese and only changes what arrives here.)
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(location = 0) in vec3 fWorldPos;
layout(location = 1) in vec3 fNormal;
layout(location = 2) in vec2 fTexCoord;
#ifdef TANGENTS
layout(location = 3) in vec4 fTangent;
#endif
#ifdef TBN_VERTEX
layout(location = 6) in vec3 fTanLight;    // tangent space (d20.vert), linear across a flat face
layout(location = 7) in vec3 fTanView;
#endif
#ifdef VERTEX_COLOR
layout(location = 8) in vec4 fColor;       // glTF COLOR_0: multiplies the base colour and its alpha
#endif
// A relief map's gradient (G and B of its RGBA16 texel, vkd20/relief/heightfield.py with_gradient), as dh per
// texel: the encoder writes 32768 + 2 (h[x+1] - h[x-1]), so zero is 32768 / 65535, not 0.5 (half a code off
// tilted every per-pixel normal by ~1e-4 on a 1024-texel map, the same way on every flat face).
vec2 relief_gradient(vec4 texel) { return (texel.gb - 32768.0 / 65535.0) * 0.25; }

#ifdef PIXEL_NORMALS
#ifndef JACOBIAN_DERIVATIVES
layout(location = 4) in vec3 fJacU;       // d(world position)/du of the base surface, from the TES
layout(location = 5) in vec3 fJacV;
#endif
// RGBA16_UNORM: r height (Gaussian-filtered at load), g and b its gradient per texel, encoded at load
// (vkd20/relief/heightfield.py with_gradient: 32768 / 65535 + 4 dh, read by relief_gradient).
layout(set = 0, binding = 4) uniform sampler2D displacement_map;

// The displaced surface is S(u, v) = P(u, v) + s h(u, v) N, so dS/du = Pu + s h_u N and dS/dv = Pv + s h_v N:
// its normal, per pixel, from the map's gradient (central differences one texel apart, bilinearly read).
vec3 displaced_normal(vec3 n, vec2 uv) {
#ifdef JACOBIAN_DERIVATIVES
    // A flat patch, drawn without tessellation (vkd20/relief/drawlists.py): its face is affine in (u, v), so the
    // screen derivatives give the Jacobian the TES computes from the patch's edges ([Pu Pv] [dux duy] =
    // [dpx dpy]), up to float rounding.
    vec3 dpx = dFdx(fWorldPos), dpy = dFdy(fWorldPos);
    vec2 dux = dFdx(fTexCoord), duy = dFdy(fTexCoord);
    float det = dux.x * duy.y - dux.y * duy.x;
    vec3 fJacU = det != 0.0 ? (dpx * duy.y - dpy * dux.y) / det : vec3(0.0);
    vec3 fJacV = det != 0.0 ? (dpy * dux.x - dpx * duy.x) / det : vec3(0.0);
#endif
    vec2 size = vec2(textureSize(displacement_map, 0));
    vec2 g = relief_gradient(textureLod(displacement_map, uv, 0.0));    // dh per texel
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

#ifdef PARALLAX
// The surface is S(u, v) = P(u, v) + s h(u, v) N, as displaced in d20.tese, with h from a 16-bit map
// (R16_UNORM, Gaussian-filtered at load like the displacement's). The march and the shading normal work
// in the face's own frame Pu = dP/du, Pv = dP/dv, N, taken from screen derivatives: on a flat face with
// affine UVs they are exact, so no tangent attribute is needed. Silhouettes and depth stay the flat
// face's: only what is seen through the face moves.
layout(set = 0, binding = 5) uniform sampler2D height_map;
// Specialization constants (they steer the loops: see d20.tese for why not uniforms).
layout(constant_id = 0) const int POM_MIN_STEPS = 8;     // steps face-on ...
layout(constant_id = 1) const int POM_MAX_STEPS = 32;    // ... and at grazing angles
layout(constant_id = 2) const int POM_REFINE = 5;        // bisections of the last step
layout(constant_id = 3) const float POM_SCALE = -0.1;    // s, world units (negative: engraved)

float pom_height(vec2 uv) { return POM_SCALE * textureLod(height_map, uv, 0.0).r; }

struct Relief { vec2 uv; vec3 normal; };

Relief parallax(vec3 n) {
    vec3 dpx = dFdx(fWorldPos), dpy = dFdy(fWorldPos);
    vec2 dux = dFdx(fTexCoord), duy = dFdy(fTexCoord);
    float det = dux.x * duy.y - dux.y * duy.x;
    Relief r = Relief(fTexCoord, n);
    if (abs(det) < 1e-20) return r;
    vec3 pu = (dpx * duy.y - dpy * dux.y) / det;       // [Pu Pv] [dux duy] = [dpx dpy]
    vec3 pv = (dpy * dux.x - dpx * duy.x) / det;
    // The view ray V in the frame: V = a Pu + b Pv + vn N; at offset z along N it has moved (a, b) z / vn in uv.
    vec3 v = normalize(fWorldPos * u.eye.w - u.eye.xyz);
    float vn = dot(v, n);
    if (vn > -1e-4) return r;                          // seen edge-on or from behind: nothing to march
    vec3 vt = v - vn * n;
    float g11 = dot(pu, pu), g12 = dot(pu, pv), g22 = dot(pv, pv);
    float gdet = g11 * g22 - g12 * g12;
    if (!(gdet > 0.0)) return r;
    vec2 rhs = vec2(dot(vt, pu), dot(vt, pv));
    vec2 duv_dz = vec2(g22 * rhs.x - g12 * rhs.y, g11 * rhs.y - g12 * rhs.x) / (gdet * vn);
    // March z from the relief's top plane to its bottom (0 and s), more steps at grazing angles, until
    // the ray is below the surface; then bisect the last step.
    float top = max(POM_SCALE, 0.0), bottom = min(POM_SCALE, 0.0);
    int steps = int(mix(float(POM_MAX_STEPS), float(POM_MIN_STEPS), -vn) + 0.5);
    float dz = (bottom - top) / float(steps);
    float z_prev = top, z = top;
    bool hit = false;
    for (int i = 0; i <= POM_MAX_STEPS; ++i) {
        if (i > steps) break;
        z = top + dz * float(i);
        if (z <= pom_height(fTexCoord + duv_dz * z)) { hit = true; break; }
        z_prev = z;
    }
    if (hit && z != z_prev) {
        float above = z_prev, below = z;
        for (int k = 0; k < POM_REFINE; ++k) {
            float mid = 0.5 * (above + below);
            if (mid <= pom_height(fTexCoord + duv_dz * mid)) below = mid; else above = mid;
        }
        // the secant of the last bracket: exact where the height is linear across it
        float fa = above - pom_height(fTexCoord + duv_dz * above);
        float fb = below - pom_height(fTexCoord + duv_dz * below);
        z = fa != fb ? above + (below - above) * fa / (fa - fb) : below;
    } else if (!hit) {
        z = bottom;
    }
    r.uv = fTexCoord + duv_dz * z;
    // The shading normal of S at the hit: dS/du = Pu + s h_u N, dS/dv = Pv + s h_v N (central differences).
    vec2 size = vec2(textureSize(height_map, 0));
    vec2 e = 1.0 / size;
    float hu = (pom_height(r.uv + vec2(e.x, 0.0)) - pom_height(r.uv - vec2(e.x, 0.0))) * 0.5 * size.x;
    float hv = (pom_height(r.uv + vec2(0.0, e.y)) - pom_height(r.uv - vec2(0.0, e.y))) * 0.5 * size.y;
    vec3 m = cross(pu + hu * n, pv + hv * n);
    float len2 = dot(m, m);
    if (len2 > 0.0) {
        m *= inversesqrt(len2);
        r.normal = dot(m, n) < 0.0 ? -m : m;           // a mirrored UV map flips the cross product
    }
    return r;
}
#endif

#ifdef PIXELRELIEF
#include "pixelrelief.glsl"
#endif
#if defined(PARALLAX) || defined(PIXELRELIEF)
#define SHIFTED_UV      // texture lookups at a uv the ray moved: the footprint is the face's own
#endif

#ifdef TEXTURE
layout(set = 0, binding = 1) uniform sampler2D albedo_map;     // sRGB format: decoded to linear
// material.uv_transform (glTF KHR_texture_transform): the albedo's uv, and a footprint's, through its 2x3 map
vec2 albedo_uv(vec2 t) { return vec2(dot(u.albedo_u.xyz, vec3(t, 1.0)), dot(u.albedo_v.xyz, vec3(t, 1.0))); }
vec2 albedo_duv(vec2 d) { return vec2(dot(u.albedo_u.xy, d), dot(u.albedo_v.xy, d)); }
layout(constant_id = 11) const int ALBEDO_LOD_FREE = 0;        // no mips, no anisotropy: the footprint decides nothing
#endif
#ifdef ENVMAP
layout(set = 0, binding = 2) uniform samplerCube environment;  // sRGB cube, seamless by definition
#endif
#ifdef PBR
#include "pbr.glsl"
#endif
#ifdef ORM
layout(set = 0, binding = 9) uniform sampler2D orm_map;        // UNORM data: R occlusion, G roughness, B metal
#endif
#ifdef EMISSIVE_MAP
layout(set = 0, binding = 10) uniform sampler2D emissive_map;  // sRGB: glTF's emissiveTexture
#endif
#ifdef NORMALMAP
layout(set = 0, binding = 3) uniform sampler2D normal_map;     // UNORM: data, never sRGB-decoded
// The map's xy scaled before normalising: glTF's normalTexture.scale (scene key material.normal_scale).
layout(constant_id = 10) const float NORMAL_SCALE = 1.0;
#endif

layout(location = 0) out vec4 outColor;
// The material's glTF switches (vkd20/frame/plan.py::material_constants): constants, not uniforms, so that a
// scene without them compiles neither the discard nor the flip, and lavapipe inlines no uniform for them.
layout(constant_id = 30) const int DOUBLE_SIDED = 0;       // material.double_sided
layout(constant_id = 31) const float ALPHA_CUTOFF = 0.0;   // material.alpha_cutoff (alphaMode MASK; 0: opaque)
layout(constant_id = 32) const int ALPHA_BLEND = 0;        // material.alpha_blend (BLEND: the alpha is written)
layout(constant_id = 33) const int LIGHT_COUNT = 0;        // the model's punctual lights pbr draws (light0..3)

// Lookups whose footprint comes from screen derivatives of what the relief moved (the reflection vector, the
// shifted uv). With rim rays (pixelrelief.rim_rays) a pixel's later rays run inside a loop that only some lanes
// of a block take, where derivatives are undefined: those rays use the footprint the pixel's own (first) ray
// measured. Without rim rays the plain implicit lookups compile (a constant decides).
#ifdef PIXELRELIEF
vec3 pr_env_dx = vec3(0.0), pr_env_dy = vec3(0.0);
vec2 pr_uv_dx = vec2(0.0), pr_uv_dy = vec2(0.0);
#endif
#ifdef ENVMAP
vec3 environment_at(vec3 r, bool first) {
#ifdef PIXELRELIEF
    if (PR_RIM_RAYS > 0) {
        vec3 rx = dFdx(r), ry = dFdy(r);
        pr_env_dx = first ? rx : pr_env_dx;
        pr_env_dy = first ? ry : pr_env_dy;
        return textureGrad(environment, r, pr_env_dx, pr_env_dy).rgb;
    }
#endif
    return texture(environment, r).rgb;
}
#endif
vec4 shifted_texture(sampler2D map, vec2 uv, bool first) {
#ifdef PIXELRELIEF
    if (PR_RIM_RAYS > 0) {
        vec2 ux = dFdx(uv), uy = dFdy(uv);
        pr_uv_dx = first ? ux : pr_uv_dx;
        pr_uv_dy = first ? uy : pr_uv_dy;
        return textureGrad(map, uv, pr_uv_dx, pr_uv_dy);
    }
#endif
    return texture(map, uv);
}

// One shaded point of the pixel: what main() was before rim rays. offset: the ray's place in the pixel, in
// pixels from its centre (pixelrelief's rim rays; 0 everywhere else); first: the pixel's own ray, which alone
// writes the depth and decides a masked material's discard.
vec4 shade(vec2 offset, bool first) {
    // glTF's doubleSided (material.double_sided): no face is culled, and a back face is lit as the Khronos
    // Sample Viewer lights it, its normal and tangent frame reversed.
    float side = (DOUBLE_SIDED == 0 || gl_FrontFacing) ? 1.0 : -1.0;
    vec3 n = normalize(fNormal) * side;
    vec2 uv = fTexCoord;
    vec3 P = fWorldPos;           // the shaded point: the relief's hit where a ray is cast
#ifdef PIXEL_NORMALS
    n = displaced_normal(n, fTexCoord);
#endif
#ifdef PARALLAX
    Relief relief = parallax(n);
    uv = relief.uv;
    n = relief.normal;
#endif
#ifdef PIXELRELIEF
    ReliefHit relief = pixel_relief(n, offset, first);      // the first ray writes gl_FragDepth
    uv = relief.uv;
    P = relief.pos;
    n = relief.normal;
    if (first) pr_first_distance = length(P - u.eye.xyz);
#endif
    vec3 tangent = vec3(0.0);
#ifdef NORMALMAP
    // Re-orthonormalise the interpolated frame (Gram-Schmidt), then rotate the sampled normal out of
    // tangent space: TBN in the fragment stage, since the frame is per face and only the fragment stage
    // sees the per-texel normal.
    vec3 nb = n;
#ifdef SHIFTED_UV
    nb = normalize(fNormal) * side;      // the map's normal replaces the relief's, read at the shifted uv
#endif
    vec3 t = normalize(fTangent.xyz - nb * dot(nb, fTangent.xyz)) * side;
    vec3 bt = cross(nb, t) * fTangent.w * side;
#ifdef SHIFTED_UV
    vec3 m = textureGrad(normal_map, uv, dFdx(fTexCoord), dFdy(fTexCoord)).xyz * 2.0 - 1.0;
#else
    vec3 m = texture(normal_map, fTexCoord).xyz * 2.0 - 1.0;
#endif
    if (u.modes.y != 0) m.xy = -m.xy;                 // bumps = "in": cavities instead of bumps
    m.xy *= NORMAL_SCALE;                             // glTF's normalTexture.scale (material.normal_scale)
    float len2 = dot(m, m);
    m = len2 > 1e-8 ? m * inversesqrt(len2) : vec3(0.0, 0.0, 1.0);
#ifdef TBN_VERTEX
    vec3 m_tangent = m;       // lit in tangent space below; the world normal only where it is read
#if defined(ENVMAP) || defined(PBR)
    n = normalize(mat3(t, bt, nb) * m);
#else
    if (u.modes.x == 2) n = normalize(mat3(t, bt, nb) * m);
#endif
#else
    n = normalize(mat3(t, bt, nb) * m);
#endif
    tangent = t;
#endif

    vec3 albedo = u.base_color.rgb;
    float shininess = u.material.y;
#ifdef TEXTURE
#ifdef SHIFTED_UV
    // the footprint of the unshifted uv: the shifted one jumps between march steps
    // (none needed where the sampler has no mips and no anisotropy: vkd20/effects/texture.py)
    vec4 tex = ALBEDO_LOD_FREE != 0 ? textureLod(albedo_map, albedo_uv(uv), 0.0)
                                    : textureGrad(albedo_map, albedo_uv(uv), albedo_duv(dFdx(fTexCoord)),
                                                  albedo_duv(dFdy(fTexCoord)));
#else
    vec4 tex = texture(albedo_map, albedo_uv(fTexCoord));
#endif
    albedo *= tex.rgb;
    if (u.material.w > 0.5) shininess = 1.0 + tex.r * 100.0;  // the lab's variant
    float alpha = u.coverage.x * tex.a;
#else
    float alpha = u.coverage.x;
#endif
#ifdef VERTEX_COLOR
    albedo *= fColor.rgb;
    alpha *= fColor.a;
#endif
    // glTF alphaMode MASK; the pixel's own ray decides
    if (first && ALPHA_CUTOFF > 0.0 && alpha < ALPHA_CUTOFF) discard;
    // BLEND: the pipeline's blend state mixes by this alpha; every other mode is opaque (glTF ignores alpha)
    float coverage = ALPHA_BLEND != 0 ? alpha : 1.0;

    int view = u.modes.x;
    if (view == 1) return vec4(albedo, coverage);
    if (view == 2) return vec4(n * 0.5 + 0.5, 1.0);
    if (view == 3) return vec4(uv, 0.0, 1.0);
    if (view == 4) {
        float z = -(u.view * vec4(P, 1.0)).z;
        // linear from near (0) to far (1); with an infinite far plane 1 - near / z, 1 at infinity
        float d = u.modes.z != 0 ? z : u.depth_range.z > 0.5 ? 1.0 - u.depth_range.x / z
                : (z - u.depth_range.x) / (u.depth_range.y - u.depth_range.x);
        return vec4(d, d, d, 1.0);
    }
    if (view == 5) return vec4(tangent * 0.5 + 0.5, 1.0);
    if (view == 6) {          // the relief ray's loop turns over pixelrelief.max_steps (1: it ran out); 0 without
#ifdef PIXELRELIEF
        float steps = relief.steps / float(PR_MAX_STEPS);
#else
        float steps = 0.0;
#endif
        return vec4(steps, steps, steps, 1.0);
    }

    vec3 v = normalize(u.eye.xyz - P * u.eye.w);        // (eye.w 0: orthographic)
    vec3 l = normalize(u.light_pos.xyz - P);
#ifdef PBR
    // glTF's BRDF under the scene's light (irradiance light_color, no falloff), world space
    float metallic = u.pbr.x, roughness = u.pbr.y, occlusion = 1.0;
#ifdef ORM
    // glTF's factors times the maps; occlusion for indirect light only
    vec3 orm = shifted_texture(orm_map, uv, first).rgb;
    metallic *= orm.b;
    roughness *= orm.g;
    occlusion = 1.0 + u.pbr.z * (orm.r - 1.0);
#endif
    vec3 color = gltf_brdf(n, v, l, albedo, metallic, roughness) * u.light_color.rgb * max(dot(n, l), 0.0);
    for (int k = 0; k < LIGHT_COUNT; k++) {       // the file's lights (a constant bound: none compiles none)
        mat4 light = k == 0 ? u.light0 : k == 1 ? u.light1 : k == 2 ? u.light2 : u.light3;
        color += punctual_light(light, n, v, P, albedo, metallic, roughness);
    }
#ifdef IBL
    color += ibl_light(n, v, albedo, metallic, roughness) * occlusion;
#else
    color += u.ambient.rgb * albedo * (1.0 - metallic) * occlusion;
#endif
#else
    vec3 lv = v;                  // the normal, light and view vectors the BRDF sees, in one space
    vec3 ln = n;
#ifdef TBN_VERTEX
    l = normalize(fTanLight);
    lv = normalize(fTanView);
    ln = m_tangent;
#endif
    vec3 h = normalize(l + lv);
    float ndl = max(dot(ln, l), 0.0);
    float spec = ndl > 0.0 ? u.material.x * pow(max(dot(ln, h), 0.0), shininess) : 0.0;
    vec3 color = u.ambient.rgb * albedo + u.light_color.rgb * (albedo * ndl + spec);

#ifdef ENVMAP        // (with PBR the environment is ibl's light, not a mirror mix)
    // World-space reflection of the view ray: the environment stays put while the camera orbits.
    vec3 r = reflect(-v, n);
    color = mix(color, environment_at(r, first), u.material.z);
#endif
#endif
    vec3 emission = u.emission.rgb;
#ifdef EMISSIVE_MAP
    emission *= shifted_texture(emissive_map, uv, first).rgb;            // emissiveFactor x strength x the texture
#endif
    return vec4(color + emission, coverage);     // glTF's emission, added after the lighting
}

void main() {
#ifdef PIXELRELIEF
    // pixelrelief.rim_rays: where the hit's distance jumps between the pixels of a 2x2 quad by more than
    // PR_RIM_JUMP pixel widths (an occluding rim inside the pixel's footprint), the colour steps there by more
    // than PR_RIM_CONTRAST (a rim that shows; at the 0 and 80 degree close-ups fewer than half the blocks then
    // fire) and the view magnifies the map, the pixel is the mean of PR_RIM_RAYS more rays at 4x MSAA's sample
    // positions: the antialiasing that MSAA gives the tessellated surface's rims. On llvmpipe a loop ends once
    // every lane of a 4x4 block is done, but its body always runs once: so the pixel's own ray is the first turn
    // of a do-while loop, and a block with no rim pixel pays nothing for the rim rays (a `for` of 0 or 4 turns
    // after it ran one masked turn everywhere: docs/tessellation.md, "Rim rays"). A constant: without rim rays
    // no loop is compiled (a loop of one turn counted 2% more at 80 degrees).
    if (PR_RIM_RAYS > 0) {
        vec4 own = vec4(0.0), sum = vec4(0.0);
        int k = 0, rays = 1;
        do {
            // the pixel's centre, then the rotated grid of 4x MSAA's standard sample positions
            vec2 o = k == 0 ? vec2(0.0) : k == 1 ? vec2(-0.125, -0.375) : k == 2 ? vec2(0.375, -0.125)
                   : k == 3 ? vec2(-0.375, 0.125) : vec2(0.125, 0.375);
            vec4 c = shade(o, k == 0);
            if (k == 0) {
                float jump = max(abs(dFdx(pr_first_distance)), abs(dFdy(pr_first_distance)));
                vec3 step3 = max(abs(dFdx(c.rgb)), abs(dFdy(c.rgb)));       // linear: what the resolve averages
                float contrast = max(max(step3.r, step3.g), step3.b);
                bool rim = u.modes.x == 0 && pr_magnified && jump > PR_RIM_JUMP * pr_pixel_width
                        && contrast > PR_RIM_CONTRAST;
                own = c;
                rays = rim ? 1 + PR_RIM_RAYS : 1;
            } else {
                sum += c;
            }
            ++k;
        } while (k < rays);
        outColor = rays > 1 ? sum / float(PR_RIM_RAYS) : own;
        return;
    }
#endif
    outColor = shade(vec2(0.0), true);
}
