#version 450
// Lab 3.2's room behind the die: one triangle that covers the screen (no vertex buffer).
#ifndef VULKAN
#define gl_VertexIndex gl_VertexID      // GL's name for the same built-in
#endif
layout(location = 0) out vec2 ndc;
void main() {
    vec2 p = vec2((gl_VertexIndex << 1) & 2, gl_VertexIndex & 2) * 2.0 - 1.0;
    ndc = p;
    gl_Position = vec4(p, 0.0, 1.0);
}
