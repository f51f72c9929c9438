#!/usr/bin/env python3
"""`metaii fig2` against the issues' yardstick: one numpy focal plane of the same lens at lattice sampling.

Usage: scripts/compare_fig2.py [rounds] [path/to/metaii]   (needs numpy; scipy optional; run from the repository root)

The numpy side is what a numpy user runs for the paper's lens (docs/fig2.md): the ideal hyperbolic phase
-k (sqrt(x^2 + y^2 + f^2) - f) over the 460 um square, sampled once per 416 nm cell, zero-padded to twice the
aperture (2212 samples, as a numpy user writes it) or to the next 5-smooth size (2250, a tuned one), and carried 5.8 mm by the band-limited angular spectrum (Matsushima and Shimobaba, Opt. Express 17,
19662, 2009): one FFT, the exact transfer function, one inverse FFT, timed end to end from sampling the lens to
the focal-plane intensity. It gives one plane. `metaii fig2` (the whole command: 16 y-z maps, focal plane, fits,
MTF, two dispersion wavelengths, figures and data files) is timed as a subprocess, wall clock, in the same round,
so both see the same machine. numpy's FFT runs on one core and fig2 on both, so when scipy is installed a third
timing takes the 2250 plane's two FFTs by scipy.fft with two workers (the rest stays numpy, as a user writes
it). Prints one JSON line per round, then the medians; the numpy plane's x FWHM is
printed beside fig2's as a check that both computed the same lens.
"""
import json, os, subprocess, sys, tempfile, time
import numpy as np

WAVELENGTH, FOCAL, APERTURE, LATTICE = 547e-9, 5.8e-3, 460e-6, 416e-9


def next_fast(n):
    # The smallest 2^a 3^b 5^c >= n.
    best = 2 * n
    p2 = 1
    while p2 < best:
        p3 = p2
        while p3 < best:
            p5 = p3
            while p5 < n:
                p5 *= 5
            best = min(best, p5)
            p3 *= 3
        p2 *= 2
    return best


def numpy_focal_plane(fast_size, fft=None):
    n = int(np.ceil(APERTURE / LATTICE))          # 1106 cells across
    # The padded grid: twice the aperture (2212 = 4 x 7 x 79), or the next 5-smooth size (2250), which
    # pocketfft transforms faster (the whole plane takes about half the time).
    m = next_fast(2 * n) if fast_size else 2 * n
    k = 2 * np.pi / WAVELENGTH
    c = (np.arange(n) - (n - 1) / 2) * LATTICE    # cell centres
    x, y = np.meshgrid(c, c, sparse=True)
    inside = (np.abs(x) <= APERTURE / 2) & (np.abs(y) <= APERTURE / 2)
    lens = np.where(inside, np.exp(-1j * k * (np.sqrt(x * x + y * y + FOCAL * FOCAL) - FOCAL)), 0)
    field = np.zeros((m, m), complex)
    o = (m - n) // 2
    field[o:o + n, o:o + n] = lens
    f = np.fft.fftfreq(m, LATTICE)
    fx, fy = np.meshgrid(f, f, sparse=True)
    # Band limit: the transfer function is sampled finely enough only within |f| < f_limit per axis.
    f_limit = 1 / (WAVELENGTH * np.sqrt((2 * FOCAL / (m * LATTICE)) ** 2 + 1))
    arg = 1 / WAVELENGTH ** 2 - fx * fx - fy * fy
    h = np.where((np.abs(fx) < f_limit) & (np.abs(fy) < f_limit) & (arg > 0),
                 np.exp(2j * np.pi * FOCAL * np.sqrt(np.maximum(arg, 0))), 0)
    fft2, ifft2 = fft or (np.fft.fft2, np.fft.ifft2)
    plane = ifft2(fft2(field) * h)
    return np.abs(plane) ** 2, m


def fwhm_x(intensity, m):
    row = intensity[m // 2 - 1: m // 2 + 1].sum(axis=0) / 2   # the two rows astride the axis (even grid)
    peak = row.argmax()
    half = row[peak] / 2
    lo = peak
    while row[lo - 1] >= half:
        lo -= 1
    hi = peak
    while row[hi + 1] >= half:
        hi += 1
    # Linear interpolation of both half-maximum crossings.
    left = lo - (row[lo] - half) / (row[lo] - row[lo - 1])
    right = hi + (row[hi] - half) / (row[hi] - row[hi + 1])
    return (right - left) * LATTICE


def main():
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    exe = sys.argv[2] if len(sys.argv) > 2 else "target/release/metaii"
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "unknown")
    print(json.dumps({"cpu": cpu, "numpy": np.__version__, "cores": os.cpu_count()}))
    try:
        import scipy.fft as sfft
        # The tuned plane on both cores, as fig2 runs: scipy's pocketfft with two workers.
        threaded = (lambda a: sfft.fft2(a, workers=2), lambda a: sfft.ifft2(a, workers=2))
    except ImportError:
        threaded = None
    plain, npy, two, fig, fig_internal = [], [], [], [], []
    with tempfile.TemporaryDirectory() as out:
        for r in range(rounds):
            t = time.perf_counter()
            numpy_focal_plane(False)
            plain.append(time.perf_counter() - t)
            t = time.perf_counter()
            intensity, m = numpy_focal_plane(True)
            npy.append(time.perf_counter() - t)
            width = fwhm_x(intensity, m)
            if threaded:
                t = time.perf_counter()
                numpy_focal_plane(True, threaded)
                two.append(time.perf_counter() - t)
            t = time.perf_counter()
            res = subprocess.run([exe, "fig2", "--out", out, "--json"], capture_output=True, text=True)
            fig.append(time.perf_counter() - t)
            if res.returncode != 0:
                sys.exit(f"metaii fig2 failed: {res.stderr.strip()}")
            report = json.load(open(os.path.join(out, "fig2.json")))
            fig_internal.append(report["stages_s"]["total"])
            print(json.dumps({"round": r, "numpy_2212_s": round(plain[-1], 4), "numpy_2250_s": round(npy[-1], 4),
                              "scipy_2250_two_workers_s": round(two[-1], 4) if threaded else None,
                              "numpy_fwhm_x_m": width, "fig2_wall_s": round(fig[-1], 4),
                              "fig2_total_s": round(fig_internal[-1], 4), "fig2_fwhm_x_m": report["fwhm_x_m"],
                              "numpy_2250_over_fig2": round(npy[-1] / fig[-1], 3)}))
    if threaded:
        print(json.dumps({"median_scipy_2250_two_workers_s": round(float(np.median(two)), 4),
                          "median_scipy_2250_two_workers_over_fig2": round(float(np.median(np.array(two) / np.array(fig))), 3)}))
    print(json.dumps({"median_numpy_2212_s": round(float(np.median(plain)), 4),
                      "median_numpy_2250_s": round(float(np.median(npy)), 4),
                      "median_fig2_wall_s": round(float(np.median(fig)), 4),
                      "median_numpy_2212_over_fig2": round(float(np.median(np.array(plain) / np.array(fig))), 3),
                      "median_numpy_2250_over_fig2": round(float(np.median(np.array(npy) / np.array(fig))), 3)}))


if __name__ == "__main__":
    main()
