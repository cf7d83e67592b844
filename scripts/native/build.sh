#!/usr/bin/env bash
# Build the headless driver of NVIDIA's CUDA "Particles" sample (scripts/bench.py --native):
#
#   bash scripts/native/build.sh SAMPLES_DIR OUTDIR
#
# SAMPLES_DIR: a checkout of github.com/NVIDIA/cuda-samples, or a bare clone of it (the
# files are then read from its HEAD). The sample's files are copied unmodified into
# OUTDIR/src (laid out as in cuda-samples), with the commit in OUTDIR/SOURCE_COMMIT; they
# are never part of this repository. Built with
# them: driver.cu, gl_stubs.cpp (the GL entry points particleSystem.cpp names, stopping the
# program if called) and stub/GL/freeglut.h (particleSystem_cuda.cu includes it, calls
# nothing), so neither libGL nor freeglut is linked. The binary: OUTDIR/particles_native.
# NVCC (nvcc) and ARCH (sm_90, Hopper) may be set in the environment. Needs the system's
# GL/gl.h and GL/glx.h (libgl-dev, libglx-dev), which the sample's helper_gl.h includes.
set -euo pipefail

if [ $# -ne 2 ]; then
    echo "usage: bash scripts/native/build.sh SAMPLES_DIR OUTDIR (SAMPLES_DIR: a cuda-samples checkout or bare clone)" >&2
    exit 2
fi
SAMPLES=$1
OUT=$2
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
NVCC=${NVCC:-nvcc}
ARCH=${ARCH:-sm_90}

SAMPLE_FILES="particleSystem.cpp particleSystem.h particleSystem.cuh particleSystem_cuda.cu
particles_kernel.cuh particles_kernel_impl.cuh"
COMMON_FILES="helper_cuda.h helper_functions.h helper_gl.h helper_math.h helper_string.h
helper_timer.h helper_image.h exception.h"

if [ ! -d "$SAMPLES" ]; then
    echo "build.sh: SAMPLES_DIR '$SAMPLES' is not a directory; allowed: a cuda-samples checkout or bare clone" >&2
    exit 2
fi
if ! command -v "$NVCC" >/dev/null 2>&1; then
    echo "build.sh: '$NVCC' not found; install the CUDA toolkit or set NVCC" >&2
    exit 2
fi

# where the sample lives has moved between releases (5_Simulations, 2_Concepts_and_Techniques)
if [ -d "$SAMPLES/Samples" ]; then
    KIND=tree
    SUB=$(cd "$SAMPLES" && ls -d Samples/*/particles 2>/dev/null | head -n 1)
    if [ "$(git -C "$SAMPLES" rev-parse --show-toplevel 2>/dev/null)" = "$(cd "$SAMPLES" && pwd -P)" ]; then
        COMMIT=$(git -C "$SAMPLES" rev-parse HEAD)
    else
        COMMIT=unknown
    fi
elif [ "$(git -C "$SAMPLES" rev-parse --is-bare-repository 2>/dev/null)" = true ]; then
    KIND=git
    SUB=
    for d in $(git -C "$SAMPLES" ls-tree -d --name-only HEAD Samples/); do
        if git -C "$SAMPLES" cat-file -e "HEAD:$d/particles/particleSystem_cuda.cu" 2>/dev/null; then
            SUB=$d/particles
            break
        fi
    done
    COMMIT=$(git -C "$SAMPLES" rev-parse HEAD)
else
    echo "build.sh: '$SAMPLES' holds no Samples/ folder and is no bare git clone; allowed: a cuda-samples checkout or bare clone" >&2
    exit 2
fi
if [ -z "${SUB:-}" ]; then
    echo "build.sh: no Samples/*/particles in '$SAMPLES'" >&2
    exit 2
fi

SRC=$OUT/src
case "$(cd "$SAMPLES" && pwd -P)/" in
    "$(mkdir -p "$OUT" && cd "$OUT" && pwd -P)/"*)
        echo "build.sh: SAMPLES_DIR '$SAMPLES' lies inside OUTDIR '$OUT'; allowed: a cuda-samples checkout or bare clone outside it" >&2
        exit 2;;
esac
rm -rf "$SRC"
mkdir -p "$SRC/$SUB" "$SRC/Common"
copy() {  # copy REL_PATH: from the checkout or the clone's HEAD into $SRC
    if [ "$KIND" = tree ]; then
        cp "$SAMPLES/$1" "$SRC/$1"
    else
        git -C "$SAMPLES" show "HEAD:$1" > "$SRC/$1"
    fi
}
for f in $SAMPLE_FILES; do copy "$SUB/$f"; done
for f in $COMMON_FILES; do copy "Common/$f"; done
echo "$COMMIT" > "$OUT/SOURCE_COMMIT"

BUILD=$OUT/build
rm -rf "$BUILD"
mkdir -p "$BUILD/stub/GL"
cp "$HERE/driver.cu" "$HERE/gl_stubs.cpp" "$BUILD/"
cp "$HERE/stub/GL/freeglut.h" "$BUILD/stub/GL/"

# the sample's CMakeLists: C++17, --extended-lambda; -O3 for host and device code
FLAGS=(-O3 -std=c++17 -arch="$ARCH" --extended-lambda -Wno-deprecated-gpu-targets
       -I"$BUILD/stub" -I"$SRC/Common" -I"$SRC/$SUB")
"$NVCC" "${FLAGS[@]}" -c "$SRC/$SUB/particleSystem_cuda.cu" -o "$BUILD/particleSystem_cuda.o"
"$NVCC" "${FLAGS[@]}" -c "$SRC/$SUB/particleSystem.cpp" -o "$BUILD/particleSystem.o"
"$NVCC" "${FLAGS[@]}" -c "$BUILD/gl_stubs.cpp" -o "$BUILD/gl_stubs.o"
"$NVCC" "${FLAGS[@]}" -c "$BUILD/driver.cu" -o "$BUILD/driver.o"
"$NVCC" -arch="$ARCH" "$BUILD"/particleSystem_cuda.o "$BUILD"/particleSystem.o \
    "$BUILD"/gl_stubs.o "$BUILD"/driver.o -o "$OUT/particles_native"
echo "built $OUT/particles_native ($ARCH) from $SUB at $COMMIT"
