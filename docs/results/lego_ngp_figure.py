"""Builds docs/results/lego-ngp.png from a lego-ngp run after `eval` and `render --path split:val`:
rows: 5 val targets (composited on white), the renders, their depth maps.

    nerf-cli fit --config configs/lego-ngp.toml --out runs/lego-ngp --set train.max_seconds=180
    nerf-cli eval --run runs/lego-ngp --split val
    nerf-cli render --run runs/lego-ngp --path split:val
    python3 docs/results/lego_ngp_figure.py runs/lego-ngp ../shared/data/nerf_synthetic/lego_100 docs/results/lego-ngp.png
"""
import sys

from PIL import Image

run, data, out = sys.argv[1:4]
frames, scale = [0, 20, 40, 60, 80], 2


def target(i):
    rgba = Image.open(f"{data}/val/r_{i}.png").convert("RGBA")
    white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
    return Image.alpha_composite(white, rgba).convert("RGB")


rows = [
    [target(i) for i in frames],
    [Image.open(f"{run}/render-split-val/rgb_{i:03}.png").convert("RGB") for i in frames],
    [Image.open(f"{run}/render-split-val/depth_{i:03}.png").convert("RGB") for i in frames],
]
w, h = rows[0][0].size
canvas = Image.new("RGB", (len(frames) * (w * scale + 4) + 4, len(rows) * (h * scale + 4) + 4), "white")
for r, row in enumerate(rows):
    for c, img in enumerate(row):
        canvas.paste(img.resize((w * scale, h * scale), Image.NEAREST), (4 + c * (w * scale + 4), 4 + r * (h * scale + 4)))
canvas.save(out)
