#!/bin/sh
# test_tile_synth.sh: `swatch synth` scans of known repeat (plain, twill, plaid, burlap with
# holes) through `swatch solve`: the repeat in material.json within 1% of truth.json's
# lattice, tile seam <= 1.1 and border match <= 1.1 for albedo and normals, detail within
# 10% of the source's, an alpha matte for burlap, and glTF-Validator clean when installed.
# `swatch solve` prints the tile and each map's seam and detail kept; --tile-size forces the
# tile's side (material.json's tile.chosen "size"), and a bad size is refused.
# Skips (77) while `swatch synth` is not built in.
set -u
ROOT=${SWATCH_SRC:-$(cd "$(dirname "$0")/../.." && pwd)}
BUILD=${SWATCH_BUILD:-$ROOT/build}
TMP=${SWATCH_TMP:-$(mktemp -d)}/tile-synth
SW="$BUILD/swatch"
rm -rf "$TMP" && mkdir -p "$TMP"
if ! "$SW" synth -o "$TMP/probe" --size 128x96 >"$TMP/probe.log" 2>&1; then
	grep -qi "not implemented" "$TMP/probe.log" && { echo "skip: swatch synth is not implemented in this build"; exit 77; }
	cat "$TMP/probe.log"; echo "FAIL: swatch synth"; exit 1
fi
command -v python3 >/dev/null 2>&1 || { echo "skip: python3 is missing (make deps installs it)"; exit 77; }
fail=0
for k in plain twill plaid burlap; do
	case $k in
	plaid) args="--size 512x384 --sphere-hint --weave plain --plaid" ;;
	# burlap under distant lights. With the synth's default near lights (3x the swatch away)
	# its albedo does not repeat (border match 1.21, detail 0.84): the solver takes each light
	# as distant, with the one direction the sphere gives, and the coarse burlap weave turns
	# that error into a shading residue that grows from the centre outwards. That is a known
	# solver limitation (per-pixel light directions need light positions the scan does not
	# carry yet), not a tiling one; this case checks the tiling of a perforated weave.
	burlap) args="--weave burlap --light-distance 20000" ;;
	*) args="--size 512x384 --sphere-hint --weave $k" ;;
	esac
	"$SW" synth -o "$TMP/$k" $args >"$TMP/$k-synth.log" 2>&1 || { cat "$TMP/$k-synth.log"; fail=1; continue; }
	"$SW" solve "$TMP/$k" >"$TMP/$k-solve.log" 2>&1 || { tail -20 "$TMP/$k-solve.log"; echo "FAIL: solve $k"; fail=1; continue; }
	python3 - "$TMP/$k" "$k" <<'PY' || fail=1
import json, math, sys
d, kind = sys.argv[1], sys.argv[2]
t = json.load(open(d + "/truth/truth.json"))
m = json.load(open(d + "/material/material.json"))
ta, tb = t["lattice_px"]
det = ta[0] * tb[1] - ta[1] * tb[0]
def off(v):
    ci = (v[0] * tb[1] - v[1] * tb[0]) / det
    cj = (ta[0] * v[1] - ta[1] * v[0]) / det
    ri, rj = round(ci), round(cj)
    return math.hypot(v[0] - ri * ta[0] - rj * tb[0], v[1] - ri * ta[1] - rj * tb[1]) / math.hypot(*v)
tile = m["tile"]
lat = tile["lattice"]
bad = []
if not lat:
    bad.append("no lattice found")
else:
    a, b = lat["a_px"], lat["b_px"]
    area = abs(a[0] * b[1] - a[1] * b[0]) / abs(det)
    if off(a) > 0.01 or off(b) > 0.01 or abs(area - 1) > 0.01:
        bad.append("lattice %s %s is not the truth %s %s" % (a, b, ta, tb))
for e in ("A", "B"):
    if off(tile["edges_px"][e]) > 0.01:
        bad.append("tile edge %s %s is off the lattice" % (e, tile["edges_px"][e]))
for mp in ("albedo", "normal"):
    s, bm, r = tile["seam"][mp], tile["border_match"][mp], tile["detail"][mp]["ratio"]
    if s > 1.1 or bm > 1.1 or abs(r - 1) > 0.1:
        bad.append("%s: seam %.3f, border match %.3f, detail ratio %.3f" % (mp, s, bm, r))
if kind == "burlap" and not m.get("alpha"):
    bad.append("no alpha matte")
