// glTF 2.0's metallic-roughness BRDF, as the specification's Appendix B writes it, and the image-based
// lighting of the ibl effect (vkd20/effects/pbr.py, vkd20/effects/ibl.py). The numpy twin of every function
// here is vkd20/textures/ibl.py (tests/test_pbr.py compares them).
const float PI = 3.14159265358979;

layout(set = 0, binding = 7) uniform sampler2D brdf_lut;      // (A, B) of the split sum at (n.v, roughness)

float ggx_d(float n_dot_h, float alpha) {
    float a2 = alpha * alpha;
    float d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    return a2 / (PI * d * d);
}

// Smith's height-correlated visibility: G / (4 n.l n.v)
float smith_correlated(float n_dot_v, float n_dot_l, float alpha) {
    float a2 = alpha * alpha;
    float gv = n_dot_l * sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2);
    float gl = n_dot_v * sqrt(n_dot_l * n_dot_l * (1.0 - a2) + a2);
    float s = gv + gl;
    return s > 0.0 ? 0.5 / s : 0.0;
}

// f(v, l) of Appendix B: the metal's conductor Fresnel of the specular lobe, the dielectric's
// fresnel_mix (ior 1.5, f0 0.04) of the Lambertian base and the lobe, mixed by metallic
vec3 gltf_brdf(vec3 n, vec3 v, vec3 l, vec3 base, float metallic, float roughness) {
    vec3 h = normalize(l + v);
    float n_dot_l = max(dot(n, l), 0.0), n_dot_v = max(dot(n, v), 0.0);
    float n_dot_h = max(dot(n, h), 0.0), v_dot_h = max(dot(v, h), 0.0);
    float alpha = roughness * roughness;
    float specular = smith_correlated(n_dot_v, n_dot_l, alpha) * ggx_d(n_dot_h, alpha);
    float fc = pow(1.0 - v_dot_h, 5.0);
    vec3 metal = (base + (1.0 - base) * fc) * specular;
    vec3 dielectric = mix(base / PI, vec3(specular), 0.04 + 0.96 * fc);
    return mix(dielectric, metal, metallic);
}

// A KHR_lights_punctual light's f E (n.l) at P: directional lux, or point and spot candela over d^2 with
// glTF's recommended range window clamp(1 - (d / range)^4, 0, 1) and the spot's smooth cone (squared).
vec3 punctual_light(mat4 light, vec3 n, vec3 v, vec3 P, vec3 base, float metallic, float roughness) {
    // branch-free (a uniform that steers a branch makes lavapipe recompile the shader at every bind):
    // local = 1 for point and spot, spot = 1 for spot
    float local = step(1.5, light[0].w), spot = step(2.5, light[0].w);
    vec3 d = light[0].xyz - P;
    float dist2 = max(dot(d, d), 1e-12);
    vec3 l = normalize(mix(-light[2].xyz, d * inversesqrt(dist2), local));
    float r = dist2 / max(light[2].w * light[2].w, 1e-30);          // range 0: no window
    float window = mix(1.0, clamp(1.0 - r * r, 0.0, 1.0), step(1e-30, light[2].w));
    float cone = clamp(dot(light[2].xyz, -l) * light[3].x + light[3].y, 0.0, 1.0);
    float falloff = mix(1.0, window / dist2 * mix(1.0, cone * cone, spot), local);
    return gltf_brdf(n, v, l, base, metallic, roughness) * light[1].rgb * (falloff * max(dot(n, l), 0.0));
}

#ifdef IBL
layout(set = 0, binding = 8) uniform samplerCube prefiltered;  // GGX-prefiltered, one level per roughness

vec3 sh_irradiance(vec3 n) {        // E(n) / pi from 9 spherical harmonics
    return max(u.sh0.rgb * 0.282095
        + (u.sh1.rgb * n.y + u.sh2.rgb * n.z + u.sh3.rgb * n.x) * 0.488603
        + (u.sh4.rgb * (n.x * n.y) + u.sh5.rgb * (n.y * n.z) + u.sh7.rgb * (n.x * n.z)) * 1.092548
        + u.sh6.rgb * (0.315392 * (3.0 * n.z * n.z - 1.0)) + u.sh8.rgb * (0.546274 * (n.x * n.x - n.y * n.y)),
        vec3(0.0));
}

// Split sum with multiple-scattering compensation (Fdez-Aguera 2019): the energy a single-scattering GGX
// lobe loses at high roughness comes back as Fms Ems of the irradiance; the diffuse takes what is left.
vec3 ibl_light(vec3 n, vec3 v, vec3 base, float metallic, float roughness) {
    float n_dot_v = clamp(dot(n, v), 1e-4, 1.0);
    // The split sum prefilters as if n = v = r; a rough lobe's energy leans from the mirror direction towards the
    // normal, so the cube is read at the lobe's dominant direction (Lagarde and de Rousiers 2014, "Moving
    // Frostbite to PBR", getSpecularDominantDir), or with ibl.z = 0 at the mirror direction itself.
    vec3 r = reflect(-v, n);
    float alpha = roughness * roughness, smooth_ = 1.0 - alpha;
    r = normalize(mix(n, r, mix(1.0, smooth_ * (sqrt(smooth_) + alpha), u.ibl.z)));
    vec3 radiance = textureLod(prefiltered, r, roughness * u.ibl.y).rgb * u.ibl.x;
    vec3 irradiance = sh_irradiance(n);
    vec2 ab = texture(brdf_lut, vec2(n_dot_v, roughness)).rg;
    vec3 f0 = mix(vec3(0.04), base, metallic);
    vec3 fss_ess = f0 * ab.x + ab.y;
    float ems = 1.0 - (ab.x + ab.y);
    vec3 f_avg = f0 + (1.0 - f0) / 21.0;
    vec3 fms_ems = fss_ess * f_avg * ems / (1.0 - ems * f_avg);
    vec3 kd = base * (1.0 - metallic) * (1.0 - fss_ess - fms_ems);
    return fss_ess * radiance + (fms_ems + kd) * irradiance;
}
#endif
