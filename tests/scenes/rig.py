"""rig.py: a physically rendered swatch rig in Blender Cycles, written as swatch scan folders
with the renderer's own truth beside the frames (docs/ACCURACY.md).

Run headless (Blender 3.4, Debian's `blender` package):

    blender -b --factory-startup --python tests/scenes/rig.py -- --scene NAME --out DIR
            [--size PX] [--samples N]

NAME is one of SCENES below. DIR/NAME/ gets scan.json, swatch-mask.png, frames/*.png (linear
16-bit) and frames/*.jpg (8-bit sRGB, as a camera delivers them), and truth/ (normal.png,
albedo.png, alpha.png from Cycles' Normal and DiffCol passes and its alpha with everything
but the swatch hidden from the camera; truth.json with the lights, bead, camera, exposure,
materials and the pattern's repeat).

Axes: Blender's world with the camera at (0, 0, H) looking straight down (no rotation), so
world x is image right and world y image up, as in swatch's camera frame; truth positions
are given in the camera frame (camera at the origin looking down -z), in millimetres. One
Blender unit is one millimetre.
"""
import json
import math
import os
import struct
import sys
import zlib

import bpy
import numpy as np

# ---- the rig --------------------------------------------------------------------------------

CAM_H = 250.0          # camera above the table, mm
FOV_MM = 48.0          # field of view across on the table, mm
SWATCH = (-22.0, -22.0, 10.0, 22.0)   # x0, y0, x1, y1 on its plane, mm
BEAD_R = 4.0           # chrome bead radius, mm
BEAD_XY = (17.0, 0.0)
LIGHT_D = 150.0        # light distance from the swatch centre, mm
LIGHT_SIZE = 5.0       # bulb radius (a frosted globe), mm


