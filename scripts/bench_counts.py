#!/usr/bin/env python3
"""Instruction counts of metaii's hot paths under valgrind's callgrind: numbers that a busy machine does not move.

Each case of `metaii bench count` (fft, propagation, rcwa, rcwa-circle, rcwa-reference, render, render-composite, render-lit-copy, view, objective,
gradient) is run twice under
`valgrind --tool=callgrind`: once with `--reps 0` (the set-up alone) and once with `--reps 2`. Half the
difference is the instructions of one run, with the set-up and the process's start cancelled. Both runs are
on one thread (the cases run sequentially; RAYON_NUM_THREADS=1 besides).

    python3 scripts/bench_counts.py [--bin target/release/metaii] [--baseline OLD_METAII] [--json OUT.json] [CASE ...]

With `--baseline`, the same counts are taken for another build, e.g. one from a worktree of an older commit.
Each case's ratio new / old is then printed: a change's cost as a ratio of counts. The CPU model and the
valgrind version are printed: the counts depend on the instruction-set paths the code takes (rustfft's AVX
kernels; the render cases use the portable builds of the paint and composite kernels). valgrind has no AVX-512, so those paths are never counted.
"""

import argparse
import json
import os
import re
import subprocess
import sys

CASES = ["fft", "propagation", "rcwa", "rcwa-circle", "rcwa-reference", "render", "render-composite", "render-lit-copy", "view", "objective", "gradient"]
REPS = 2


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def collected(binary, case, reps, optional=False):
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", binary, "bench", "count", case, "--reps", str(reps), "--max-time", "none"]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if optional and p.returncode == 2:
        return None
    if p.returncode != 0:
        sys.exit(f"bench_counts: {' '.join(cmd)} failed ({p.returncode}): {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ''}")
    m = re.search(r"Collected : (\d+)", p.stderr)
    if not m:
        sys.exit(f"bench_counts: no instruction count in valgrind's output for {case}")
    return int(m.group(1))


def per_run(binary, case, optional=False):
    """Instructions of one run and of the set-up; `None` when `optional` and the binary has no such case (an
    older baseline: exit code 2, the refusal of bad input)."""
    base = collected(binary, case, 0, optional)
    if base is None:
        return None, None
    runs = collected(binary, case, REPS)
    return (runs - base) / REPS, base


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cases", nargs="*", default=CASES, help=f"cases to count (default: all of {', '.join(CASES)})")
    ap.add_argument("--bin", default="target/release/metaii", help="the metaii binary (default: target/release/metaii)")
    ap.add_argument("--baseline", help="another metaii binary to count the same cases with, for ratios")
    ap.add_argument("--json", help="also write the results to this JSON file")
    a = ap.parse_args()
    for c in a.cases:
        if c not in CASES:
            sys.exit(f"bench_counts: case: expected one of {', '.join(CASES)}, got `{c}`")
    for b in [a.bin] + ([a.baseline] if a.baseline else []):
        if not os.access(b, os.X_OK):
            sys.exit(f"bench_counts: {b}: expected an executable metaii binary (cargo build --release -p metaii)")
    try:
        version = subprocess.run(["valgrind", "--version"], capture_output=True, text=True).stdout.strip()
    except FileNotFoundError:
        sys.exit("bench_counts: valgrind not found (Debian: apt install valgrind)")
    out = {"cpu": cpu_model(), "valgrind": version, "reps": REPS, "cases": {}}
    print(f"CPU: {out['cpu']}; {version}; instructions per run (setup cancelled: ({REPS} runs - 0 runs) / {REPS})")
    for c in a.cases:
        n, setup = per_run(a.bin, c)
        row = {"instructions": n, "setup_instructions": setup}
        line = f"{c:15s} {n:16,.0f}"
        if a.baseline:
            old, _ = per_run(a.baseline, c, optional=True)
            if old is None:
                line += "   baseline has no such case"
            else:
                row["baseline_instructions"] = old
                row["ratio"] = n / old
                line += f"   baseline {old:16,.0f}   ratio {n / old:.4f}"
        out["cases"][c] = row
        print(line, flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2, sort_keys=True)
            f.write("\n")


if __name__ == "__main__":
    main()
