#version 450
// Lab 3.3, fragment stage: lab 3.1's, with the shading normal read from a tangent-space normal map and
// rotated out of tangent space by the TBN matrix (the geometry stays flat).
#ifdef VULKAN
#define UNIFORM
layout(std140, set = 0, binding = 0) uniform Frame {
#else
#define UNIFORM uniform
#endif
    UNIFORM mat4 model;
    UNIFORM mat4 view;
    UNIFORM mat4 proj;
    UNIFORM mat4 normal_matrix;
    UNIFORM vec4 eye;
    UNIFORM vec4 light_pos;
    UNIFORM vec4 light_color;
    UNIFORM vec4 ambient;
    UNIFORM vec4 base_color;
    UNIFORM vec4 material;
#ifdef VULKAN
};
// "Texture unit 0" becomes binding 1 of set 0: a combined image sampler (the image and its VkSampler).
layout(set = 0, binding = 1) uniform sampler2D tex_sampler;
layout(set = 0, binding = 3) uniform sampler2D normal_sampler;  // the lab's "*": a binding, fixed here
#else
uniform sampler2D tex_sampler;          // its texture unit set by glUniform1i
uniform sampler2D normal_sampler;       // texture unit 1 (the lab's "*")
#endif

layout(location = 0) in vec3 fWorldPos;
layout(location = 1) in vec3 fNormal;
layout(location = 2) in vec2 fTexCoord;
layout(location = 3) in vec4 fTangent;
layout(location = 0) out vec4 outColor;

void main() {
    vec4 tex = texture(tex_sampler, fTexCoord);   // an sRGB image: the sampler returns linear light
    vec3 albedo = base_color.rgb * tex.rgb;
    vec3 n = normalize(fNormal);
    // The interpolated frame made orthonormal again (Gram-Schmidt); b from n and t, on the side w says.
    vec3 t = normalize(fTangent.xyz - n * dot(n, fTangent.xyz));
    vec3 b = cross(n, t) * fTangent.w;
    vec3 m = texture(normal_sampler, fTexCoord).xyz * 2.0 - 1.0;   // [0, 1] back to [-1, 1] (a UNORM image)
    // (negate m.xy here for cavities instead of the map's bumps)
    n = normalize(mat3(t, b, n) * normalize(m));                   // tangent space -> world space
    vec3 v = normalize(eye.xyz - fWorldPos);
    vec3 l = normalize(light_pos.xyz - fWorldPos);
    vec3 h = normalize(l + v);
    float ndl = max(dot(n, l), 0.0);
    float spec = ndl > 0.0 ? material.x * pow(max(dot(n, h), 0.0), material.y) : 0.0;
    vec3 color = ambient.rgb * albedo + light_color.rgb * (albedo * ndl + spec);
    outColor = vec4(color, 1.0);
}
