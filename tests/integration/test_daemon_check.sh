#!/bin/sh
# scan.check_relight: a daemon scan's solve ends with the leave-one-light-out relighting check
# (as `swatch check` makes it) in the scan's check folder, its figures in material.json's
# "check" and its time in "timings", and the results page shows each light's figure and the
# contact sheet, with no "no check yet" line; the same scan with the key off (the default)
# makes no check and the page says how to make one. A check that cannot run (lights with no
# frames to check: fewer than 4) is a warning in material.json, not a failed scan.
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
assert mc["median_psnr"] > 20 and isinstance(mc["flagged"], list) and mc["ok"] == (not mc["flagged"]), mc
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
