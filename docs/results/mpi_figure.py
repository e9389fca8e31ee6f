"""Builds docs/results/mpi-fern.png from the fern_mpi bench: for each split (LLFF's every-8th views,
then the 3 outer cameras), the held-out target with the biggest MPI-vs-ngp gap in PSNR, then
the MPI render and the ngp render of it, with each render's PSNR printed.

    nerf-cli bench --suite configs/bench/fern_mpi.toml --out bench-results/fern_mpi
    B=bench-results/fern_mpi/runs
    for r in $B/*; do nerf-cli eval --run $r --split val; done
    python3 docs/results/mpi_figure.py $B ../shared/data/nerf_llff_data/fern docs/results/mpi-fern.png
"""
import json
import os
import sys

import numpy as np
from PIL import Image

runs, fern, out = sys.argv[1:4]
PAIRS = [
    ("every 8th view (interpolation)", "mpi-32-planes--fern-mpi-", "ngp--fern-ngp-"),
    ("outer cameras (extrapolation)", "mpi--outer-views-held-out", "ngp--outer-views-held-out"),
]


def report(run):
    with open(os.path.join(runs, run, "eval-val.json")) as f:
        return {i["name"]: i["psnr"] for i in json.load(f)["images"]}


def stem(name):
    """eval's file name for a frame: characters other than [A-Za-z0-9._-] become '_'."""
    return "".join(c if c.isascii() and (c.isalnum() or c in "-_.") else "_" for c in name)


rows = []
for label, mpi, ngp in PAIRS:
    a, b = report(mpi), report(ngp)
    name = max(a, key=lambda n: b[n] - a[n])
    render = lambda run: Image.open(os.path.join(runs, run, "eval-val", stem(name) + ".png")).convert("RGB")
    m, n = render(mpi), render(ngp)
    target = Image.open(os.path.join(fern, name)).convert("RGB").resize(m.size, Image.BOX)
    rows.append([target, m, n])
    print(f"{label}: {name}: MPI {a[name]:.2f} dB, ngp {b[name]:.2f} dB; means MPI {np.mean(list(a.values())):.2f}, ngp {np.mean(list(b.values())):.2f}")

w, h = rows[0][0].size
sheet = Image.new("RGB", (3 * w, len(rows) * h), "white")
for r, row in enumerate(rows):
    for c, img in enumerate(row):
        sheet.paste(img, (c * w, r * h))
sheet.save(out)
print(f"wrote {out}: columns target, MPI, ngp; rows {', '.join(p[0] for p in PAIRS)}")
