#!/usr/bin/python3
"""accuracy.py: swatch against physically rendered scenes (tests/scenes, docs/ACCURACY.md).

    accuracy.py [--swatch build/swatch] [--scenes tests/scenes] [--bounds FILE] [--set NAME]
                [--only SCENE,...] [--work DIR] [--keep]

For every scene (a scan folder with truth/ beside its frames, rendered by tests/scenes/rig.py)
and its JPEG variant (NAME.jpeg: the same scan with each frame's `also` 8-bit sRGB JPEG as its
file, colour srgb, read here through djpeg) it copies the scenes into a scratch folder, runs
`swatch calibrate` (light directions from the chrome bead), `swatch solve --calib` and `swatch
check --calib`, and compares what swatch wrote with the renderer's truth. Beside each figure it
prints the same figure for a reference solve done here in numpy: per-pixel least squares with
the true distant light directions (and powers) at the swatch centre; beside the tile's seam
and detail scores (material.json's), the same scores of a tile cut at the true repeat from
swatch's maps where swatch cuts its own. Each figure that has a bound in the bounds file's set
(default "accuracy") passes or fails; a bound {"times_reference": F} is F times the reference
of the same run; a row marked "known" there is a failure owned by a later issue: reported as
KNOWN, and it does not change the exit status ("calibrate": {"known": ...} lets a scene whose
`swatch calibrate` fails be solved on with the true directions at the bead). Ends with "N
passed, N failed" (N known of the failed); exits 0 when every failure is a known one, 1 when
another fails or a known one passes (drop the mark), 2 on bad usage or a scene that cannot be
read or measured.
"""
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

import numpy as np


class Bad(Exception):
    pass


# ---- PNG (8/16-bit grey, grey+alpha, RGB, RGBA; every filter type) --------------------------

def read_png(path):
    try:
        data = open(path, "rb").read()
    except OSError as e:
        raise Bad("%s: %s" % (path, e.strerror))
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise Bad("%s: not a PNG file" % path)
    pos, idat, ihdr = 8, [], None
    while pos + 8 <= len(data):
        n, tag = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if tag == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif tag == b"IDAT":
            idat.append(body)
        elif tag == b"IEND":
            break
        pos += 12 + n
    if not ihdr:
        raise Bad("%s: no IHDR" % path)
    w, h, bits, ctype, _, _, interlace = ihdr
    chans = {0: 1, 2: 3, 4: 2, 6: 4}.get(ctype)
    if chans is None or bits not in (8, 16) or interlace:
        raise Bad("%s: PNG colour type %d, %d bits, interlace %d not read here" % (path, ctype, bits, interlace))
    try:
        raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
    except zlib.error as e:
        raise Bad("%s: bad image data (%s)" % (path, e))
    bpp = chans * bits // 8
    stride = w * bpp
    if raw.size != h * (stride + 1):
        raise Bad("%s: image data is %d bytes, expected %d" % (path, raw.size, h * (stride + 1)))
    rows = raw.reshape(h, stride + 1)
    ft, px = rows[:, 0], rows[:, 1:].astype(np.int32)
    out = np.zeros((h, stride), np.int32)
    prev = np.zeros(stride, np.int32)
    for y in range(h):
        f, r = ft[y], px[y]
        if f == 0:
            cur = r
        elif f == 1:
            cur = np.cumsum(r.reshape(w, bpp), axis=0).ravel() & 255
        elif f == 2:
            cur = (r + prev) & 255
        elif f in (3, 4):
            cur = r.copy()
            for x in range(w):
                s = slice(x * bpp, (x + 1) * bpp)
                a = cur[x * bpp - bpp:x * bpp] if x else np.zeros(bpp, np.int32)
                b = prev[s]
                c = prev[x * bpp - bpp:x * bpp] if x else np.zeros(bpp, np.int32)
                if f == 3:
                    cur[s] = (cur[s] + (a + b) // 2) & 255
                else:
                    pa, pb, pc = np.abs(b - c), np.abs(a - c), np.abs(a + b - 2 * c)
                    pr = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
                    cur[s] = (cur[s] + pr) & 255
        else:
            raise Bad("%s: row %d has filter type %d" % (path, y, f))
        out[y] = cur
        prev = cur
    b8 = out.astype(np.uint8)
    if bits == 16:
        v = b8.reshape(h, w * chans, 2)
        img = (v[:, :, 0].astype(np.float64) * 256 + v[:, :, 1]) / 65535.0
    else:
        img = b8.astype(np.float64) / 255.0
    return img.reshape(h, w, chans)


def read_jpeg(path):
    """An 8-bit JPEG through djpeg (libjpeg-turbo-progs) as a binary PNM; values in [0, 1]."""
    try:
        p = subprocess.run(["djpeg", "-pnm", path], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    except OSError as e:
        raise Bad("%s: djpeg cannot run (%s; it is in libjpeg-turbo-progs)" % (path, e.strerror))
    if p.returncode:
        raise Bad("%s: djpeg failed: %s" % (path, p.stderr.decode(errors="replace").strip()))
    data = p.stdout
    fields, pos = [], 0
    while len(fields) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos)
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        fields.append(data[pos:end])
        pos = end
    magic, w, h, mx = fields[0], int(fields[1]), int(fields[2]), int(fields[3])
    chans = {b"P5": 1, b"P6": 3}.get(magic)
    if chans is None or mx != 255:
        raise Bad("%s: djpeg wrote %s with maximum %d, not read here" % (path, magic, mx))
    px = np.frombuffer(data[pos + 1:pos + 1 + w * h * chans], np.uint8)
    if px.size != w * h * chans:
        raise Bad("%s: djpeg wrote %d bytes of pixels, expected %d" % (path, px.size, w * h * chans))
    return px.reshape(h, w, chans).astype(np.float64) / 255.0


def read_frame(path, color):
    """A frame as linear values: PNG or JPEG, linearised when the scan's colour is sRGB."""
    img = read_jpeg(path) if path.lower().endswith((".jpg", ".jpeg")) else read_png(path)
    return srgb_to_linear(img) if color == "srgb" else img


def srgb_to_linear(v):
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))


def unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def angles_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(unit(a) * unit(b), axis=-1), -1, 1)))


def blur(a, m, sigma):
    """Gaussian of a over the pixels of m (normalised convolution), by FFT with zero padding."""
    h, w = m.shape
    pad = int(3 * sigma) + 1
    H, W = h + 2 * pad, w + 2 * pad
    fy, fx = np.fft.fftfreq(H)[:, None], np.fft.fftfreq(W)[None, :]
    g = np.exp(-2 * (np.pi * sigma) ** 2 * (fx * fx + fy * fy))

    def conv(x):
        z = np.zeros((H, W))
        z[pad:pad + h, pad:pad + w] = x
        return np.real(np.fft.ifft2(np.fft.fft2(z) * g))[pad:pad + h, pad:pad + w]

    den = np.maximum(conv(m.astype(float)), 1e-9)
    return conv(a * m) / den


def highpass_normals(n, m, sigma):
    """The normals with their slopes' low frequencies (Gaussian sigma) removed."""
    nz = np.maximum(n[..., 2], 0.05)
    p, q = n[..., 0] / nz, n[..., 1] / nz
    p = p - blur(p, m, sigma)
    q = q - blur(q, m, sigma)
    return unit(np.stack([p, q, np.ones_like(p)], -1))


# ---- tile scores (the formulas of src/solve/tile_score.c, docs/MAPS.md "Tile") -------------

def neighbour_diffs(im):
    """Euclidean differences (over channels) of horizontal and of vertical neighbours."""
    return (np.sqrt(np.sum((im[:, 1:] - im[:, :-1]) ** 2, axis=-1)),
            np.sqrt(np.sum((im[1:] - im[:-1]) ** 2, axis=-1)))


def tile_seam(t):
    """Mean difference across the wrap borders over the mean neighbour difference inside."""
    h, w = t.shape[:2]
    dx, dy = neighbour_diffs(t)
    border = (np.sqrt(np.sum((t[:, -1] - t[:, 0]) ** 2, -1)).sum() +
              np.sqrt(np.sum((t[-1] - t[0]) ** 2, -1)).sum()) / (h + w)
    inside = (dx.sum() + dy.sum()) / (dx.size + dy.size)
    return float(border / inside) if inside > 0 else 1.0


def tile_detail(im, m=None):
    """Mean neighbour difference, over the pairs inside m when given."""
    dx, dy = neighbour_diffs(im)
    if m is None:
        return float((dx.sum() + dy.sum()) / (dx.size + dy.size))
    mx, my = m[:, 1:] & m[:, :-1], m[1:] & m[:-1]
    return float((dx[mx].sum() + dy[my].sum()) / max(mx.sum() + my.sum(), 1))


