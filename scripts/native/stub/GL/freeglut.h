/* Stand-in for freeglut's header: particleSystem_cuda.cu includes it but calls no GLUT
   function, so the headless driver builds without freeglut installed. */
#ifndef PARTICLES_NATIVE_STUB_FREEGLUT_H
#define PARTICLES_NATIVE_STUB_FREEGLUT_H
#include <GL/gl.h>
#endif
