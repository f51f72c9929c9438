"""Time scipy.fft.fft2 (2 workers) and numpy.fft.fft2 on an n x n complex array: `scipy_fft.py N f64|f32 ROUND`."""
import sys
import time

import numpy as np
import scipy.fft as sf

n, prec, rnd = int(sys.argv[1]), sys.argv[2], sys.argv[3]
dt = np.complex128 if prec == "f64" else np.complex64
a = (np.random.default_rng(1).standard_normal((n, n)) + 1j).astype(dt)
for name, f, runs in (("scipy", lambda: sf.fft2(a, workers=2), 15 if n <= 2048 else 5), ("numpy", lambda: np.fft.fft2(a), 5 if n <= 2048 else 3)):
    f()
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    print(f"round {rnd} {name} {n} {prec} median_s={np.median(ts):.4f} runs={runs}")
