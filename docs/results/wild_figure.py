"""Builds docs/results/wild-train.png and docs/results/wild-val.png from the lego_100_wild bench.

wild-train.png, rows: 5 wild training images with occluders (as the models saw them), the
NeRF-W render of each with its own latents, the static field alone, the transient field alone.
wild-val.png, rows: 5 clean val targets, then plain ngp, NeRF-A and NeRF-W (mean latent).
It also prints each run's "ghost" measure over all val views: on the pixels where the clean
target is empty (alpha 0), the mean rendered opacity and the share of pixels above 0.1.

    nerf-cli bench --suite configs/bench/lego_100_wild.toml --out bench-results/lego_100_wild
    B=bench-results/lego_100_wild/runs
    nerf-cli wild --data ../shared/data/nerf_synthetic/lego_100 --out runs/lego_100_wild_data
    nerf-cli render --run $B/nerf-w--appearance---transient- --path split:train
    for r in plain-ngp nerf-a--appearance- nerf-w--appearance---transient-; do
      nerf-cli render --run $B/$r --path split:val; done
    python3 docs/results/wild_figure.py $B runs/lego_100_wild_data ../shared/data/nerf_synthetic/lego_100 docs/results
"""
import json
import sys

import numpy as np
from PIL import Image

runs, wild, clean, out = sys.argv[1:5]
scale = 2
W = "nerf-w--appearance---transient-"


def on_white(path):
    rgba = Image.open(path).convert("RGBA")
    return Image.alpha_composite(Image.new("RGBA", rgba.size, (255, 255, 255, 255)), rgba).convert("RGB")


def grid(rows, path):
    w, h = rows[0][0].size
    canvas = Image.new("RGB", (len(rows[0]) * (w * scale + 4) + 4, len(rows) * (h * scale + 4) + 4), "white")
    for r, row in enumerate(rows):
        for c, img in enumerate(row):
            canvas.paste(img.resize((w * scale, h * scale), Image.NEAREST), (4 + c * (w * scale + 4), 4 + r * (h * scale + 4)))
    canvas.save(path)


manifest = json.load(open(f"{wild}/wild.json"))
occluded = [i for i, f in enumerate(manifest["frames"]) if f["occluders"]][:5]
train = f"{runs}/{W}/render-split-train"
grid(
    [
        [on_white(f"{wild}/train/r_{i}.png") for i in occluded],
        [Image.open(f"{train}/rgb_{i:03}.png").convert("RGB") for i in occluded],
        [Image.open(f"{train}/static_{i:03}.png").convert("RGB") for i in occluded],
        [Image.open(f"{train}/transient_{i:03}.png").convert("RGB") for i in occluded],
    ],
    f"{out}/wild-train.png",
)
frames = [0, 20, 40, 60, 80]
grid(
    [[on_white(f"{clean}/val/r_{i}.png") for i in frames]]
    + [[Image.open(f"{runs}/{r}/render-split-val/rgb_{i:03}.png").convert("RGB") for i in frames] for r in ["plain-ngp", "nerf-a--appearance-", W]],
    f"{out}/wild-val.png",
)
print("occluded training frames shown:", occluded)

for r in ["plain-ngp", "nerf-a--appearance-", W]:
    mean, share = [], []
    for i in range(len(json.load(open(f"{clean}/transforms_val.json"))["frames"])):
        alpha = np.asarray(Image.open(f"{clean}/val/r_{i}.png").convert("RGBA"))[..., 3]
        opacity = np.asarray(Image.open(f"{runs}/{r}/render-split-val/opacity_{i:03}.png").convert("L")) / 255.0
        empty = opacity[alpha == 0]
        mean.append(empty.mean())
        share.append((empty > 0.1).mean())
    print(f"{r}: mean opacity on empty background {np.mean(mean):.4f}, pixels above 0.1: {100 * np.mean(share):.2f} %")
