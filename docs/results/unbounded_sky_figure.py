"""Builds docs/results/unbounded-sky.png: four val views of the procedural scene under its sky
(configs/quickstart-sky.toml, 400 steps), each the target, the contracted model's render, and
the two bounded boxes' renders (±2: the cameras inside it; ±1: the spheres' box).

    nerf-cli fit --config configs/quickstart-sky.toml --out runs/sky-c
    nerf-cli fit --config configs/quickstart-sky.toml --set 'model.ngp.contraction="none"' --out runs/sky-box2
    nerf-cli fit --config configs/quickstart-sky.toml --set 'model.ngp.contraction="none"' \
      --set 'model.ngp.aabb=[-1, -1, -1, 1, 1, 1]' --out runs/sky-box1
    for r in sky-c sky-box2 sky-box1; do nerf-cli eval --run runs/$r --split val --targets; done
    python3 docs/results/unbounded_sky_figure.py runs/sky-c runs/sky-box2 runs/sky-box1 \
      docs/results/unbounded-sky.png
"""
import sys

from PIL import Image

contracted, box2, box1, out = sys.argv[1:5]
views = ["val_000", "val_002", "val_004", "val_006"]
scale, gap = 3, 3
columns = [
    [Image.open(f"{contracted}/eval-val/targets/{v}.png").convert("RGB")]
    + [Image.open(f"{run}/eval-val/{v}.png").convert("RGB") for run in (contracted, box2, box1)]
    for v in views
]
w, h = columns[0][0].size
rows = len(columns[0])
canvas = Image.new("RGB", (len(views) * (w * scale + gap) + gap, rows * (h * scale + gap) + gap), "white")
for c, column in enumerate(columns):
    for r, img in enumerate(column):
        canvas.paste(img.resize((w * scale, h * scale), Image.NEAREST), (gap + c * (w * scale + gap), gap + r * (h * scale + gap)))
canvas.save(out)
