"""GLSL sources and how they are compiled.

The sample's shaders.cpp in GLSL 3.30: matrices and attributes are our own
uniforms and inputs instead of the fixed-function gl_ModelViewMatrix,
gl_Vertex and gl_Color, so the same code runs in Mesa's and NVIDIA's
compatibility contexts. The arithmetic of the sphere shading is the sample's.
"""
from __future__ import annotations

# Point sprites sized like a sphere of radius pointRadius seen from the eye:
# pointScale / dist pixels per world unit (the sample's vertexShader).
PARTICLE_VERTEX = """
#version 330
layout(location = 0) in vec4 position;
layout(location = 1) in vec4 color;
uniform mat4 modelview;
uniform mat4 projection;
uniform float pointRadius;  // particle radius in world units
uniform float pointScale;   // window height / tan(fov / 2)
out vec4 vertexColor;
void main()
{
    vec4 posEye = modelview * vec4(position.xyz, 1.0);
    float dist = length(posEye.xyz);
    gl_PointSize = pointRadius * (pointScale / dist);
    gl_Position = projection * posEye;
    vertexColor = color;
}
"""

# The sample's spherePixelShader: a normal from the sprite coordinate,
# pixels outside the unit circle discarded, diffuse light only.
SPHERE_FRAGMENT = """
#version 330
in vec4 vertexColor;
out vec4 fragColor;
const vec3 lightDir = vec3(0.577, 0.577, 0.577);
void main()
{
    vec3 N;
    N.xy = gl_PointCoord * vec2(2.0, -2.0) + vec2(-1.0, 1.0);
    float mag = dot(N.xy, N.xy);
    if (mag > 1.0) discard;
    N.z = sqrt(1.0 - mag);
    float diffuse = max(0.0, dot(lightDir, N));
    fragColor = vertexColor * diffuse;
}
"""

# PARTICLE_POINTS mode: one-pixel points in the particle colour.
POINT_VERTEX = """
#version 330
layout(location = 0) in vec4 position;
layout(location = 1) in vec4 color;
uniform mat4 modelview;
uniform mat4 projection;
out vec4 vertexColor;
void main()
{
    gl_PointSize = 1.0;
    gl_Position = projection * (modelview * vec4(position.xyz, 1.0));
    vertexColor = color;
}
"""

POINT_FRAGMENT = """
#version 330
in vec4 vertexColor;
out vec4 fragColor;
void main()
{
    fragColor = vertexColor;
}
"""

# The wire cube and the collider: one colour, no lighting (as glColor3f + glut shapes).
FLAT_VERTEX = """
#version 330
layout(location = 0) in vec3 position;
uniform mat4 modelviewProjection;
void main()
{
    gl_Position = modelviewProjection * vec4(position, 1.0);
}
"""

FLAT_FRAGMENT = """
#version 330
uniform vec4 color;
out vec4 fragColor;
void main()
{
    fragColor = color;
}
"""

# Panels drawn in window pixels from a texture (opaque boxes; a texel of alpha < 0.5 would
# let the scene show through, and is not drawn).
OVERLAY_VERTEX = """
#version 330
layout(location = 0) in vec2 pixel;      // window pixels, origin top left
layout(location = 1) in vec2 texCoord;
uniform vec2 viewport;
out vec2 uv;
void main()
{
    gl_Position = vec4(pixel.x / viewport.x * 2.0 - 1.0, \
1.0 - pixel.y / viewport.y * 2.0, 0.0, 1.0);
    uv = texCoord;
}
"""

OVERLAY_FRAGMENT = """
#version 330
in vec2 uv;
uniform sampler2D panel;
out vec4 fragColor;
void main()
{
    vec4 texel = texture(panel, uv);
    if (texel.a < 0.5) discard;
    fragColor = vec4(texel.rgb, 1.0);
}
"""


class ShaderError(RuntimeError):
    """A GLSL program that did not compile or link; the message carries the driver's log."""


def compile_program(vertex_source: str, fragment_source: str, name: str) -> int:
    """Compile and link one program; raise ShaderError with the info log on failure."""
    from OpenGL import GL
    shaders = []
    for kind, source in ((GL.GL_VERTEX_SHADER, vertex_source),
                         (GL.GL_FRAGMENT_SHADER, fragment_source)):
        shader = GL.glCreateShader(kind)
        GL.glShaderSource(shader, source)
        GL.glCompileShader(shader)
        if not GL.glGetShaderiv(shader, GL.GL_COMPILE_STATUS):
            log = GL.glGetShaderInfoLog(shader)
            stage = "vertex" if kind == GL.GL_VERTEX_SHADER else "fragment"
            raise ShaderError(f"{name}: {stage} shader did not compile:\n"
                              f"{log.decode(errors='replace') if isinstance(log, bytes) else log}")
        shaders.append(shader)
    program = GL.glCreateProgram()
    for shader in shaders:
        GL.glAttachShader(program, shader)
    GL.glLinkProgram(program)
    for shader in shaders:
        GL.glDeleteShader(shader)  # freed with the program
    if not GL.glGetProgramiv(program, GL.GL_LINK_STATUS):
        log = GL.glGetProgramInfoLog(program)
        raise ShaderError(f"{name}: program did not link:\n"
                          f"{log.decode(errors='replace') if isinstance(log, bytes) else log}")
    return program
