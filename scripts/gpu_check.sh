#!/usr/bin/env bash
# The project on a CUDA machine: the card, the sample's benchmark lines and the GPU test
# suite. Run from the repository root:
#   bash scripts/gpu_check.sh [OUTDIR]          (OUTDIR: ./gpu-check by default)
# Writes OUTDIR/card.txt, OUTDIR/bench.log, OUTDIR/gpu_suite.log and OUTDIR/img/ (the
# drawing tests' pictures), ends with a short summary (the suite's last line and the
# Throughput lines) and exits with the suite's status.
#
# The benchmark lines come first: they take seconds, and a suite cut short still leaves
# them. Each size runs in the defaults (a CUDA graph, integrate+hash fused, the sort chosen
# by N), in the sample's own sequence (--no-graph --no-fuse --sort radix), in the grid's
# fast mode (--fast) and with the one-sweep sort (--sort onesweep, opt-in until timed), with
# the reorder fused into its last pass (its default) and without (--no-fuse-reorder). The
# suite names tests/gpu first so that the core kernels' tests run before the long ones, and
# -v names each result as it comes, so that a stopped run still says what failed; -rfEs
# lists failures, errors and the reason of every skip (no EGL, no Xvfb, ...).
set -uo pipefail
OUTDIR=${1:-gpu-check}
mkdir -p "$OUTDIR/img"
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
export PARTICLES_GPU_IMAGES=$OUTDIR/img

{
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1 \
        || echo "nvidia-smi failed"
    python3 -c "import cupy; print('cupy', cupy.__version__)" 2>&1 | tail -n 1
} | tee "$OUTDIR/card.txt"

: > "$OUTDIR/bench.log"
sizes=("-n 16384 --grid 64" "-n 262144 --grid 64" "-n 2097152 --grid 128 --radius 0.0078125")
plain="--no-graph --no-fuse --sort radix"
configs=("${sizes[@]}")
for size in "${sizes[@]}"; do configs+=("$size $plain"); done
for size in "${sizes[@]}"; do configs+=("$size --fast"); done
for size in "${sizes[@]}"; do configs+=("$size --sort onesweep"); done
for size in "${sizes[@]}"; do configs+=("$size --sort onesweep --no-fuse-reorder"); done
for cfg in "${configs[@]}"; do
    # shellcheck disable=SC2086  # $cfg is a list of arguments
    python3 -m particles bench $cfg -i 300 --backend cuda 2>&1 | grep -v "^$" \
        | sed "s/^/[$cfg] /" | tee -a "$OUTDIR/bench.log"
done

python3 -m pytest -m gpu -v --tb=short -rfEs tests/gpu tests 2>&1 | tee "$OUTDIR/gpu_suite.log"
suite=${PIPESTATUS[0]}

echo "== summary"
head -n 1 "$OUTDIR/card.txt"
tail -n 1 "$OUTDIR/gpu_suite.log"
grep Throughput "$OUTDIR/bench.log"
exit "$suite"
