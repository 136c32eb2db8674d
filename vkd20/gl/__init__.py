"""The OpenGL twin of the renderer, for the porting study: the same scene, mesh, textures, matrices,
levels and GLSL sources, drawn with moderngl on Mesa llvmpipe through a headless EGL context.

`python -m vkd20 render --api gl` uses it; `vkd20.gl.shaders` turns the Vulkan GLSL into GL GLSL (and
lists every difference); `vkd20.gl.renderer.GLRenderer` is the GL side of each Vulkan call.
Needs the `[gl]` extra (moderngl) and Debian's EGL/GL Mesa packages (libegl1 libgl1 libegl-mesa0
libgl1-mesa-dri).
"""
