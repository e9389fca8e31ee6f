"""Builds docs/results/export-lego.png: a lego_100 training view beside the exported point
cloud and mesh seen from the same camera (the mesh twice: with its vertex colours, and grey
with Lambert shading to show the geometry). The exports are drawn in the scene's own world
coordinates through the scene's own camera, so the picture also checks that they line up.

    nerf-cli fit --config configs/lego-ngp.toml --out runs/lego-ngp --set train.max_seconds=300
    nerf-cli export --run runs/lego-ngp --mesh runs/lego-ngp/mesh.ply --largest 1 \
        --pointcloud runs/lego-ngp/points.ply
    python3 docs/results/export_figure.py runs/lego-ngp ../shared/data/nerf_synthetic/lego_100 \
        docs/results/export-lego.png

Needs numpy, plyfile and Pillow. The drawing is a z-buffered splat of points sampled on each
triangle (a small software rasteriser; no OpenGL on this machine).
"""
import json
import sys

import numpy as np
from PIL import Image
from plyfile import PlyData

run, data, out = sys.argv[1:4]
FRAMES = [0, 37]
SIZE = 400


def camera(i):
    meta = json.load(open(f"{data}/transforms_train.json"))
    frame = meta["frames"][i]
    c2w = np.array(frame["transform_matrix"], dtype=np.float64)[:3]
    target = Image.open(f"{data}/{frame['file_path']}.png").convert("RGBA")
    white = Image.new("RGBA", target.size, (255, 255, 255, 255))
    target = Image.alpha_composite(white, target).convert("RGB").resize((SIZE, SIZE), Image.LANCZOS)
    f = 0.5 * SIZE / np.tan(0.5 * meta["camera_angle_x"])
    return c2w, f, target


def project(p, c2w, f):
    """OpenGL camera (looks down −z): pixel column, row and depth."""
    q = (p - c2w[:, 3]) @ c2w[:, :3]
    z = -q[:, 2]
    return SIZE / 2 + f * q[:, 0] / z, SIZE / 2 - f * q[:, 1] / z, z


def splat(p, rgb, c2w, f):
    u, v, z = project(p, c2w, f)
    ok = (z > 0) & (u >= 0) & (u < SIZE) & (v >= 0) & (v < SIZE)
    u, v, z, rgb = u[ok].astype(int), v[ok].astype(int), z[ok], rgb[ok]
    pix = v * SIZE + u
    order = np.lexsort((z, pix))  # nearest first within each pixel
    pix, rgb = pix[order], rgb[order]
    first = np.r_[True, pix[1:] != pix[:-1]]
    img = np.full((SIZE * SIZE, 3), 255.0)
    img[pix[first]] = rgb[first]
    return Image.fromarray(img.reshape(SIZE, SIZE, 3).clip(0, 255).astype(np.uint8))


def mesh_samples(path, c2w, shaded):
    ply = PlyData.read(path)
    vx = ply["vertex"]
    xyz = np.stack([vx["x"], vx["y"], vx["z"]], 1).astype(np.float64)
    n = np.stack([vx["nx"], vx["ny"], vx["nz"]], 1).astype(np.float64)
    col = np.stack([vx["red"], vx["green"], vx["blue"]], 1).astype(np.float64)
    faces = np.stack(ply["face"]["vertex_indices"]).astype(np.int64)
    # Barycentric samples on every triangle, enough to cover its pixels at this size.
    bary = np.array([[a, b, 4 - a - b] for a in range(5) for b in range(5 - a)], dtype=np.float64) / 4.0
    pts, rgb = [], []
    for w in bary:
        pts.append(sum(w[k] * xyz[faces[:, k]] for k in range(3)))
        if shaded:
            normal = sum(w[k] * n[faces[:, k]] for k in range(3))
            normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
            light = c2w[:, 2] + 0.5 * c2w[:, 1]  # from the camera, a little above
            light /= np.linalg.norm(light)
            shade = 0.2 + 0.8 * np.clip(normal @ light, 0, 1)
            rgb.append(np.outer(shade, [225.0, 225.0, 225.0]))
        else:
            rgb.append(sum(w[k] * col[faces[:, k]] for k in range(3)))
    return np.concatenate(pts), np.concatenate(rgb)


rows = []
for i in FRAMES:
    c2w, f, target = camera(i)
    ply = PlyData.read(f"{run}/points.ply")["vertex"]
    pts = np.stack([ply["x"], ply["y"], ply["z"]], 1).astype(np.float64)
    pc = splat(pts, np.stack([ply["red"], ply["green"], ply["blue"]], 1).astype(np.float64), c2w, f)
    colored = splat(*mesh_samples(f"{run}/mesh.ply", c2w, False), c2w, f)
    grey = splat(*mesh_samples(f"{run}/mesh.ply", c2w, True), c2w, f)
    rows.append([target, pc, colored, grey])
canvas = Image.new("RGB", (4 * (SIZE + 4) + 4, len(rows) * (SIZE + 4) + 4), "white")
for r, row in enumerate(rows):
    for c, img in enumerate(row):
        canvas.paste(img, (4 + c * (SIZE + 4), 4 + r * (SIZE + 4)))
# 256 colours (median cut, no dither) keep the file small; the drawing has few distinct colours.
canvas.quantize(colors=256, method=Image.MEDIANCUT, dither=Image.NONE).save(out, optimize=True)
print(f"wrote {out}")
