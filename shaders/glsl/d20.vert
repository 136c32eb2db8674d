#version 450
// Vertex stage of the die. Without DISPLACEMENT it transforms to clip space (the lab's Lab-2 shader).
// With DISPLACEMENT it only passes object-space geometry on, as the lab's bare-bones 3.4 vertex shader:
// the tessellation evaluation stage displaces first and applies model/view/projection afterwards.
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(location = 0) in vec3 Position;
layout(location = 1) in vec3 Normal;
layout(location = 2) in vec2 TexCoord;
#ifdef TANGENTS
layout(location = 3) in vec4 Tangent;   // xyz tangent, w handedness of the UV map
#endif
#ifdef PATCH_INFO
layout(location = 4) in vec4 PatchInfo; // per patch: where the displacement map is non-zero (d20.tesc)
#endif
#ifdef MESH_JACOBIAN
// The relief mesh (vkd20/relief/displaced.py): displaced on the CPU, so the base surface's UV Jacobian, which
// the TES computes for per-pixel normals, comes with each vertex (xyz; w unused).
layout(location = 5) in vec4 JacU;
layout(location = 6) in vec4 JacV;
#endif
#ifdef VERTEX_COLOR
layout(location = 7) in vec4 Color;     // a model's vertex colours (glTF COLOR_0), linear RGBA
#endif

#ifdef DISPLACEMENT
layout(location = 0) out vec3 vPosition;
layout(location = 1) out vec3 vNormal;
layout(location = 2) out vec2 vTexCoord;
#ifdef TANGENTS
layout(location = 3) out vec4 vTangent;
#endif
#ifdef PATCH_INFO
layout(location = 4) out vec4 vPatch;
#endif
void main() {
    vPosition = Position;
    vNormal = Normal;
    vTexCoord = TexCoord;
#ifdef TANGENTS
    vTangent = Tangent;
#endif
#ifdef PATCH_INFO
    vPatch = PatchInfo;
#endif
}
#else
layout(location = 0) out vec3 fWorldPos;
layout(location = 1) out vec3 fNormal;
layout(location = 2) out vec2 fTexCoord;
#ifdef TANGENTS
layout(location = 3) out vec4 fTangent;
#endif
#ifdef MESH_JACOBIAN
layout(location = 4) out vec3 fJacU;
layout(location = 5) out vec3 fJacV;
#endif
#ifdef TBN_VERTEX
// Lab 3.3's alternative (material.tbn = "vertex"): the light and view vectors moved into tangent space
// here, once per vertex, instead of the sampled normal out of it per fragment.
layout(location = 6) out vec3 fTanLight;
layout(location = 7) out vec3 fTanView;
#endif
#ifdef VERTEX_COLOR
layout(location = 8) out vec4 fColor;
#endif
#ifdef PUSH_MVP
// The model and view-projection matrices from the command buffer (vkCmdPushConstants) instead of the
// uniform block: the porting study's alternative, measured by `bench --study pushconstants`. 128 bytes,
// the least every Vulkan device offers (maxPushConstantsSize); the rest still comes from the block.
layout(push_constant) uniform Push { mat4 model; mat4 view_proj; } pc;
#define MODEL pc.model
#define CLIP_FROM_WORLD pc.view_proj
#else
#define MODEL u.model
#define CLIP_FROM_WORLD (u.proj * u.view)
#endif
void main() {
    vec4 world = MODEL * vec4(Position, 1.0);
    fWorldPos = world.xyz;
    fNormal = mat3(u.normal_matrix) * Normal;
    fTexCoord = TexCoord;
#ifdef TANGENTS
    fTangent = vec4(mat3(MODEL) * Tangent.xyz, Tangent.w);
#endif
#ifdef TBN_VERTEX
    vec3 nw = normalize(fNormal);
    vec3 tw = normalize(fTangent.xyz - nw * dot(nw, fTangent.xyz));
    mat3 tbn = mat3(tw, cross(nw, tw) * fTangent.w, nw);      // orthonormal: its inverse is its transpose
    fTanLight = transpose(tbn) * (u.light_pos.xyz - world.xyz);
    fTanView = transpose(tbn) * (u.eye.xyz - world.xyz * u.eye.w);
#endif
#ifdef MESH_JACOBIAN
    fJacU = mat3(MODEL) * JacU.xyz;
    fJacV = mat3(MODEL) * JacV.xyz;
#endif
#ifdef VERTEX_COLOR
    fColor = Color;
#endif
    gl_Position = CLIP_FROM_WORLD * world;
}
#endif
