#!/usr/bin/env bash
# Build the headless driver of NVIDIA's CUDA "Particles" sample (scripts/bench.py --native):
#
#   git clone https://github.com/NVIDIA/cuda-samples
#   bash scripts/native/build.sh cuda-samples OUTDIR
#
# SAMPLES_DIR: a checkout of github.com/NVIDIA/cuda-samples; the sample's files are compiled
# from it unmodified and are never part of this repository (the checkout's commit goes to
# OUTDIR/SOURCE_COMMIT, which the benchmark page names). Built with them: driver.cu,
# gl_stubs.cpp (the GL entry points particleSystem.cpp names, stopping the program if
# called) and stub/GL/freeglut.h (particleSystem_cuda.cu includes it, calls nothing), so
# neither libGL nor freeglut is linked. The binary: OUTDIR/particles_native.
# NVCC (nvcc) and ARCH (nvcc's -arch, native by default) may be set in the environment.
# Needs the system's GL/gl.h and GL/glx.h (libgl-dev, libglx-dev), which the sample's
# helper_gl.h includes.
set -euo pipefail

if [ $# -ne 2 ]; then
    echo "usage: bash scripts/native/build.sh SAMPLES_DIR OUTDIR (SAMPLES_DIR: a cuda-samples checkout)" >&2
    exit 2
fi
SAMPLES=$1
OUT=$2
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
NVCC=${NVCC:-nvcc}
ARCH=${ARCH:-native}

if [ ! -d "$SAMPLES" ]; then
    echo "build.sh: SAMPLES_DIR '$SAMPLES' is not a directory; allowed: a cuda-samples checkout" >&2
    exit 2
fi
if ! command -v "$NVCC" >/dev/null 2>&1; then
    echo "build.sh: '$NVCC' not found; install the CUDA toolkit or set NVCC" >&2
    exit 2
fi

# the sample's folder differs between cuda-samples versions (5_Simulations, 2_Concepts_and_Techniques)
if [ ! -d "$SAMPLES/Samples" ]; then
    echo "build.sh: '$SAMPLES' holds no Samples/ folder; allowed: a cuda-samples checkout" >&2
    exit 2
fi
SUB=$(cd "$SAMPLES" && ls -d Samples/*/particles 2>/dev/null | head -n 1)
if [ -z "$SUB" ]; then
    echo "build.sh: no Samples/*/particles in '$SAMPLES'" >&2
    exit 2
fi
SAMPLES=$(cd "$SAMPLES" && pwd -P)
COMMIT=unknown  # SAMPLES_DIR is not a git checkout: no commit to name
if [ "$(git -C "$SAMPLES" rev-parse --show-toplevel 2>/dev/null)" = "$SAMPLES" ]; then
    COMMIT=$(git -C "$SAMPLES" rev-parse HEAD)
fi
mkdir -p "$OUT"
echo "$COMMIT" > "$OUT/SOURCE_COMMIT"

BUILD=$(cd "$OUT" && pwd -P)/build
case "$SAMPLES/" in
    "$BUILD/"*)
        echo "build.sh: SAMPLES_DIR '$SAMPLES' lies inside OUTDIR's build folder, which is rebuilt; allowed: a cuda-samples checkout outside it" >&2
        exit 2;;
esac
rm -rf "$BUILD"
mkdir -p "$BUILD/stub/GL"
cp "$HERE/driver.cu" "$HERE/gl_stubs.cpp" "$BUILD/"
cp "$HERE/stub/GL/freeglut.h" "$BUILD/stub/GL/"

# the sample's CMakeLists: C++17, --extended-lambda; -O3 for host and device code
FLAGS=(-O3 -std=c++17 -arch="$ARCH" --extended-lambda -Wno-deprecated-gpu-targets
       -I"$BUILD/stub" -I"$SAMPLES/Common" -I"$SAMPLES/$SUB")
"$NVCC" "${FLAGS[@]}" -c "$SAMPLES/$SUB/particleSystem_cuda.cu" -o "$BUILD/particleSystem_cuda.o"
"$NVCC" "${FLAGS[@]}" -c "$SAMPLES/$SUB/particleSystem.cpp" -o "$BUILD/particleSystem.o"
"$NVCC" "${FLAGS[@]}" -c "$BUILD/gl_stubs.cpp" -o "$BUILD/gl_stubs.o"
"$NVCC" "${FLAGS[@]}" -c "$BUILD/driver.cu" -o "$BUILD/driver.o"
"$NVCC" -arch="$ARCH" "$BUILD"/particleSystem_cuda.o "$BUILD"/particleSystem.o \
    "$BUILD"/gl_stubs.o "$BUILD"/driver.o -o "$OUT/particles_native"
echo "built $OUT/particles_native ($ARCH) from $SUB at $COMMIT"
