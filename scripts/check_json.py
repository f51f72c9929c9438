#!/usr/bin/env python3
"""The JSON that `metaii` prints for the paper systems, saved and compared (issue 14: unchanged by the library move).

    python3 scripts/check_json.py save    BIN DIR   # run BIN, write DIR/<case>.json
    python3 scripts/check_json.py compare BIN DIR   # run BIN, compare with DIR/<case>.json; exit 1 on a change

The saved outputs of the binary before the library move are in tests/golden/cli-json/ (written by `save` with the
binary of commit 2d3b62c). Run from the repository root. Timing keys (`seconds`, `*_s`, `*_seconds`) are dropped; the output folder and the
repository's path are replaced by `<OUT>` and `<REPO>`. Numbers must be equal (`--rtol` relaxes that).
"""
import json, os, re, subprocess, sys, tempfile

CASES = {
    "system-real": ["system", "--json"],
    "system-ar": ["system", "--system", "paper-ar", "--json"],
    "fig2-ideal": ["fig2", "--out", "{out}/fig2", "--json"],
    "fig2-quantized": ["fig2", "--lens", "quantized", "--out", "{out}/fig2q", "--json"],
    "propagate": ["propagate", "--json"],
    "rcwa": ["rcwa", "--width", "200nm", "--json"],
    "rcwa-circle": ["rcwa", "--width", "250nm", "--shape", "circle", "--wavelength", "460nm", "--json"],
    "library": ["library", "--out", "{out}/library", "--json"],
    "render": ["render", "--system", "paper-real", "--scene", "data/scenes/paper-real.toml", "--out", "{out}/eia.png", "--json"],
    "view": ["view", "--system", "paper-real", "--scene", "data/scenes/paper-real.toml", "--focus", "-36.25mm", "--angle", "0",
             "--retina", "256", "--out", "{out}/retina.png", "--json"],
    "focus-cue-real": ["focus-cue", "--out", "{out}/fc-real", "--json"],
    "focus-cue-ar": ["focus-cue", "--mode", "ar", "--out", "{out}/fc-ar", "--json"],
    "resolution": ["resolution", "--out", "{out}/resolution", "--json"],
}


def timing(key):
    return key == "seconds" or key.endswith("_s") or key.endswith("_seconds")


# The one intended change: the built-in scenes were read from the source tree (an absolute path in the JSON) and
# are compiled into the program since the library move, reported as `built-in:NAME`.
OLD_SCENE = re.compile(r"^<REPO>/crates/metaii/\.\./\.\./data/scenes/([\w-]+)\.toml$")


def clean(v, out, repo):
    if isinstance(v, dict):
        return {k: clean(x, out, repo) for k, x in v.items() if not timing(k)}
    if isinstance(v, list):
        return [clean(x, out, repo) for x in v]
    if isinstance(v, str):
        return OLD_SCENE.sub(r"built-in:\1", v.replace(out, "<OUT>").replace(repo, "<REPO>"))
    return v


def diff(a, b, path, rtol, found):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                found.append(f"{path}.{k}: {'added' if k not in a else 'removed'}")
            else:
                diff(a[k], b[k], f"{path}.{k}", rtol, found)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            found.append(f"{path}: length {len(a)} -> {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", rtol, found)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) and not isinstance(b, bool):
        if a != b and abs(a - b) > rtol * max(abs(a), abs(b)):
            found.append(f"{path}: {a!r} -> {b!r}")
    elif a != b:
        found.append(f"{path}: {a!r} -> {b!r}")


def main():
    args = sys.argv[1:]
    rtol = 0.0
    if "--rtol" in args:
        i = args.index("--rtol")
        rtol = float(args[i + 1])
        del args[i:i + 2]
    only = None
    if "--only" in args:
        i = args.index("--only")
        only = args[i + 1].split(",")
        del args[i:i + 2]
    if len(args) != 3 or args[0] not in ("save", "compare"):
        sys.exit(__doc__)
    mode, binary, folder = args[0], os.path.abspath(args[1]), args[2]
    repo = os.getcwd()
    os.makedirs(folder, exist_ok=True)
    changed = 0
    for name, argv in CASES.items():
        if only and name not in only:
            continue
        with tempfile.TemporaryDirectory() as out:
            run = subprocess.run([binary] + [a.format(out=out) for a in argv], capture_output=True, text=True)
            if run.returncode != 0:
                print(f"{name}: exit {run.returncode}: {run.stderr.strip()}")
                changed += 1
                continue
            value = clean(json.loads(run.stdout), out, repo)
        path = os.path.join(folder, name + ".json")
        if mode == "save":
            with open(path, "w") as f:
                json.dump(value, f, indent=1, sort_keys=True)
            print(f"{name}: saved")
            continue
        with open(path) as f:
            before = clean(json.load(f), out, repo)
        found = []
        diff(before, value, name, rtol, found)
        print(f"{name}: {'unchanged' if not found else f'{len(found)} changes'}")
        for line in found[:20]:
            print("   ", line)
        changed += bool(found)
    sys.exit(1 if changed else 0)


if __name__ == "__main__":
    main()