def cubic_weights(pos, n):
    """Rows of bicubic (a = -0.75, OpenCV's) interpolation weights at positions pos over n
    samples, the edge replicated."""
    a = -0.75
    W = np.zeros((len(pos), n))
    base = np.floor(pos).astype(int)
    for k in range(-1, 3):
        d = np.abs(pos - (base + k))
        w = np.where(d <= 1, ((a + 2) * d - (a + 3)) * d * d + 1,
                     np.where(d < 2, ((a * d - 5 * a) * d + 8 * a) * d - 4 * a, 0.0))
        np.add.at(W, (np.arange(len(pos)), np.clip(base + k, 0, n - 1)), w)
    return W


def cut_tile(im, origin, size_px, wh):
    """The axis-aligned tile of size_px (x, y; fractional) from origin, resampled to wh pixels
    (bicubic), as swatch's warp does for a tile whose edges are the image axes."""
    xs = origin[0] + np.arange(wh[0]) * size_px[0] / wh[0]
    ys = origin[1] + np.arange(wh[1]) * size_px[1] / wh[1]
    Wx, Wy = cubic_weights(xs, im.shape[1]), cubic_weights(ys, im.shape[0])
    rows = (Wy @ im.reshape(im.shape[0], -1)).reshape(len(ys), im.shape[1], -1)
    return np.einsum("xw,ywc->yxc", Wx, rows, optimize=True)


def tile_figures(d, mj, truth, mask, s_a, s_n, s_al):
    """Seam and detail of swatch's tile (material.json) and of a tile cut at the true repeat
    (the multiple nearest swatch's tile size, from swatch's origin) from swatch's full-frame
    maps, scored by the same formulas."""
    tile = mj.get("tile") or {}
    if not tile.get("size_px") or not isinstance(tile.get("seam"), dict):
        return {}
    R = {}
    rep = truth.get("repeat_mm")
    true_t = {}
    if rep:
        mm = truth["mm_per_px"]
        n = [max(1, round(tile["size_mm"][i] / rep[i])) if tile.get("size_mm") else 1 for i in range(2)]
        size = [n[i] * rep[i] / mm for i in range(2)]
        wh = [max(2, int(round(v))) for v in size]
        org = tile.get("origin_px") or [0.0, 0.0]
        if org[0] + size[0] + 2 <= s_a.shape[1] and org[1] + size[1] + 2 <= s_a.shape[0]:
            true_t["albedo"] = cut_tile(s_a, org, size, wh)
            true_t["normal"] = unit(cut_tile(s_n, org, size, wh))
            if s_al is not None:
                true_t["alpha"] = cut_tile(s_al[..., None], org, size, wh)
            R["tile_true_px"] = wh
    src = {"albedo": s_a, "normal": s_n}
    for k in ("albedo", "normal", "alpha"):
        if k not in tile["seam"]:
            continue
        t = true_t.get(k)
        R["tile_seam_" + k] = (float(tile["seam"][k]), tile_seam(t) if t is not None else None)
        dj = (tile.get("detail") or {}).get(k)
        if isinstance(dj, dict) and k in src:
            dt = tile_detail(t) / tile_detail(src[k], mask) if t is not None else None
            R["tile_detail_" + k] = (float(dj["ratio"]), dt)
    return R


# ---- the reference solve ----------------------------------------------------------------------

def lstsq_normals(I, L):
    """I: k x h x w x 3 linear frames, L: k x 3 (direction times relative power). Per pixel
    least squares of the grey image on the lights; albedo per channel. Returns n, albedo."""
    k, h, w, _ = I.shape
    grey = I.mean(axis=3).reshape(k, -1)
    Lp = np.linalg.pinv(L)
    g = (Lp @ grey).T.reshape(h, w, 3)
    n = unit(g)
    shade = np.clip(np.einsum("kc,hwc->khw", L, n), 1e-6, None)
    alb = np.einsum("khw,khwc->hwc", shade, I) / np.sum(shade * shade, axis=0)[..., None]
    return n, alb


def psnr(a, b, m):
    d = (a - b)[m]
    rmse = math.sqrt(float(np.mean(d * d)))
    return 20 * math.log10(1.0 / max(rmse, 1e-12))


def reference_loo(I, L, m):
    out = []
    for k in range(len(L)):
        keep = [j for j in range(len(L)) if j != k]
        n, alb = lstsq_normals(I[keep], L[keep])
        pred = alb * np.clip(n @ L[k], 0, None)[..., None]
        out.append(psnr(np.clip(pred, 0, 1), I[k], m))
    return out


