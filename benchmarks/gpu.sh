#!/usr/bin/env bash
# The GPU run, meant to work the first time on a fresh NVIDIA machine without internet:
#   1. install offline from a wheelhouse built beforehand (benchmarks/build_wheelhouse.sh)
#      into a fresh virtual environment (or use the current Python with --no-install),
#   2. check the device: an NVIDIA GPU that JAX sees, and whether MuJoCo Warp imports,
#   3. MJX throughput of the training episode at batch 4,096-32,768 and one ARS iteration
#      (2 x 64 directions x 8 tracks x 10 s), both robots, both MJX implementations
#      (impl=jax, impl=warp): benchmarks/mjx_impl.py; and the scaling sweep on MJX,
#   4. the Rabbit recipe (lmpc_jax.experiments.rabbit_slopes, MJX, the faster implementation:
#      --mjx-impl auto) and its acceptance table (lmpc_jax.experiments.acceptance),
#   5. one JSON of everything: OUT/gpu_results.json (each step's output, time, status).
#
# Usage:
#   bash benchmarks/gpu.sh [--wheelhouse DIR] [--out DIR] [--no-install] [--quick] [--dry-run]
#     --wheelhouse DIR  wheels to install from, offline (default: wheelhouse/)
#     --out DIR         results (default: results/gpu)
#     --no-install      use the current Python environment as it is
#     --quick           small batches and 2 training iterations (a smoke test of the script)
#     --dry-run         print every command instead of running it (works without a GPU)
# Targets (issue 17, one H100): Rabbit >= 10M and Digit >= 2M physics steps/s; the
# iteration under 2 s; Rabbit trained to its acceptance table in under 1 minute.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
wheelhouse=wheelhouse out=results/gpu install=1 quick=0 dry=0
while [ $# -gt 0 ]; do
  case "$1" in
    --wheelhouse) wheelhouse=${2:?--wheelhouse needs a folder}; shift 2 ;;
    --out) out=${2:?--out needs a folder}; shift 2 ;;
    --no-install) install=0; shift ;;
    --quick) quick=1; shift ;;
    --dry-run) dry=1; shift ;;
    -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
    *) echo "gpu.sh: error: unknown option '$1' (allowed: --wheelhouse DIR, --out DIR," \
         "--no-install, --quick, --dry-run)" >&2; exit 2 ;;
  esac
done

die() { echo "gpu.sh: error: $*" >&2; exit 1; }
say() { echo "gpu.sh: $*" >&2; }
run() {  # run (or with --dry-run print) a command
  if [ "$dry" = 1 ]; then printf '+'; printf ' %q' "$@"; printf '\n'; else "$@"; fi
}
mkdir -p "$out"
out=$(cd "$out" && pwd)
steps_file="$out/steps.jsonl"
: > "$steps_file"

# -- 1. install ------------------------------------------------------------------------
py=python3
if [ "$install" = 1 ]; then
  [ -d "$wheelhouse" ] || [ "$dry" = 1 ] || die "no wheelhouse at '$wheelhouse': build it \
on a machine with internet (bash benchmarks/build_wheelhouse.sh $wheelhouse), copy it here, \
or pass --no-install to use the current environment"
  venv="$out/venv"
  run python3 -m venv "$venv"
  py="$venv/bin/python"
  run "$py" -m pip install --no-index --find-links "$wheelhouse" --upgrade pip \
    || say "pip upgrade skipped (not in the wheelhouse)"
  run "$py" -m pip install --no-index --find-links "$wheelhouse" "lmpc-jax[gpu]" \
    || die "offline install failed: the wheelhouse lacks a wheel (see the pip line above); \
rebuild it for this machine's Python ($(python3 -V 2>&1)) with build_wheelhouse.sh"
fi
[ "$dry" = 1 ] || command -v "$py" >/dev/null || die "no Python at $py"

