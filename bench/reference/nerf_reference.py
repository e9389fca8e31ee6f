#!/usr/bin/env python3
"""PyTorch (CPU) reference of nerf-cli's NeRF, for side-by-side timing in `nerf-cli bench`.

It reads a *resolved* nerf-cli config (the `config.toml` nerf-cli writes, every key present) and
trains the same model on the same data with the same recipe, then writes a run directory that
`nerf-cli bench` reads like its own: `metrics.jsonl` (val PSNR at the `eval.at_seconds` points,
training time excluding validation) and `summary.json`.

How it is kept faithful (each item mirrors a file in nerf-core / nerf-data):
- data (`nerf-data/src/blender.rs`, `byte_image.rs`): Blender `transforms_{train,val}.json`,
  RGBA PNGs composited on `data.background` (straight alpha), optional integer area
  downscale, near 2, far 6, fx = W / (2 tan(camera_angle_x / 2)).
- rays (`camera.rs`): pixel centres, OpenGL camera (x right, y up, looking down -z),
  unnormalised directions with camera-z = -1, d_world = R d_cam, origin = camera centre.
- batches (`ray_sampler.rs`): `train.batch_size` pixels drawn uniformly over all training
  pixels per step (the central `precrop_fraction` for the first `precrop_steps`).
- encoding (`frequency_encoding.rs`): [x, sin(2^0 pi x), cos(2^0 pi x), ...,
  sin(2^(L-1) pi x), cos(2^(L-1) pi x)], the raw input first, each octave's sines (all inputs)
  then its cosines, octaves of pi; positions with `position_frequencies`, unit directions
  with `direction_frequencies`.
- field (`nerf_field.rs`): `depth` Linear(width)+ReLU layers with the encoded position
  concatenated after the layers in `skips`; density head Linear(1) then the density
  activation; feature head Linear(width) (no activation); colour head
  [feature, dir enc] -> Linear(color_width) + ReLU -> Linear(3) + sigmoid. Weights and biases
  U(-1/sqrt(fan_in), 1/sqrt(fan_in)) (the same distribution; the draws differ).
- sampler (`sampler.rs`): `coarse_samples` points from near to far inclusive (even in depth or
  disparity), jittered uniformly between midpoints in training; with `fine_samples > 0`,
  inverse-CDF samples from the interior coarse weights between coarse midpoints (+1e-5),
  merged with the coarse ones and sorted, through a second field.
- renderer (`renderer.rs`): delta_i = (t_{i+1} - t_i)|d|, last 1e10|d|, tau = clamp(relu(sigma)
  delta, max=100), T = exp(-exclusive cumsum tau), w = T(1 - exp(-tau)),
  rgb = sum w c + (1 - sum w) background.
- loss and optimiser (`scene_fitter.rs`): MSE of the fine (and coarse) render, Adam with
  Burn's defaults (beta 0.9/0.999, eps 1e-5), lr * lr_final_ratio^(step / lr_decay_steps).
- validation (`scene_fitter.rs::validate`): `eval.val_images` frames evenly spaced through the
  val split, rendered deterministically, PSNR on 8-bit round-tripped images; SSIM is not
  computed here (null).
Only what the lego/NeRF bench suites use is implemented: data.kind = "blender",
model.kind = "nerf"; anything else is refused with a message naming the key.
"""

import argparse
import json
import math
import os
import resource
import sys
import time
import tomllib

import numpy as np
import torch
from PIL import Image


def fail(message):
    print(f"nerf_reference: {message}", file=sys.stderr)
    sys.exit(2)


def load_split(path, split, background, downscale):
    meta_path = os.path.join(path, f"transforms_{split}.json")
    try:
        with open(meta_path) as f:
            meta = json.load(f)
    except OSError as e:
        fail(f"cannot read {meta_path}: {e}")
    images, poses = [], []
    for frame in meta["frames"]:
        name = frame["file_path"]
        if not name.endswith(".png"):
            name += ".png"
        img = np.asarray(Image.open(os.path.join(path, name)).convert("RGBA"), dtype=np.float32) / 255.0
        if downscale > 1:
            h, w = img.shape[0] // downscale, img.shape[1] // downscale
            img = img[: h * downscale, : w * downscale].reshape(h, downscale, w, downscale, 4)
            # alpha-weighted area filter, as nerf-data's downscale
            a = img[..., 3:4]
            rgb = (img[..., :3] * a).sum(axis=(1, 3)) / np.maximum(a.sum(axis=(1, 3)), 1e-12)
            img = np.concatenate([rgb, a.mean(axis=(1, 3))], axis=-1)
        rgb = img[..., :3] * img[..., 3:4] + (1.0 - img[..., 3:4]) * np.asarray(background, dtype=np.float32)
        images.append(rgb)
        poses.append(np.asarray(frame["transform_matrix"], dtype=np.float32)[:3, :4])
    h, w = images[0].shape[:2]
    focal = 0.5 * w / math.tan(0.5 * float(meta["camera_angle_x"]))
    return np.stack(images), np.stack(poses), focal