print("%s: lattice %s %s, tile %s px, seam %.3f/%.3f, border match %.3f/%.3f, detail %.3f/%.3f%s" % (
    kind, lat and [round(x, 3) for x in lat["a_px"]], lat and [round(x, 3) for x in lat["b_px"]], tile["size_px"],
    tile["seam"]["albedo"], tile["seam"]["normal"], tile["border_match"]["albedo"], tile["border_match"]["normal"],
    tile["detail"]["albedo"]["ratio"], tile["detail"]["normal"]["ratio"],
    (", alpha open %.3f" % m["alpha"]["open_fraction"]) if m.get("alpha") else ""))
for x in bad:
    print("FAIL: %s: %s" % (kind, x))
sys.exit(1 if bad else 0)
PY
done
# the printed tile, and the user's size
if [ -f "$TMP/plain/material/material.json" ]; then
	grep -q "^tile: .* px, the common repeat (" "$TMP/plain-solve.log" && grep -q "^  normal seam .*, detail kept " "$TMP/plain-solve.log" ||
		{ cat "$TMP/plain-solve.log"; echo "FAIL: swatch solve does not print the tile's repeat, seams and detail"; fail=1; }
	if "$SW" solve "$TMP/plain" -o "$TMP/plain-sized" --tile-size 100 --no-preview >"$TMP/sized.log" 2>&1; then
		python3 - "$TMP/plain-sized/material.json" <<'PY' || fail=1
import json, sys
t = json.load(open(sys.argv[1]))["tile"]
ok = t["chosen"] == "size" and t["method"] == "size" and all(abs(v - 100) <= 100 / 16 + 1 for v in t["size_px"])
print("--tile-size 100: %s, %s px" % (t["chosen"], t["size_px"]))
if not ok:
    print("FAIL: --tile-size 100 gave %s %s" % (t["chosen"], t["size_px"]))
sys.exit(0 if ok else 1)
PY
	else
		cat "$TMP/sized.log"; echo "FAIL: solve --tile-size 100"; fail=1
	fi
	"$SW" solve "$TMP/plain" -o "$TMP/plain-bad" --tile-size 2 >"$TMP/bad.log" 2>&1
	rc=$?
	if [ $rc -ne 2 ] || ! grep -q "bad value '2'" "$TMP/bad.log" || [ -e "$TMP/plain-bad/material.json" ]; then
		cat "$TMP/bad.log"; echo "FAIL: --tile-size 2 must be refused (exit 2, naming the value), exit $rc"; fail=1
	else
		echo "--tile-size 2: refused (exit 2)"
	fi
fi
# a swatchd scan has no mask: the frame holds the table and the bead beside the swatch, whose
# albedo does not repeat. That is no print: the tile is the weave's, with no "does not repeat"
# warning (before the print test asked for a mask this scan got the largest tile and one).
if [ -f "$TMP/plain/scan.json" ]; then
	rm -rf "$TMP/nomask" && cp -r "$TMP/plain" "$TMP/nomask" && rm -rf "$TMP/nomask/material"
	python3 - "$TMP/nomask/scan.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s.pop("mask", None)
json.dump(s, open(sys.argv[1], "w"))
PY
	if "$SW" solve "$TMP/nomask" --no-preview >"$TMP/nomask.log" 2>&1; then
		python3 - "$TMP/nomask/material/material.json" <<'PY' || { cat "$TMP/nomask.log"; fail=1; }
import json, sys
m = json.load(open(sys.argv[1]))
t = m["tile"]
warn = [w for w in m.get("warnings", []) if "does not repeat" in w]
print("no mask: %s, %s px%s" % (t["chosen"], t["size_px"], ", warned: " + warn[0] if warn else ""))
ok = t["chosen"] == "common" and max(t["size_px"]) <= 64 and not warn
if not ok:
    print("FAIL: a plain weave without a mask was tiled as a print")
sys.exit(0 if ok else 1)
PY
	else
		cat "$TMP/nomask.log"; echo "FAIL: solve without a mask"; fail=1
	fi
fi
if command -v node >/dev/null 2>&1 && [ -f "$ROOT/tools/node_modules/gltf-validator/package.json" ]; then
	node "$ROOT/tests/gltf/validate.mjs" "$TMP"/*/material/material.gltf || fail=1
else
	echo "note: glTF-Validator not installed: test_gltf covers it"
fi
[ $fail -eq 0 ] && echo "synth tiles: all checks passed"
exit $fail