# -- 2. the device ---------------------------------------------------------------------
if [ "$dry" = 0 ]; then
  command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version \
    --format=csv,noheader >&2 || say "nvidia-smi not found (is this a GPU machine?)"
  "$py" - > "$out/device.json" <<'EOF' || die "JAX sees no GPU (jax.devices() above): install \
jax[cuda12] matching the driver (the gpu extra), or check CUDA_VISIBLE_DEVICES"
import importlib.util, json, sys
import jax
d = jax.devices()[0]
info = {"platform": d.platform, "device": getattr(d, "device_kind", str(d)),
        "devices": jax.device_count(), "jax": jax.__version__,
        "mujoco_warp": importlib.util.find_spec("mujoco_warp") is not None}
import mujoco
info["mujoco"] = mujoco.__version__
print(json.dumps(info))
print(json.dumps(info), file=sys.stderr)
sys.exit(0 if d.platform == "gpu" else 1)
EOF
  "$py" -c "from lmpc_jax._mjx import resolve_impl; print('training uses --mjx-impl auto =', resolve_impl('auto'))" >&2
fi

# -- 3.-4. the steps -------------------------------------------------------------------
step() {  # step NAME CMD...: its stdout to OUT/NAME.json, one line in steps.jsonl
  local name=$1; shift
  say "step $name: $*"
  if [ "$dry" = 1 ]; then run "$@"; return 0; fi
  local t0 rc=0
  t0=$(date +%s.%N)
  "$@" > "$out/$name.json" 2> "$out/$name.log" || rc=$?
  local dt
  dt=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
  printf '{"step": "%s", "rc": %d, "wall_s": %s}\n' "$name" "$rc" "$dt" >> "$steps_file"
  [ "$rc" = 0 ] || say "step $name failed (rc $rc): see $out/$name.log (going on)"
}
if [ "$quick" = 1 ]; then
  batches=(256 1024) dirs=8 trk=2 ep=1 iters=2 sweep=(16 64)
else
  batches=(4096 8192 16384 32768) dirs=64 trk=8 ep=10 iters=150 sweep=(16 64 256 1024 4096)
fi
for robot in rabbit digit; do
  step "mjx_impl_$robot" "$py" benchmarks/mjx_impl.py --robot "$robot" --impls jax warp \
    --batch "${batches[@]}" --directions "$dirs" --tracks "$trk" --episode-seconds "$ep" --json
done
step scaling_mjx "$py" benchmarks/scaling.py --backends mjx --mjx-processes 1 \
  --mjx-directions "${sweep[@]}" --tracks 1 --episode-seconds 1 --json \
  --markdown "$out/scaling_mjx.md" --note "GPU run of benchmarks/gpu.sh"
# the Rabbit recipe on MJX with the faster implementation (auto), then its acceptance table
step rabbit_recipe "$py" -m lmpc_jax.experiments.rabbit_slopes --train.backend mjx \
  --train.mjx-impl auto --train.iterations "$iters" --train.no-progress \
  --train.run-dir "$out/rabbit_slopes" --train.export "$out/rabbit_nominal.json"
step rabbit_acceptance "$py" -m lmpc_jax.experiments.acceptance --policy "$out/rabbit_nominal.json"

# -- 5. one JSON -----------------------------------------------------------------------
[ "$dry" = 1 ] && exit 0
"$py" - "$out" "$repo" <<'EOF'
import glob, json, os, subprocess, sys
out, repo = sys.argv[1], sys.argv[2]
def load(path):
    try:
        text = open(path).read().strip()
    except OSError:
        return None
    try:
        return json.loads(text)
    except ValueError:  # several JSON lines (the recipe's rows) or plain text
        rows = []
        for line in text.splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                pass
        return rows or text[-4000:]
steps = [json.loads(l) for l in open(os.path.join(out, "steps.jsonl"))]
res = {"device": load(os.path.join(out, "device.json")), "steps": steps}
for s in steps:
    res[s["step"]] = load(os.path.join(out, s["step"] + ".json"))
try:
    res["commit"] = subprocess.run(["git", "-C", repo, "rev-parse", "HEAD"], capture_output=True,
                                   text=True).stdout.strip()
except OSError:
    pass
path = os.path.join(out, "gpu_results.json")
json.dump(res, open(path, "w"), indent=1)
failed = [s["step"] for s in steps if s["rc"] != 0]
print(f"gpu.sh: wrote {path}" + (f"; failed steps: {', '.join(failed)}" if failed else ""))
sys.exit(1 if failed else 0)
EOF
