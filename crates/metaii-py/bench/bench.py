"""The Python package's overheads, each measured in one run beside the Rust side (docs/python.md).

    python crates/metaii-py/bench/bench.py [--json]

1. Call overhead of small calls: `System.load` of a built-in system against the same request timed in Rust
   (`_native._system_seconds`), and a one-cell rcwa at 9 orders against the report's own Rust-timed `seconds`.
2. `metaii.render` on the 1920 x 1080 panel (data/systems/panel-1080p.toml): the Python call's wall time against
   the Rust time inside it (the report's `seconds`), from a scene file and from layer arrays.
3. `rcwa.sweep` of 64 widths x 3 wavelengths against `metaii library` (the CLI's own `seconds`) at the same
   widths, wavelengths and orders (medians of 3 runs each; the CLI is a fresh process each run).
"""

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import metaii
from metaii import _native

REPO = Path(__file__).resolve().parents[3]


def median_time(f, n, warmup=3):
    for _ in range(warmup):
        f()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main():
    as_json = "--json" in sys.argv
    exe = Path(os.environ.get("METAII_BIN", REPO / "target" / "release" / "metaii"))
    out = {"cpu": _native._cpu_model(), "python": platform.python_version(), "numpy": np.__version__}

    # 1. Small calls.
    req = {"system": "paper-real"}
    rust = _native._system_seconds(req, 2000)
    py = median_time(lambda: metaii.System.load("paper-real"), 2000)
    out["system_load"] = {"python_s": py, "rust_s": rust, "overhead_s": py - rust}
    cells = []
    for _ in range(2000):
        t = time.perf_counter()
        c = metaii.rcwa.solve(200e-9, 547e-9, harmonics=9)
        cells.append((time.perf_counter() - t, c.seconds))
    assert c.orders == 9
    cells = cells[200:]
    overheads = [w - s for w, s in cells]
    out["rcwa_cell_9_orders"] = {
        "python_s": statistics.median(w for w, _ in cells),
        "rust_s": statistics.median(s for _, s in cells),
        "overhead_s": statistics.median(overheads),
    }

    # 2. Render on the full panel.
    panel = metaii.System.load(REPO / "data" / "systems" / "panel-1080p.toml")
    scene = REPO / "data" / "scenes" / "bench8.toml"
    rows = []
    for _ in range(15):
        t = time.perf_counter()
        r = metaii.render(panel, scene=scene)
        rows.append((time.perf_counter() - t, r.seconds))
    assert r.eia.shape == (1080, 1920, 3)
    wall, inner = statistics.median(w for w, _ in rows[3:]), statistics.median(s for _, s in rows[3:])
    out["render_1080p_scene_file"] = {"python_s": wall, "rust_s": inner, "ratio": wall / inner, "method": r.method}
    try:
        import tomllib
    except ImportError:  # Python < 3.11
        import tomli as tomllib

    from PIL import Image

    layers = [
        (np.asarray(Image.open(scene.parent / lay["image"]).convert("RGB")), lay["z"], lay["pitch"])
        for lay in tomllib.loads(scene.read_text())["layer"]
    ]
    rows = []
    for _ in range(15):
        t = time.perf_counter()
        r2 = metaii.render(panel, layers)
        rows.append((time.perf_counter() - t, r2.seconds))
    assert np.array_equal(r2.eia, r.eia)
    wall, inner = statistics.median(w for w, _ in rows[3:]), statistics.median(s for _, s in rows[3:])
    out["render_1080p_layer_arrays"] = {"python_s": wall, "rust_s": inner, "ratio": wall / inner, "layers": len(layers)}

    # 3. The sweep against `metaii library` at the same widths (0 to period - gap), wavelengths and orders.
    harmonics = 97
    lib = [str(exe), "library", "--widths", "64", "--harmonics", str(harmonics), "--out", str(REPO / "target" / "bench-library"), "--json"]
    runs = [json.loads(subprocess.run(lib, check=True, capture_output=True, text=True).stdout) for _ in range(3)]
    cli_s = statistics.median(r["seconds"] for r in runs)
    widths, wavelengths = np.asarray(runs[0]["curves"][0]["width_m"]), runs[0]["wavelengths_m"]
    walls = []
    for _ in range(3):
        t = time.perf_counter()
        s = metaii.rcwa.sweep(widths, wavelengths, harmonics=harmonics)
        walls.append(time.perf_counter() - t)
    assert s.t00.shape == (3, 64)
    # The same solves: the library's unwrapped phases are the sweep's.
    assert np.array_equal(s.phase_rad[0], np.asarray(runs[0]["curves"][0]["phase_rad"]))
    wall = statistics.median(walls)
    out["rcwa_sweep_64x3"] = {"python_s": wall, "cli_library_s": cli_s, "ratio": wall / cli_s, "orders": s.orders}

    if as_json:
        print(json.dumps(out, indent=1))
        return
    print(f"CPU: {out['cpu']}; Python {out['python']}, numpy {out['numpy']}")
    for k in ("system_load", "rcwa_cell_9_orders"):
        v = out[k]
        print(f"{k}: Python {v['python_s'] * 1e6:.1f} us, Rust {v['rust_s'] * 1e6:.1f} us, overhead {v['overhead_s'] * 1e6:.1f} us")
    for k in ("render_1080p_scene_file", "render_1080p_layer_arrays"):
        v = out[k]
        print(f"{k}: Python {v['python_s'] * 1e3:.2f} ms, Rust {v['rust_s'] * 1e3:.2f} ms, ratio {v['ratio']:.3f}")
    v = out["rcwa_sweep_64x3"]
    print(f"rcwa_sweep_64x3 ({v['orders']} orders): Python {v['python_s']:.3f} s, metaii library {v['cli_library_s']:.3f} s, ratio {v['ratio']:.3f}")


if __name__ == "__main__":
    main()
