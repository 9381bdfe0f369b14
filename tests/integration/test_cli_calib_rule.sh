#!/bin/sh
# test_cli_calib_rule.sh: the README's sequence `swatch calibrate DIR; swatch solve DIR` solves
# with the calib.json calibrate just wrote (material.json's lights_from and light directions
# are that file's, and the solve says so on stderr); a DIR/calib.json edited by hand is what
# the solve uses; one with another light count is not used, the solve says why and uses the
# sphere; --calib wins over DIR/calib.json; `swatch check` follows the same rule.
set -u
B="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/cli-calib-rule"
rm -rf "$T"; mkdir -p "$T"
fail() { echo "FAIL: $*"; exit 1; }
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import json' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3"; exit 77; }

"$B" synth -o "$T/scan" --size 384x256 >/dev/null || fail "synth"
"$B" calibrate "$T/scan" -q || fail "calibrate"
[ -f "$T/scan/calib.json" ] || fail "calibrate did not write SCANDIR/calib.json"
# light 0 nudged by hand: only a solve that reads this file reports this direction (the file
# made distant: with point lights a light's direction follows from its position)
"$PY" - "$T/scan/calib.json" <<'PY' || fail "edit calib.json"
import json, math, sys
c = json.load(open(sys.argv[1]))
assert c["model"] == "point", c.get("model_note")
d = [0.30, 0.40, math.sqrt(1 - 0.30 ** 2 - 0.40 ** 2)]
c["lights"][0]["direction"] = d
c["model"] = "distant"
json.dump(c, open(sys.argv[1], "w"))
PY
"$B" solve "$T/scan" --no-preview --no-tile >"$T/solve.out" 2>"$T/solve.err" || fail "solve: $(cat "$T/solve.err")"
cat "$T/solve.err"
grep -q "light directions from calib.json $T/scan/calib.json" "$T/solve.err" ||
	fail "the solve must say on stderr it used $T/scan/calib.json: $(cat "$T/solve.err")"
grep -q "light 0: \[0.3000, 0.4000, 0.8660\]" "$T/solve.err" || fail "stderr must list the directions used"
"$PY" - "$T/scan/material/material.json" "$T/scan/calib.json" <<'PY' || fail "material.json's lights are not calib.json's"
import json, sys
m = json.load(open(sys.argv[1])); c = json.load(open(sys.argv[2]))
assert m["lights_from"] == "calib.json " + sys.argv[2], m["lights_from"]
for a, b in zip(m["lights"], c["lights"]):
    assert max(abs(x - y) for x, y in zip(a["direction"], b["direction"])) < 1e-6, (a, b)
PY

# --calib names another file: that one wins over DIR/calib.json
"$B" synth -o "$T/other" --size 384x256 >/dev/null || fail "synth other"
"$B" calibrate "$T/other" -o "$T/other-calib.json" -q || fail "calibrate other"
"$B" solve "$T/scan" -o "$T/mat2" --calib "$T/other-calib.json" --no-preview --no-tile >/dev/null 2>"$T/solve2.err" ||
	fail "solve --calib"
grep -q "light directions from calib.json $T/other-calib.json" "$T/solve2.err" || fail "--calib must win: $(cat "$T/solve2.err")"

# a calib.json with another light count in DIR: not used, said why, the sphere instead
"$B" synth -o "$T/five" --size 384x256 --lights 5 >/dev/null || fail "synth 5 lights"
"$B" calibrate "$T/five" -q || fail "calibrate five"
cp "$T/five/calib.json" "$T/scan/calib.json"
"$B" solve "$T/scan" --no-preview --no-tile >"$T/solve3.out" 2>"$T/solve3.err" || fail "solve with a 5-light calib.json: $(cat "$T/solve3.err")"
cat "$T/solve3.out"
grep -q "light directions from sphere" "$T/solve3.err" || fail "a 5-light calib.json must fall back to the sphere: $(cat "$T/solve3.err")"
grep -q "calib.json not used: it has 5 lights but the scan has 6" "$T/solve3.out" ||
	fail "the solve must say why DIR/calib.json was not used: $(cat "$T/solve3.out")"
grep -q "has 5 lights but the scan has 6" "$T/scan/material/material.json" || fail "material.json's warnings must say it"

# swatch check follows the same rule
cp "$T/other-calib.json" "$T/scan/calib.json"
"$B" check "$T/scan" -q || fail "check"
grep -q "\"lights_from\": \"calib.json $T/scan/calib.json\"" "$T/scan/check/check.json" ||
	fail "check must use SCANDIR/calib.json: $(grep lights_from "$T/scan/check/check.json")"
echo ok