def light_positions(seed, centre, dist=None):
    """Six lamps around centre: azimuths a sixth of a turn apart, elevations alternating near
    40 and 58 deg; every lamp LIGHT_D away, or dist[k] (a scene's "light_d")."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * math.pi)
    out = []
    for i in range(6):
        az = phase + 2 * math.pi * i / 6 + rng.uniform(-0.1, 0.1)
        el = math.radians((40.0 if i % 2 == 0 else 58.0) + rng.uniform(-3, 3))
        d = LIGHT_D if dist is None else dist[i]
        out.append([centre[0] + d * math.cos(el) * math.cos(az),
                    centre[1] + d * math.cos(el) * math.sin(az),
                    centre[2] + d * math.sin(el)])
    return out


# ---- procedural fabrics: height (mm), colour (linear RGB), coverage, on a grid of points ----

def smoothstep_sign(t, s0, s1):
    """s0 -> s1 across one crossing pitch, cosine eased; t in [0, 1)."""
    return s0 + (s1 - s0) * (1 - np.cos(np.pi * t)) * 0.5


def yarn_profile(d):
    """Height of a round-topped yarn across its width, d in half-widths (|d| < 1 inside)."""
    return np.power(np.clip(1 - d * d, 0, 1), 0.6)


def plain_weave(x, y, p, wfrac, thick, und, over):
    """Warp yarns run along y (column i at x = (i + .5) p), weft along x. over(i, j): warp on top
    at crossing (i, j). Returns height, which (1 warp, 0 weft, -1 gap), warp index, weft index,
    position along the yarn (for twist ridges)."""
    au, av = x / p, y / p
    i, j = np.floor(au).astype(int), np.floor(av).astype(int)
    da = (au - i - 0.5) * 2 / wfrac
    db = (av - j - 0.5) * 2 / wfrac
    t = av - 0.5
    j0 = np.floor(t).astype(int)
    s0 = np.where(over(i, j0), 1.0, -1.0)
    s1 = np.where(over(i, j0 + 1), 1.0, -1.0)
    hw = np.where(np.abs(da) < 1, und * smoothstep_sign(t - j0, s0, s1) + thick * yarn_profile(da), -1e9)
    t = au - 0.5
    i0 = np.floor(t).astype(int)
    s0 = np.where(over(i0, j), -1.0, 1.0)
    s1 = np.where(over(i0 + 1, j), -1.0, 1.0)
    hf = np.where(np.abs(db) < 1, und * smoothstep_sign(t - i0, s0, s1) + thick * yarn_profile(db), -1e9)
    which = np.where(hw >= hf, 1, 0)
    which = np.where((hw < -1e8) & (hf < -1e8), -1, which)
    h = np.maximum(hw, hf)
    return h, which, i, j, np.where(which == 1, y, x), np.where(which == 1, da, db)


PLAID_SEQ = [0, 0, 0, 0, 1, 1, 2, 2, 1, 1, 3, 3]
PLAID_PAL = np.array([[0.50, 0.08, 0.06], [0.06, 0.10, 0.32], [0.70, 0.62, 0.38], [0.05, 0.22, 0.08]])
# twill: a warp stripe over 10 threads (6 navy, 1 ochre, 2 wine, 1 ochre), so the colour
# repeat (10 threads) is longer than the 2/2 twill's (4 threads)
STRIPE_SEQ = [0, 0, 0, 0, 0, 0, 1, 2, 2, 1]
STRIPE_PAL = np.array([[0.05, 0.07, 0.20], [0.62, 0.45, 0.12], [0.36, 0.05, 0.09]])
TWILL_WEFT = np.array([0.30, 0.30, 0.33])


# jersey: course stripes, 8 courses each of navy, cream and brick (a 24-course colour repeat
# in y; in x the repeat is one wale)
JERSEY_SEQ = [0] * 8 + [1] * 8 + [2] * 8
JERSEY_PAL = np.array([[0.05, 0.08, 0.22], [0.66, 0.60, 0.46], [0.42, 0.10, 0.06]])


def jersey_knit(x, y, wale, course, thick, und):
    """Single jersey, technical face: wales (columns of stitches) along y at x = (i + .5) wale,
    courses (rows) along x, course j from y = j course. Each stitch shows as a V: two legs, round
    yarns tilted out from the wale's centre line, the V's point at the bottom of its course and
    its legs running up past the top of it, where they pass behind the next course's stitch
    (the interlooping): each leg dips at both ends. Returns height, coverage (0 between the
    legs: the back of the loops), the course of the yarn on top, its distance across the leg
    (in half-widths)."""
    hw = 0.22 * wale                     # the leg's half-width, mm
    t0, t1 = -0.25, 1.3                  # a leg's extent along its course, in courses
    best = np.full(x.shape, -1e9)
    cj = np.zeros(x.shape, int)
    across = np.ones(x.shape)
    au, av = x / wale, y / course
    i0, j0 = np.floor(au).astype(int), np.floor(av).astype(int)
    for di in (-1, 0, 1):
        u = au - (i0 + di) - 0.5
        for dj in (-1, 0, 1):
            j = j0 + dj
            t = av - j
            inside_t = (t > t0) & (t < t1)
            for side in (-1.0, 1.0):
                uc = side * (0.07 + 0.30 * t)          # the leg's centre line, in wales
                slope = 0.30 * wale / course           # dx/dy of the leg
                d = (u - uc) * wale / math.sqrt(1 + slope * slope) / hw
                along = np.sin(np.pi * np.clip((t - t0) / (t1 - t0), 0, 1))
                h = np.where(inside_t & (np.abs(d) < 1),
                             thick * yarn_profile(d) + und * (along - 0.5), -1e9)
                take = h > best
                best = np.where(take, h, best)
                cj = np.where(take, j, cj)
                across = np.where(take, d, across)
    cover = best > -1e8
    return best, cover, cj, across


def fabric(scene, x, y):
    """Height (mm, over the swatch plane), colour, coverage (1 thread, 0 hole) at points."""
    p = scene["pitch_mm"]
    kind = scene["fabric"]
    if kind == "plain-plaid" or kind == "plain":
        h, which, i, j, along, across = plain_weave(x, y, p, 0.92, 0.22 * p, 0.10 * p,
                                                    lambda a, b: (a + b) % 2 == 0)
        gap_h = -0.10 * p - 0.2 * 0.22 * p
        if kind == "plain-plaid":
            seq = np.array(PLAID_SEQ)
            cw = PLAID_PAL[seq[np.mod(i, 12)]]
            cf = PLAID_PAL[seq[np.mod(j, 12)]]
        else:
            cw = np.broadcast_to(np.array([0.55, 0.40, 0.28]), x.shape + (3,))
            cf = np.broadcast_to(np.array([0.42, 0.43, 0.50]), x.shape + (3,))
        twist = 0.03 * p
    elif kind == "twill-stripe":
        # 2/2 twill: warp i over weft j where (i - j) mod 4 < 2, floats over two threads, the
        # diagonal rising to the right; striped warp, plain grey weft
        h, which, i, j, along, across = plain_weave(x, y, p, 0.94, 0.22 * p, 0.09 * p,
                                                    lambda a, b: np.mod(a - b, 4) < 2)
        gap_h = -0.09 * p - 0.2 * 0.22 * p
        cw = STRIPE_PAL[np.array(STRIPE_SEQ)[np.mod(i, 10)]]
        cf = np.broadcast_to(TWILL_WEFT, x.shape + (3,))
        twist = 0.03 * p
    elif kind == "burlap":
        h, which, i, j, along, across = plain_weave(x, y, p, 0.58, 0.28 * p, 0.14 * p,
                                                    lambda a, b: (a + b) % 2 == 0)
        gap_h = None
        # jute's uneven tone, one of three per yarn (so the repeat is 6 yarns, 9.6 mm)
        tone = np.array([1.0, 0.86, 1.12])
        base = np.array([0.46, 0.33, 0.17])
        cw = base[None] * tone[np.mod(i, 3)][..., None]
        cf = base[None] * tone[np.mod(j + 1, 3)][..., None]
        twist = 0.05 * p
    elif kind == "jersey-knit":
        wale, course = scene["pitch_mm"], scene["course_mm"]
        h, knit, j, across = jersey_knit(x, y, wale, course, 0.30 * wale, 0.12 * wale)
        # between the legs: the back of the loops, low and in shadow, the same yarn's colour
        jj = np.floor(y / course).astype(int)
        back = JERSEY_PAL[np.array(JERSEY_SEQ)[np.mod(jj, 24)]] * 0.45
        col = np.where(knit[..., None], JERSEY_PAL[np.array(JERSEY_SEQ)[np.mod(j, 24)]], back)
        col = col * (0.85 + 0.15 * np.clip(1 - across * across, 0, 1))[..., None]
        h = np.where(knit, h, -0.12 * wale - 0.35 * 0.30 * wale)
        return h, col, np.ones(x.shape, bool)
    elif kind == "satin":
        # 5-harness satin (move 2), warp-faced: warp i goes under weft j only where
        # (j - 2 i) mod 5 == 0, so it floats over four wefts along y; near-untwisted filament
        h, which, i, j, along, across = plain_weave(x, y, p, 0.96, 0.16 * p, 0.07 * p,
                                                    lambda a, b: np.mod(b - 2 * a, 5) != 0)
        gap_h = -0.07 * p - 0.2 * 0.16 * p
        cw = np.broadcast_to(np.array([0.40, 0.05, 0.09]), x.shape + (3,))
        cf = np.broadcast_to(np.array([0.28, 0.04, 0.07]), x.shape + (3,))
        twist = 0.008 * p
    else:
        raise SystemExit("rig.py: unknown fabric '%s'" % kind)
    col = np.where((which == 1)[..., None], cw, cf)
    # ply twist: ridges across the yarn at 50 degrees, a quarter of the pitch apart
    ridge = twist * np.cos(2 * np.pi * (along + 0.8 * across * p * 0.5) / (0.25 * p))
    cover = which >= 0
    h = np.where(cover, h + ridge * np.clip(1 - across * across, 0, 1), gap_h if gap_h is not None else 0.0)
    col = np.where(cover[..., None], col * (0.85 + 0.15 * np.clip(1 - across * across, 0, 1))[..., None],
                   np.array([0.05, 0.05, 0.05]))
    return h, col, cover


def base_surface(scene, x, y):
    """The swatch's large-scale shape (mm above its plane): a fold for the non-flat scenes."""
    if scene.get("fold"):
        a, x0, s = scene["fold"]
        return a * np.exp(-((x - x0) ** 2) / (2 * s * s)) + 0.04 * (y + 22.0)
    return np.zeros_like(x)


