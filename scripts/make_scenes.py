#!/usr/bin/env python3
"""Writes the scene layers in data/scenes/ (pure standard library; rerun to regenerate them).

- paper-real/: the paper's real-mode scene: "3" on the central depth plane (z = -36.25 mm), "D" 10 mm behind.
- bench8/: eight sparse layers, uniform in diopters from 30 mm to 300 mm, for `metaii bench render`.
"""
import os, struct, zlib

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "scenes")

def png(path, w, h, rows):
    raw = b"".join(b"\x00" + bytes(r) for r in rows)
    def chunk(t, d):
        c = struct.pack(">I", len(d)) + t + d
        return c + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    data += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(data)

# 5 x 7 glyphs.
GLYPHS = {
    "3": ["11110", "00001", "00001", "01110", "00001", "00001", "11110"],
    "D": ["11100", "10010", "10001", "10001", "10001", "10010", "11100"],
}

def glyph(path, ch, size, cell, colour):
    rows = []
    ox, oy = (size - 5 * cell) // 2, (size - 7 * cell) // 2
    for r in range(size):
        row = []
        for c in range(size):
            gr, gc = (r - oy) // cell, (c - ox) // cell
            on = 0 <= gr < 7 and 0 <= gc < 5 and r >= oy and c >= ox and GLYPHS[ch][gr][gc] == "1"
            row += colour if on else [0, 0, 0]
        rows.append(row)
    png(path, size, size, rows)

def sparse(path, size, seed, colour):
    state = seed
    rows = [[0] * (3 * size) for _ in range(size)]
    block = 8
    for br in range(size // block):
        for bc in range(size // block):
            state = (state * 6364136223846793005 + 1442695040888963407) % (1 << 64)
            if (state >> 33) % 100 < 25:
                for r in range(br * block, (br + 1) * block):
                    for c in range(bc * block, (bc + 1) * block):
                        rows[r][3 * c:3 * c + 3] = colour
    png(path, size, size, rows)

def main():
    os.makedirs(os.path.join(HERE, "paper-real"), exist_ok=True)
    glyph(os.path.join(HERE, "paper-real", "three.png"), "3", 150, 12, [0, 255, 0])
    glyph(os.path.join(HERE, "paper-real", "d.png"), "D", 150, 12, [0, 255, 0])
    os.makedirs(os.path.join(HERE, "bench8"), exist_ok=True)
    colours = [[255, 64, 64], [64, 255, 64], [64, 64, 255], [255, 255, 64], [255, 64, 255], [64, 255, 255], [255, 160, 64], [200, 200, 200]]
    for i in range(8):
        sparse(os.path.join(HERE, "bench8", f"layer{i}.png"), 512, 1000 + i, colours[i])

if __name__ == "__main__":
    main()
