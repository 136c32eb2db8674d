#version 450
// Lab 3.4, vertex stage: the lab's bare-bones one. No matrices: the tessellation stages work on the
// original geometry and the evaluation stage applies model, view and projection last.
layout(location = 0) in vec3 Position;
layout(location = 1) in vec3 Normal;
layout(location = 2) in vec2 TexCoord;
layout(location = 0) out vec3 vPosition;
layout(location = 1) out vec3 vNormal;
layout(location = 2) out vec2 vTexCoord;
void main() {
    vPosition = Position;
    vNormal = Normal;
    vTexCoord = TexCoord;
}
