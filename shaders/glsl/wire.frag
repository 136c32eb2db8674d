#version 450
// Wireframe overlay for the tessellation contact sheet: the same interface as d20.frag, flat colour.
layout(location = 0) in vec3 fWorldPos;
layout(location = 1) in vec3 fNormal;
layout(location = 2) in vec2 fTexCoord;
#ifdef TANGENTS
layout(location = 3) in vec4 fTangent;
#endif
#ifdef VERTEX_COLOR
layout(location = 8) in vec4 fColor;
#endif
layout(location = 0) out vec4 outColor;
void main() {
    outColor = vec4(0.02, 0.02, 0.02, 1.0);
}