def bead_highlights(I, bead):
    """Orthographic light directions from each frame's brightest spot on the bead (the simple
    script's calibration), for comparison with swatch's."""
    cu, cv, r = bead["center"][0], bead["center"][1], bead["radius"]
    h, w = I.shape[1:3]
    vv, uu = np.mgrid[0:h, 0:w]
    on = (uu - cu) ** 2 + (vv - cv) ** 2 < (0.95 * r) ** 2
    dirs = []
    for f in I:
        g = f.mean(axis=2)
        t = g[on].max() * 0.9
        sel = on & (g >= t)
        u, v = uu[sel].mean(), vv[sel].mean()
        x, y = (u - cu) / r, -(v - cv) / r
        N = np.array([x, y, math.sqrt(max(0.0, 1 - x * x - y * y))])
        V = np.array([0.0, 0.0, 1.0])
        dirs.append(2 * N.dot(V) * N - V)
    return np.array(dirs)


def triangulation_alpha(d, scan):
    """The straightforward triangulation matte (on linear values, the JPEG variant's decoded
    and linearised): the bare backdrops a quadratic per channel
    fitted where the two backdrop frames differ most (the top 40% of the 99th percentile of
    |Iw - Ib|^2), alpha = 1 - (Iw - Ib).(Bw - Bb) / |Bw - Bb|^2; no model of the swatch's
    shadow on its card."""
    fr = {f.get("backdrop"): f["file"] for f in scan["frames"] if f["role"] == "backdrop"}
    col = scan.get("color")
    iw, ib = (read_frame(os.path.join(d, fr[k]), col) for k in ("white", "black"))
    d2 = ((iw - ib) ** 2).sum(axis=2)
    sel = d2 >= 0.6 * np.percentile(d2, 99)
    h, w = d2.shape
    vv, uu = np.mgrid[0:h, 0:w]
    u, v = 2.0 * uu / w - 1, 2.0 * vv / h - 1
    B = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], -1)
    db = np.zeros_like(iw)
    for c in range(iw.shape[2]):
        cw = np.linalg.lstsq(B[sel], iw[..., c][sel], rcond=None)[0]
        cb = np.linalg.lstsq(B[sel], ib[..., c][sel], rcond=None)[0]
        db[..., c] = B @ (cw - cb)
    t = ((iw - ib) * db).sum(axis=2) / np.maximum((db * db).sum(axis=2), 1e-8)
    return np.clip(1 - t, 0, 1)


# ---- one scene ----------------------------------------------------------------------------------

def run(cmd, log):
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with open(log, "a") as f:
        f.write("$ %s\n%s\n" % (" ".join(cmd), p.stdout))
    if p.returncode:
        raise Bad("%s failed (exit %d): %s" % (" ".join(cmd[:2]), p.returncode, p.stdout.strip().splitlines()[-1:]))
    return p.stdout


JPEG = ".jpeg"


def has_jpeg(d):
    """Whether every light frame of the scan in d lists an 8-bit JPEG in its `also`."""
    try:
        scan = json.load(open(os.path.join(d, "scan.json")))
    except (OSError, ValueError):
        return False
    lf = [f for f in scan.get("frames", []) if f.get("role") == "light"]
    return bool(lf) and all(any(str(a).lower().endswith(".jpg") for a in f.get("also", [])) for f in lf)


def make_jpeg_variant(src, dst):
    """The scan in src as a camera's JPEGs deliver it: a copy whose frames are their `also`
    JPEGs, colour sRGB, and whose flat field (a sibling scene) is that scene's JPEG variant."""
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(src, dst)
    scan = json.load(open(os.path.join(dst, "scan.json")))
    for f in scan["frames"]:
        jp = [a for a in f.get("also", []) if str(a).lower().endswith(".jpg")]
        if jp:
            f["also"] = [f["file"]]
            f["file"] = jp[0]
    scan["color"] = "srgb"
    scan["id"] = scan.get("id", "scene") + "-jpeg"
    if isinstance(scan.get("flatfield"), str):
        scan["flatfield"] = scan["flatfield"].rstrip("/") + JPEG
    with open(os.path.join(dst, "scan.json"), "w") as f:
        json.dump(scan, f, indent=2)


def calib_from_truth(truth, path):
    """calib.json with the true directions at the bead (what a bead calibration that works
    finds: on the other scenes swatch's are within 0.6-0.8 deg of them), intensities 1."""
    lights = [{"index": l["index"], "direction": l["direction_at_bead"], "intensity": 1.0}
              for l in truth["lights"]]
    with open(path, "w") as f:
        json.dump({"format": "swatch-calib/1", "lights": lights, "projection": "perspective",
                   "focal_px": truth["focal_px"], "frame": truth["size"],
                   "note": "written by accuracy.py from truth.json: swatch calibrate failed (a known failure)"}, f, indent=1)


