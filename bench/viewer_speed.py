#!/usr/bin/env python3
"""How fast the viewer answers, per run: serves each run with `nerf-cli view --port 0` and asks for
frames over HTTP as the page does (POST /api/render), the camera turning a little each time.
Prints a Markdown table: the page's own sizes for the run (its default long side, the smallest
of 64, 128, 256, 512 at least the training images' long side up to 256, and the frame it shows
while the camera moves: a quarter of that, or what renders in 100 ms where that is smaller, as
the page adapts it from the full frame's speed), the time from starting `view` to the first low
frame (a quarter: nothing is measured yet), the median time and frame rate of the low and the
full frame, then of renders at 64, 128 and 256 px on the long side (3 each, after one warm-up;
times seen by the client, HTTP included).

    python3 bench/viewer_speed.py target/release/nerf-cli RUN_DIR [RUN_DIR ...]
"""
import json
import math
import statistics
import subprocess
import sys
import time
import urllib.request

SIDES = (64, 128, 256)
REPEATS = 3


def post(url, body):
    req = urllib.request.Request(
        url, data=json.dumps(body).encode(), method="POST", headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(req, timeout=600) as r:
        r.read()
        return float(r.headers["X-Render-Ms"])


def turned(cam, angle):
    """The page's camera orbited by `angle` radians about +up through the target (Rodrigues)."""
    e, t, u = cam["eye"], cam["target"], cam["up"]
    n = math.sqrt(sum(x * x for x in u))
    k = [x / n for x in u]
    v = [e[i] - t[i] for i in range(3)]
    c, s = math.cos(angle), math.sin(angle)
    kv = sum(k[i] * v[i] for i in range(3))
    kxv = [k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0]]
    r = [v[i] * c + kxv[i] * s + k[i] * kv * (1 - c) for i in range(3)]
    return [t[i] + r[i] for i in range(3)]


def size(info, side):
    w, h = info["image"]["width"], info["image"]["height"]
    a = w / h
    return (side, max(1, round(side / a))) if a >= 1 else (max(1, round(side * a)), side)


def page_sides(info):
    """The page's default long side and its moving (low) frame's, as viewer.js picks them."""
    long = max(info["image"]["width"], info["image"]["height"])
    full = next((c for c in (64, 128, 256, 512, 800) if c >= min(long, 256)), 256)
    return max(8, round(full / 4)), full


def timed(url, body, cam, w, h):
    """Median seconds of REPEATS renders of w×h after one warm-up, the camera turning each time,
    as the client sees them and as the server reports them (X-Render-Ms)."""
    times, server = [], []
    for i in range(REPEATS + 1):
        b = dict(body, eye=turned(cam, 0.05 * (i + 1)), width=w, height=h)
        t0 = time.perf_counter()
        ms = post(url + "api/render", b)
        if i:
            times.append(time.perf_counter() - t0)
            server.append(ms)
    return statistics.median(times), statistics.median(server)


def moving_side(info, quarter, w, h, server_ms):
    """The page's moving frame once it has measured a w×h frame in server_ms (viewer.js lowSide:
    what renders in 100 ms, at most the quarter of the full frame, at least 8 px)."""
    a = info["image"]["width"] / info["image"]["height"]
    fits = math.sqrt(w * h / server_ms * 100 * max(a, 1 / a))
    return max(8, min(quarter, round(fits)))


def measure(binary, run):
    started = time.perf_counter()
    p = subprocess.Popen([binary, "view", "--run", run, "--port", "0"], stdout=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        url = line[line.index("http://"):].split()[0]
        info = json.load(urllib.request.urlopen(url + "api/info"))
        cam = info["camera"]
        low, full = page_sides(info)
        w, h = size(info, low)
        body = {"eye": cam["eye"], "target": cam["target"], "up": cam["up"], "fov_y": cam["fov_y"],
                "width": w, "height": h}
        post(url + "api/render", body)
        first = time.perf_counter() - started
        row = {"run": run, "model": info["model"], "step": info["step"], "first": first, "sides": {}}
        w, h = size(info, full)
        full_times = timed(url, body, cam, w, h)
        w, h = size(info, moving_side(info, low, w, h, full_times[1]))
        row["sides"]["low"] = (w, h, timed(url, body, cam, w, h)[0])
        row["sides"]["full"] = (*size(info, full), full_times[0])
        for side in SIDES:
            w, h = size(info, side)
            row["sides"][side] = (w, h, timed(url, body, cam, w, h)[0])
        return row
    finally:
        p.kill()
        p.wait()


def main():
    binary, runs = sys.argv[1], sys.argv[2:]
    rows = [measure(binary, r) for r in runs]
    head = "| run | model | step | start → first low frame | page, moving | page, at rest |"
    print(head + "".join(f" {s} px |" for s in SIDES))
    print("|" + "---|" * (6 + len(SIDES)))
    for r in rows:
        cells = "".join(f" {w}×{h}: {t * 1e3:.0f} ms ({1 / t:.1f} fps) |" for w, h, t in r["sides"].values())
        print(f"| {r['run']} | {r['model']} | {r['step']} | {r['first']:.2f} s |{cells}")


if __name__ == "__main__":
    main()