# ---- Blender scene --------------------------------------------------------------------------

def new_material(name, build):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    shader = build(nt)
    nt.links.new(shader.outputs[0], out.inputs["Surface"])
    return m


def principled(nt, colour=None, attr=None, **kw):
    b = nt.nodes.new("ShaderNodeBsdfPrincipled")
    if attr:
        a = nt.nodes.new("ShaderNodeAttribute")
        a.attribute_name = attr
        nt.links.new(a.outputs["Color"], b.inputs["Base Color"])
    elif colour is not None:
        b.inputs["Base Color"].default_value = (colour[0], colour[1], colour[2], 1.0)
    for k, v in kw.items():
        b.inputs[k].default_value = v
    return b


def yarn_shader(nt, scene):
    """The yarn: a Principled BSDF coloured per vertex, plus, for a scene with "sheen", a Velvet
    BSDF added on top (a cloth's grazing lobe). Principled's own Sheen is not used: Cycles
    counts it as diffuse, so it would leak into the DiffCol pass that is the albedo truth;
    Velvet is a glossy closure and stays out of it."""
    b = principled(nt, attr="Col", **scene["spec"])
    if scene.get("tangent"):
        # the anisotropic lobe's tangent: one world direction (along the floats); Cycles
        # makes it orthogonal to the shading normal
        tv = nt.nodes.new("ShaderNodeCombineXYZ")
        for k, c in zip("XYZ", scene["tangent"]):
            tv.inputs[k].default_value = c
        nt.links.new(tv.outputs[0], b.inputs["Tangent"])
    sh = scene.get("sheen")
    if not sh:
        return b
    v = nt.nodes.new("ShaderNodeBsdfVelvet")
    v.inputs["Sigma"].default_value = sh["sigma"]
    v.inputs["Color"].default_value = (sh["weight"], sh["weight"], sh["weight"], 1.0)
    add = nt.nodes.new("ShaderNodeAddShader")
    nt.links.new(b.outputs[0], add.inputs[0])
    nt.links.new(v.outputs[0], add.inputs[1])
    return add


