#!/usr/bin/env bash
# One command for a machine with a GPU: builds nerf-cli for it, fits lego_400 with instant-ngp
# (lego-ngp.toml, the fused kernels: CubeCL on the GPU) on wgpu for a time budget, scores the val split,
# and prints the card, rays/s, steps and val PSNR. About 8 minutes on a GPU machine with 16
# cores, most of it the build.
#
#   bench/gpu.sh                          # from the repository root
#   DATA=/path/to/lego_400 BUDGET=120 bench/gpu.sh
#
# Environment (defaults in brackets):
#   DATA      the NeRF-synthetic lego folder [../shared/data/nerf_synthetic/lego_400]; a GPU
#             machine without ../shared needs a copy of it in an ignored folder
#   BUDGET    training budget in seconds [120]
#   KERNELS   model.kernels, "fused" or "tensor" [fused]
#   MARCHER   model.ngp.marcher, "auto" (the device marcher on wgpu), "host" or "device" [auto]
#   VAL       val images scored at the end, evenly spaced through the split [20]
#   PROFILE   cargo profile [gpu: the GPU stack fully optimised]; FEATURES [gpu: Burn's
#             autotuning and kernel fusion; `fusion` for fusion alone]. PROFILE=release
#             FEATURES= reuses a CPU build (a smoke test through lavapipe).
#   OUT       run directory [runs/gpu-lego400]; replaced if it exists
#
# CUDA: Burn's `cuda` feature downloads a prebuilt LLVM when it builds, which a machine
# without internet cannot do, and nerf-cli has no CUDA backend; wgpu (Vulkan) is what runs.
set -euo pipefail
cd "$(dirname "$0")/.."

DATA="${DATA:-../shared/data/nerf_synthetic/lego_400}"
BUDGET="${BUDGET:-120}"
KERNELS="${KERNELS:-fused}"
MARCHER="${MARCHER:-auto}"
VAL="${VAL:-20}"
PROFILE="${PROFILE:-gpu}"
FEATURES="${FEATURES-gpu}"
OUT="${OUT:-runs/gpu-lego400}"

if [ ! -f "$DATA/transforms_train.json" ]; then
  echo "bench/gpu.sh: $DATA has no transforms_train.json (set DATA to the lego_400 folder)" >&2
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
"$cli" fit --config configs/lego-ngp.toml --out "$OUT" --quiet \
  --set "data.path=\"$DATA\"" --set 'backend="wgpu"' --set "train.max_seconds=$BUDGET" \
  --set "model.kernels=\"$KERNELS\"" --set "model.ngp.marcher=\"$MARCHER\"" --set eval.every=0 --set "eval.val_images=$VAL"
python3 - "$OUT" <<'PY'
import json, sys
s = json.load(open(f"{sys.argv[1]}/summary.json"))
print(f"backend {s['backend']}: {s['steps']} steps in {s['train_seconds']:.1f} s, {s['rays_per_s']:.0f} rays/s")
print(f"val PSNR {s['final_psnr']:.2f} dB, SSIM {s.get('final_ssim')} (the best constant image: {s.get('baseline_psnr')})")
PY
