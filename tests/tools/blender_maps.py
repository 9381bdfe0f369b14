# blender_maps.py: Blender reads a material folder's maps as swatch wrote them.
#   blender -b --factory-startup --python tests/tools/blender_maps.py -- DIR
# DIR holds NAME.png, NAME.exr and NAME.f32 (the array written: tests/tools/mapdump.c) for
# albedo, normal, height, confidence and alpha. Each file is loaded with bpy (PNG as
# Non-Color, so that Blender hands back the stored codes over 2^bits - 1; EXR linear as
# stored) and compared with the array in the file's encoding (docs/MAPS.md "Precision"):
# PNG within half a code (16 bits), or a step of its significant bits when its sBIT chunk says
# fewer (half a step rounding, half the low bits' fill; 0.1 of a code more for the sRGB
# table), EXR half within 2^-11 relatively, EXR float exactly. Prints a line per file and exits 1 when any is off.
import math
import struct
import sys

import bpy

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
if len(args) != 1:
    print("usage: blender -b --factory-startup --python blender_maps.py -- DIR")
    sys.exit(2)
d = args[0]


def srgb(v):
    v = min(max(v, 0.0), 1.0)
    return v * 12.92 if v <= 0.0031308 else 1.055 * v ** (1 / 2.4) - 0.055


def clamp(v):
    return min(max(v, 0.0), 1.0)


def read_f32(name):
    with open("%s/%s.f32" % (d, name), "rb") as f:
        w, h, c = struct.unpack("<3i", f.read(12))
        a = struct.unpack("<%df" % (w * h * c), f.read())
    return w, h, c, a


def sbit(path):
    """The significant bits the PNG's sBIT chunk gives its first channel, or None."""
    with open(path, "rb") as f:
        b = f.read()
    at = 8
    while at + 12 <= len(b):
        n = struct.unpack(">I", b[at:at + 4])[0]
        kind = b[at + 4:at + 8]
        if kind == b"sBIT":
            return b[at + 8]
        if kind == b"IDAT":
            break
        at += 12 + n
    return None


def load(path, non_color):
    im = bpy.data.images.load(path)
    if non_color:
        im.colorspace_settings.name = "Non-Color"
    px = im.pixels[:]  # RGBA, rows bottom up
    return im.size[0], im.size[1], px


bad = 0
specs = [("albedo", 16, "srgb", True), ("normal", 16, "signed", True), ("height", 16, "range", False),
         ("confidence", 8, "plain", True), ("alpha", 16, "plain", True)]
for name, bits, enc, half in specs:
    w, h, c, a = read_f32(name)
    lo = min(a) if enc == "range" else 0.0
    hi = max(a) if enc == "range" else 1.0
    full = (1 << bits) - 1
    sig = sbit("%s/%s.png" % (d, name)) or bits
    step = full / ((1 << sig) - 1)
    bound = (step if sig < bits else 0.5) + (0.1 if enc == "srgb" else 0.0)
    bw, bh, px = load("%s/%s.png" % (d, name), True)
    assert (bw, bh) == (w, h), (name, bw, bh, w, h)
    worst = 0.0
    for y in range(h):
        for x in range(w):
            for k in range(c):
                v = a[(y * w + x) * c + k]
                if enc == "srgb":
                    v = srgb(v)
                elif enc == "signed":
                    v = (v + 1) / 2
                elif enc == "range":
                    v = (v - lo) / (hi - lo)
                got = px[((h - 1 - y) * w + x) * 4 + k]
                worst = max(worst, abs(got - clamp(v)) * full)
    ok = worst <= bound
    bad += not ok
    print("blender %-10s PNG %2d-bit, %2d significant: within %.3f codes (bound %.2f) %s"
          % (name, bits, sig, worst, bound, "ok" if ok else "OFF"))
    bw, bh, px = load("%s/%s.exr" % (d, name), False)
    assert (bw, bh) == (w, h), (name, bw, bh, w, h)
    worst = 0.0
    for y in range(h):
        for x in range(w):
            for k in range(c):
                v = a[(y * w + x) * c + k]
                got = px[((h - 1 - y) * w + x) * 4 + k]
                worst = max(worst, abs(got - v) / max(abs(v), 2.0 ** -14))
    ok = worst <= (1.0 / 2048 if half else 1e-7)
    bad += not ok
    print("blender %-10s EXR %s: within %.2g relatively %s" % (name, "half" if half else "float", worst,
                                                              "ok" if ok else "OFF"))
print("blender: %d of %d files off" % (bad, 2 * len(specs)))
sys.exit(1 if bad else 0)
