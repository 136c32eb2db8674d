#version 450
// Lab 3.4, tessellation control: the patch (one face) passed through; how finely to split it.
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


layout(vertices = 3) out;
layout(location = 0) in vec3 vPosition[];
layout(location = 1) in vec3 vNormal[];
layout(location = 2) in vec2 vTexCoord[];
layout(location = 0) out vec3 tcPosition[];
layout(location = 1) out vec3 tcNormal[];
layout(location = 2) out vec2 tcTexCoord[];

void main() {
    tcPosition[gl_InvocationID] = vPosition[gl_InvocationID];
    tcNormal[gl_InvocationID] = vNormal[gl_InvocationID];
    tcTexCoord[gl_InvocationID] = vTexCoord[gl_InvocationID];
    if (gl_InvocationID == 0) {
        gl_TessLevelInner[0] = tess.x;         // the lab's 64
        gl_TessLevelOuter[0] = tess.y;         // and 1
        gl_TessLevelOuter[1] = tess.y;
        gl_TessLevelOuter[2] = tess.y;
    }
}