def camera_dirs(h, w, focal):
    col, row = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    x = (col + 0.5 - 0.5 * w) / focal
    y = -(row + 0.5 - 0.5 * h) / focal
    return np.stack([x, y, -np.ones_like(x)], axis=-1)  # [h, w, 3]


def rays_for(poses, frame_idx, pixel_idx, dirs_cam):
    d_cam = dirs_cam.reshape(-1, 3)[pixel_idx]  # [n, 3]
    r = poses[frame_idx, :, :3]  # [n, 3, 3]
    d = np.einsum("nij,nj->ni", r, d_cam)
    o = poses[frame_idx, :, 3]
    return torch.from_numpy(o), torch.from_numpy(d)


def encode(x, octaves):
    freqs = (2.0 ** torch.arange(octaves, dtype=torch.float32)) * math.pi  # [L]
    scaled = x[:, None, :] * freqs[None, :, None]  # [n, L, d]
    enc = torch.stack([torch.sin(scaled), torch.cos(scaled)], dim=2).reshape(x.shape[0], -1)  # [n, L, 2, d]
    return torch.cat([x, enc], dim=-1)


def linear(fan_in, fan_out):
    layer = torch.nn.Linear(fan_in, fan_out)
    bound = 1.0 / math.sqrt(fan_in)
    torch.nn.init.uniform_(layer.weight, -bound, bound)
    torch.nn.init.uniform_(layer.bias, -bound, bound)
    return layer


class Field(torch.nn.Module):
    def __init__(self, n):
        super().__init__()
        self.pf, self.df, self.skips = n["position_frequencies"], n["direction_frequencies"], set(n["skips"])
        pe, de = 3 + 6 * self.pf, 3 + 6 * self.df
        width = n["width"]
        layers, fan_in = [], pe
        for i in range(n["depth"]):
            layers.append(linear(fan_in, width))
            fan_in = width + pe if i in self.skips else width
        self.trunk = torch.nn.ModuleList(layers)
        self.density = linear(fan_in, 1)
        self.feature = linear(fan_in, width)
        self.color_hidden = linear(width + de, n["color_width"])
        self.color_out = linear(n["color_width"], 3)
        self.activation = n["density_activation"]

    def forward(self, x, d):
        ex = encode(x, self.pf)
        h = ex
        for i, layer in enumerate(self.trunk):
            h = torch.relu(layer(h))
            if i in self.skips:
                h = torch.cat([h, ex], dim=-1)
        raw = self.density(h).squeeze(-1)
        if self.activation == "relu":
            sigma = torch.relu(raw)
        elif self.activation == "softplus":
            sigma = torch.nn.functional.softplus(raw)
        else:
            sigma = torch.exp(raw)
        c = torch.relu(self.color_hidden(torch.cat([self.feature(h), encode(d, self.df)], dim=-1)))
        return sigma, torch.sigmoid(self.color_out(c))


def stratified(near, far, n_rays, samples, spacing, train):
    u = torch.linspace(0.0, 1.0, samples)
    if spacing == "disparity":
        t = 1.0 / (1.0 / near + (1.0 / far - 1.0 / near) * u)
    else:
        t = near + (far - near) * u
    t = t.expand(n_rays, samples)
    if train and samples > 1:
        mids = 0.5 * (t[:, 1:] + t[:, :-1])
        upper = torch.cat([mids, t[:, -1:]], dim=1)
        lower = torch.cat([t[:, :1], mids], dim=1)
        t = lower + (upper - lower) * torch.rand(n_rays, samples)
    return t


