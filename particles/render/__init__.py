"""Drawing the particles: the sample's render_particles.cpp and shaders.cpp, and more.

- ``context``: where the pictures are drawn: a glfw window, or off screen
  through OSMesa (no GPU) or EGL (GPU machine). It picks PyOpenGL's platform
  and so must run before anything imports ``OpenGL``.
- ``camera``: the sample's viewer (translate, then rotate; 10 % inertia).
- ``shaders``: GLSL sources, the sample's sphere shading among them.
- ``renderer``: ``ParticleRenderer`` (points or shaded point-sprite spheres)
  and ``SceneRenderer`` (clear colour, wire cube or the scene's box, collider,
  particles).
- ``interop``: the position buffer shared between OpenGL and CUDA.
- ``overlay``: the slider panel, the menu panel and the colour legend (text drawn
  with Pillow, each an opaque box over the scene).
- ``snapshot``: one frame off screen, written as PNG.

This package's ``__init__`` imports none of them, so that importing
``particles.render`` never fixes the OpenGL platform by accident.
"""
