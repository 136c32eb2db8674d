// The one uniform block every stage reads (std140, set 0, binding 0).
// vkd20/frame/uniforms.py FIELDS packs it; tests/test_shader_interface.py checks every offset against
// glslang's reflection of the compiled variants.
layout(std140, set = 0, binding = 0) uniform Frame {
    mat4 model;
    mat4 view;
    mat4 proj;
    mat4 normal_matrix;   // inverse-transpose of model (upper 3x3 used)
    mat4 ndc_to_ray;      // (ndc x, y, 0, 1) -> the world-space view ray, for the environment background
    vec4 eye;             // world-space camera position: the origin (vkd20/scene/world.py: relative to the eye,
                          // in units of the mesh's size), w 1; orthographic: the direction to the eye, w 0
    vec4 light_pos;       // world-space point light
    vec4 light_color;     // linear rgb * intensity
    vec4 ambient;         // linear rgb
    vec4 base_color;      // linear rgb multiplied into the albedo
    vec4 material;        // x specular, y shininess, z reflectivity r, w specular mode (0 blinn-phong, 1 lab)
    vec4 depth_range;     // x near, y far (for the linear depth view), z 1: infinite far (y unused),
                          // w 1: clip z is [-1, 1] (GL's default), for a shader writing gl_FragDepth
    vec4 tess;            // x inner level, y outer level, z displacement scale, w normal step (edge fraction)
    vec4 disp_kernel;     // x kernel radius, y sigma, z sampling: for the sidecar only; the TES takes them as
                          // specialization constants (see d20.tese)
    vec4 viewport;        // x width, y height (pixels), z pixels per segment (adaptive levels), w max level
    ivec4 modes;          // x view (0 shaded 1 albedo 2 normal 3 uv 4 depth 5 tangent 6 steps), y bumps "in",
                          // z depth view writes the eye-space depth itself (render(depth=True))
    vec4 emission;        // rgb: the linear radiance the surface emits (glTF emissiveFactor x emissiveStrength)
    vec4 coverage;        // x the base colour's alpha (alphaMode MASK compares it with ALPHA_CUTOFF, d20.frag)
    vec4 albedo_u;        // the albedo's uv transform (glTF KHR_texture_transform, in our v-up uvs):
    vec4 albedo_v;        // u' = dot(albedo_u.xyz, (u, v, 1)), v' = dot(albedo_v.xyz, (u, v, 1))
    vec4 pbr;             // x metallic, y perceptual roughness (glTF's metallicFactor, roughnessFactor),
                          // z occlusion strength (orm)
    vec4 ibl;             // x intensity, y the prefiltered cube's last level (roughness 1), z 1: read it at the
                          // lobe's dominant direction (ibl.dominant_direction), 0: at the mirror direction
    vec4 sh0;             // sh0..sh8: the environment's irradiance over pi as spherical harmonics (rgb)
    vec4 sh1;
    vec4 sh2;
    vec4 sh3;
    vec4 sh4;
    vec4 sh5;
    vec4 sh6;
    vec4 sh7;
    vec4 sh8;
    ivec4 punctual;       // x the number of a glTF's KHR_lights_punctual lights in light0..light3 (pbr; the
                          // loop's bound is d20.frag's LIGHT_COUNT constant: this is for the sidecar's readers)
    mat4 light0;          // columns: position (world, eye-relative) and type (1 directional, 2 point,
    mat4 light1;          // 3 spot); linear colour x intensity; the direction it shines and its range
    mat4 light2;          // (0: none); the spot cone's scale and offset (vkd20/frame/uniforms.py)
    mat4 light3;
    vec4 eye_clip;        // proj * view * eye: the eye's clip position (pixelrelief's hit depth, from the
                          // fragment's own: clip space is affine along the view ray)
} u;
