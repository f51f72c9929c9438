#!/usr/bin/env python3
"""The voxel-pixel LUT render in numpy, beside `metaii bench render`, on the same system and scene, in one run.

Usage: scripts/compare_render.py [rounds] [system.toml] [scene.toml]   (needs numpy; run from the repository root)
Prints one JSON line per round: numpy's median frame time and metaii's (the separable render plan, the full
LUT and the viewpoint reference), interleaved so that both see the same machine load.
"""
import json, subprocess, sys, time, tomllib, zlib, struct, os
import numpy as np

def read_png(path):
    # Minimal decoder for the 8-bit RGB, filter-0 PNGs that scripts/make_scenes.py writes.
    data = open(path, "rb").read()
    pos, idat, w, h = 8, b"", 0, 0
    while pos < len(data):
        n, t = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if t == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour == 2, f"{path}: only 8-bit RGB"
        elif t == b"IDAT":
            idat += body
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + 3 * w)
    assert (raw[:, 0] == 0).all(), f"{path}: only filter 0"
    return raw[:, 1:].reshape(h, w, 3)

def length(t):
    units = {"mm": 1e-3, "um": 1e-6, "nm": 1e-9, "m": 1.0}
    t = str(t).strip()
    for u in ("mm", "um", "nm", "m"):
        if t.endswith(u):
            return float(t[: -len(u)]) * units[u]
    return float(t)

def build(system, scene):
    sysf = tomllib.load(open(system, "rb"))
    d = length(sysf["display"]["pixel_pitch"]); nx, ny = sysf["display"]["resolution"]
    p = length(sysf["lens_array"]["pitch"]); mx, my = sysf["lens_array"]["count"]; g = length(sysf["layout"]["gap"])
    sc = tomllib.load(open(scene, "rb")); base = os.path.dirname(scene)
    layers = []
    for l in sc["layer"]:
        z = length(l["z"]); img = read_png(os.path.join(base, l["image"]))
        pitch = d * abs(z) / g if l.get("pitch", "auto") == "auto" else length(l["pitch"])
        layers.append((z, pitch, img))
    layers.sort(key=lambda t: -t[0])  # nearest the eye first
    j = np.arange(nx); r = np.arange(ny)
    x = ((j + 0.5 - nx / 2) * d)[None, :]; y = ((ny / 2 - r - 0.5) * d)[:, None]
    a = np.floor(x / p + mx / 2); b = np.floor(y / p + my / 2)
    inside = (a >= 0) & (a < mx) & (b >= 0) & (b < my)
    cx = (a + 0.5 - mx / 2) * p; cy = (b + 0.5 - my / 2) * p
    idx, offset, flat = [], 0, []
    for z, v, img in layers:
        H, W, _ = img.shape; m = -z / g
        col = np.floor((cx + (x - cx) * m) / v + W / 2); row = np.floor(H / 2 - (cy + (y - cy) * m) / v)
        ok = inside & (col >= 0) & (col < W) & (row >= 0) & (row < H)
        idx.append(np.where(ok, offset + row * W + col, -1).astype(np.int64).ravel())
        flat.append(img.reshape(-1, 3)); offset += H * W
    rgb = np.concatenate(flat + [np.zeros((1, 3), np.uint8)])  # index -1 -> the black sentinel
    # Packed as little-endian R, G, B, 0 in one uint32, so "black" is one comparison and a gather moves 4 bytes.
    voxels = np.zeros((len(rgb), 4), np.uint8); voxels[:, :3] = rgb
    return np.stack(idx), voxels.view(np.uint32).ravel(), (ny, nx)

def render(lut, voxels, shape):
    c = voxels[lut]                      # layers x pixels, one gather
    out = c[-1].copy()
    for l in range(len(c) - 2, -1, -1):  # painter's order: nearer lit voxels overwrite
        np.copyto(out, c[l], where=c[l] != 0)
    return out.view(np.uint8).reshape(*shape, 4)[..., :3]

def main():
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    system = sys.argv[2] if len(sys.argv) > 2 else "data/systems/paper-real.toml"
    scene = sys.argv[3] if len(sys.argv) > 3 else "data/scenes/bench8.toml"
    lut, voxels, shape = build(system, scene)
    for k in range(rounds):
        ts = []
        for _ in range(30):
            t = time.perf_counter(); render(lut, voxels, shape); ts.append(time.perf_counter() - t)
        npy = float(np.median(ts))
        m = json.loads(subprocess.run(["./target/release/metaii", "bench", "render", "--system", system, "--scene", scene, "--frames", "200", "--json"], check=True, capture_output=True, text=True).stdout)
        print(json.dumps({"round": k, "pixels": m["pixels"], "layers": m["layers"], "numpy_median_frame_s": npy, "metaii_median_frame_s": m["median_frame_s"], "metaii_outside_pool_median_frame_s": m["separable_outside_pool_median_frame_s"], "metaii_sequential_median_frame_s": m["separable_sequential_median_frame_s"], "kernel": m["kernel"], "metaii_lut_median_frame_s": m["lut_median_frame_s"], "output_copy_s": m["output_copy_s"], "reference_median_frame_s": m["reference_median_frame_s"], "numpy_over_metaii": npy / m["median_frame_s"], "numpy": np.__version__}))

if __name__ == "__main__":
    main()