def measure(sw, d, log, calib_known=False):
    truth = json.load(open(os.path.join(d, "truth/truth.json")))
    scan = json.load(open(os.path.join(d, "scan.json")))
    mask = read_png(os.path.join(d, scan["mask"]))[..., 0] > 0.5
    t_n = read_png(os.path.join(d, "truth/normal.png")) * 2 - 1
    t_a = read_png(os.path.join(d, "truth/albedo.png"))
    t_al = read_png(os.path.join(d, "truth/alpha.png"))[..., 0]
    frames = sorted((f for f in scan["frames"] if f["role"] == "light"), key=lambda f: f["light"])
    I = np.stack([read_frame(os.path.join(d, f["file"]), scan.get("color", "linear")) for f in frames])

    calib = os.path.join(d, "calib.json")
    R = {"calibrate_error": None}
    try:
        run([sw, "calibrate", d, "-q"], log)
    except Bad as e:
        # a failure the bounds mark known: solve on with the true directions at the bead, so
        # the rest of the table is still measured (the light rows are then not swatch's)
        if not calib_known:
            raise
        R["calibrate_error"] = str(e)
        calib_from_truth(truth, calib)
    run([sw, "solve", d, "--calib", calib, "--no-preview", "-q"], log)
    run([sw, "check", d, "--calib", calib, "-o", os.path.join(d, "check"), "-q"], log)
    cj = json.load(open(calib))
    mj = json.load(open(os.path.join(d, "material/material.json")))
    chk = json.load(open(os.path.join(d, "check/check.json")))
    s_n = read_png(os.path.join(d, "material/normal.png")) * 2 - 1
    s_a = srgb_to_linear(read_png(os.path.join(d, "material/albedo.png")))

    tl = truth["lights"]
    tdir = np.array([l["direction"] for l in tl])
    trel = np.array([l["relative_irradiance"] for l in tl])
    sdir = np.array([l["direction"] for l in sorted(cj["lights"], key=lambda l: l["index"])])
    e = angles_deg(sdir, tdir)
    rdir = bead_highlights(I, truth["bead"])
    er = angles_deg(rdir, tdir)
    if R["calibrate_error"] is None:
        R["light_mean_deg"] = (float(e.mean()), float(er.mean()))
        R["light_worst_deg"] = (float(e.max()), float(er.max()))
    # light positions (mm, camera frame) when calib.json gives them ("-" until it does)
    spos = [l.get("position_mm", l.get("position")) for l in sorted(cj["lights"], key=lambda l: l["index"])]
    if all(isinstance(p, list) and len(p) == 3 for p in spos) and len(spos) == len(tl):
        ep = np.linalg.norm(np.array(spos, float) - np.array([l["position_mm"] for l in tl]), axis=1)
        R["light_pos_mean_mm"] = (float(ep.mean()), None)
        R["light_pos_worst_mm"] = (float(ep.max()), None)
    else:
        R["light_pos_mean_mm"] = (None, None)
        R["light_pos_worst_mm"] = (None, None)
    ints = None
    ff = mj.get("inputs", {}) if isinstance(mj.get("inputs"), dict) else {}
    for src in (mj, ff, mj.get("flatten") if isinstance(mj.get("flatten"), dict) else {}):
        if isinstance(src, dict) and isinstance(src.get("flatfield_intensities"), list):
            ints = np.array(src["flatfield_intensities"], float)
    if ints is None:
        ints = np.array([l.get("intensity", 1.0) for l in sorted(mj["lights"], key=lambda l: l["index"])], float)
    srel = ints / ints.mean()
    R["power_worst_pct"] = (float(np.max(np.abs(srel / trel - 1)) * 100), 0.0)

    # the reference solve: true directions and powers at the swatch centre
    L = tdir * trel[:, None]
    r_n, r_a = lstsq_normals(I, L)
    full = mask & (t_al > 0.99)
    # keep off the swatch's border, where the pixel filter mixes in the table
    R["pixels"] = int(full.sum())
    for tag, est in (("swatch", s_n), ("ref", r_n)):
        a = angles_deg(est, t_n)[full]
        R.setdefault("normal_mean_deg", []).append(float(a.mean()))
        R.setdefault("normal_median_deg", []).append(float(np.median(a)))
        R.setdefault("normal_p95_deg", []).append(float(np.percentile(a, 95)))
    pitch_px = (truth.get("pitch_mm") or 1.0) / truth["mm_per_px"]
    sigma = 3.0 * pitch_px
    th = highpass_normals(t_n, full, sigma)
    for est in (s_n, r_n):
        a = angles_deg(highpass_normals(est, full, sigma), th)[full]
        R.setdefault("normal_hp_mean_deg", []).append(float(a.mean()))
    for est in (s_a, r_a):
        x, y = est[full], t_a[full]
        s = float(np.sum(x * y) / max(np.sum(x * x), 1e-12))
        R.setdefault("albedo_rel_rms_pct", []).append(float(np.sqrt(np.mean((s * x - y) ** 2)) / np.mean(y) * 100))
    s_al = None
    if scan.get("perforated"):
        ap = os.path.join(d, "material/alpha.png")
        s_al = read_png(ap)[..., 0] if os.path.exists(ap) else np.ones_like(t_al)
        bl = scan.get("backlight")
        r_al = np.clip(1 - read_png(os.path.join(d, bl["file"])).mean(axis=2) / bl["panel"], 0, 1)
        R["alpha_mae"] = (float(np.mean(np.abs(s_al - t_al)[mask])), float(np.mean(np.abs(r_al - t_al)[mask])))
        tri = triangulation_alpha(d, scan)
        R["alpha_tri_mae"] = (float(np.mean(np.abs(tri - t_al)[mask])), None)
        op = [float(np.mean(a[mask] < 0.5) * 100) for a in (s_al, r_al, t_al, tri)]
        R["alpha_open_off_pts"] = (abs(op[0] - op[2]), abs(op[1] - op[2]))
        R["alpha_open_pct"] = op
    rep = truth.get("repeat_mm")
    tile = mj.get("tile", {})
    if rep and tile.get("size_mm"):
        ratio = [tile["size_mm"][i] / rep[i] for i in range(2)]
        off = max(abs(r - round(r)) / max(round(r), 1) for r in ratio) if min(ratio) > 0.5 else 1.0
        R["tile_vs_repeat_pct"] = (off * 100, None)
        R["tile_ratio"] = ratio
    elif rep:
        R["tile_vs_repeat_pct"] = (100.0, None)
        R["tile_ratio"] = None
    R.update(tile_figures(d, mj, truth, mask, s_a, s_n, s_al))
    ps = [l["psnr"] for l in chk["lights"]]
    rp = reference_loo(I, L, full)
    R["loo_psnr_median_db"] = (float(np.median(ps)), float(np.median(rp)))
    R["loo_psnr_worst_db"] = (float(np.min(ps)), float(np.min(rp)))
    # the reflectance lobe (docs/ACCURACY.md): swatch check --lobe beside swatch check (the
    # Lambertian relighting above) in the reference column; the lobe's anisotropy direction
    # from swatch solve --lobe against the truth's, where the truth has one
    run([sw, "check", d, "--calib", calib, "--lobe", "-o", os.path.join(d, "check-lobe"), "-q"], log)
    pl = [l["psnr"] for l in json.load(open(os.path.join(d, "check-lobe/check.json")))["lights"]]
    R["loo_lobe_psnr_median_db"] = (float(np.median(pl)), float(np.median(ps)))
    R["loo_lobe_psnr_worst_db"] = (float(np.min(pl)), float(np.min(ps)))
    an = truth.get("anisotropy")
    if an and an.get("direction_image_deg") is not None:
        run([sw, "solve", d, "--calib", calib, "--lobe", "--no-preview", "--no-tile", "-o",
             os.path.join(d, "material-lobe"), "-q"], log)
        lobe = json.load(open(os.path.join(d, "material-lobe/material.json"))).get("reflectance", {})
        deg = lobe.get("anisotropy_deg")
        if deg is None:
            R["lobe_aniso_dir_deg"] = (180.0, None)  # no anisotropy found: as far off as can be
        else:
            e = abs(float(deg) - float(an["direction_image_deg"])) % 180.0
            R["lobe_aniso_dir_deg"] = (min(e, 180.0 - e), None)
    return R