def mesh_object(name, verts, quads, colours=None):
    me = bpy.data.meshes.new(name)
    nv, nq = len(verts), len(quads)
    me.vertices.add(nv)
    me.vertices.foreach_set("co", verts.astype(np.float32).ravel())
    me.loops.add(nq * 4)
    me.loops.foreach_set("vertex_index", quads.astype(np.int32).ravel())
    me.polygons.add(nq)
    me.polygons.foreach_set("loop_start", np.arange(0, nq * 4, 4, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(nq, 4, dtype=np.int32))
    me.polygons.foreach_set("use_smooth", np.ones(nq, dtype=bool))
    if colours is not None:
        ca = me.color_attributes.new(name="Col", type="FLOAT_COLOR", domain="POINT")
        rgba = np.concatenate([colours, np.ones((nv, 1))], axis=1).astype(np.float32)
        ca.data.foreach_set("color", rgba.ravel())
    me.update(calc_edges=True)
    me.validate()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def build_swatch(scene, z0, step):
    x0, y0, x1, y1 = SWATCH
    xs = np.arange(x0, x1 + 1e-9, step)
    ys = np.arange(y0, y1 + 1e-9, step)
    X, Y = np.meshgrid(xs, ys)
    h, col, cover = fabric(scene, X, Y)
    Z = z0 + base_surface(scene, X, Y) + h
    ny, nx = X.shape
    verts = np.stack([X, Y, Z], -1).reshape(-1, 3)
    idx = np.arange(nx * ny).reshape(ny, nx)
    q = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)
    if scene.get("holes"):
        # a quad stays where the fabric covers its centre: real holes in the mesh
        cx = 0.5 * (X[:-1, :-1] + X[1:, 1:])
        cy = 0.5 * (Y[:-1, :-1] + Y[1:, 1:])
        _, _, cc = fabric(scene, cx, cy)
        q = q[cc.ravel()]
    return mesh_object("swatch", verts, q, col.reshape(-1, 3))


def plane(name, x0, y0, x1, y1, z):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return mesh_object(name, v, np.array([[0, 1, 2, 3]]))


def setup(scene, size, samples):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = samples
    sc.cycles.use_adaptive_sampling = False
    sc.cycles.use_denoising = False
    sc.cycles.max_bounces = 6
    sc.cycles.diffuse_bounces = 3
    sc.cycles.glossy_bounces = 3
    sc.cycles.transmission_bounces = 0
    sc.cycles.transparent_max_bounces = 2
    # no caustics from the bead onto the table (they are fireflies at these sample counts)
    sc.cycles.caustics_reflective = False
    sc.cycles.caustics_refractive = False
    sc.cycles.sample_clamp_indirect = 0.0
    # no Russian roulette on weak light samples: these lights are dim in Blender's units
    sc.cycles.light_sampling_threshold = 0.0
    sc.render.threads_mode = "FIXED"
    sc.render.threads = 2
    sc.render.resolution_x = size
    sc.render.resolution_y = size
    sc.render.resolution_percentage = 100
    sc.render.dither_intensity = 0.0
    sc.view_settings.view_transform = "Standard"
    sc.view_settings.look = "None"
    sc.view_settings.exposure = 0.0
    sc.view_settings.gamma = 1.0
    sc.display_settings.display_device = "sRGB"
    sc.sequencer_colorspace_settings.name = "sRGB"
    sc.unit_settings.system = "NONE"
    world = bpy.data.worlds.new("room")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    world.cycles.sampling_method = "NONE"  # the dark room is no light: never sample it
    sc.world = world

    cam = bpy.data.cameras.new("camera")
    cam.type = "PERSP"
    cam.sensor_fit = "HORIZONTAL"
    cam.sensor_width = 36.0
    focal_px = CAM_H / (FOV_MM / size)
    cam.lens = focal_px * 36.0 / size
    cam.clip_start = 1.0
    cam.clip_end = 1000.0
    co = bpy.data.objects.new("camera", cam)
    co.location = (0.0, 0.0, CAM_H)
    sc.collection.objects.link(co)
    sc.camera = co
    return sc, focal_px


def exr_out(sc, folder):
    """Compositor: every pass we read, as 32-bit float EXR files in folder (linear)."""
    vl = sc.view_layers[0]
    vl.use_pass_normal = True
    vl.use_pass_diffuse_color = True
    sc.use_nodes = True
    nt = sc.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    rl = nt.nodes.new("CompositorNodeRLayers")
    fo = nt.nodes.new("CompositorNodeOutputFile")
    fo.base_path = folder
    fo.format.file_format = "OPEN_EXR"
    fo.format.color_depth = "32"
    fo.format.exr_codec = "ZIP"
    fo.file_slots.clear()
    for name in ("Image", "Normal", "DiffCol"):
        fo.file_slots.new(name)
        nt.links.new(rl.outputs[name], fo.inputs[name])
    comp = nt.nodes.new("CompositorNodeComposite")
    nt.links.new(rl.outputs["Image"], comp.inputs["Image"])


def render_passes(sc, folder, tag, seed):
    d = os.path.join(folder, tag)
    os.makedirs(d, exist_ok=True)
    sc.node_tree.nodes["File Output"].base_path = d
    sc.cycles.seed = seed
    sc.frame_set(1)
    sc.render.filepath = os.path.join(d, "composite")
    bpy.ops.render.render(write_still=False)
    out = {}
    for name in ("Image", "Normal", "DiffCol"):
        path = os.path.join(d, "%s0001.exr" % name)
        img = bpy.data.images.load(path)
        w, h = img.size
        a = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(a)
        out[name] = a.reshape(h, w, 4)[::-1].copy()
        bpy.data.images.remove(img)
    return out


# ---- files ----------------------------------------------------------------------------------

