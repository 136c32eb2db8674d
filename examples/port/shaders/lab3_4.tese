#version 450
// Lab 3.4, tessellation evaluation: each new vertex interpolated, displaced along the face's normal by
// the map, given a normal from two displaced neighbours, then transformed to clip space.
#ifdef VULKAN
// Vulkan has no loose uniforms: the values live in one block (std140) at set 0, binding 0, filled from a
// buffer. Declared without an instance name, its members read as plain names, as GL's loose ones do.
#define UNIFORM
layout(std140, set = 0, binding = 0) uniform Frame {
#else
#define UNIFORM uniform   // GL: each one set from Python by glUniform*(glGetUniformLocation(...))
#endif
    UNIFORM mat4 model;
    UNIFORM mat4 view;
    UNIFORM mat4 proj;            // Vulkan's has y flipped and depth 0..1; GL's y up and depth -1..1
    UNIFORM mat4 normal_matrix;   // inverse-transpose of model
    UNIFORM vec4 eye;             // world-space camera position
    UNIFORM vec4 light_pos;       // world-space point light
    UNIFORM vec4 light_color;     // linear rgb
    UNIFORM vec4 ambient;         // linear rgb
    UNIFORM vec4 base_color;      // linear rgb, multiplied into the texture's albedo
    UNIFORM vec4 material;        // x specular, y shininess
    UNIFORM vec4 tess;            // x inner level, y outer level, z displacement scale, w normal step
#ifdef VULKAN
};
#endif


// Winding: Vulkan's tessellation domain has its origin at the upper left, GL's at the lower left, which
// mirrors the domain; the same triangles come out counter-clockwise with `cw` in Vulkan and `ccw` in GL.
#ifdef VULKAN
layout(triangles, equal_spacing, cw) in;
layout(set = 0, binding = 4) uniform sampler2D disp_sampler;
#else
layout(triangles, equal_spacing, ccw) in;
uniform sampler2D disp_sampler;         // texture unit 2
#endif
layout(location = 0) in vec3 tcPosition[];
layout(location = 1) in vec3 tcNormal[];
layout(location = 2) in vec2 tcTexCoord[];
layout(location = 0) out vec3 teWorldPos;
layout(location = 1) out vec3 teNormal;
layout(location = 2) out vec2 teTexCoord;

// The lab's gaussian_sample (Figure 4a): 5 x 5 bilinear taps one texel apart, weighted by a normalised
// Gaussian of sigma 1 texel. (vkd20 filters the map once at load and takes one tap: the same surface.)
float gaussian_sample(vec2 uv) {
    vec2 texel = 1.0 / vec2(textureSize(disp_sampler, 0));
    float sum = 0.0, weights = 0.0;
    for (int j = -2; j <= 2; ++j) {
        for (int i = -2; i <= 2; ++i) {
            float w = exp(-float(i * i + j * j) / 2.0);
            sum += w * textureLod(disp_sampler, uv + vec2(i, j) * texel, 0.0).r;   // no derivatives here: level 0
            weights += w;
        }
    }
    return sum / weights;
}

void main() {
    vec3 b = gl_TessCoord;                                   // barycentric (alpha, beta, gamma)
    vec3 v = tcPosition[0] * b.x + tcPosition[1] * b.y + tcPosition[2] * b.z;
    vec2 uv = tcTexCoord[0] * b.x + tcTexCoord[1] * b.y + tcTexCoord[2] * b.z;
    vec3 n = normalize(tcNormal[0]);                         // the patch's normal (a flat face)
    float scale = tess.z;                                    // the lab's -0.1: engraved
    vec3 p = v + n * (scale * gaussian_sample(uv));
    // Two neighbours a fixed fraction h of each edge away, in space and in uv: eqs. (8)-(13), except that
    // (13)'s 0.02 |e1| e1 has units of length squared (it changes with the die's size); h e1 does not.
    vec3 e1 = tcPosition[1] - tcPosition[0], e2 = tcPosition[2] - tcPosition[0];
    vec2 t1 = tcTexCoord[1] - tcTexCoord[0], t2 = tcTexCoord[2] - tcTexCoord[0];
    float h = tess.w;
    vec3 p1 = v + h * e1 + n * (scale * gaussian_sample(uv + h * t1));
    vec3 p2 = v + h * e2 + n * (scale * gaussian_sample(uv + h * t2));
    vec3 dn = cross(p1 - p, p2 - p);
    vec3 normal = dot(dn, dn) > 0.0 ? normalize(dn) : n;
    vec4 world = model * vec4(p, 1.0);
    teWorldPos = world.xyz;
    teNormal = mat3(normal_matrix) * normal;
    teTexCoord = uv;
    gl_Position = proj * view * world;
}
