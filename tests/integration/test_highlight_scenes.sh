#!/bin/sh
# test_highlight_scenes.sh: highlight rejection and the lobe fit on the committed Blender
# Cycles renders (tests/scenes/, docs/ACCURACY.md), with the true directions at the bead:
#   - matte scenes keep their normals: on plain-plaid and white-card the normals with
#     highlight rejection are within 0.1 degree (mean, over the mask) of those without;
#   - white-card (flat, Lambertian): swatch solve --lobe finds no lobe, and says why;
#   - satin-silk (a satin's anisotropic highlights): rejection brings the normals' mean error
#     against the renderer's truth down by at least 5 degrees (14.2 -> 5.5 when written; 1.1
#     since its normals come from the colour's part orthogonal to white, solve/specfree.h);
#   - that solve from the colour runs on the satin (shiny) and not on the two matte scenes.
set -u
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import numpy' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3 with numpy (python3-numpy)"; exit 77; }
SW="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/highlight-scenes"
rm -rf "$T"
mkdir -p "$T"
fail=0
for s in plain-plaid white-card satin-silk; do
	cp -r "$SWATCH_SRC/tests/scenes/$s" "$T/$s"
	"$PY" - "$SWATCH_SRC/tests/tools" "$T/$s" <<'PY' || exit 1
import json, sys
sys.path.insert(0, sys.argv[1])
import accuracy
d = sys.argv[2]
accuracy.calib_from_truth(json.load(open(d + "/truth/truth.json")), d + "/calib.json")
PY
	"$SW" solve "$T/$s" --calib "$T/$s/calib.json" --no-preview --no-tile -q -o "$T/$s/with" || { echo "FAIL: solve $s"; exit 1; }
	"$SW" solve "$T/$s" --calib "$T/$s/calib.json" --no-preview --no-tile --no-highlights -q -o "$T/$s/without" ||
		{ echo "FAIL: solve $s --no-highlights"; exit 1; }
done
"$SW" solve "$T/white-card" --calib "$T/white-card/calib.json" --no-preview --no-tile --lobe -q -o "$T/white-card/lobe" ||
	{ echo "FAIL: solve white-card --lobe"; exit 1; }
"$PY" - "$SWATCH_SRC/tests/tools" "$T" <<'PY' || fail=1
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import accuracy as A
T = sys.argv[2]
bad = 0
def load(d, sub):
    scan = json.load(open(d + "/scan.json"))
    mask = A.read_png(d + "/" + scan["mask"])[..., 0] > 0.5
    full = mask & (A.read_png(d + "/truth/alpha.png")[..., 0] > 0.99)
    return full, A.read_png(d + "/" + sub + "/normal.png") * 2 - 1
for s in ("plain-plaid", "white-card"):
    d = T + "/" + s
    full, nw = load(d, "with")
    _, no = load(d, "without")
    moved = float(A.angles_deg(nw, no)[full].mean())
    hl = json.load(open(d + "/with/material.json"))["highlights"]
    print("%s: %d of %d pixels lost a sample; normals moved %.3f deg mean (at most 0.1)" %
          (s, hl["pixels_rejected"], hl["pixels_tested"], moved))
    if not moved <= 0.1:
        print("FAIL: %s's normals moved %.3f deg with highlight rejection" % (s, moved)); bad = 1
    sf = hl["specular_free"]
    print("%s: white share %.4f, specular-free solve %s" % (s, sf["white_share"], "applied" if sf["applied"] else "not applied"))
    if sf["applied"]:
        print("FAIL: the matte %s was taken for shiny" % s); bad = 1
r = json.load(open(T + "/white-card/lobe/material.json"))["reflectance"]
print("white-card --lobe: found %s: %s" % (r["found"], r["note"]))
if r["found"] or r["specular"] != 0 or "flat" not in r["note"]:
    print("FAIL: a lobe found on the flat white card"); bad = 1
d = T + "/satin-silk"
full, nw = load(d, "with")
_, no = load(d, "without")
tn = A.read_png(d + "/truth/normal.png") * 2 - 1
e1, e0 = float(A.angles_deg(nw, tn)[full].mean()), float(A.angles_deg(no, tn)[full].mean())
print("satin-silk: normals %.2f deg mean against the truth without rejection, %.2f with" % (e0, e1))
sf = json.load(open(d + "/with/material.json"))["highlights"]["specular_free"]
print("satin-silk: white share %.4f, %d pixels solved from their colour" % (sf["white_share"], sf["pixels"]))
if not sf["applied"] or sf["pixels"] <= 0:
    print("FAIL: satin-silk was not solved from its colour"); bad = 1
if not e1 <= e0 - 5:
    print("FAIL: satin-silk's normals did not gain 5 degrees from highlight rejection"); bad = 1
sys.exit(bad)
PY
[ "$fail" = 0 ] && echo "ok"
exit "$fail"
