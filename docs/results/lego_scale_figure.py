"""Builds docs/results/lego-scale.png from `nerf-cli fit` runs of the scale presets: val PSNR
(the preset's `eval.at_seconds` validations, 4 val views) and samples per training ray against
training time, one line per run, with NeRF's published 800² figure for reference.

    nerf-cli fit --config configs/lego-400.toml --out runs/lego-400
    nerf-cli fit --config configs/lego-800.toml --out runs/lego-800 --set train.max_seconds=1800
    python3 docs/results/lego_scale_figure.py docs/results/lego-scale.png \
        "400² (lego-400)=runs/lego-400" "800² (lego-800, 30 min)=runs/lego-800"

Every argument after the output is LABEL=RUN_DIR; each run's metrics.jsonl gives the points
(`val_psnr` lines for PSNR, every logged line for samples per ray).
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

out = sys.argv[1]
runs = [arg.split("=", 1) for arg in sys.argv[2:]]
fig, (psnr_ax, spr_ax) = plt.subplots(1, 2, figsize=(12, 4.2))
for label, run in runs:
    lines = [json.loads(l) for l in (Path(run) / "metrics.jsonl").read_text().splitlines() if l.strip()]
    val = [(l["elapsed_s"], l["val_psnr"]) for l in lines if l.get("val_psnr") is not None]
    psnr_ax.plot([t for t, _ in val], [p for _, p in val], marker="o", label=label)
    for t, p in val[-1:]:
        psnr_ax.annotate(f"{p:.2f}", (t, p), textcoords="offset points", xytext=(4, -12), fontsize=8)
    spr = [(l["elapsed_s"], l["samples_per_ray"]) for l in lines if l.get("samples_per_ray") is not None]
    spr_ax.plot([t for t, _ in spr], [s for _, s in spr], label=label)
psnr_ax.axhline(32.54, color="grey", linestyle="--", linewidth=1)
psnr_ax.text(0.02, 32.62, "NeRF, 800² test (1–2 days, one V100)", fontsize=8, color="grey",
             transform=psnr_ax.get_yaxis_transform())
psnr_ax.set_xscale("log")
psnr_ax.set_xlabel("training seconds (2 CPU cores)")
psnr_ax.set_ylabel("val PSNR (dB), 4 views")
psnr_ax.legend(fontsize=8)
psnr_ax.grid(alpha=0.3)
spr_ax.set_xscale("log")
spr_ax.set_yscale("log")
spr_ax.set_xlabel("training seconds")
spr_ax.set_ylabel("samples per training ray")
spr_ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(out, dpi=110)
print(f"wrote {out}")
