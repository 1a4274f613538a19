#!/usr/bin/env bash
# GPU figures for the README: throughput and ARS iteration at large batch, on MJX.
# Usage (on a machine with an NVIDIA GPU and `pip install -e '.[cuda]'`):
#   bash benchmarks/gpu.sh [OUT_DIR]
# Writes OUT_DIR/{throughput,ars_iteration}_{rabbit,digit}.json.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results/gpu}
mkdir -p "$out"
python -c "import jax; d = jax.devices()[0]; assert d.platform == 'gpu', d; print(d)"
for robot in rabbit digit; do
  python -c "from lmpc_jax.robots import get_robot; get_robot('$robot')" 2>/dev/null || continue
  python benchmarks/throughput.py --robot "$robot" --batch 1024 4096 16384 --seconds 2 \
    --json > "$out/throughput_$robot.json"
  # 2 x 64 directions x 8 tracks x 10,000 steps (20 s at 2 ms), the issue's setting
  python benchmarks/ars_iteration.py --robot "$robot" --backend mjx --directions 64 \
    --tracks 8 --episode-seconds 20 --json > "$out/ars_iteration_$robot.json"
  cat "$out/throughput_$robot.json" "$out/ars_iteration_$robot.json"
done
