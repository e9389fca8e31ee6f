"""Golden PSNR/SSIM values for tests/tests/metrics_golden.rs.

Reference implementation: scikit-image (0.26) `peak_signal_noise_ratio` and
`structural_similarity(gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
data_range=1.0, channel_axis=-1)`: the Wang et al. 11x11 Gaussian SSIM, mean over the valid
region (skimage crops the filter's 5-pixel border) and the channels.

The images are closed-form patterns that tests/tests/metrics_golden.rs rebuilds exactly
(computed in float64, stored as float32). Regenerate with:

    pip install scikit-image==0.26.0 numpy
    python3 tests/golden/metrics_golden.py > tests/golden/metrics_golden.json
"""
import json

import numpy as np
from skimage.metrics import peak_signal_noise_ratio, structural_similarity


def pattern(case, h, w, ch):
    r, c, k = np.meshgrid(np.arange(h), np.arange(w), np.arange(ch), indexing="ij")
    r, c, k = r.astype(np.float64), c.astype(np.float64), k.astype(np.float64)
    if case == "smooth_vs_shifted":
        a = 0.5 + 0.4 * np.sin(0.31 * c + 0.17 * r + 1.3 * k)
        b = 0.5 + 0.35 * np.sin(0.31 * c + 0.17 * r + 1.3 * k + 0.4) + 0.05 * np.cos(2.1 * c - 1.3 * r + k)
    elif case == "quantised":
        a = 0.5 + 0.4 * np.sin(0.31 * c + 0.17 * r + 1.3 * k)
        b = np.round((a * 0.9 + 0.05) * 255.0) / 255.0
    elif case == "anticorrelated_grey":
        a = np.mod(r * 7.0 + c * 3.0, 16.0) / 15.0
        b = 1.0 - a
    else:
        raise ValueError(case)
    return a.astype(np.float32), b.astype(np.float32)


CASES = [("smooth_vs_shifted", 32, 40, 3), ("quantised", 24, 24, 3), ("anticorrelated_grey", 16, 16, 1)]

out = []
for name, h, w, ch in CASES:
    a, b = pattern(name, h, w, ch)
    a64, b64 = a.astype(np.float64), b.astype(np.float64)
    psnr = peak_signal_noise_ratio(a64, b64, data_range=1.0)
    ssim = structural_similarity(
        a64, b64, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
        data_range=1.0, channel_axis=-1,
    )
    out.append({"name": name, "height": h, "width": w, "channels": ch, "psnr": float(psnr), "ssim": float(ssim)})

print(json.dumps({"generator": "tests/golden/metrics_golden.py", "cases": out}, indent=2))
