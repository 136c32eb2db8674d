#version 450
// Each pixel's view ray, from the projection's x and y scales and the view's rotation, looks up the room.
// In Vulkan ndc.y points down and proj[1][1] is negative; in GL both are the other way: the ray is the same.
#ifdef VULKAN
#define UNIFORM
layout(std140, set = 0, binding = 0) uniform Frame {
#else
#define UNIFORM uniform
#endif
    UNIFORM mat4 model;
    UNIFORM mat4 view;
    UNIFORM mat4 proj;
#ifdef VULKAN
};
layout(set = 0, binding = 2) uniform samplerCube env_sampler;
#else
uniform samplerCube env_sampler;
#endif
layout(location = 0) in vec2 ndc;
layout(location = 0) out vec4 outColor;
void main() {
    vec3 ray = transpose(mat3(view)) * vec3(ndc.x / proj[0][0], ndc.y / proj[1][1], -1.0);
    outColor = vec4(texture(env_sampler, ray).rgb, 0.0);     // alpha 0: background, not die
}
