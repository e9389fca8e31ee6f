"""An independent reader for the exports' PLY files (Python's plyfile, not this project's code).

    python3 read_ply.py FILE.ply

Prints one JSON object: the header's element counts and properties, every vertex position (as
a list, for the caller to check against known geometry), the vertex colours' mean, and for a
mesh the enclosed volume (divergence theorem, in float64) and the number of edges that are not
shared by exactly two faces.
"""

import json
import sys

import numpy as np
from plyfile import PlyData


def main(path):
    ply = PlyData.read(path)
    vertex = ply["vertex"]
    names = [p.name for p in vertex.properties]
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float64)
    out = {
        "format": ply.text and "ascii" or ply.byte_order,
        "elements": {e.name: e.count for e in ply.elements},
        "vertex_properties": names,
        "vertices": xyz.tolist(),
        "comments": list(ply.comments),
    }
    if "red" in names:
        rgb = np.stack([vertex["red"], vertex["green"], vertex["blue"]], axis=1).astype(np.float64)
        out["color_mean"] = (rgb.mean(axis=0) / 255.0).tolist()
    if "face" in ply:
        faces = np.stack(ply["face"]["vertex_indices"]).astype(np.int64)
        a, b, c = xyz[faces[:, 0]], xyz[faces[:, 1]], xyz[faces[:, 2]]
        out["volume"] = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
        edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        edges.sort(axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        out["bad_edges"] = int((counts != 2).sum())
        out["max_index"] = int(faces.max())
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
