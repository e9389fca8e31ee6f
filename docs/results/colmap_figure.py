"""Builds docs/results/colmap-lego.png: four held-out views of lego_100 written as a COLMAP
capture, the target (top) above colmap-ngp's render after the bench's 3 minutes (bottom).

    cargo run --release -p nerf-tests --bin lego-as-colmap -- ../shared/data/nerf_synthetic/lego_100 runs/lego-colmap
    nerf-cli bench --suite configs/bench/colmap_lego.toml --out runs/bench-colmap
    nerf-cli eval --run "runs/bench-colmap/runs/RUN" --split val --targets
    python3 docs/results/colmap_figure.py "runs/bench-colmap/runs/RUN" docs/results/colmap-lego.png
"""
import sys
from pathlib import Path

from PIL import Image

run, out = Path(sys.argv[1]), sys.argv[2]
names = sorted(p.name for p in (run / "eval-val" / "targets").glob("*.png"))
picks = [names[i * len(names) // 4] for i in range(4)]
scale, gap = 2, 3
rows = [[Image.open(run / "eval-val" / "targets" / n).convert("RGB") for n in picks],
        [Image.open(run / "eval-val" / n).convert("RGB") for n in picks]]
w, h = rows[0][0].size
canvas = Image.new("RGB", (4 * (w * scale + gap) + gap, 2 * (h * scale + gap) + gap), "white")
for r, row in enumerate(rows):
    for c, img in enumerate(row):
        canvas.paste(img.resize((w * scale, h * scale), Image.NEAREST), (gap + c * (w * scale + gap), gap + r * (h * scale + gap)))
canvas.save(out)
print("views:", ", ".join(picks))
