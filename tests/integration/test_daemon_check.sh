#!/bin/sh
# scan.check_relight: a daemon scan's solve ends with the leave-one-light-out relighting check
# (as `swatch check` makes it) in the scan's check folder, its figures in material.json's
# "check" and its time in "timings", and the results page shows each light's figure and the
# contact sheet, with no "no check yet" line; the same scan with the key off (the default)
# makes no check and the page says how to make one. A check that cannot run (lights with no
# frames to check: fewer than 4) is a warning in material.json, not a failed scan.
# Those scans are swatch synth's, made by the model the solver inverts; the check's figures
# are also judged on a Blender Cycles render (tests/scenes/plain-plaid, replayed on the mock
# rig, frame checks, solve and check on): the daemon's check must be `swatch check`'s of the
# same folder, and the frames the daemon stored, checked inside the renderer's swatch outline
# (the scene's swatch-mask.png), must earn the scene's leave-one-out PSNR bounds
# (tests/scenes/bounds.json, the accuracy set: median and worst). The daemon's own figures
# are judged against those bounds too: a daemon scan has no mask, so its check compares the
# frames where the swatch's relief says the swatch is (check.json's compared.swatch_region),
# not over the table, the bead and the shadows beside it.
. "$(dirname "$0")/lib.sh"

"$B/swatch" synth -o "$T/replay" --size 384x256 >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; exit 1; }
start_daemon -o scan.solve=true -o solve.threads=2 -o scan.check_relight=true
out=$($CTL --json scan --wait)
rc=$?
last=$(echo "$out" | tail -n 1)
check "check_relight on: the scan exits 0" [ $rc -eq 0 ]
dir=$(echo "$last" | sed -n 's/.*"dir":"\([^"]*\)".*/\1/p')
mat=$(echo "$last" | sed -n 's/.*"material":"\([^"]*\)".*/\1/p')
check "the check's files in the scan's check folder" sh -c "[ -s '$dir/check/check.json' ] && [ -s '$dir/check/check.png' ]"
check "material.json: the check's figures, one per light in check.json, its time" python3 - "$mat/material.json" "$dir/check/check.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
c = json.load(open(sys.argv[2]))
mc = m["check"]
print("  check: median %.2f dB, lowest %.2f dB, %.1f s (the solve's total %.1f s)" %
      (mc["median_psnr"], mc["min_psnr"], m["timings"]["check"], m["timings"]["total"]))
assert mc["dir"] == "../check" and abs(mc["median_psnr"] - c["median_psnr"]) < 1e-6, mc
assert mc["median_psnr"] > 30 and isinstance(mc["flagged"], list) and mc["ok"] == (not mc["flagged"]), mc
assert len(c["lights"]) == 6 and m["timings"]["check"] > 0
PY
P=$mat/index.html
check "the page: a row per light, the contact sheet, no 'no check yet'" python3 - "$P" <<'PY'
import re, sys
html = open(sys.argv[1]).read()
table = re.search(r'<table id="check-lights">(.*?)</table>', html, re.S)
assert table and len(re.findall(r"<tr[^>]*><td>\d+</td><td>[0-9.]+ dB</td>", table.group(1))) == 6, "rows"
assert 'id="check-sheet"' in html and 'id="check-none"' not in html
PY
stop_daemon

start_daemon -o scan.solve=true -o solve.threads=2
out=$($CTL --json scan --wait)
rc=$?
last=$(echo "$out" | tail -n 1)
dir=$(echo "$last" | sed -n 's/.*"dir":"\([^"]*\)".*/\1/p')
mat=$(echo "$last" | sed -n 's/.*"material":"\([^"]*\)".*/\1/p')
check "check_relight off (the default): the scan exits 0, no check made" sh -c "[ $rc -eq 0 ] && [ ! -e '$dir/check' ] && ! grep -q '\"check\"' '$mat/material.json'"
check "the page says how to make one, naming the key" sh -c "grep -q 'id=\"check-none\"' '$mat/index.html' && grep -q 'scan.check_relight = true' '$mat/index.html'"
stop_daemon

