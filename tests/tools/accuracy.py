#!/usr/bin/python3
"""accuracy.py: swatch against physically rendered scenes (tests/scenes, docs/ACCURACY.md).

    accuracy.py [--swatch build/swatch] [--scenes tests/scenes] [--bounds FILE] [--set NAME]
                [--only SCENE,...] [--work DIR] [--keep]

For every scene (a scan folder with truth/ beside its frames, rendered by tests/scenes/rig.py)
it copies the scenes into a scratch folder, runs `swatch calibrate` (light directions from the
chrome bead), `swatch solve --calib` and `swatch check --calib`, and compares what swatch wrote
with the renderer's truth. Beside each figure it prints the same figure for a reference solve
done here in numpy: per-pixel least squares with the true distant light directions (and
powers) at the swatch centre. Each figure that has a bound in the bounds file's set (default
"accuracy") passes or fails; a row marked "known" there is a failure owned by a later issue:
reported as KNOWN, and it does not change the exit status. Ends with "N passed, N failed" (N
known of the failed); exits 0 when every failure is a known one, 1 otherwise, 2 on bad usage
or a scene that cannot be read.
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
    """The straightforward triangulation matte: the bare backdrops a quadratic per channel
    fitted where the two backdrop frames differ most (the top 40% of the 99th percentile of
    |Iw - Ib|^2), alpha = 1 - (Iw - Ib).(Bw - Bb) / |Bw - Bb|^2; no model of the swatch's
    shadow on its card."""
    fr = {f.get("backdrop"): f["file"] for f in scan["frames"] if f["role"] == "backdrop"}
    iw, ib = read_png(os.path.join(d, fr["white"])), read_png(os.path.join(d, fr["black"]))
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


def measure(sw, d, log):
    truth = json.load(open(os.path.join(d, "truth/truth.json")))
    scan = json.load(open(os.path.join(d, "scan.json")))
    mask = read_png(os.path.join(d, scan["mask"]))[..., 0] > 0.5
    t_n = read_png(os.path.join(d, "truth/normal.png")) * 2 - 1
    t_a = read_png(os.path.join(d, "truth/albedo.png"))
    t_al = read_png(os.path.join(d, "truth/alpha.png"))[..., 0]
    frames = sorted((f for f in scan["frames"] if f["role"] == "light"), key=lambda f: f["light"])
    I = np.stack([read_png(os.path.join(d, f["file"])) for f in frames])

    run([sw, "calibrate", d, "-q"], log)
    calib = os.path.join(d, "calib.json")
    run([sw, "solve", d, "--calib", calib, "--no-preview", "-q"], log)
    run([sw, "check", d, "--calib", calib, "-o", os.path.join(d, "check"), "-q"], log)
    cj = json.load(open(calib))
    mj = json.load(open(os.path.join(d, "material/material.json")))
    chk = json.load(open(os.path.join(d, "check/check.json")))
    s_n = read_png(os.path.join(d, "material/normal.png")) * 2 - 1
    s_a = srgb_to_linear(read_png(os.path.join(d, "material/albedo.png")))

    R = {}
    tl = truth["lights"]
    tdir = np.array([l["direction"] for l in tl])
    trel = np.array([l["relative_irradiance"] for l in tl])
    sdir = np.array([l["direction"] for l in sorted(cj["lights"], key=lambda l: l["index"])])
    e = angles_deg(sdir, tdir)
    rdir = bead_highlights(I, truth["bead"])
    er = angles_deg(rdir, tdir)
    R["light_mean_deg"] = (float(e.mean()), float(er.mean()))
    R["light_worst_deg"] = (float(e.max()), float(er.max()))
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
    ps = [l["psnr"] for l in chk["lights"]]
    rp = reference_loo(I, L, full)
    R["loo_psnr_median_db"] = (float(np.median(ps)), float(np.median(rp)))
    R["loo_psnr_worst_db"] = (float(np.min(ps)), float(np.min(rp)))
    return R


ROWS = [
    ("light_mean_deg", "light dir mean (deg)", "max"),
    ("light_worst_deg", "light dir worst (deg)", "max"),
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
    ("loo_psnr_median_db", "leave-one-out PSNR median (dB)", "min"),
    ("loo_psnr_worst_db", "leave-one-out PSNR worst (dB)", "min"),
]


def fmt(v):
    if v is None:
        return "-"
    return "%.3f" % v if abs(v) < 1 else "%.2f" % v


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
    names = sorted(n for n in os.listdir(opt["--scenes"])
                   if os.path.exists(os.path.join(opt["--scenes"], n, "scan.json")))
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
    for n in sorted(os.listdir(opt["--scenes"])):
        src = os.path.join(opt["--scenes"], n)
        if os.path.exists(os.path.join(src, "scan.json")):
            shutil.rmtree(os.path.join(work, n), ignore_errors=True)
            shutil.copytree(src, os.path.join(work, n))
    rc = 0
    for n in names:
        try:
            results[n] = measure(opt["--swatch"], os.path.join(work, n), log)
        except (Bad, OSError, ValueError, KeyError) as e:
            print("accuracy: scene %s: %s" % (n, e), file=sys.stderr)
            results[n] = None
            rc = 2
    passed = failed = known = 0
    print("%-16s %-31s %10s %10s %10s  %s" % ("scene", "figure", "swatch", "reference", "bound", "result"))
    for n in names:
        R = results[n]
        if R is None:
            print("%-16s %-31s %10s" % (n, "(not measured: see above)", ""))
            failed += 1
            continue
        sb = bounds.get(n, {})
        for key, label, sense in ROWS:
            if key not in R:
                continue
            s, r = R[key]
            b = sb.get(key)
            res = ""
            if b is not None:
                lim = b["bound"] if isinstance(b, dict) else b
                ok = s is not None and (s <= lim if sense == "max" else s >= lim)
                if ok:
                    passed += 1
                    res = "pass" + (" (marked known: drop the mark)" if isinstance(b, dict) and b.get("known") else "")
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
            print("%-16s %-31s %10s %10s %10s  %s" % (n, label, fmt(s), fmt(r), bs, res))
        if R.get("alpha_open_pct"):
            print("%-16s %-31s %s" % (n, "  open % swatch/ref/truth/tri", "%.1f / %.1f / %.1f / %.1f" % tuple(R["alpha_open_pct"])))
        if R.get("tile_ratio"):
            print("%-16s %-31s %10s" % (n, "  tile / true repeat", "%.3f x %.3f" % tuple(R["tile_ratio"])))
    with open(os.path.join(work, "accuracy.json"), "w") as f:
        json.dump(results, f, indent=1)
    print("work folder: %s (calibrate/solve/check output in log, figures in accuracy.json)" % work
          if keep or opt["--work"] else "")
    if not keep and not opt["--work"]:
        shutil.rmtree(work, ignore_errors=True)
    print("%d passed, %d failed (%d of them known)" % (passed, failed, known))
    if rc:
        return rc
    return 0 if failed == known else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
