#!/bin/sh
# swatchctl test-shot [--light N] over the real socket on the mock rig (its replay frames):
# per channel the clipped fraction, headroom and black level, a focus measure, the bead
# line (found in one frame of synth's scan where its truth says; mkscan's scan has none:
# not found, said why); the lights all off after.
# (The focus figure's response to blur: tests/unit/test_testshot.c.) scan.preflight = true refuses a scan
# whose light 0 frame clips (mkscan --saturate 0), naming the light and channels, nothing
# created; a scan that does not clip starts.
. "$(dirname "$0")/lib.sh"

"$B/swatch" synth -o "$T/replay" --size 384x256 >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; exit 1; }
start_daemon -o camera.focal_px=384   # synth's lens: its width
$CTL test-shot --light 2 >"$T/ts.out"
rc=$?
cat "$T/ts.out"
check "test-shot --light 2: exit 0 (nothing clips)" [ $rc -eq 0 ]
check "it names the light and the size" grep -qx 'test shot under light 2: 384x256' "$T/ts.out"
check "a row per channel" [ "$(grep -c '^  [RGB]  *[0-9.]*%  *[-0-9.]* stops  *[0-9.]*$' "$T/ts.out")" -eq 3 ]
# the bead: said either way (found at..., or NOT FOUND with the finder's reason); in one frame
# of synth's scan it is found where synth's truth says its image circle is
check "the bead line says found or why not" grep -q '^  bead:    \(found at (\|NOT FOUND: \)' "$T/ts.out"
check "the bead found in the one frame, at synth's sphere (centre within 1.5 px, radius 6%)" python3 - "$T/ts.out" "$T/replay/truth/lights.json" <<'PY'
import json, re, sys
m = re.search(r"^  bead:    found at \(([-0-9.]+), ([-0-9.]+)\), radius ([0-9.]+) px$", open(sys.argv[1]).read(), re.M)
assert m, "not found"
x, y, r = map(float, m.groups())
sp = json.load(open(sys.argv[2]))["sphere"]
(tx, ty), tr = sp["center"], sp["radius"]
print("bead (%.1f, %.1f) r %.1f; synth's (%.1f, %.1f) r %.1f" % (x, y, r, tx, ty, tr))
assert ((x - tx) ** 2 + (y - ty) ** 2) ** 0.5 < 1.5 and abs(r / tr - 1) < 0.06
PY
check "the exposure does not clip" grep -qx '  exposure: does not clip the swatch' "$T/ts.out"
check "the trace: light 2 alone on for the capture, all off after" sh -c "tail -n 3 '$T/trace' | tr '\n' '|' | grep -q '^lights 4|capture light 2|lights 0|\$'"
$CTL --json test-shot --light 2 >"$T/ts.json"
check "--json: the figures in range" python3 - "$T/ts.json" "$T/replay/frames/light-2.png" <<'PY'
import json, sys
r = json.loads(open(sys.argv[1]).read())
assert r["ok"] and r["light"] == 2 and r["size"] == [384, 256], r
assert isinstance(r["bead"]["found"], bool) and r["clips"] is None, r
# the black level is the frame's 0.1st percentile: at or above 0, well under the mean; a
# headroom of less than 0 or clipping would have been flagged above
for k in "RGB":
    c = r["channels"][k]
    assert 0 <= c["black"] < 0.2 and c["headroom_stops"] > 0 and c["clipped"] < 0.005, (k, c)
assert r["focus"] > 0, r
PY

stop_daemon
make_replay --saturate 0
start_daemon -o scan.preflight=true
$CTL test-shot >"$T/ts0.out"
rc=$?
cat "$T/ts0.out"
check "test-shot of a clipping light 0: exit 1" [ $rc -eq 1 ]
check "it says so, naming the channels" grep -q '^  CLIPS:   the exposure would clip the swatch under light 0: R [0-9.]*%, G [0-9.]*%, B [0-9.]*% of its pixels' "$T/ts0.out"
check "the bead is not found (mkscan has none), said why" grep -q '^  bead:    NOT FOUND: ' "$T/ts0.out"
n=$(ls "$T/scans" 2>/dev/null | wc -l)
$CTL scan >"$T/scan.out" 2>"$T/scan.err"
rc=$?
cat "$T/scan.err"
check "scan.preflight: the scan is refused (exit 1, rig)" sh -c "[ $rc -eq 1 ] && grep -q '^swatchctl: rig: pre-flight: the exposure would clip the swatch under light 0: ' '$T/scan.err'"
check "nothing created" [ "$(ls "$T/scans" 2>/dev/null | wc -l)" -eq "$n" ]
check "every light off after the pre-flight" sh -c "tail -n 1 '$T/trace' | grep -qx 'lights 0'"
check "test-shot --light 3 (not saturated): exit 0" sh -c "$CTL test-shot --light 3 | grep -qx '  exposure: does not clip the swatch'"
check "test-shot --light 9: refused, naming the range" sh -c "$CTL test-shot --light 9 2>&1 | grep -q 'bad_argument: test_shot: light 9: the rig has lights 0..'"
check "test-shot --light x: usage, exit 2" sh -c "$CTL test-shot --light x 2>/dev/null; [ \$? -eq 2 ]"
stop_daemon
make_replay
start_daemon -o scan.preflight=true
before=$(grep -c '^capture light 0$' "$T/trace")
id=$($CTL scan)
check "scan.preflight with an exposure that does not clip: the scan starts" sh -c "[ -n '$id' ] && [ -d '$T/scans/$id' ]"
wait_for 20 state_is idle
check "light 0 was shot twice: the test shot and the scan's frame" [ $(($(grep -c '^capture light 0$' "$T/trace") - before)) -eq 2 ]
check "test-shot --help" sh -c "$CTL test-shot --help | grep -q -- '^  --light'"
if command -v bash >/dev/null; then
	got=$(bash -c '. "$1"; COMP_WORDS=(swatchctl test-shot -); COMP_CWORD=2; _swatchctl; printf "%s\n" "${COMPREPLY[@]}"' \
		sh "$S/completion/swatchctl.bash" | sort | tr '\n' ' ')
	check "completion of 'test-shot -'" [ "$got" = "--help --light -h " ]
fi
stop_daemon
finish
