#!/usr/bin/env bash
# Scenes on a GPU machine, from the repository root: the scene GPU tests, the
# model-flag measurement (docs/MODEL_FLAGS.md + .json) and every built-in
# scene run on the cuda backend with --verbose (its progress output).
# Logs and results go to $OUT (or ./out).
set -uo pipefail
OUT=${OUT:-out}
mkdir -p "$OUT/runs"
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/card.txt"

python3 -m pytest -m gpu -q -rs tests/gpu/test_scenes_gpu.py 2>&1 | tee "$OUT/scenes_gpu.log"
tests=${PIPESTATUS[0]}

python3 scripts/bench_model_flags.py --steps "${BENCH_STEPS:-500}" --rounds "${BENCH_ROUNDS:-5}" \
    --out "$OUT/MODEL_FLAGS.md" 2>&1 | tee "$OUT/bench_model_flags.log"

python3 -m particles scenes | tee "$OUT/scenes.txt"
for scene in $(python3 -m particles scenes | awk '{print $1}'); do
    python3 -m particles run "$scene" --steps "${RUN_STEPS:-200}" --every 50 --backend cuda \
        --verbose --out "$OUT/runs/$scene" 2>&1 | tee "$OUT/runs/$scene.log" | tail -n 3
    rm -f "$OUT"/runs/"$scene"/frame_*.vtu   # keep the .pvd, the CSV and the checkpoint only
done
echo "== summary"
tail -n 1 "$OUT/scenes_gpu.log"
grep -E "SPH off / no SPH code" "$OUT/MODEL_FLAGS.md"
exit $tests
