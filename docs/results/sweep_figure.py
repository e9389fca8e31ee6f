"""Tiles images side by side with a label under each: the sweep docs' "a failed run beside a
good one" figures.

    python3 docs/results/sweep_figure.py OUT.png "LABEL=IMAGE.png" "LABEL=IMAGE.png" ...

Each image is scaled (nearest neighbour) to the height of the first times --scale (default 3).
"""
import sys

from PIL import Image, ImageDraw

args = sys.argv[1:]
scale = 3
if args and args[0].startswith("--scale="):
    scale = int(args.pop(0).split("=", 1)[1])
out, pairs = args[0], [a.split("=", 1) for a in args[1:]]
imgs = [Image.open(path).convert("RGB") for _, path in pairs]
h = imgs[0].size[1] * scale
imgs = [im.resize((im.size[0] * h // im.size[1], h), Image.NEAREST) for im in imgs]
pad, label_h = 6, 18
canvas = Image.new("RGB", (sum(im.size[0] for im in imgs) + pad * (len(imgs) + 1), h + label_h + 2 * pad), "white")
draw = ImageDraw.Draw(canvas)
x = pad
for (label, _), im in zip(pairs, imgs):
    canvas.paste(im, (x, pad))
    draw.text((x, h + pad + 3), label, fill="black")
    x += im.size[0] + pad
canvas.save(out)
