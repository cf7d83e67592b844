// The OpenGL entry points particleSystem.cpp names (its VBO path, taken only when
// bUseOpenGL is true). The sample defines them in particles.cpp, the windowed program,
// which the headless driver leaves out; here each stops the program if ever called, so
// the driver links without libGL and cannot draw by mistake.
#define HELPERGL_EXTERN_GL_FUNC_IMPLEMENTATION
#include <helper_gl.h>

#include <cstdio>
#include <cstdlib>

namespace {
[[noreturn]] void no_gl(const char *name)
{
    fprintf(stderr, "particles_native: %s called, but the headless driver has no OpenGL\n",
            name);
    exit(1);
}
} // namespace

namespace __HelperGL {
PFNGLBINDBUFFERPROC glBindBuffer = [](GLenum, GLuint) { no_gl("glBindBuffer"); };
PFNGLDELETEBUFFERSPROC glDeleteBuffers = [](GLsizei, const GLuint *) {
    no_gl("glDeleteBuffers");
};
PFNGLBUFFERDATAPROC glBufferData = [](GLenum, GLsizeiptr, const void *, GLenum) {
    no_gl("glBufferData");
};
PFNGLBUFFERSUBDATAPROC glBufferSubData = [](GLenum, GLintptr, GLsizeiptr, const void *) {
    no_gl("glBufferSubData");
};
PFNGLGENBUFFERSPROC glGenBuffers = [](GLsizei, GLuint *) { no_gl("glGenBuffers"); };
PFNGLMAPBUFFERPROC glMapBuffer = [](GLenum, GLenum) -> void * { no_gl("glMapBuffer"); };
PFNGLUNMAPBUFFERPROC glUnmapBuffer = [](GLenum) -> GLboolean { no_gl("glUnmapBuffer"); };
} // namespace __HelperGL
