#!/usr/bin/env bash
# The fused ops on wgpu against the tensor ops, through whatever Vulkan driver wgpu finds
# (Mesa's lavapipe on a machine without a GPU): lego-ngp on lego_100 for STEPS steps each,
# back to back, and the training seconds, rays/s and val PSNR of each. OLD, when set, is a
# nerf-cli binary of another commit, run with the fused ops as a third row (for example the
# build before the CubeCL kernels, whose `Cube` implementation read the data back).
# A very short fit (2 steps) of the fused ops fails at validation on lavapipe: while the
# occupancy grid is still full, wgpu cannot allocate a buffer it needs (docs/results/kernels.md).
#
#   bench/lavapipe_kernels.sh                         # from the repository root
#   STEPS=40 OLD=/path/to/old/nerf-cli bench/lavapipe_kernels.sh
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS="${STEPS:-40}"
DATA="${DATA:-../shared/data/nerf_synthetic/lego_100}"
OUT="${OUT:-runs/lavapipe-kernels}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/nerf-xdg}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
cargo build --release -p nerf-cli
NEW="${CARGO_TARGET_DIR:-target}/release/nerf-cli"

run() { # label binary kernels
  local out="$OUT/$1"
  rm -rf "$out" && mkdir -p "$OUT"
  if ! "$2" fit --config configs/lego-ngp.toml --out "$out" --quiet --set 'backend="wgpu"' \
    --set "data.path=\"$DATA\"" --set "train.steps=$STEPS" --set train.max_seconds=0 \
    --set eval.every=0 --set eval.val_images=2 --set "model.kernels=\"$3\"" > "$out.log" 2>&1; then
    echo "$1: the fit failed (the end of $out.log says why)"
    return
  fi
  python3 - "$1" "$out" <<'PY'
import json, sys
s = json.load(open(f"{sys.argv[2]}/summary.json"))
print(f"{sys.argv[1]:>14}: {s['steps']} steps in {s['train_seconds']:.1f} s, {s['rays_per_s']:.0f} rays/s, val {s['final_psnr']:.2f} dB")
PY
}
run tensor "$NEW" tensor
[ -n "${OLD:-}" ] && run fused-old "$OLD" fused
run fused "$NEW" fused