def png_bytes(a, bits):
    """PNG (grey or RGB) with every row Sub-filtered (filter type 1), zlib level 9."""
    if a.ndim == 2:
        a = a[:, :, None]
    h, w, c = a.shape
    mx = (1 << bits) - 1
    q = np.clip(np.rint(a * mx), 0, mx).astype(">u2" if bits == 16 else np.uint8)
    raw = q.reshape(h, w * c).view(np.uint8).reshape(h, -1)
    bpp = c * bits // 8
    filt = raw.copy()
    filt[:, bpp:] = raw[:, bpp:] - raw[:, :-bpp]
    rows = np.concatenate([np.ones((h, 1), np.uint8), filt], axis=1).tobytes()

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bits, {1: 0, 3: 2}[c], 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b""))


def write_png(path, a, bits=16):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(png_bytes(a, bits))


def write_jpeg(sc, path, lin):
    """8-bit sRGB JPEG through Blender's colour management (view transform Standard, no
    dither), as a camera delivers it."""
    h, w, _ = lin.shape
    img = bpy.data.images.new("jpeg", w, h, alpha=True, float_buffer=True)
    rgba = np.concatenate([lin, np.ones((h, w, 1), np.float32)], axis=2)[::-1]
    img.pixels.foreach_set(rgba.astype(np.float32).ravel())
    sc.render.image_settings.file_format = "JPEG"
    sc.render.image_settings.quality = 92
    sc.render.image_settings.color_mode = "RGB"
    img.save_render(path, scene=sc)
    bpy.data.images.remove(img)


# ---- scenes ---------------------------------------------------------------------------------

SCENES = {
    "plain-plaid": {
        "stresses": "a plain weave whose colour repeat (a 12-thread plaid) is six times the weave's",
        "fabric": "plain-plaid", "pitch_mm": 1.0, "seed": 11,
        "spec": {"Specular": 0.25, "Roughness": 0.75},
        "repeat_mm": [12.0, 12.0],
    },
    "twill-stripe": {
        "stresses": "a 2/2 twill with sheen (a cloth's grazing lobe) and a 10-thread warp stripe longer "
                    "than the twill's 4-thread repeat: the tile must hold 20 x 4 threads",
        "fabric": "twill-stripe", "pitch_mm": 0.8, "seed": 53,
        "spec": {"Specular": 0.3, "Roughness": 0.6}, "sheen": {"sigma": 0.35, "weight": 0.25},
        "repeat_mm": [16.0, 3.2],
    },
    "burlap-holes": {
        "stresses": "open holes: a perforated weave 10 mm over its backdrop (alpha, shadows on the card)",
        "fabric": "burlap", "pitch_mm": 1.6, "seed": 23, "holes": True, "gap_mm": 10.0,
        "spec": {"Specular": 0.2, "Roughness": 0.85},
        "repeat_mm": [9.6, 9.6],
    },
    "nonflat-unequal": {
        "stresses": "a swatch that is not flat (a 2.5 mm fold) under lights of unequal power",
        "fabric": "plain", "pitch_mm": 1.0, "seed": 37, "fold": [2.5, -8.0, 5.0],
        "powers": [1.0, 0.62, 1.35, 0.8, 1.18, 0.7], "flatfield": "white-card",
        "spec": {"Specular": 0.25, "Roughness": 0.75},
        "repeat_mm": [2.0, 2.0],
    },
    "jersey-knit": {
        "stresses": "a single jersey knit (V-shaped interlooped stitches, 1.0 mm wales, 0.7 mm courses) with "
                    "course stripes every 8 courses in three colours: a colour lattice whose period is one "
                    "wale in x and 24 courses in y",
        "fabric": "jersey-knit", "pitch_mm": 1.0, "course_mm": 0.7, "seed": 61,
        "spec": {"Specular": 0.25, "Roughness": 0.8},
        "repeat_mm": [1.0, 16.8], "knit_repeat_mm": [1.0, 0.7], "stripe_repeat_mm": [None, 16.8],
    },
    "satin-silk": {
        "stresses": "a 5-harness satin (floats over four wefts along y) with a low-roughness anisotropic "
                    "specular lobe whose tangent runs along the floats: anisotropic highlights",
        "fabric": "satin", "pitch_mm": 0.6, "seed": 71,
        "spec": {"Specular": 0.5, "Roughness": 0.3, "Anisotropic": 0.8, "Anisotropic Rotation": 0.0},
        "tangent": [0.0, 1.0, 0.0], "anisotropy_direction_deg": 90.0,
        "repeat_mm": [3.0, 3.0],
    },
    "two-beads": {
        "stresses": "two chrome beads in view (the reflected rays from both meet at the lamp) under near "
                    "lamps at unequal distances (95-150 mm) and powers: light positions without a given distance",
        "fabric": "plain", "pitch_mm": 1.0, "seed": 83, "beads": [(17.0, 16.0), (17.0, -16.0)],
        "light_d": [95.0, 130.0, 110.0, 150.0, 100.0, 120.0],
        "powers": [1.0, 0.8, 1.15, 0.9, 1.25, 0.75],
        "spec": {"Specular": 0.25, "Roughness": 0.75},
        "repeat_mm": [2.0, 2.0],
    },
    "white-card": {
        "stresses": "a flat white card under nonflat-unequal's lights: the flat field, and a flat truth",
        "fabric": "card", "seed": 37, "powers": [1.0, 0.62, 1.35, 0.8, 1.18, 0.7],
        "spec": {"Specular": 0.1, "Roughness": 0.9},
        "repeat_mm": None,
    },
}


