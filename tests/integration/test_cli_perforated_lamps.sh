#!/bin/sh
# test_cli_perforated_lamps.sh: a perforated swatch's lamps are placed from its yarns' shading
# (the rendered burlap-holes: a jute weave 10 mm over its black card, one bead, no distance
# and no white card). `swatch calibrate` places them as points ("yarns", the model note saying
# why); `swatch solve` without a calib.json places them so too and keeps the matte it made for
# it, which is to the byte the matte a `swatch solve --calib` makes in its finish (and
# material.json's "alpha" the same), and says so in material.json.
set -u
B="$SWATCH_BUILD/swatch"
S="${SWATCH_SRC:-.}"
T="$SWATCH_TMP/cli-perforated-lamps"
rm -rf "$T"; mkdir -p "$T"
fail() { echo "FAIL: $*"; exit 1; }
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import json' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3"; exit 77; }
n=0

cp -r "$S/tests/scenes/burlap-holes" "$T/own" || fail "copy the scene"
cp -r "$S/tests/scenes/burlap-holes" "$T/calib" || fail "copy the scene"
"$B" calibrate "$T/calib" >"$T/calibrate.out" 2>&1 || fail "calibrate: $(cat "$T/calibrate.out")"
grep -q "positions from yarns, powers from yarns" "$T/calibrate.out" ||
	fail "calibrate must place the lamps from the yarns: $(cat "$T/calibrate.out")"
grep -q "^note: point lights; a perforated swatch: its yarns' shading read" "$T/calibrate.out" ||
	fail "calibrate must say why: $(cat "$T/calibrate.out")"
n=$((n + 1))
"$B" solve "$T/calib" --calib "$T/calib/calib.json" --no-preview -q >"$T/solve-calib.out" 2>&1 ||
	fail "solve --calib: $(cat "$T/solve-calib.out")"
rm "$T/calib/calib.json"
"$B" solve "$T/own" --no-preview -q >"$T/solve-own.out" 2>&1 || fail "solve: $(cat "$T/solve-own.out")"
[ ! -f "$T/own/calib.json" ] || fail "the scene must not bring a calib.json"
cmp "$T/own/material/alpha.png" "$T/calib/material/alpha.png" ||
	fail "the matte kept from placing the lamps differs from the one the finish makes"
n=$((n + 1))
"$PY" - "$T/own/material/material.json" "$T/calib/material/material.json" <<'PY' || fail "material.json"
import json, sys
own = json.load(open(sys.argv[1])); cal = json.load(open(sys.argv[2]))
for m in (own, cal):
    assert m["light_model"] == "point", m.get("light_model_note")
    assert m["light_positions_from"] == "yarns", m["light_positions_from"]
    assert m["light_powers_from"] == "yarns", m["light_powers_from"]
    assert "yarns' shading" in m["light_model_note"], m["light_model_note"]
assert own["lights_from"] == "sphere", own["lights_from"]
assert cal["lights_from"].startswith("calib.json"), cal["lights_from"]
assert own["alpha"] == cal["alpha"], (own["alpha"], cal["alpha"])
# the finish made no second matte: its time is the fill's
assert own["finish"]["timings"]["matte_s"] < cal["finish"]["timings"]["matte_s"], (
    own["finish"]["timings"], cal["finish"]["timings"])
PY
n=$((n + 1))
echo "$n passed, 0 failed"
