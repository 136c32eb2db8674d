#version 450
// Tessellation control: pass the patch through and set the levels (lab 3.4, "how much to tessellate").
// Every edge gets the same outer level, computed from nothing but the scene, so the two patches that
// share an edge always subdivide it identically: a precondition for a crack-free surface.
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(vertices = 3) out;

layout(location = 0) in vec3 vPosition[];
layout(location = 1) in vec3 vNormal[];
layout(location = 2) in vec2 vTexCoord[];
#ifdef NORMALMAP
layout(location = 3) in vec4 vTangent[];
#endif

layout(location = 0) out vec3 tcPosition[];
layout(location = 1) out vec3 tcNormal[];
layout(location = 2) out vec2 tcTexCoord[];
#ifdef NORMALMAP
layout(location = 3) out vec4 tcTangent[];
#endif

void main() {
    tcPosition[gl_InvocationID] = vPosition[gl_InvocationID];
    tcNormal[gl_InvocationID] = vNormal[gl_InvocationID];
    tcTexCoord[gl_InvocationID] = vTexCoord[gl_InvocationID];
#ifdef NORMALMAP
    tcTangent[gl_InvocationID] = vTangent[gl_InvocationID];
#endif
    if (gl_InvocationID == 0) {
        gl_TessLevelInner[0] = u.tess.x;
        gl_TessLevelOuter[0] = u.tess.y;
        gl_TessLevelOuter[1] = u.tess.y;
        gl_TessLevelOuter[2] = u.tess.y;
    }
}