def anisotropy_truth(S):
    """The anisotropic lobe as Cycles 3.4's Principled BSDF sets it up: GGX alphas roughness^2
    over and times sqrt(1 - 0.9 anisotropic) along and across the tangent."""
    r, an = S["spec"]["Roughness"], S["spec"].get("Anisotropic", 0.0)
    aspect = math.sqrt(1 - 0.9 * an)
    return {"tangent_world": S["tangent"], "rotation": S["spec"].get("Anisotropic Rotation", 0.0),
            "direction_image_deg": S["anisotropy_direction_deg"],
            "direction_note": "the tangent's angle in the image from +x (right) toward +y (up): along the floats",
            "alpha_along_tangent": r * r / aspect, "alpha_across_tangent": r * r * aspect}


def project(focal_px, size, P):
    """Camera-frame point (mm) to pixel (pixel-centre coordinates)."""
    c = (size - 1) * 0.5
    return c + focal_px * P[0] / -P[2], c - focal_px * P[1] / -P[2]


def bead_circle(focal_px, size, C, r):
    """The bead's image circle along the radial direction (the tangent rays' projections)."""
    C = np.asarray(C, float)
    dist = np.linalg.norm(C)
    a = C / dist
    beta = math.asin(r / dist)
    z = np.array([0.0, 0.0, -1.0])
    p = z - a.dot(z) * a
    p = p / np.linalg.norm(p) if np.linalg.norm(p) > 1e-9 else np.array([1.0, 0, 0])
    e1 = math.cos(beta) * a + math.sin(beta) * p
    e2 = math.cos(beta) * a - math.sin(beta) * p
    u1, v1 = project(focal_px, size, e1)
    u2, v2 = project(focal_px, size, e2)
    return [0.5 * (u1 + u2), 0.5 * (v1 + v2), 0.5 * math.hypot(u1 - u2, v1 - v2)]