ROWS = [
    ("light_mean_deg", "light dir mean (deg)", "max"),
    ("light_worst_deg", "light dir worst (deg)", "max"),
    ("light_pos_mean_mm", "light position mean (mm)", "max"),
    ("light_pos_worst_mm", "light position worst (mm)", "max"),
    ("power_worst_pct", "light power worst (%)", "max"),
    ("normal_mean_deg", "normal mean (deg)", "max"),
    ("normal_median_deg", "normal median (deg)", "max"),
    ("normal_p95_deg", "normal p95 (deg)", "max"),
    ("normal_hp_mean_deg", "normal high-pass mean (deg)", "max"),
    ("albedo_rel_rms_pct", "albedo rel. RMS (%)", "max"),
    ("alpha_mae", "alpha MAE", "max"),
    ("alpha_tri_mae", "alpha MAE, plain triangulation", "max"),
    ("alpha_open_off_pts", "alpha open fraction off (pts)", "max"),
    ("tile_vs_repeat_pct", "tile off repeat (%)", "max"),
    ("tile_seam_albedo", "tile seam albedo", "max"),
    ("tile_seam_normal", "tile seam normal", "max"),
    ("tile_seam_alpha", "tile seam alpha", "max"),
    ("tile_detail_albedo", "tile detail albedo (ratio)", "min"),
    ("tile_detail_normal", "tile detail normal (ratio)", "min"),
    ("loo_psnr_median_db", "leave-one-out PSNR median (dB)", "min"),
    ("loo_psnr_worst_db", "leave-one-out PSNR worst (dB)", "min"),
    ("loo_lobe_psnr_median_db", "LOO PSNR with lobe median (dB)", "min"),
    ("loo_lobe_psnr_worst_db", "LOO PSNR with lobe worst (dB)", "min"),
    ("lobe_aniso_dir_deg", "lobe anisotropy dir off (deg)", "max"),
]


