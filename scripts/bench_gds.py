#!/usr/bin/env python3
"""`metaii gds` against gdstk on the paper's array, measured in one run (docs/fab.md).

    target/py-venv/bin/python scripts/bench_gds.py [path/to/metaii]     # needs numpy and gdstk

metaii writes the paper's 4 x 4 array, hierarchical and flat, and reports the time of the write (the layout
and the RCWA library before it are timed apart). gdstk then writes the same pillars from metaii's
`pillar_map.npy`: hierarchical as one cell per width, one lens cell with a reference per pillar and a 4 x 4
array of it; flat as every pillar its own rectangle. gdstk's time is building the cells and writing the file.
Peak memory is each process's maximum resident set.
"""

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
EXE = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "target" / "release" / "metaii"


def cpu():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def metaii(out, *flags):
    p = subprocess.run(["/usr/bin/time", "-f", "%M", str(EXE), "gds", "--out", str(out), "--json", *flags], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout), int(p.stderr.strip().splitlines()[-1]) / 1024


def gdstk_write(tmp, report, flat):
    import gdstk

    level = np.load(tmp / "hier" / "pillar_map.npy")
    my, mx, n, _ = level.shape
    a, pitch, i0 = 416e-3, 460.0, -n // 2  # um
    widths = [w * 1e6 for w in report["width_m"]]
    t = time.perf_counter()
    lib = gdstk.Library(unit=1e-6, precision=1e-9)
    if flat:
        top = lib.new_cell("ARRAY")
        for b in range(my):
            for ai in range(mx):
                rows, cols = np.nonzero(level[b, ai] != 255)
                for r, c in zip(rows, cols):
                    w = widths[level[b, ai, r, c]]
                    if w > 0:
                        x = (ai + 0.5 - mx / 2) * pitch + (i0 + c + 0.5) * a
                        y = (b + 0.5 - my / 2) * pitch + (i0 + r + 0.5) * a
                        top.add(gdstk.rectangle((x - w / 2, y - w / 2), (x + w / 2, y + w / 2)))
    else:
        pillars = {}
        for k, w in enumerate(widths):
            if w > 0:
                cell = lib.new_cell(f"PILLAR_{k}")
                cell.add(gdstk.rectangle((-w / 2, -w / 2), (w / 2, w / 2)))
                pillars[k] = cell
        lens = lib.new_cell("LENS")
        rows, cols = np.nonzero(level[0, 0] != 255)
        for r, c in zip(rows, cols):
            k = level[0, 0, r, c]
            if k in pillars:
                lens.add(gdstk.Reference(pillars[k], ((i0 + c + 0.5) * a, (i0 + r + 0.5) * a)))
        top = lib.new_cell("ARRAY")
        top.add(gdstk.Reference(lens, ((0.5 - mx / 2) * pitch, (0.5 - my / 2) * pitch), columns=mx, rows=my, spacing=(pitch, pitch)))
    out = tmp / ("gdstk-flat.gds" if flat else "gdstk-hier.gds")
    lib.write_gds(str(out))
    return time.perf_counter() - t, out.stat().st_size


def main():
    print(f"CPU: {cpu()}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        rows = []
        for kind, flags in (("hier", []), ("flat", ["--flat"])):
            report, rss = metaii(tmp / kind / "array.gds", *flags)
            rows.append((kind, report, rss))
            print(f"metaii {kind}: {report['pillars']} pillars, {report['gds_bytes'] / 1e6:.1f} MB written in {report['write_s']:.3f} s "
                  f"(layout and RCWA library {report['layout_s']:.2f} s before it), peak memory {rss:.0f} MB")
        for kind, report, _ in rows:
            before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            seconds, size = gdstk_write(tmp, rows[0][1], kind == "flat")
            after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"gdstk {kind}: {size / 1e6:.1f} MB in {seconds:.2f} s (this process's peak memory {after:.0f} MB, {before:.0f} MB before): "
                  f"metaii is {seconds / report['write_s']:.1f}x faster")


if __name__ == "__main__":
    main()
