#!/usr/bin/env bash
# compute-sanitizer memcheck over the GPU core tests: no out-of-bounds access, particles
# outside the world included. Run on a CUDA machine from the repository root:
#   bash scripts/sanitizer.sh [OUTDIR]          (OUTDIR: ./gpu-check/sanitizer by default)
# Logs go to OUTDIR; one "ERROR SUMMARY: N errors" line per file is printed and kept in
# OUTDIR/sanitizer_summary.txt.
#
# cupy's memory pool is turned off (PARTICLES_CUPY_POOL=0, honoured by tests/conftest.py):
# inside a pooled block an access past an array's end lands in another array and memcheck
# cannot see it; without the pool every array is its own cudaMalloc. API errors are not
# reported (cupy probes the driver with calls that may fail by design); memory access
# errors are. The long tests (2^24 particles, 100 000 steps, the memory refusal, the
# hundreds of steps around the stable limit and at 1000 c0) are left out: memcheck slows
# kernels tens of times. The first file (the edge cases: positions outside the world,
# faces, one cell) gets half the time, the others share the rest.
#   SANITIZER_SECONDS  total time bound (default 170)
#   SANITIZER_FILES    the test files (default below)
set -uo pipefail
OUTDIR=${1:-gpu-check/sanitizer}
mkdir -p "$OUTDIR"
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1 PARTICLES_CUPY_POOL=0
TOTAL=${SANITIZER_SECONDS:-170}
FILES=${SANITIZER_FILES:-"tests/gpu/test_extremes_gpu.py tests/gpu/test_cuda_backend.py tests/gpu/test_sph_gpu.py"}
SKIP="not 100k and not 2_pow_24 and not more_particles_than and not stable_step and not 1000_sound"

CS=$(command -v compute-sanitizer 2>/dev/null)
for c in /usr/local/cuda/bin/compute-sanitizer /usr/local/cuda-*/bin/compute-sanitizer \
         /usr/local/cuda/compute-sanitizer/compute-sanitizer /opt/nvidia/*/compute-sanitizer; do
    [ -z "$CS" ] && [ -x "$c" ] && CS=$c
done
if [ -z "$CS" ]; then
    CS=$(timeout 20 find / -xdev -name compute-sanitizer -type f -perm -u+x 2>/dev/null | head -n 1)
fi
if [ -z "$CS" ]; then
    echo "sanitizer: compute-sanitizer not found (PATH, /usr/local/cuda*/bin)" | tee "$OUTDIR/sanitizer_summary.txt"
    exit 3
fi
"$CS" --version 2>&1 | tail -n 1 | tee "$OUTDIR/sanitizer_version.txt"
OPTS=(--tool memcheck --leak-check no)
"$CS" --help 2>&1 | grep -q -- "--report-api-errors" && OPTS+=(--report-api-errors no)

start=$(date +%s)
status=0
: > "$OUTDIR/sanitizer_summary.txt"
n=$(echo $FILES | wc -w)
for f in $FILES; do
    name=$(basename "$f" .py)
    left=$(( TOTAL - ($(date +%s) - start) ))
    if [ "$f" = "${FILES%% *}" ] && [ "$n" -gt 1 ]; then share=$(( left / 2 )); else share=$(( left / n )); fi
    n=$(( n - 1 ))
    if [ "$share" -lt 15 ]; then
        echo "$name: not run (time bound spent)" | tee -a "$OUTDIR/sanitizer_summary.txt"; status=1; continue
    fi
    log=$OUTDIR/memcheck_$name.log
    timeout -k 10 "$share" "$CS" "${OPTS[@]}" --log-file "$log" \
        python3 -m pytest -q -m gpu -p no:cacheprovider "$f" -k "$SKIP" \
        > "$OUTDIR/memcheck_$name.pytest.log" 2>&1
    rc=$?
    summary=$(grep -h "ERROR SUMMARY" "$log" 2>/dev/null | tail -n 1)
    invalid=$(grep -c "Invalid __global__\|Invalid __shared__\|Out-of-range\|Misaligned" "$log" 2>/dev/null)
    [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ] && summary="cut by its ${share} s bound, no summary; ${invalid:-0} invalid accesses logged so far"
    echo "$name: ${summary:-no ERROR SUMMARY line} (exit $rc; pytest: $(tail -n 1 "$OUTDIR/memcheck_$name.pytest.log"))" \
        | tee -a "$OUTDIR/sanitizer_summary.txt"
    case "$summary" in *"ERROR SUMMARY: 0 errors"*) ;; *) status=1 ;; esac
    # a run with many reports writes hundreds of megabytes: its first megabyte says enough
    [ -f "$log" ] && [ "$(stat -c %s "$log")" -gt 2000000 ] && { head -c 1000000 "$log" > "$log.head"; mv "$log.head" "$log"; }
done
exit $status
