#!/usr/bin/env bash
# Run on a GPU machine from the repository root: the GPU test suite, then the
# sample's benchmark lines. Logs go to $OUT (or ./out).
set -uo pipefail
OUT=${OUT:-out}
mkdir -p "$OUT"
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$OUT/card.txt"
python3 -c "import cupy; print('cupy', cupy.__version__)" | tee -a "$OUT/card.txt"

python3 -m pytest -m gpu -q -rs tests ${PYTEST_ARGS:-} 2>&1 | tee "$OUT/gpu_suite.log"
suite=${PIPESTATUS[0]}

: > "$OUT/bench.log"
for cfg in "-n 16384 --grid 64" "-n 16384 --grid 64 --graph" "-n 262144 --grid 64" "-n 262144 --grid 64 --graph" "-n 2097152 --grid 128 --radius 0.0078125" "-n 2097152 --grid 128 --radius 0.0078125 --graph"; do
    python3 -m particles bench $cfg -i 300 --backend cuda 2>&1 | grep -v "^$" | sed "s/^/[$cfg] /" | tee -a "$OUT/bench.log"
done
echo "== summary"
tail -n 1 "$OUT/gpu_suite.log"
grep Throughput "$OUT/bench.log"
exit $suite
