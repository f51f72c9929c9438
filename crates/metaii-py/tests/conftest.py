"""Shared helpers of the Python suite: the CLI to compare against, and a small PNG reader."""

import json
import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]

#: Keys that hold wall-clock times or the files written: they differ between any two runs.
TIMING_KEYS = {"seconds", "stages_s", "first_lens_stages_s", "dispersion_stages_s", "files", "lut_build_s", "render_s", "image_s", "cue_s", "sweep_s", "ascent_s", "evaluation_s", "total_s", "library_s", "scan_s", "realise_s"}


@pytest.fixture(scope="session")
def cli():
    """Run the metaii program (METAII_BIN, else target/release/metaii, which scripts/test.sh builds)."""
    exe = Path(os.environ.get("METAII_BIN", REPO / "target" / "release" / "metaii"))
    if not exe.exists():
        pytest.fail(f"{exe}: the metaii binary is missing; build it with `cargo build --release -p metaii` or set METAII_BIN")

    def run(*args, cwd=None):
        p = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, cwd=cwd)
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout)

    return run


def untimed(d):
    """A report without its timing keys (recursively): those listed, and every key in seconds (`_s`, the unit
    suffix of the JSON keys), which are all run times."""
    if isinstance(d, dict):
        return {k: untimed(v) for k, v in d.items() if k not in TIMING_KEYS and not k.endswith("_s")}
    if isinstance(d, list):
        return [untimed(v) for v in d]
    return d


def read_png(path):
    """An 8- or 16-bit RGB PNG (not interlaced) as an (H, W, 3) array: enough to read what metaii writes."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    pos, idat, header = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
    w, h, depth, colour, _, _, interlace = header
    assert colour == 2 and interlace == 0 and depth in (8, 16), header
    bpp = 3 * depth // 8
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8)
    stride = w * bpp
    out = np.zeros((h, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for r in range(h):
        f = raw[r * (stride + 1)]
        line = raw[r * (stride + 1) + 1 : (r + 1) * (stride + 1)].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 255
        else:
            cur = np.zeros(stride, dtype=np.int32)
            for i in range(stride):
                a = cur[i - bpp] if i >= bpp else 0
                b = prev[i]
                c = prev[i - bpp] if i >= bpp else 0
                if f == 1:
                    pred = a
                elif f == 3:
                    pred = (a + b) // 2
                else:
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[i] = (line[i] + pred) & 255
        out[r] = cur
        prev = cur
    if depth == 8:
        return out.reshape(h, w, 3)
    return out.view(">u2").reshape(h, w, 3).astype(np.uint16)


@pytest.fixture
def sigint():
    """Python's own SIGINT handler for the test. A process started in the background by a shell without job
    control inherits SIGINT ignored, and then `_thread.interrupt_main()` does nothing."""
    import signal

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)
