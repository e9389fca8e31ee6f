#!/usr/bin/env bash
# Interleaved A/B fits of lego-ngp.toml: variant A, then B, PAIRS times, each STEPS steps with
# no time budget and no validation until the end, printing the training seconds, rays/s and
# val PSNR of each run. What kernels.md's marcher and fusion comparisons ran:
#
#   SET_A='model.ngp.marcher="host"' SET_B='model.ngp.marcher="device"' STEPS=1000 bench/ngp_ab.sh
#   BACKEND=wgpu STEPS=40 SET_A='model.ngp.marcher="host"' SET_B='model.ngp.marcher="device"' bench/ngp_ab.sh
#   cargo build --release -p nerf-cli --features fusion && cp target/release/nerf-cli /tmp/nerf-cli-fusion
#   cargo build --release -p nerf-cli
#   BACKEND=wgpu STEPS=160 PAIRS=1 BIN_B=/tmp/nerf-cli-fusion bench/ngp_ab.sh
#
# Environment (defaults in brackets): BACKEND [flex], STEPS [1000], PAIRS [3], DATA
# [../shared/data/nerf_synthetic/lego_100], SET_A / SET_B one `--set` value each [none],
# BIN_A / BIN_B the nerf-cli binaries [this checkout's release build], OUT [runs/ngp-ab].
set -euo pipefail
cd "$(dirname "$0")/.."
BACKEND="${BACKEND:-flex}"
STEPS="${STEPS:-1000}"
PAIRS="${PAIRS:-3}"
DATA="${DATA:-../shared/data/nerf_synthetic/lego_100}"
OUT="${OUT:-runs/ngp-ab}"
BUILT="${CARGO_TARGET_DIR:-target}/release/nerf-cli"
BIN_A="${BIN_A:-$BUILT}"
BIN_B="${BIN_B:-$BUILT}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/nerf-xdg}"
mkdir -p "$XDG_RUNTIME_DIR" "$OUT" && chmod 700 "$XDG_RUNTIME_DIR"

run() { # label binary set pair
  local out="$OUT/$1-$4"
  local extra=()
  [ -n "$3" ] && extra=(--set "$3")
  rm -rf "$out"
  if ! "$2" fit --config configs/lego-ngp.toml --out "$out" --quiet --set "backend=\"$BACKEND\"" \
    --set "data.path=\"$DATA\"" --set "train.steps=$STEPS" --set train.max_seconds=0 \
    --set eval.every=0 --set eval.val_images=2 "${extra[@]}" > "$out.log" 2>&1; then
    echo "$1: the fit failed (the end of $out.log says why)"
    return
  fi
  python3 - "$1" "$out" <<'PY'
import json, sys
s = json.load(open(f"{sys.argv[2]}/summary.json"))
print(f"{sys.argv[1]}: {s['steps']} steps in {s['train_seconds']:.1f} s, {s['rays_per_s']:.0f} rays/s, val {s['final_psnr']:.3f} dB")
PY
}
echo "lego-ngp on $BACKEND, $STEPS steps, A = ${SET_A:-(defaults)} ($BIN_A), B = ${SET_B:-(defaults)} ($BIN_B)"
for pair in $(seq "$PAIRS"); do
  run A "$BIN_A" "${SET_A:-}" "$pair"
  run B "$BIN_B" "${SET_B:-}" "$pair"
done
