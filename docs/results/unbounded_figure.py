"""Builds docs/results/unbounded-fox.jpg: held-out fox views, the photo (downscaled 8x with an
area filter, as the loader does) beside the contracted model's render and the box-only one's.

    nerf-cli fit --config configs/fox-ngp.toml --set train.max_seconds=150 \
      --set 'model.ngp.contraction="mipnerf360"' --out runs/fox-c
    nerf-cli fit --config configs/fox-ngp.toml --set train.max_seconds=150 --out runs/fox-box
    nerf-cli eval --run runs/fox-c --split val
    nerf-cli eval --run runs/fox-box --split val
    python3 docs/results/unbounded_figure.py ../shared/data/instant_ngp/fox runs/fox-c runs/fox-box \
      docs/results/unbounded-fox.jpg
"""
import sys

from PIL import Image

data, contracted, box, out = sys.argv[1:5]
views = ["0001", "0022", "0046", "0097"]
scale, gap = 1, 3
columns = []
for v in views:
    render = Image.open(f"{contracted}/eval-val/images_{v}.png").convert("RGB")
    w, h = render.size
    photo = Image.open(f"{data}/images/{v}.jpg").convert("RGB").resize((w, h), Image.BOX)
    columns.append([photo, render, Image.open(f"{box}/eval-val/images_{v}.png").convert("RGB")])
w, h = columns[0][0].size
canvas = Image.new("RGB", (len(views) * 3 * (w * scale + gap) + gap * len(views), h * scale + 2 * gap), "white")
x = gap
for col in columns:
    for img in col:
        canvas.paste(img.resize((w * scale, h * scale), Image.NEAREST), (x, gap))
        x += w * scale + gap
    x += gap
canvas.save(out, quality=90)
