#!/bin/sh
# Re-solving a kept scan in the daemon over the real socket on the mock rig: `swatchctl
# resolve ID [solve options] [--wait]` runs on a worker (the daemon answers meanwhile), the
# new material replaces the old one only once whole (the old one is there throughout), a
# failed re-solve keeps the old material, one re-solve at a time, none of a scan being
# captured, a scan whose solve had failed is done once re-solved.
. "$(dirname "$0")/lib.sh"

"$B/swatch" synth -o "$T/replay" >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; cat "$T/synth.log"; exit 1; }
start_daemon -o scan.solve=true -o solve.threads=1 -o camera.latency_ms=200
id=$($CTL scan --label linen --wait | sed -n 's/^done: //p')
mat=$T/scans/$id/material
check "a solved scan with a tile" sh -c "[ -n '$id' ] && [ -d '$mat/tile' ] && [ -f '$mat/material.json' ]"
before=$(md5sum <"$mat/material.json")

# a re-solve without the tile, followed by polling: the old material.json stays readable
# until the new folder takes its place in one rename
$CTL resolve "$id" --no-tile >"$T/resolve.out"
check "resolve: accepted, says so" grep -qx "re-solving $id ('swatchctl watch' follows it)" "$T/resolve.out"
check "status shows the re-solve" sh -c "$CTL status | grep -q '^re-solving: $id ('"
check "a second resolve meanwhile: busy, naming the running one" sh -c "$CTL resolve '$id' 2>&1 | grep -q '^swatchctl: busy: scan $id is being re-solved'"
check "note meanwhile: busy" sh -c "$CTL note '$id' x 2>&1 | grep -q '^swatchctl: busy: scan $id is being re-solved'"
check "the daemon serves meanwhile (scans)" sh -c "$CTL scans | grep -q '^$id '"
gone=0 n=0
while $CTL status | grep -q '^re-solving:'; do
	[ -f "$mat/material.json" ] || gone=$((gone + 1))
	n=$((n + 1))
	sleep 0.05
done
echo "  polled $n times during the re-solve"
check "material/material.json was there at every poll ($n)" [ $gone -eq 0 ]
check "the new material: no tile (the option applied), a new material.json" sh -c "[ ! -d '$mat/tile' ] && [ \"\$(md5sum <'$mat/material.json')\" != '$before' ] && tr -d ' \n' <'$mat/material.json' | grep -q '\"tile\":{\"enabled\":false'"
check "no leftover of the swap" [ ! -e "$T/scans/$id/.material.new" ]
check "scan.json records the re-solve" sh -c "grep -q '\"resolved\": \"20[0-9-]*T[0-9:]*Z\"' '$T/scans/$id/scan.json' && grep -q '\"status\": \"done\"' '$T/scans/$id/scan.json'"

# --wait: progress, then the material; tile back on (the config's default)
out=$($CTL resolve "$id" --wait)
rc=$?
echo "$out" | tail -n 3
check "resolve --wait: exit 0" [ $rc -eq 0 ]
check "resolve --wait: the solver's stages, then the material" sh -c "echo '$out' | grep -q '^solve [0-9]*/[0-9]*' && echo '$out' | grep -qx '  material: $mat'"
check "the tile is back" [ -d "$mat/tile" ]
good=$(md5sum <"$mat/material.json")
$CTL --json resolve "$id" --wait >"$T/resolve.json"
check "--json: the events as they are, done with kind resolve" sh -c "tail -n 1 '$T/resolve.json' | grep -q '\"event\":\"done\".*\"kind\":\"resolve\"'"
good=$(md5sum <"$mat/material.json")

# a frame that no longer decodes: the re-solve fails, naming it; the old material stays whole
cp "$T/scans/$id/frames/light-2.png" "$T/light-2.png"
printf 'not a png' >"$T/scans/$id/frames/light-2.png"
$CTL resolve "$id" --wait >"$T/fail.out" 2>"$T/fail.err"
rc=$?
cat "$T/fail.err"
check "a failing re-solve: exit 1" [ $rc -eq 1 ]
check "the error names the frame" grep -q "light-2.png" "$T/fail.err"
check "and says the old material is kept" grep -qx "  kept:     $mat" "$T/fail.err"
check "the old material untouched" sh -c "[ \"\$(md5sum <'$mat/material.json')\" = '$good' ] && [ -d '$mat/tile' ] && [ -f '$mat/albedo.png' ]"
check "no partial new folder left" [ ! -e "$T/scans/$id/.material.new" ]
cp "$T/light-2.png" "$T/scans/$id/frames/light-2.png"

# a scan whose solve had failed (its record): done once re-solved
python3 - "$T/scans/$id/scan.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
m["status"] = "failed"
m["error"] = {"code": "solve", "message": "solve: simulated", "frames_kept": 7}
json.dump(m, open(sys.argv[1], "w"), indent=2)
PY
check "a failed scan's re-solve: exit 0" sh -c "$CTL resolve '$id' --wait >/dev/null"
check "its scan.json now says done, without the error" sh -c "grep -q '\"status\": \"done\"' '$T/scans/$id/scan.json' && ! grep -q '\"error\"' '$T/scans/$id/scan.json'"

# not while the scan is being captured; bad options named
run=$($CTL scan --label running)
check "resolve of the scan being captured: busy" sh -c "$CTL resolve '$run' 2>&1 | grep -q '^swatchctl: busy: scan $run is .*: it cannot be re-solved until it ends'"
check "resolve of no such scan: not_found" sh -c "$CTL resolve 2026-01-01T00-00-00-x 2>&1 | grep -q '^swatchctl: not_found: '"
check "resolve --shadow 2: refused by the daemon, named" sh -c "$CTL resolve '$id' --shadow 2 2>&1 | grep -q \"bad_argument: resolve: 'shadow' must be between 0 and 1\""
check "resolve --sigma x: usage, exit 2" sh -c "$CTL resolve '$id' --sigma x 2>&1 | grep -q \"'x' is not a number\"; [ \$($CTL resolve '$id' --sigma x >/dev/null 2>&1; echo \$?) -eq 2 ]"
wait_for 20 state_is idle
# the new scan's material arrived by the normal solve; a re-solve at shutdown stops, old kept
runmat=$(md5sum <"$T/scans/$run/material/material.json")
$CTL resolve "$run" >/dev/null
check "SIGTERM during a re-solve: exit 0" stop_daemon
check "the log says the re-solve was interrupted" grep -q "scan $run: re-solve interrupted: cancelled; the old material (if any) kept" "$T/log"
check "the interrupted re-solve kept the old material" sh -c "[ \"\$(md5sum <'$T/scans/$run/material/material.json')\" = '$runmat' ] && [ ! -e '$T/scans/$run/.material.new' ]"
check "resolve --help" sh -c "$B/swatchctl resolve --help | grep -q -- '^  --no-tile'"
if command -v bash >/dev/null; then
	want=$($B/swatchctl resolve --help | awk '/^  -/ { sub(/^  /, ""); sub(/  .*/, ""); n = split($0, o, ", ");
		for (i = 1; i <= n; i++) { split(o[i], w, " "); print w[1] } }' | sort | tr '\n' ' ')
	got=$(bash -c '. "$1"; COMP_WORDS=(swatchctl resolve -); COMP_CWORD=2; _swatchctl; printf "%s\n" "${COMPREPLY[@]}"' \
		sh "$S/completion/swatchctl.bash" | sort | tr '\n' ' ')
	check "completion of 'resolve -': $want" [ "$got" = "$want" ]
fi
finish
