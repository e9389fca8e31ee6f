"""Builds docs/results/captures.png from a finished `nerf-cli bench --suite configs/bench/captures.toml`:
per scene (fox, fern in world space, the sky), samples per training ray, training rays per
second and held-out PSNR against training time, before and after.

    nerf-cli bench --suite configs/bench/captures.toml --out bench-results/captures
    python3 docs/results/captures_figure.py bench-results/captures docs/results/captures.png

Samples per ray and rays per second come from each run's metrics.jsonl (one point per logged
step: `samples_per_ray` is the mean since the previous line, `rays_per_s` the mean since the
start); held-out PSNR from the bench's results.jsonl (its validation points).
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

bench, out = Path(sys.argv[1]), sys.argv[2]
points = [json.loads(line) for line in (bench / "results.jsonl").read_text().splitlines() if line.strip()]
scenes = [("fox", "fox"), ("fern world", "fern in world space"), ("sky", "the spheres under a sky")]


def run_dir(label):
    """The run folder the bench gave `label` (its slug: ASCII letters and digits lowercased,
    every other character '-')."""
    slug = "".join(c.lower() if c.isascii() and c.isalnum() else "-" for c in label)
    return bench / "runs" / slug


def metrics(label):
    path = run_dir(label) / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


fig, axes = plt.subplots(len(scenes), 3, figsize=(13, 3.2 * len(scenes)))
for row, (prefix, title) in enumerate(scenes):
    labels = sorted({p["label"] for p in points if p["label"].startswith(prefix + ",")})
    for label in labels:
        style = "--" if "before" in label else "-"
        lines = metrics(label)
        t = [m["elapsed_s"] for m in lines if m.get("samples_per_ray") is not None]
        spr = [m["samples_per_ray"] for m in lines if m.get("samples_per_ray") is not None]
        axes[row][0].plot(t, spr, style, label=label)
        rays = [m.get("rays_per_s") or 0 for m in lines]
        axes[row][1].plot([m["elapsed_s"] for m in lines], rays, style, label=label)
        pts = sorted((p["elapsed_s"], p["val_psnr"]) for p in points if p["label"] == label)
        axes[row][2].plot([p[0] for p in pts], [p[1] for p in pts], style + "o", label=label)
    axes[row][0].set_ylabel(f"{title}\nsamples per ray")
    axes[row][0].set_yscale("log")
    axes[row][1].set_ylabel("training rays / s (mean so far)")
    axes[row][2].set_ylabel("held-out PSNR (dB)")
    for a in axes[row]:
        a.set_xlabel("training seconds")
        a.grid(alpha=0.3)
    axes[row][2].legend(fontsize=8)
fig.tight_layout()
fig.savefig(out, dpi=90)
print(out)
