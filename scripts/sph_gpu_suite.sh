#!/usr/bin/env bash
# Run on a GPU machine from the repository root: the SPH GPU tests, the three
# validations (JSON, and plots where matplotlib imports), and the SPH step
# timings. Everything lands in $OUT (or ./out). Plots can be made afterwards on
# any machine with matplotlib from the JSON:
#   particles validate dambreak --from-json OUT/dambreak.json --plot docs/figures/dambreak_gpu.png
# Expected on one H100: tests ~2 min (module compile + NumPy twins), thesis
# seconds, hydrostatic 20,40,80 ~1 min, dam break (scripts/sph_dambreak_gpu.sh: the
# trend 20,40,80 and the finest resolution whose run fits 5 minutes) ~7 min.
# SLAB_RES=20,40 adds the periodic slab's dam break (particles validate dambreak --slab).
# Over the 10-minute limit of one device command: run it in two, e.g.
#   SKIP_DAMBREAK=1 scripts/sph_gpu_suite.sh      then      scripts/sph_dambreak_gpu.sh
set -uo pipefail
OUT=${OUT:-out}
mkdir -p "$OUT"
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
HS_RES=${HS_RES:-20,40,80}
BENCH_RES=${BENCH_RES:-100 200 400 800}
BACKEND=${BACKEND:-cuda}
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$OUT/card.txt"
python3 -c "import cupy; print('cupy', cupy.__version__)" | tee -a "$OUT/card.txt"
plot() { python3 -c "import matplotlib" 2>/dev/null && echo "--plot $OUT/$1.png"; }

suite=0
if [ -z "${SKIP_TESTS:-}" ]; then  # scripts/gpu_suite.sh runs these with the whole GPU suite
    python3 -m pytest -m gpu -q -rs tests/test_sph_gpu.py ${PYTEST_ARGS:-} 2>&1 | tee "$OUT/sph_gpu_tests.log"
    suite=${PIPESTATUS[0]}
fi
status=0
python3 -m particles validate thesis --backend "$BACKEND" --json "$OUT/thesis.json" $(plot thesis) \
    2>&1 | tee "$OUT/thesis.txt" || status=1
python3 -m particles validate hydrostatic --backend "$BACKEND" --resolution "$HS_RES" --quiet \
    --json "$OUT/hydrostatic.json" $(plot hydrostatic) 2>&1 | tee "$OUT/hydrostatic.txt" || status=1
if [ -n "${SLAB_RES:-}" ]; then  # the quasi-2D periodic slab (12 layers in z) beside the 2D runs
    python3 -m particles validate dambreak --slab --backend "$BACKEND" --resolution "$SLAB_RES" \
        --quiet --json "$OUT/dambreak_slab.json" $(plot dambreak_slab) 2>&1 \
        | tee "$OUT/dambreak_slab.txt" || status=1
fi
if [ -z "${SKIP_DAMBREAK:-}" ]; then  # the trend and the finest resolution that fits 5 minutes
    OUT=$OUT BACKEND=$BACKEND bash scripts/sph_dambreak_gpu.sh || status=1
fi
python3 scripts/bench_sph.py --scene dambreak --backend "$BACKEND" --steps 200 \
    $(for r in $BENCH_RES; do echo --resolution $r; done) 2>&1 | tee "$OUT/sph_bench.txt"
echo "== summary"
[ -f "$OUT/sph_gpu_tests.log" ] && tail -n 1 "$OUT/sph_gpu_tests.log"
grep -h "^validation\|FAIL\|(.* s)$\|^fine run" "$OUT"/thesis.txt "$OUT"/hydrostatic.txt \
    "$OUT"/dambreak_trend.txt "$OUT"/dambreak_fine.txt "$OUT"/dambreak_slab.txt 2>/dev/null
[ $suite -eq 0 ] && exit $status || exit $suite
