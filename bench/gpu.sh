#!/usr/bin/env bash
# One command for a machine with a GPU: builds nerf-cli for it, fits lego at 800² with
# instant-ngp (configs/lego-800.toml, the fused kernels: CubeCL on the GPU) on wgpu for a time
# budget, validating 4 val views at log-spaced times, scores the whole val split (200 views at
# 800²) with `nerf-cli eval` at the end, and
# prints the card, rays/s, steps, val PSNR and the training time to 30, 33 and 35 dB (the
# GPU row of docs/results/lego-scale.md's table). About 10 minutes on a GPU machine with 16
# cores, most of it the build; one 15-minute loan.
#
#   bench/gpu.sh                          # from the repository root
#   DATA=/path/to/lego_800 BUDGET=300 bench/gpu.sh
#
# Environment (defaults in brackets):
#   DATA      the NeRF-synthetic lego folder [../shared/data/nerf_synthetic/lego_800]; a GPU
#             machine without ../shared needs a copy of it in an ignored folder
#   CONFIG    the preset [configs/lego-800.toml]
#   BUDGET    training budget in seconds [300]
#   KERNELS   model.kernels, "fused" or "tensor" [fused]
#   MARCHER   model.ngp.marcher, "auto" (the device marcher on wgpu), "host" or "device" [auto]
#   PROFILE   cargo profile [gpu: the GPU stack fully optimised]; FEATURES [gpu: Burn's
#             autotuning and kernel fusion; `fusion` for fusion alone]. PROFILE=release
#             FEATURES= reuses a CPU build (a smoke test through lavapipe:
#             PROFILE=release FEATURES= BUDGET=20 CONFIG=configs/lego-ngp.toml
#             DATA=../shared/data/nerf_synthetic/lego_100 bench/gpu.sh).
#   OUT       run directory [runs/gpu-lego800]; replaced if it exists
#
# CUDA: Burn's `cuda` feature downloads a prebuilt LLVM when it builds, which a machine
# without internet cannot do, and nerf-cli has no CUDA backend; wgpu (Vulkan) is what runs.
set -euo pipefail
cd "$(dirname "$0")/.."

DATA="${DATA:-../shared/data/nerf_synthetic/lego_800}"
CONFIG="${CONFIG:-configs/lego-800.toml}"
BUDGET="${BUDGET:-300}"
KERNELS="${KERNELS:-fused}"
MARCHER="${MARCHER:-auto}"
PROFILE="${PROFILE:-gpu}"
FEATURES="${FEATURES-gpu}"
OUT="${OUT:-runs/gpu-lego800}"

if [ ! -f "$DATA/transforms_train.json" ]; then
  echo "bench/gpu.sh: $DATA has no transforms_train.json (set DATA to the lego_800 folder)" >&2
  exit 2
fi
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/nerf-xdg}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"

echo "== build (profile $PROFILE, features '${FEATURES}')"
start=$(date +%s)
cargo build --profile "$PROFILE" ${FEATURES:+--features "nerf-cli/$FEATURES"} -p nerf-cli
dir="${CARGO_TARGET_DIR:-target}/$PROFILE"
[ "$PROFILE" = dev ] && dir="${CARGO_TARGET_DIR:-target}/debug"
cli="$dir/nerf-cli"
echo "   built in $(( $(date +%s) - start )) s"
command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader

rm -rf "$OUT"
echo "== fit $DATA, $BUDGET s, kernels $KERNELS, marcher $MARCHER, wgpu"
"$cli" fit --config "$CONFIG" --out "$OUT" --quiet \
  --set "data.path=\"$DATA\"" --set 'backend="wgpu"' --set "train.max_seconds=$BUDGET" \
  --set "model.kernels=\"$KERNELS\"" --set "model.ngp.marcher=\"$MARCHER\"" --set eval.every=0 \
  --set 'eval.at_seconds=[10, 20, 30, 45, 60, 90, 120, 180, 240, 300, 450, 600]' --set eval.val_images=4
# The final score over the whole val split, from the last checkpoint (the fit validated 4 views).
"$cli" eval --run "$OUT" --split val --out "$OUT/eval-val.json" > /dev/null
python3 - "$OUT" <<'PY'
import json, sys
s = json.load(open(f"{sys.argv[1]}/summary.json"))
print(f"backend {s['backend']}: {s['steps']} steps in {s['train_seconds']:.1f} s, {s['rays_per_s']:.0f} rays/s")
print(f"val PSNR {s['final_psnr']:.2f} dB over 4 views, SSIM {s.get('final_ssim')} (the best constant image: {s.get('baseline_psnr')})")
val = [json.loads(l) for l in open(f"{sys.argv[1]}/metrics.jsonl") if '"val_psnr"' in l]
for bar in (30.0, 33.0, 35.0):
    hit = next((v for v in val if v["val_psnr"] >= bar), None)
    print(f"time to {bar:.0f} dB: " + (f"{hit['elapsed_s']:.0f} s (step {hit['step']})" if hit else "not reached"))
e = json.load(open(f"{sys.argv[1]}/eval-val.json"))
print(f"eval of {len(e['images'])} val views: {e['psnr']:.2f} dB, SSIM {e.get('ssim')}, in {e['seconds']:.0f} s")
PY
