#!/bin/sh
# test_check_synth.sh: `swatch check` on a `swatch synth` Lambertian scan with distant lights,
# the lights given as a calib.json made from the synth's truth: every light predicted at high
# PSNR, none flagged. The same scan with light 2's frame replaced by light 4's: light 2 is
# flagged, alone, and the text says what was measured, the worst light, the re-check without
# it and what a flag means. (With the solver's own sphere calibration the check's median is
# printed, not asserted: that judges the calibration, not the check.)
set -eu
SW="$SWATCH_BUILD/swatch"
T="$SWATCH_TMP/check-synth"
rm -rf "$T"; mkdir -p "$T"
PY=""
for p in python3 /usr/bin/python3; do
	if "$p" -c 'import json' 2>/dev/null; then PY=$p; break; fi
done
[ -n "$PY" ] || { echo "skip: no python3"; exit 77; }

"$SW" synth -o "$T/scan" --size 384x256 --light-distance 100000 >/dev/null
"$PY" - "$T/scan/truth/lights.json" "$T/truth-calib.json" <<'PY'
import json, sys
t = json.load(open(sys.argv[1]))
c = {"format": "swatch-calib/1",
     "lights": [{"index": l["index"], "direction": l["direction"], "intensity": 1.0} for l in t["lights"]]}
json.dump(c, open(sys.argv[2], "w"))
PY
"$SW" check "$T/scan" --calib "$T/truth-calib.json" -o "$T/good" >"$T/good.out"
grep -qF "No light flagged" "$T/good.out" || { echo "FAIL: the good scan's text: $(cat "$T/good.out")"; exit 1; }
"$PY" - "$T/good/check.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
ls = j["lights"]
assert len(ls) == 6, ls
for l in ls:
    assert l["psnr"] > 40, l
    assert not l["flagged"], l
assert j["ok"] is True
print("synth scan, truth lights: psnr", ", ".join("%.1f" % l["psnr"] for l in ls))
PY
test -s "$T/good/check.png"

cp -r "$T/scan" "$T/swapped"
cp "$T/swapped/frames/light-4.png" "$T/swapped/frames/light-2.png"
"$SW" check "$T/swapped" --calib "$T/truth-calib.json" -o "$T/bad" >"$T/bad.out"
cat "$T/bad.out"
# the text says what was measured, which light is worst, why it is left out of the re-check
# and what its flag means
for want in "Leave-one-light-out relighting check" "solved from the other 5 lights" \
	"predicted from them (Lambert)" "PSNR = -20 log10(RMS error / full scale), higher is better" \
	"light  2  rmse" "FLAGGED" "the worst is light 2" "spoils every other light's solve" \
	"predicted" "again without light 2 (from 4 lights)" "more than 6.0 dB below that" \
	"1 flagged: light 2" "the frame is another light's"; do
	grep -qF -- "$want" "$T/bad.out" || { echo "FAIL: swatch check's text lacks '$want'"; exit 1; }
done
"$PY" - "$T/bad/check.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
flagged = [l["index"] for l in j["lights"] if l["flagged"]]
assert flagged == [2], j["lights"]
assert j["flagged"] == [2] and j["ok"] is False
print("light 2 swapped for light 4: psnr", ", ".join("%.1f" % l["psnr"] for l in j["lights"]),
      "; flagged", flagged, "; re-check median without it %.1f dB" % j["recheck"]["median_psnr"])
PY

# the solver's own calibration (the chrome sphere): reported, not asserted
if "$SW" check "$T/scan" -o "$T/sphere" -q 2>"$T/sphere.err"; then
	"$PY" -c 'import json,sys; j=json.load(open(sys.argv[1])); print("with the sphere calibration: median %.1f dB, flagged %s" % (j["median_psnr"], j["flagged"]))' "$T/sphere/check.json"
else
	echo "note: the check with the sphere calibration failed: $(cat "$T/sphere.err")"
fi
echo ok