def fmt(v):
    if v is None:
        return "-"
    return "%.3f" % v if abs(v) < 1 else "%.2f" % v


def bounds_problem(bounds):
    """What is wrong with a bounds set (None when nothing): each scene's keys are figures of
    ROWS (or "calibrate"), each a number, {"bound": number, "known": text} or
    {"times_reference": number, "known": text} ("known" optional; "calibrate" only known)."""
    if not isinstance(bounds, dict):
        return "not an object of scenes"
    figures = {k for k, _, _ in ROWS}
    num = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
    for n, sb in bounds.items():
        if not isinstance(sb, dict):
            return "scene %s: not an object of figures" % n
        for k, v in sb.items():
            where = "scene %s, %s" % (n, k)
            if k == "calibrate":
                if not (isinstance(v, dict) and isinstance(v.get("known"), str)):
                    return "%s: must be {\"known\": \"why\"}" % where
                continue
            if k not in figures:
                return "%s: no such figure (one of %s)" % (where, ", ".join(sorted(figures)))
            if num(v):
                continue
            if not isinstance(v, dict) or sum(1 for x in ("bound", "times_reference") if num(v.get(x))) != 1 \
                    or not isinstance(v.get("known", ""), str) or set(v) - {"bound", "times_reference", "known"}:
                return "%s: must be a number, {\"bound\": B} or {\"times_reference\": F}, with an optional \"known\"" % where
    return None


