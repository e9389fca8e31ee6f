"""Builds docs/results/captures-fox.jpg: held-out fox views, each as a row of the photo
(downscaled 8x with an area filter, as the loader does), the render and depth map (near white,
far black) of the run before issue 38's recipe, and the render and depth map after it.

    nerf-cli bench --suite configs/bench/captures.toml --out bench-results/captures
    B=bench-results/captures/runs
    nerf-cli render --run $B/fox--before --path split:val --out $B/fox--before/render-val
    nerf-cli render --run $B/fox--after--fox-ngp- --path split:val --out $B/fox--after--fox-ngp-/render-val
    python3 docs/results/captures_views.py ../shared/data/instant_ngp/fox $B/fox--before/render-val \
      $B/fox--after--fox-ngp-/render-val docs/results/captures-fox.jpg

The val split is every 8th frame of transforms.json (counting the 17 it names but that are
not shipped) whose image exists, in file order; the render's i-th camera is the i-th of them.
"""
import json
import sys
from pathlib import Path

from PIL import Image

data, before, after, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4]
frames = json.loads((data / "transforms.json").read_text())["frames"]
val = [data / f["file_path"] for i, f in enumerate(frames) if i % 8 == 0 and (data / f["file_path"]).exists()]
rows = [0, 2, 4, 6]
gap = 3
tiles = []
for i in rows:
    rgb = Image.open(before / f"rgb_{i:03}.png").convert("RGB")
    w, h = rgb.size
    photo = Image.open(val[i]).convert("RGB").resize((w, h), Image.BOX)
    tiles.append(
        [
            photo,
            rgb,
            Image.open(before / f"depth_{i:03}.png").convert("RGB"),
            Image.open(after / f"rgb_{i:03}.png").convert("RGB"),
            Image.open(after / f"depth_{i:03}.png").convert("RGB"),
        ]
    )
w, h = tiles[0][0].size
canvas = Image.new("RGB", (5 * (w + gap) + gap, len(rows) * (h + gap) + gap), "white")
for r, row in enumerate(tiles):
    for c, img in enumerate(row):
        canvas.paste(img, (gap + c * (w + gap), gap + r * (h + gap)))
canvas.save(out, quality=90)
print(out)
