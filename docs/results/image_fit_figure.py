"""Builds docs/results/image-fit.png from three run directories: target | naive | PE | Gaussian.

    nerf-cli fit --config configs/image-naive.toml --out runs/naive
    nerf-cli fit --config configs/image-pe.toml --out runs/pe
    nerf-cli fit --config configs/image-gaussian.toml --out runs/gaussian
    python3 docs/results/image_fit_figure.py runs/naive runs/pe runs/gaussian docs/results/image-fit.png
"""
import json
import sys

from PIL import Image, ImageDraw

naive, pe, gauss, out = sys.argv[1:5]
scale, pad, label_h = 4, 6, 16
tiles = [(f"{naive}/target.png", "target")]
for run, name in [(naive, "naive"), (pe, "PE L=8"), (gauss, "Gaussian s=10")]:
    s = json.load(open(f"{run}/summary.json"))
    tiles.append((f"{run}/render.png", f"{name} {s['final_psnr']:.1f} dB"))
imgs = [Image.open(p).convert("RGB") for p, _ in tiles]
w, h = imgs[0].size
W = len(imgs) * (w * scale + pad) + pad
canvas = Image.new("RGB", (W, h * scale + 2 * pad + label_h), "white")
draw = ImageDraw.Draw(canvas)
for i, (img, (_, label)) in enumerate(zip(imgs, tiles)):
    x = pad + i * (w * scale + pad)
    canvas.paste(img.resize((w * scale, h * scale), Image.NEAREST), (x, pad))
    draw.text((x, h * scale + pad + 2), label, fill="black")
canvas.save(out)