def sample_pdf(bins, weights, samples, train):
    weights = weights.detach() + 1e-5
    pdf = weights / weights.sum(dim=1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[:, :1]), torch.cumsum(pdf, dim=1)], dim=1)
    if train:
        u = torch.rand(cdf.shape[0], samples)
    else:
        u = torch.linspace(0.0, 1.0, samples).expand(cdf.shape[0], samples).contiguous()
    inds = torch.searchsorted(cdf, u, right=True)
    below = (inds - 1).clamp(0, cdf.shape[1] - 1)
    above = inds.clamp(0, cdf.shape[1] - 1)
    c0, c1 = torch.gather(cdf, 1, below), torch.gather(cdf, 1, above)
    b0, b1 = torch.gather(bins, 1, below), torch.gather(bins, 1, above)
    denom = torch.where(c1 - c0 < 1e-5, torch.ones_like(c1), c1 - c0)
    return (b0 + (u - c0) / denom * (b1 - b0)).detach()


def render(field, o, d, t, background):
    n, s = t.shape
    norm = d.norm(dim=-1, keepdim=True)
    pts = o[:, None, :] + d[:, None, :] * t[..., None]
    dirs = (d / norm)[:, None, :].expand(n, s, 3)
    sigma, rgb = field(pts.reshape(-1, 3), dirs.reshape(-1, 3))
    sigma, rgb = sigma.reshape(n, s), rgb.reshape(n, s, 3)
    delta = torch.cat([(t[:, 1:] - t[:, :-1]).clamp(min=0.0), torch.full((n, 1), 1e10)], dim=1) * norm
    tau = (torch.relu(sigma) * delta).clamp(max=100.0)
    inclusive = torch.cumsum(tau, dim=1)
    exclusive = torch.cat([torch.zeros(n, 1), inclusive[:, :-1]], dim=1)
    w = torch.exp(-exclusive) * (1.0 - torch.exp(-tau))
    colour = (w[..., None] * rgb).sum(dim=1) + (1.0 - w.sum(dim=1, keepdim=True)) * background
    return colour, w


def forward(fields, o, d, near, far, n, train, background):
    coarse_t = stratified(near, far, o.shape[0], n["coarse_samples"], n["spacing"], train)
    coarse, w = render(fields[0], o, d, coarse_t, background)
    if len(fields) == 1:
        return coarse, None
    s = n["coarse_samples"]
    mids = 0.5 * (coarse_t[:, 1:] + coarse_t[:, :-1])
    extra = sample_pdf(mids, w[:, 1 : s - 1], n["fine_samples"], train)
    fine_t, _ = torch.sort(torch.cat([coarse_t.detach(), extra], dim=1), dim=1)
    fine, _ = render(fields[1], o, d, fine_t, background)
    return fine, coarse


