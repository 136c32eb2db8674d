#version 450
// Lab 3.1, vertex stage: the die's corners to clip space; the world position, normal and uv passed on.
// One file for both APIs: glslangValidator -V (Vulkan) defines VULKAN, OpenGL's own compiler does not.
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
#ifdef VULKAN
};
#endif

// Vulkan: the locations are the pipeline's vertex input attributes; GL: glVertexAttribPointer's indices.
layout(location = 0) in vec3 Position;
layout(location = 1) in vec3 Normal;
layout(location = 2) in vec2 TexCoord;

layout(location = 0) out vec3 fWorldPos;
layout(location = 1) out vec3 fNormal;
layout(location = 2) out vec2 fTexCoord;

void main() {
    vec4 world = model * vec4(Position, 1.0);
    fWorldPos = world.xyz;
    fNormal = mat3(normal_matrix) * Normal;
    fTexCoord = TexCoord;               // passed on unchanged (the lab's "new out variable")
    gl_Position = proj * view * world;
}