def main(argv):
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(os.path.dirname(here))
    opt = {"--swatch": os.path.join(root, "build/swatch"), "--scenes": os.path.join(root, "tests/scenes"),
           "--bounds": None, "--set": "accuracy", "--only": None, "--work": None}
    keep = False
    it = iter(argv)
    for a in it:
        if a in opt:
            opt[a] = next(it, None)
            if opt[a] is None:
                print("accuracy: %s needs a value" % a, file=sys.stderr)
                return 2
        elif a == "--keep":
            keep = True
        elif a in ("-h", "--help"):
            print(__doc__)
            return 0
        else:
            print("accuracy: unknown argument '%s' (see --help)" % a, file=sys.stderr)
            return 2
    bpath = opt["--bounds"] or os.path.join(opt["--scenes"], "bounds.json")
    try:
        bounds = json.load(open(bpath))[opt["--set"]]
    except (OSError, ValueError, KeyError) as e:
        print("accuracy: bounds %s, set '%s': %s" % (bpath, opt["--set"], e), file=sys.stderr)
        return 2
    bad = bounds_problem(bounds)
    if bad:
        print("accuracy: bounds %s, set '%s': %s" % (bpath, opt["--set"], bad), file=sys.stderr)
        return 2
    scenes = sorted(n for n in os.listdir(opt["--scenes"])
                    if os.path.exists(os.path.join(opt["--scenes"], n, "scan.json")))
    # every scene, each followed by its JPEG variant (NAME.jpeg: the frames' `also` JPEGs)
    names = []
    for n in scenes:
        names.append(n)
        if has_jpeg(os.path.join(opt["--scenes"], n)):
            names.append(n + JPEG)
    if opt["--only"]:
        want = opt["--only"].split(",")
        missing = [w for w in want if w not in names]
        if missing:
            print("accuracy: no scene %s in %s" % (", ".join(missing), opt["--scenes"]), file=sys.stderr)
            return 2
        names = want
    work = opt["--work"] or tempfile.mkdtemp(prefix="swatch-accuracy.")
    os.makedirs(work, exist_ok=True)
    log = os.path.join(work, "log")
    results = {}
    # copies of the scenes measured and of the scenes their scans name as flat field (a JPEG
    # variant's flat field is the sibling's variant)
    need = set()
    for n in names:
        base = n[:-len(JPEG)] if n.endswith(JPEG) else n
        need.add(base)
        try:
            ff = json.load(open(os.path.join(opt["--scenes"], base, "scan.json"))).get("flatfield")
        except (OSError, ValueError):
            ff = None
        if isinstance(ff, str) and os.path.basename(ff.rstrip("/")) in scenes:
            need.add(os.path.basename(ff.rstrip("/")))
    for n in sorted(need):
        shutil.rmtree(os.path.join(work, n), ignore_errors=True)
        shutil.copytree(os.path.join(opt["--scenes"], n), os.path.join(work, n))
    for n in sorted(need):
        if has_jpeg(os.path.join(work, n)):
            make_jpeg_variant(os.path.join(work, n), os.path.join(work, n + JPEG))
    rc = 0
    for n in names:
        try:
            cb = bounds.get(n, {}).get("calibrate")
            results[n] = measure(opt["--swatch"], os.path.join(work, n), log,
                                 isinstance(cb, dict) and bool(cb.get("known")))
        except (Bad, OSError, ValueError, KeyError) as e:
            print("accuracy: scene %s: %s" % (n, e), file=sys.stderr)
            results[n] = None
            rc = 2
    passed = failed = known = stale = 0
    print("%-21s %-31s %10s %10s %10s  %s" % ("scene", "figure", "swatch", "reference", "bound", "result"))
    for n in names:
        R = results[n]
        if R is None:
            print("%-21s %-31s %10s" % (n, "(not measured: see above)", ""))
            failed += 1
            continue
        sb = bounds.get(n, {})
        cb = sb.get("calibrate")
        if isinstance(cb, dict) and cb.get("known"):
            if R["calibrate_error"]:
                failed += 1
                known += 1
                print("%-21s %-31s %10s %10s %10s  KNOWN (%s): %s; solved with the true directions at the bead" %
                      (n, "swatch calibrate", "failed", "-", "succeeds", cb["known"], R["calibrate_error"]))
            else:
                passed += 1
                stale += 1
                print("%-21s %-31s %10s %10s %10s  pass (marked known: drop the mark)" %
                      (n, "swatch calibrate", "ok", "-", "succeeds"))
        for key, label, sense in ROWS:
            if key not in R:
                continue
            s, r = R[key]
            b = sb.get(key)
            res = ""
            if isinstance(b, dict) and "times_reference" in b:
                # a bound relative to the reference in the same run (the tile rows: what a tile
                # cut at the true repeat scores where swatch cuts its own)
                b = dict(b, bound=b["times_reference"] * r) if r is not None else None
            if b is not None:
                lim = b["bound"] if isinstance(b, dict) else b
                ok = s is not None and (s <= lim if sense == "max" else s >= lim)
                if ok:
                    passed += 1
                    res = "pass"
                    if isinstance(b, dict) and b.get("known"):
                        stale += 1
                        res += " (marked known: drop the mark)"
                elif isinstance(b, dict) and b.get("known"):
                    failed += 1
                    known += 1
                    res = "KNOWN (%s)" % b["known"]
                else:
                    failed += 1
                    res = "FAIL"
                bs = ("<= " if sense == "max" else ">= ") + fmt(lim)
            else:
                bs = "-"
            print("%-21s %-31s %10s %10s %10s  %s" % (n, label, fmt(s), fmt(r), bs, res))
            if key == "tile_vs_repeat_pct" and R.get("tile_ratio"):
                print("%-21s %-31s %10s" % (n, "  tile / true repeat", "%.3f x %.3f" % tuple(R["tile_ratio"])))
        if R.get("alpha_open_pct"):
            print("%-21s %-31s %s" % (n, "  open % swatch/ref/truth/tri", "%.1f / %.1f / %.1f / %.1f" % tuple(R["alpha_open_pct"])))
    with open(os.path.join(work, "accuracy.json"), "w") as f:
        json.dump(results, f, indent=1)
    print("work folder: %s (calibrate/solve/check output in log, figures in accuracy.json)" % work
          if keep or opt["--work"] else "")
    if not keep and not opt["--work"]:
        shutil.rmtree(work, ignore_errors=True)
    print("%d passed, %d failed (%d of them known)%s" % (passed, failed, known,
          ", %d marked known but passing" % stale if stale else ""))
    if rc:
        return rc
    return 0 if failed == known and not stale else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
