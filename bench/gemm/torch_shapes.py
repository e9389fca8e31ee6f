"""torch's matmul (MKL on x86) on the shapes of bench/gemm/src/main.rs, 2 threads, 20 repetitions."""
import time

import torch

torch.set_num_threads(2)
N = 49152


def run(a, b, label):
    for _ in range(3):
        a @ b
    start, reps = time.perf_counter(), 20
    for _ in range(reps):
        a @ b
    s = (time.perf_counter() - start) / reps
    m, k = a.shape
    n = b.shape[1]
    print(f"{label:34} {s * 1e3:8.3f} ms {2 * m * n * k / s / 1e9:7.1f} GFLOP/s")


x, w, g = torch.rand(N, 64), torch.rand(64, 64), torch.rand(N, 64)
run(x, w, "x·W [N,64]·[64,64]")
run(g, w.t(), "g·Wᵀ")
run(x.t(), g, "xᵀ·g [64,N]·[N,64]")
x2 = torch.rand(N, 127)
run(x2, torch.rand(127, 64), "skip [N,127]·[127,64]")
run(x2.t(), g, "skip xᵀ·g")
run(torch.rand(N, 91), torch.rand(91, 32), "colour [N,91]·[91,32]")
