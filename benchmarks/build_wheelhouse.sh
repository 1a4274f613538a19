#!/usr/bin/env bash
# Build the wheelhouse that benchmarks/gpu.sh installs from, on a machine WITH internet,
# so that the GPU machine (often without it) installs everything offline.
#
# Usage:  bash benchmarks/build_wheelhouse.sh [WHEELHOUSE_DIR]     (default: wheelhouse/)
#   env PYTHON=python3.11     the Python of the GPU machine (same minor version!)
#   env PLATFORM=manylinux_2_28_x86_64   its platform tag (x86-64 Linux, glibc >= 2.28)
#
# Downloads wheels of lmpc-jax's dependencies with the `gpu` extra (jax[cuda12], mujoco,
# mujoco-mjx, mujoco-warp, warp-lang, brax, ...) for that Python and platform, builds the
# wheel of this package, and writes WHEELHOUSE/MANIFEST.txt (name, version, sha256).
# Copy the folder to the GPU machine next to the repository and run benchmarks/gpu.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-wheelhouse}
py=${PYTHON:-python3}
platform=${PLATFORM:-manylinux_2_28_x86_64}

die() { echo "build_wheelhouse.sh: error: $*" >&2; exit 1; }
command -v "$py" >/dev/null || die "no $py on PATH (set PYTHON=...)"
pyver=$("$py" -c 'import sys; print(f"{sys.version_info[0]}{sys.version_info[1]}")')
"$py" -m pip --version >/dev/null 2>&1 || die "$py has no pip"
mkdir -p "$out"
echo "wheelhouse $out for cp$pyver on $platform"

# 1. this package as a wheel (its package data: models, presets, policies)
"$py" -m pip wheel --no-deps --wheel-dir "$out" . \
  || die "could not build the lmpc-jax wheel (pip wheel .)"

# 2. every dependency, binary wheels only, for the GPU machine's Python and platform;
# mujoco-warp must match mujoco's version: pin it to the mujoco installed here when it
# exists on the index, else let pip pick a compatible pair
mj=$("$py" -c 'import mujoco; print(mujoco.__version__)' 2>/dev/null || true)
pins=()
if [ -n "$mj" ]; then pins+=("mujoco==$mj" "mujoco-mjx==$mj"); fi
want=("lmpc-jax[gpu]" "${pins[@]}")
fetch() {
  "$py" -m pip download --dest "$out" --find-links "$out" --only-binary=:all: \
    --python-version "$pyver" --implementation cp --platform "$platform" \
    --platform manylinux2014_x86_64 --platform linux_x86_64 "$@"
}
if ! fetch "${want[@]}" "mujoco-warp==${mj:-0}" 2>/dev/null; then
  echo "mujoco-warp==${mj:-?} not found; letting pip choose a compatible mujoco-warp"
  fetch "${want[@]}" || die "pip download failed (internet? the platform tag $platform?)"
fi

# 3. a manifest the GPU run records in its results
(cd "$out" && for w in *.whl; do
  printf '%s %s\n' "$(sha256sum "$w" | cut -c1-16)" "$w"
done) > "$out/MANIFEST.txt"
echo "$(wc -l < "$out/MANIFEST.txt") wheels in $out (MANIFEST.txt); copy it to the GPU machine:"
echo "  bash benchmarks/gpu.sh --wheelhouse $out"
