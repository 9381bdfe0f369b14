#!/usr/bin/env python3
"""render_fixtures.py: small synthetic inputs for the render/check integration tests, written
with numpy and zlib only (16-bit PNG).

  render_fixtures.py scan DIR [--swap K:J]   a 6-light Lambertian scan (linear 16-bit frames,
                                             scan.json with "lights"); --swap K:J makes light
                                             K's file a copy of light J's photograph
  render_fixtures.py material DIR            a material folder with PNG maps only (albedo
                                             sRGB-encoded, normal (n+1)/2, alpha with holes)
"""
import json
import os
import struct
import sys
import zlib

import numpy as np


def write_png16(path, a):
    a = np.clip(a, 0.0, 1.0)
    if a.ndim == 2:
        a = a[:, :, None]
    h, w, c = a.shape
    color = {1: 0, 3: 2}[c]
    raw = (a * 65535.0 + 0.5).astype(">u2").reshape(h, w * c)
    rows = b"".join(b"\x00" + r.tobytes() for r in raw)

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, color, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(rows, 6)) + chunk(b"IEND", b"")
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path, "wb") as f:
        f.write(png)


LIGHTS = np.array([[0.62, 0.10, 0.78], [0.25, 0.58, 0.77], [-0.40, 0.45, 0.80],
                   [-0.64, -0.12, 0.76], [-0.20, -0.60, 0.77], [0.38, -0.46, 0.80]])
LIGHTS /= np.linalg.norm(LIGHTS, axis=1, keepdims=True)


def maps(w, h):
    y, x = np.mgrid[0:h, 0:w].astype(float)
    fx, fy = 2 * np.pi * x / 24.0, 2 * np.pi * y / 17.0
    n = np.stack([0.35 * np.sin(fx) * np.cos(fy), 0.3 * np.cos(fx + fy), np.ones_like(fx)], -1)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    a = np.stack([0.45 + 0.2 * np.sin(fx / 3), 0.35 + 0 * fx, 0.25 + 0.15 * np.cos(fy / 2)], -1)
    return a, n


def scan(d, swap):
    w, h = 96, 72
    a, n = maps(w, h)
    rng = np.random.default_rng(5)
    frames = []
    imgs = []
    for k, l in enumerate(LIGHTS):
        shade = np.clip(n @ l, 0, None)[:, :, None]
        imgs.append(a * shade + rng.normal(0, 0.003, a.shape))
    if swap:
        k, j = swap
        imgs[k] = imgs[j].copy()
    for k, im in enumerate(imgs):
        name = "frames/light-%d.png" % k
        write_png16(os.path.join(d, name), im)
        frames.append({"role": "light", "light": k, "file": name})
    doc = {"format": "swatch-scan/1", "id": "synthetic-check", "color": "linear",
           "frames": frames, "lights": LIGHTS.tolist(), "mm_per_px": 0.1}
    with open(os.path.join(d, "scan.json"), "w") as f:
        json.dump(doc, f, indent=2)


def material(d):
    w = 64
    a, n = maps(w, w)
    srgb = np.where(a <= 0.0031308, a * 12.92, 1.055 * np.power(a, 1 / 2.4) - 0.055)
    write_png16(os.path.join(d, "albedo.png"), srgb)
    write_png16(os.path.join(d, "normal.png"), (n + 1) / 2)
    y, x = np.mgrid[0:w, 0:w]
    write_png16(os.path.join(d, "alpha.png"), (((x // 8) + (y // 8)) % 4 != 0).astype(float))
    with open(os.path.join(d, "material.json"), "w") as f:
        json.dump({"format": "swatch-material/1", "mm_per_px": 0.25}, f)


if __name__ == "__main__":
    kind, d = sys.argv[1], sys.argv[2]
    if kind == "scan":
        swap = None
        if len(sys.argv) > 4 and sys.argv[3] == "--swap":
            swap = tuple(int(v) for v in sys.argv[4].split(":"))
        scan(d, swap)
    else:
        material(d)