def psnr(a, b):
    mse = float(np.mean((a - b) ** 2))
    return float("inf") if mse == 0 else -10.0 * math.log10(mse)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, help="a resolved nerf-cli config.toml")
    ap.add_argument("--out", required=True, help="run directory to write")
    args = ap.parse_args()
    with open(args.config, "rb") as f:
        cfg = tomllib.load(f)
    data, model, train, ev = cfg["data"], cfg["model"], cfg["train"], cfg["eval"]
    if data["kind"] != "blender":
        fail(f'data.kind = "{data["kind"]}": the reference implements "blender" only')
    if model["kind"] != "nerf":
        fail(f'model.kind = "{model["kind"]}": the reference implements "nerf" only')
    bg = data["background"]
    background = {"white": [1.0, 1.0, 1.0], "black": [0.0, 0.0, 0.0]}.get(bg) if isinstance(bg, str) else bg.get("color")
    if background is None:
        fail(f"data.background = {bg!r}: the reference implements white, black and a fixed colour")
    torch.manual_seed(cfg["seed"])
    np.random.seed(cfg["seed"])
    torch.set_num_threads(os.cpu_count() or 1)
    images, poses, focal = load_split(data["path"], "train", background, data["downscale"])
    val_images, val_poses, val_focal = load_split(data["path"], "val", background, data["downscale"])
    nf, h, w, _ = images.shape
    dirs_cam, val_dirs = camera_dirs(h, w, focal), camera_dirs(h, w, val_focal)
    n = model["nerf"]
    fields = [Field(n)] + ([Field(n)] if n["fine_samples"] > 0 else [])
    params = [p for f in fields for p in f.parameters()]
    n_params = sum(p.numel() for p in params)
    opt = torch.optim.Adam(params, lr=train["lr"], betas=(0.9, 0.999), eps=1e-5)
    bg_t = torch.tensor(background, dtype=torch.float32)
    near, far = 2.0, 6.0
    decay = train["lr_decay_steps"] or max(train["steps"] - 1, 1)
    flat = torch.from_numpy(images.reshape(nf, -1, 3))
    at = list(ev["at_seconds"])
    budget = train["max_seconds"] if train["max_seconds"] > 0 else float("inf")
    os.makedirs(args.out, exist_ok=True)
    metrics = open(os.path.join(args.out, "metrics.jsonl"), "w")
    k = ev["val_images"] or len(val_images)
    k = min(k, len(val_images))
    val_frames = [j * len(val_images) // k for j in range(k)]

    def validate():
        scores = []
        with torch.no_grad():
            for fi in val_frames:
                pix = np.arange(h * w)
                o, d = rays_for(val_poses, np.full(h * w, fi), pix, val_dirs)
                out = []
                for s0 in range(0, h * w, ev["chunk"]):
                    c, _ = forward(fields, o[s0 : s0 + ev["chunk"]], d[s0 : s0 + ev["chunk"]], near, far, n, False, bg_t)
                    out.append(c)
                img = torch.cat(out).clamp(0, 1).numpy().reshape(h, w, 3)
                r8 = np.round(img * 255.0) / 255.0
                t8 = np.round(val_images[fi] * 255.0) / 255.0
                scores.append(psnr(r8, t8))
        return float(np.mean(scores))

    train_s, eval_s, step, rays_done, last_psnr = 0.0, 0.0, 0, 0, float("nan")
    val_psnr = None
    stopped = "steps"
    while step < train["steps"]:
        started = time.perf_counter()
        crop = train["precrop_fraction"] if step < train["precrop_steps"] else 1.0
        ch, cw = max(1, min(h, round(h * crop))), max(1, min(w, round(w * crop)))
        r0, c0 = (h - ch) // 2, (w - cw) // 2
        bs = train["batch_size"]
        fi = np.random.randint(0, nf, bs)
        pix = (r0 + np.random.randint(0, ch, bs)) * w + c0 + np.random.randint(0, cw, bs)
        o, d = rays_for(poses, fi, pix, dirs_cam)
        target = flat[torch.from_numpy(fi), torch.from_numpy(pix)]
        for g in opt.param_groups:
            g["lr"] = train["lr"] * train["lr_final_ratio"] ** (step / decay)
        best, coarse = forward(fields, o, d, near, far, n, True, bg_t)
        fine_mse = ((best - target) ** 2).mean()
        loss = fine_mse + (((coarse - target) ** 2).mean() if coarse is not None else 0.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        train_s += time.perf_counter() - started
        rays_done += bs
        last_psnr = -10.0 * math.log10(max(fine_mse.item(), 1e-12))
        last = step == train["steps"] or train_s >= budget
        if last and step < train["steps"]:
            stopped = "max_seconds"
        due = bool(at) and train_s >= at[0]
        while at and train_s >= at[0]:
            at.pop(0)
        line = {"step": step, "elapsed_s": train_s, "loss": loss.item(), "psnr": last_psnr, "lr": opt.param_groups[0]["lr"],
                "rays_per_s": rays_done / max(train_s, 1e-9)}
        if due or last:
            e = time.perf_counter()
            val_psnr = validate()
            eval_s += time.perf_counter() - e
            line["val_psnr"] = val_psnr
        if due or last or step % train["log_every"] == 0:
            metrics.write(json.dumps(line) + "\n")
            metrics.flush()
        if last:
            break
    summary = {
        "backend": "pytorch-cpu", "steps": step, "train_seconds": train_s, "eval_seconds": eval_s,
        "final_psnr": val_psnr if val_psnr is not None else last_psnr, "train_psnr": None,
        "train_pixels": int(nf * h * w), "val_pixels": int(len(val_images) * h * w), "final_ssim": None,
        "params": int(n_params), "samples_per_s": rays_done / max(train_s, 1e-9), "rays_per_s": rays_done / max(train_s, 1e-9),
        "stopped_by": stopped, "data_kind": "blender", "data_path": data["path"], "width": w, "height": h,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "config_hash": "",
        "nerf_cli_version": f"reference (torch {torch.__version__})",
    }
    tmp = os.path.join(args.out, "summary.json.tmp")
    with open(tmp, "w") as f:
        json.dump(summary, f, indent=2)
    os.replace(tmp, os.path.join(args.out, "summary.json"))
    print(f"reference: {step} steps in {train_s:.1f} s, val PSNR {summary['final_psnr']:.2f} dB, {n_params} params -> {args.out}")


if __name__ == "__main__":
    main()
