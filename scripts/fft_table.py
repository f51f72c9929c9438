"""Turn the output of scripts/compare_fft.sh into the markdown table of docs/benchmarks.md (ratios per round)."""
import collections
import re
import statistics
import sys

rows = collections.defaultdict(dict)
for line in sys.stdin:
    m = re.match(r"round (\d+) (\w+) (\d+) (f\d\d) median_s=([\d.]+)", line)
    if m:
        r, tool, n, p, t = m.groups()
        rows[(int(n), p)].setdefault(tool, []).append((int(r), float(t)))
print("| size | precision | metaii median (ms) | scipy, 2 workers (ms) | numpy (ms) | scipy / metaii per round | numpy / metaii |")
print("|---|---|---|---|---|---|---|")
for (n, p), d in sorted(rows.items()):
    me, sc, nu = (dict(d[k]) for k in ("metaii", "scipy", "numpy"))
    ratios = [sc[r] / me[r] for r in sorted(me)]
    nratios = [nu[r] / me[r] for r in sorted(me)]
    ms = lambda v: " / ".join(f"{x * 1e3:.1f}" for _, x in sorted(v.items()))
    print(f"| {n} | {p} | {ms(me)} | {ms(sc)} | {ms(nu)} | {' / '.join(f'{x:.2f}' for x in ratios)} (median {statistics.median(ratios):.2f}) | {statistics.median(nratios):.1f} |")
