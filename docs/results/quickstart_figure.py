"""Builds docs/results/quickstart.png from a quickstart run after `eval` and `render --path orbit`:
top row: the 8 val renders; bottom: 4 orbit RGB frames and their depth maps.

    nerf-cli fit --config configs/quickstart.toml --out runs/quickstart
    nerf-cli eval --run runs/quickstart --split val
    nerf-cli render --run runs/quickstart --path orbit --frames 12
    python3 docs/results/quickstart_figure.py runs/quickstart docs/results/quickstart.png
"""
import sys

from PIL import Image

sys.path.insert(0, ".")
run, out = sys.argv[1:3]
scale, n = 3, 8
renders = [Image.open(f"{run}/eval-val/val_{i:03}.png").convert("RGB") for i in range(n)]
orbit = [Image.open(f"{run}/render-orbit/rgb_{i:03}.png").convert("RGB") for i in range(0, 12, 3)]
depth = [Image.open(f"{run}/render-orbit/depth_{i:03}.png").convert("RGB") for i in range(0, 12, 3)]
w, h = renders[0].size
rows = [renders, orbit + depth]
canvas = Image.new("RGB", (n * w * scale + (n + 1) * 4, len(rows) * (h * scale + 4) + 4), "white")
for r, row in enumerate(rows):
    for c, img in enumerate(row):
        canvas.paste(img.resize((w * scale, h * scale), Image.NEAREST), (4 + c * (w * scale + 4), 4 + r * (h * scale + 4)))
canvas.save(out)
