#version 450
// One triangle that covers the screen; the fragment stage turns each pixel into a world direction.
layout(location = 0) out vec2 ndc;
void main() {
    vec2 p = vec2((gl_VertexIndex << 1) & 2, gl_VertexIndex & 2) * 2.0 - 1.0;
    ndc = p;
    gl_Position = vec4(p, 1.0, 1.0);   // depth 1: behind everything (Vulkan depth is 0..1)
}