# the rendered plain-plaid (Blender Cycles, the renderer's truth beside it)
SCENE=plain-plaid
rm -rf "$T/replay"
cp -r "$S/tests/scenes/$SCENE" "$T/replay"
start_daemon -o scan.solve=true -o solve.threads=2 -o scan.check_relight=true
out=$($CTL --json scan --label "$SCENE" --wait)
rc=$?
last=$(echo "$out" | tail -n 1)
dir=$(echo "$last" | sed -n 's/.*"dir":"\([^"]*\)".*/\1/p')
mat=$(echo "$last" | sed -n 's/.*"material":"\([^"]*\)".*/\1/p')
stop_daemon
check "$SCENE: the scan exits 0, the check made" sh -c "[ $rc -eq 0 ] && [ -s '$dir/check/check.json' ]"
# bound NAME: the scene's bound for the figure NAME (a number, or {"bound": B, ...})
bound() {
	python3 -c 'import json, sys
b = json.load(open(sys.argv[1]))["accuracy"][sys.argv[2]][sys.argv[3]]
print(b["bound"] if isinstance(b, dict) else b)' "$S/tests/scenes/bounds.json" "$SCENE" "$1"
}
med_bound=$(bound loo_psnr_median_db) && worst_bound=$(bound loo_psnr_worst_db) || { echo "FAIL - $SCENE's bounds"; exit 1; }
# earns CHECK.JSON: its median and worst PSNR at or above the scene's bounds
earns() {
	python3 - "$1" "$med_bound" "$worst_bound" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
mb, wb = float(sys.argv[2]), float(sys.argv[3])
ps = [l["psnr"] for l in c["lights"]]
print("  %s: median %.2f dB (bound %.1f), worst %.2f dB (bound %.1f), mask %s" %
      (sys.argv[1], c["median_psnr"], mb, c["min_psnr"], wb, c["compared"]["mask"]))
assert len(ps) == 6 and abs(min(ps) - c["min_psnr"]) < 1e-6
sys.exit(0 if c["median_psnr"] >= mb and c["min_psnr"] >= wb else 1)
PY
}
# the offline check of the daemon's folder, as it is (no mask) and inside the scene's mask
cp -r "$dir" "$T/offline"
rm -rf "$T/offline/check"
check "$SCENE: swatch check of the daemon's folder runs" "$B/swatch" check "$T/offline" -o "$T/offline/check" -q
check "$SCENE: the daemon's check figures are swatch check's" python3 - "$dir/check/check.json" "$T/offline/check/check.json" "$mat/material.json" <<'PY'
import json, sys
d, o, m = (json.load(open(p)) for p in sys.argv[1:4])
assert [l["psnr"] for l in d["lights"]] == [l["psnr"] for l in o["lights"]], (d["lights"], o["lights"])
assert d["flagged"] == o["flagged"] and d["compared"] == o["compared"]
assert abs(m["check"]["median_psnr"] - d["median_psnr"]) < 1e-6 and m["check"]["flagged"] == d["flagged"]
PY
cp "$S/tests/scenes/$SCENE/swatch-mask.png" "$T/offline/"
python3 -c 'import json, sys
p = sys.argv[1]; s = json.load(open(p)); s["mask"] = "swatch-mask.png"; json.dump(s, open(p, "w"))' "$T/offline/scan.json"
rm -rf "$T/offline/check-mask"
check "$SCENE: swatch check of the daemon's folder with the scene's mask runs" "$B/swatch" check "$T/offline" -o "$T/offline/check-mask" -q
check "$SCENE: inside the renderer's swatch, the daemon's frames earn the scene's bounds" earns "$T/offline/check-mask/check.json"
check "$SCENE: the daemon's check earns the scene's bounds (no mask: inside the swatch its relief finds)" \
	earns "$dir/check/check.json"
check "$SCENE: the daemon's check compared inside the swatch found from the relief" python3 - "$dir/check/check.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))["compared"]
r = c["swatch_region"]
assert c["mask"] is None and r["from"] == "relief" and 0.3 < r["fraction"] < 0.95, c
assert c["excluded_outside_swatch"] > 0, c
PY
rm -rf "$T/offline"

# three lights: the check needs four; the scan is done, the warning says why
"$B/swatch" synth -o "$T/replay3" --size 192x128 --lights 3 >"$T/synth3.log" 2>&1 || { echo "FAIL - swatch synth --lights 3"; cat "$T/synth3.log"; exit 1; }
rm -rf "$T/replay" && mv "$T/replay3" "$T/replay"
start_daemon -o scan.solve=true -o solve.threads=2 -o scan.check_relight=true -o lights.count=3
out=$($CTL --json scan --wait)
rc=$?
last=$(echo "$out" | tail -n 1)
mat=$(echo "$last" | sed -n 's/.*"material":"\([^"]*\)".*/\1/p')
echo "  | $(grep -o '"relighting check not made[^"]*"' "$mat/material.json")"
check "3 lights: the scan is done, the check a warning with its reason" sh -c "[ $rc -eq 0 ] && grep -q '\"relighting check not made: ' '$mat/material.json' && grep -q '\"error\"' '$mat/material.json'"
stop_daemon
finish