def main(argv):
    args = {"--size": "384", "--samples": "32"}
    it = iter(argv)
    for a in it:
        if a in ("--scene", "--out", "--size", "--samples"):
            args[a] = next(it, None)
        else:
            raise SystemExit("rig.py: unknown argument '%s'" % a)
    name = args.get("--scene")
    if name not in SCENES:
        raise SystemExit("rig.py: --scene must be one of %s" % ", ".join(SCENES))
    if not args.get("--out"):
        raise SystemExit("rig.py: --out DIR is needed")
    size, samples = int(args["--size"]), int(args["--samples"])
    S = SCENES[name]
    out = os.path.join(args["--out"], name)
    tmp = os.path.join(out, ".exr")
    os.makedirs(os.path.join(out, "frames"), exist_ok=True)
    os.makedirs(os.path.join(out, "truth"), exist_ok=True)

    sc, focal_px = setup(S, size, samples)
    gap = S.get("gap_mm", 0.0)
    zsw = gap + 0.3                      # the swatch's plane (world z, mm)
    card = S["fabric"] == "card"
    objs = []
    if card:
        sw = plane("swatch", -24.5, -24.5, 24.5, 24.5, zsw)
        sw.data.materials.append(new_material("card", lambda nt: principled(
            nt, colour=(0.80, 0.80, 0.78), **S["spec"])))
    else:
        sw = build_swatch(S, zsw, FOV_MM / size / 2.0)
        sw.data.materials.append(new_material("yarn", lambda nt: yarn_shader(nt, S)))
    objs.append(sw)
    # a grey table (the bead, dark with the dark room in it, stands out against it); for
    # perforated fabric a card under the swatch that is the backdrop: black, white or emissive
    table = plane("table", -200, -200, 200, 200, 0.0)
    table.data.materials.append(new_material("table", lambda nt: principled(
        nt, colour=(0.2, 0.2, 0.2), Specular=0.2, Roughness=0.8)))
    hidden = [table]
    if S.get("holes"):
        card_ob = plane("card", -30.0, -30.0, 12.5, 30.0, 0.05)
        card_ob.data.materials.append(new_material("black", lambda nt: principled(
            nt, colour=(0.03, 0.03, 0.03), Specular=0.2, Roughness=0.8)))
        hidden.append(card_ob)
    # the chrome beads, resting on the swatch's plane: one at BEAD_XY, or a scene's "beads"
    bead_cs = [(bx, by, zsw + BEAD_R) for bx, by in S.get("beads", [BEAD_XY])]
    bead_c = bead_cs[0]
    chrome = new_material("chrome", lambda nt: principled(
        nt, colour=(0.9, 0.9, 0.9), Metallic=1.0, Roughness=0.0))
    beads = []
    for bc_w in bead_cs:
        bpy.ops.mesh.primitive_uv_sphere_add(segments=96, ring_count=48, radius=BEAD_R, location=bc_w)
        bead = bpy.context.active_object
        bpy.ops.object.shade_smooth()
        bead.data.materials.append(chrome)
        beads.append(bead)

    centre_w = np.array([0.5 * (SWATCH[0] + SWATCH[2]), 0.5 * (SWATCH[1] + SWATCH[3]), zsw])
    lp = light_positions(S["seed"], centre_w, S.get("light_d"))
    powers = S.get("powers", [1.0] * 6)
    lights = []
    for k, P in enumerate(lp):
        ld = bpy.data.lights.new("light-%d" % k, "POINT")
        ld.energy = 2000.0 * powers[k]
        ld.shadow_soft_size = LIGHT_SIZE
        lo = bpy.data.objects.new("light-%d" % k, ld)
        lo.location = P
        sc.collection.objects.link(lo)
        lights.append(lo)

    exr_out(sc, tmp)
    # one frame per light, that light alone
    lin = []
    for k in range(6):
        for j, lo in enumerate(lights):
            lo.hide_render = j != k
        r = render_passes(sc, tmp, "light-%d" % k, 1000 + k)
        lin.append(r["Image"][:, :, :3])
    # truth: Normal, DiffCol and alpha with everything but the swatch hidden from the camera
    for o in hidden + beads:
        o.visible_camera = False
    sc.render.film_transparent = True
    for lo in lights:
        lo.hide_render = False
    truth = render_passes(sc, tmp, "truth", 7)
    sc.render.film_transparent = False
    for o in hidden + beads:
        o.visible_camera = True
    extra = {}
    if S.get("holes"):
        # over the white card, every light on at 1/6 of its power (as the daemon's backdrop
        # frames), and the backlight panel alone; over the black card the same exposure is the
        # mean of the light frames (light transport is linear), so it is not rendered again
        tmat_white = new_material("white", lambda nt: principled(nt, colour=(0.85, 0.85, 0.85), Specular=0.1, Roughness=0.9))
        card_ob.data.materials[0] = tmat_white
        for j, lo in enumerate(lights):
            lo.data.energy = 2000.0 * powers[j] / 6.0
        extra["backdrop-white"] = render_passes(sc, tmp, "backdrop-white", 2001)["Image"][:, :, :3]
        extra["backdrop-black"] = sum(lin) / 6.0
        def emit(nt):
            e = nt.nodes.new("ShaderNodeEmission")
            e.inputs["Strength"].default_value = 1.0
            e.inputs["Color"].default_value = (1, 1, 1, 1)
            return e
        card_ob.data.materials[0] = new_material("panel", emit)
        for lo in lights:
            lo.hide_render = True
        extra["backlight"] = render_passes(sc, tmp, "backlight", 2002)["Image"][:, :, :3]

    # the swatch region and its mask (the outline projected from its plane, 3 px inside)
    cam = np.array([0.0, 0.0, CAM_H])
    zc = zsw - CAM_H
    u0, v0 = project(focal_px, size, [SWATCH[0], SWATCH[3], zc])
    u1, v1 = project(focal_px, size, [SWATCH[2], SWATCH[1], zc])
    if card:
        u0, v0, u1, v1 = 4.0, 4.0, size - 5.0, size - 5.0
        bc = bead_circle(focal_px, size, np.array(bead_c) - cam, BEAD_R)
        u1 = min(u1, bc[0] - 1.6 * bc[2])
    uu, vv = np.meshgrid(np.arange(size), np.arange(size))
    mask = (uu >= u0 + 3) & (uu <= u1 - 3) & (vv >= v0 + 3) & (vv <= v1 - 3)
    write_png(os.path.join(out, "swatch-mask.png"), mask.astype(float), bits=8)

    # one exposure for every light frame: the swatch's 99.9th percentile at 0.85 of full scale
    stack = np.stack(lin)
    exposure = 0.85 / float(np.percentile(stack[:, mask, :], 99.9))
    frames = []
    for k in range(6):
        f = lin[k] * exposure
        write_png(os.path.join(out, "frames/light-%d.png" % k), f)
        write_jpeg(sc, os.path.join(out, "frames/light-%d.jpg" % k), np.clip(f, 0, 1))
        frames.append({"role": "light", "light": k, "file": "frames/light-%d.png" % k,
                       "also": ["frames/light-%d.jpg" % k]})
    scan = {"format": "swatch-scan/1", "id": "scene-" + name, "color": "linear", "frames": frames,
            "camera": {"focal_px": focal_px}, "mm_per_px": (CAM_H - zsw) / focal_px,
            "mask": "swatch-mask.png", "status": "done", "kind": "scan", "label": name, "rig": "blender-cycles"}
    # no 'sphere' hint: swatch finds the bead itself; its true image circle is in truth.json
    if S.get("holes"):
        for bd in ("black", "white"):
            f = extra["backdrop-" + bd] * exposure
            write_png(os.path.join(out, "frames/backdrop-%s.png" % bd), f)
            write_jpeg(sc, os.path.join(out, "frames/backdrop-%s.jpg" % bd), np.clip(f, 0, 1))
            frames.append({"role": "backdrop", "backdrop": bd, "file": "frames/backdrop-%s.png" % bd,
                           "also": ["frames/backdrop-%s.jpg" % bd]})
        bl_exp = 0.8  # the bare panel at 0.8 of full scale
        write_png(os.path.join(out, "frames/backlight.png"), extra["backlight"] * bl_exp)
        scan["backlight"] = {"file": "frames/backlight.png", "panel": bl_exp,
                             "note": "the emissive backdrop alone, front lights off; not a swatch-scan/1 role"}
        scan["perforated"] = True
    if S.get("flatfield"):
        scan["flatfield"] = "../" + S["flatfield"]
    with open(os.path.join(out, "scan.json"), "w") as f:
        json.dump(scan, f, indent=2)

    # truth maps
    a = np.clip(truth["Image"][:, :, 3], 0, 1)
    safe = np.maximum(a, 1e-6)[..., None]
    n = truth["Normal"][:, :, :3]
    n = n / np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-9)
    n[a < 1e-3] = (0, 0, 1)
    alb = np.where(a[..., None] > 1e-3, truth["DiffCol"][:, :, :3] / safe, 0)
    write_png(os.path.join(out, "truth/normal.png"), (n + 1) / 2)
    write_png(os.path.join(out, "truth/albedo.png"), np.clip(alb, 0, 1))
    write_png(os.path.join(out, "truth/alpha.png"), a)

    C = centre_w - cam
    C[2] = zc + float(np.mean(base_surface(S, np.array([centre_w[0]]), np.array([centre_w[1]]))))
    bc = bead_circle(focal_px, size, np.array(bead_c) - cam, BEAD_R)
    tl = []
    for k, P in enumerate(lp):
        Pc = np.array(P) - cam
        d = Pc - C
        dist = np.linalg.norm(d)
        db = Pc - (np.array(bead_c) - cam)
        tl.append({"index": k, "position_mm": Pc.tolist(), "power_w": 2000.0 * powers[k],
                   "direction": (d / dist).tolist(), "direction_at_bead": (db / np.linalg.norm(db)).tolist(),
                   "distance_mm": dist, "irradiance_at_centre": 2000.0 * powers[k] / dist ** 2})
    mean_e = np.mean([l["irradiance_at_centre"] for l in tl])
    for l in tl:
        l["relative_irradiance"] = l["irradiance_at_centre"] / mean_e
    rep = S.get("repeat_mm")
    truth_j = {
        "scene": name, "stresses": S["stresses"], "blender": bpy.app.version_string,
        "frame": "camera: x right, y up, z toward the camera; mm; the camera at the origin looking down -z",
        "size": [size, size], "samples": samples, "focal_px": focal_px, "camera_height_mm": CAM_H,
        "mm_per_px": (CAM_H - zsw) / focal_px, "exposure": exposure,
        "swatch_plane_z_mm": zc, "swatch_centre_mm": C.tolist(),
        "swatch_rect_px": [u0, v0, u1, v1], "gap_to_backdrop_mm": gap if S.get("holes") else None,
        "lights": tl, "light_radius_mm": LIGHT_SIZE,
        "bead": {"center_mm": (np.array(bead_c) - cam).tolist(), "radius_mm": BEAD_R, "center": bc[:2],
                 "radius": bc[2], "material": "Principled, metallic 1, roughness 0, base 0.9"},
        **({"beads": [{"center_mm": (np.array(b) - cam).tolist(), "radius_mm": BEAD_R,
                       "center": bead_circle(focal_px, size, np.array(b) - cam, BEAD_R)[:2],
                       "radius": bead_circle(focal_px, size, np.array(b) - cam, BEAD_R)[2]} for b in bead_cs]}
           if len(bead_cs) > 1 else {}),
        "material": {"bsdf": "Principled", **S["spec"],
                     **({"sheen": "Velvet BSDF added: sigma %g, colour %g" % (S["sheen"]["sigma"], S["sheen"]["weight"])}
                        if S.get("sheen") else {})},
        "fabric": S["fabric"], "pitch_mm": S.get("pitch_mm"), "fold": S.get("fold"),
        **({"course_mm": S["course_mm"], "knit_repeat_mm": S["knit_repeat_mm"],
            "stripe_repeat_mm": S["stripe_repeat_mm"]} if S.get("knit_repeat_mm") else {}),
        **({"anisotropy": anisotropy_truth(S)} if S.get("tangent") else {}),
        "repeat_mm": rep, "repeat_px": None if rep is None else [r / ((CAM_H - zsw) / focal_px) for r in rep],
        "maps": {"normal": "truth/normal.png: (n + 1) / 2, camera frame, from Cycles' Normal pass",
                 "albedo": "truth/albedo.png: linear (not sRGB), from Cycles' DiffCol pass over alpha",
                 "alpha": "truth/alpha.png: linear, the swatch's coverage (all else hidden from the camera)"},
    }
    with open(os.path.join(out, "truth/truth.json"), "w") as f:
        json.dump(truth_j, f, indent=2)
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)
    print("rig.py: wrote %s (exposure %.4g)" % (out, exposure))


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
