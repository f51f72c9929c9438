#!/usr/bin/env python3
"""The sweep's benchmarks (docs/sweeps.md), measured in one run with the metaii program; Python's standard
library only.

    python3 scripts/bench_sweep.py [path/to/metaii]

1. Scaling: one shard on one thread against two shards run at once, one thread each (two cores).
2. Overhead: the shard report's seconds per point spent outside the experiments, with tiny points (a 9-order
   cell) so the overhead is not hidden.
3. The phase-coverage study (data/sweeps/phase-coverage.toml) on every core, and its cost extrapolated to the
   issue's 800,000-solve design space on a 100-node array.
"""

import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EXE = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "target" / "release" / "metaii"

SCALING = """
experiment = "rcwa"
metrics = ["t00_power", "phase_rad"]
chunk = 16
[base]
harmonics = 49
[[axis]]
name = "height"
range = { from = "400nm", to = "900nm", count = 6 }
[[axis]]
name = "fill"
range = { from = 0.0, to = 0.9, count = 40 }
"""

TINY = SCALING.replace("harmonics = 49", "harmonics = 9").replace("count = 40", "count = 400")


def cpu():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def sweep(spec, out, *extra):
    return subprocess.Popen([str(EXE), "sweep", str(spec), "--out", str(out), "--json", *extra], stdout=subprocess.PIPE, text=True)


def main():
    print(f"CPU: {cpu()}")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        (d / "s.toml").write_text(SCALING)
        t = time.perf_counter()
        p = sweep(d / "s.toml", d / "one", "--threads", "1")
        one = json.loads(p.communicate()[0])
        t1 = time.perf_counter() - t
        t = time.perf_counter()
        ps = [sweep(d / "s.toml", d / "two", "--threads", "1", "--shard", f"{k}/2") for k in range(2)]
        for p in ps:
            p.communicate()
        t2 = time.perf_counter() - t
        print(f"scaling: {one['points']} points (49 orders): one shard on one thread {t1:.2f} s, two shards at once {t2:.2f} s: {t1 / t2:.2f}x")
        # The machine's own ceiling: the same busy loop once, then twice at once.
        loop = [sys.executable, "-c", "s = 0\nfor i in range(30_000_000): s += i"]
        t = time.perf_counter()
        subprocess.run(loop, check=True)
        b1 = time.perf_counter() - t
        t = time.perf_counter()
        for p in [subprocess.Popen(loop) for _ in range(2)]:
            p.wait()
        b2 = time.perf_counter() - t
        print(f"ceiling: a busy loop once {b1:.2f} s, twice at once {b2:.2f} s: {2 * b1 / b2:.2f}x (two shards reach {t1 / t2 / (2 * b1 / b2):.0%} of it)")
        (d / "tiny.toml").write_text(TINY)
        p = sweep(d / "tiny.toml", d / "tiny", "--threads", "1")
        tiny = json.loads(p.communicate()[0])
        print(f"overhead: {tiny['points']} points (9 orders, {tiny['seconds'] / tiny['points'] * 1e3:.3f} ms each in all): {tiny['overhead_per_point_s'] * 1e6:.1f} us per point outside the experiment")
        t = time.perf_counter()
        p = sweep(REPO / "data" / "sweeps" / "phase-coverage.toml", d / "cov")
        cov = json.loads(p.communicate()[0])
        tc = time.perf_counter() - t
        cores = __import__("os").cpu_count()
        per_point_core = tc * cores / cov["points"]
        core_h = 800_000 * per_point_core / 3600
        print(f"phase coverage: {cov['points']} points in {tc:.1f} s on {cores} cores ({per_point_core * 1e3:.1f} core-ms per point, 49 orders with its phase unwrapped from the empty cell)")
        print(
            f"extrapolated: 800,000 such points: {core_h:.1f} core-hours; on 100 nodes of 32 cores {core_h * 3600 / 3200:.0f} s of compute "
            f"(per-point cost as here, each node's scaling as measured above), plus Slurm's scheduling and start-up"
        )


if __name__ == "__main__":
    main()
