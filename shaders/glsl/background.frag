#version 450
// The environment behind the die: the same cube image the reflection samples.
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"
layout(set = 0, binding = 2) uniform samplerCube environment;
layout(location = 0) in vec2 ndc;
layout(location = 0) out vec4 outColor;
void main() {
    vec3 dir = (u.ndc_to_ray * vec4(ndc, 0.0, 1.0)).xyz;
    outColor = vec4(texture(environment, dir).rgb, 0.0);  // alpha 0: background, not die
}
