#!/bin/sh
# swatchd as an operator meets it, on the mock rig over the real socket: one state event per
# change; solver progress that only goes forward through one stage list (matte only when
# there are backdrop frames); a typo in scan.json named in the done event, the log and
# material.json (and on swatch solve's stderr); pre-flight checks that refuse a scan before
# the first shutter with nothing shot (a calibration with too few lights, a replay without
# the backdrop frames, a scan.dir that cannot be written); config paths made absolute.
. "$(dirname "$0")/lib.sh"

# events FILE: the --json lines of FILE that are events, as "event state stage step steps".
events() {
	python3 -c '
import json, sys
for line in open(sys.argv[1]):
    try:
        e = json.loads(line)
    except ValueError:
        continue
    if "event" in e:
        print(e["event"], e.get("state", "-"), e.get("stage", "-"), e.get("step", "-"), e.get("steps", "-"))
' "$1"
}

# progress_forward FILE: the solver's progress (every stage after capture) has one steps
# count and steps 1, 2, ... in order, never going back; capture steps never go back either.
progress_forward() {
	events "$1" | awk '
	$1 != "progress" { next }
	$3 == "capture" { if ($4 < cap) { print "  capture went back: " $0; bad = 1 } cap = $4; next }
	{ if (steps && $5 != steps) { print "  steps changed: " $0; bad = 1 }
	  if ($4 <= last) { print "  went back: " $0; bad = 1 }
	  steps = $5; last = $4; n++ }
	END { if (n == 0) { print "  no solver progress"; bad = 1 } exit bad }'
}

stages() { events "$1" | awk '$1 == "progress" && $3 != "capture" { printf "%s ", $3 }'; }

# ---- progress and state events: a scan without holes ----------------------------------------
make_replay
start_daemon -o scan.solve=true -o solve.threads=2
$CTL --json scan --wait >"$T/plain.json" 2>&1
check "the scan is done" sh -c "tail -n 1 '$T/plain.json' | grep -q '\"event\":\"done\"'"
echo "  stages: $(stages "$T/plain.json")"
check "one 'state capturing' event per scan" [ "$(events "$T/plain.json" | grep -c '^state capturing ')" -eq 1 ]
check "one 'state solving' event" [ "$(events "$T/plain.json" | grep -c '^state solving ')" -eq 1 ]
check "solver progress only goes forward, one stage list" progress_forward "$T/plain.json"
check "no matte stage on a scan without backdrop frames" sh -c "! echo '$(stages "$T/plain.json")' | grep -qw matte"
check "the stages: load .. export, preview" [ "$(stages "$T/plain.json")" = "load calibrate solve flatten height tile export preview " ]
check "the done event has no warnings" sh -c "tail -n 1 '$T/plain.json' | grep -q '\"warnings\":\[\]'"
stop_daemon

# ---- a perforated scan: the matte is one of the stages --------------------------------------
make_replay --perforated
start_daemon -o scan.solve=true -o solve.threads=2
$CTL --json scan --perforated --wait >"$T/perf.json" 2>&1 &
W=$!
for i in 1 2; do
	wait_for 20 state_is waiting && $CTL continue >/dev/null
	wait_for 20 sh -c "! $CTL status | grep -q '^state: waiting'"
done
wait $W
check "the perforated scan is done" sh -c "tail -n 1 '$T/perf.json' | grep -q '\"event\":\"done\"'"
echo "  stages: $(stages "$T/perf.json")"
check "perforated: solver progress only goes forward" progress_forward "$T/perf.json"
check "perforated: matte is a stage, after flatten" [ "$(stages "$T/perf.json")" = "load calibrate solve flatten matte height tile export preview " ]
check "perforated: state capturing, waiting, capturing, waiting, capturing, solving" \
	[ "$(events "$T/perf.json" | awk '$1 == "state" { printf "%s ", $2 }')" = "capturing waiting capturing waiting capturing solving " ]
stop_daemon

# ---- a typo in scan.json --------------------------------------------------------------------
# The mock camera copies the replay's "camera" into each scan: camera.focal is a typo of
# camera.focal_px.
make_replay
python3 - "$T/replay/scan.json" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1]))
j["camera"] = {"focal": 1200}
json.dump(j, open(sys.argv[1], "w"), indent=1)
EOF
start_daemon -o scan.solve=true -o solve.threads=2
$CTL --json scan --wait >"$T/typo.json" 2>&1
last=$(tail -n 1 "$T/typo.json")
check "typo: the scan is done" sh -c "echo '$last' | grep -q '\"event\":\"done\"'"
msg="scan.json: unknown key 'camera.focal': did you mean 'camera.focal_px'?"
check "typo: the done event's warnings name both spellings" sh -c "echo \"\$1\" | grep -qF \"\$2\"" - "$last" "$msg"
check "typo: the daemon's log has it" grep -qF "$msg" "$T/log"
mat=$(echo "$last" | sed -n 's/.*"material":"\([^"]*\)".*/\1/p')
check "typo: material.json's warnings have it" grep -qF "$msg" "$mat/material.json"
stop_daemon

# swatch solve: top-level typos, on stderr and in material.json; unknown keys are kept
make_replay
python3 - "$T/replay/scan.json" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1]))
j["mm_per_pix"] = 0.05
j["msk"] = "frames/light-0.png"
j["notes"] = "linen, second try"
json.dump(j, open(sys.argv[1], "w"), indent=1)
EOF
"$B/swatch" solve -o "$T/solved" "$T/replay" >"$T/solve.out" 2>"$T/solve.err"
check "swatch solve succeeds" [ $? -eq 0 ]
sed 's/^/  | /' "$T/solve.err"
check "swatch solve: stderr names mm_per_pix and mm_per_px" grep -qF "scan.json: unknown key 'mm_per_pix': did you mean 'mm_per_px'?" "$T/solve.err"
check "swatch solve: stderr names msk and mask" grep -qF "scan.json: unknown key 'msk': did you mean 'mask'?" "$T/solve.err"
check "swatch solve: an unrelated key is no warning" sh -c "! grep -q notes '$T/solve.err'"
check "swatch solve: material.json's warnings" sh -c "grep -qF mm_per_pix '$T/solved/material.json' && grep -qF \"'msk'\" '$T/solved/material.json'"
check "the unknown keys stay in scan.json" sh -c "grep -q mm_per_pix '$T/replay/scan.json' && grep -q notes '$T/replay/scan.json'"

# ---- pre-flight: nothing shot ---------------------------------------------------------------
# no_shots: the trace has no capture and no light switched on since it was emptied
no_shots() { ! grep -q '^capture' "$T/trace" && ! grep -Eq '^lights [1-9]' "$T/trace"; }
no_scan_folder() { [ -z "$(ls "$T/scans" 2>/dev/null)" ]; }

# a calibration of 6 lights on a rig of 8
make_replay -n 8 --no-lights
mkdir -p "$T/state"
python3 - "$T/state/calib.json" <<'EOF'
import json, math, sys
lights = []
for k in range(6):
    a = 2 * math.pi * k / 6
    lights.append({"index": k, "direction": [0.5 * math.cos(a), 0.5 * math.sin(a), 0.8], "intensity": 1.0})
json.dump({"format": "swatch-calib/1", "lights": lights}, open(sys.argv[1], "w"))
EOF
rm -rf "$T/scans"
start_daemon -o lights.count=8
: >"$T/trace"
out=$($CTL scan 2>&1)
rc=$?
echo "  | $out"
check "6-light calibration, 8 lights: the scan is refused" [ $rc -eq 1 ]
check "the message names the calibration and both counts" sh -c "echo \"\$1\" | grep -q 'rig:.*calib.json has 6 lights but the rig has 8'" - "$out"
check "nothing was shot, no light switched on" no_shots
check "no scan folder was made" no_scan_folder
check "the daemon keeps serving" sh -c "$CTL status | grep -q '^state: idle'"
stop_daemon
rm -f "$T/state/calib.json"

# a perforated scan on a replay without backdrop frames
make_replay
start_daemon
: >"$T/trace"
out=$($CTL scan --perforated 2>&1)
rc=$?
echo "  | $out"
check "no backdrop frames to replay: the perforated scan is refused" [ $rc -eq 1 ]
check "the message names the missing frame" sh -c "echo \"\$1\" | grep -q 'rig: capture 8 of 9: mock camera: the replayed scan .* has no backdrop black frame'" - "$out"
check "nothing was shot, no light switched on" no_shots
check "no scan folder was made" no_scan_folder
check "a plain scan still works" sh -c "$CTL scan --wait >/dev/null"
$CTL cancel >/dev/null 2>&1
wait_for 10 state_is idle

# scan.dir gone and replaced by a file: refused before each scan
rm -rf "$T/scans"
: >"$T/scans"
: >"$T/trace"
out=$($CTL scan 2>&1)
echo "  | $out"
check "scan.dir is a file: refused naming scan.dir" sh -c "echo \"\$1\" | grep -q '^swatchctl: io: scan.dir'" - "$out"
check "nothing was shot" no_shots
rm -f "$T/scans"
stop_daemon

# scan.dir that cannot be written: swatchd does not start
$SWATCHD --foreground -o socket.path="$SOCK" -o scan.dir=/proc/scans -o camera.replay="$T/replay" \
	-o daemon.state_dir="$T/state" >"$T/start.log" 2>&1 &
P=$!
i=0
while kill -0 $P 2>/dev/null && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
if kill -0 $P 2>/dev/null; then
	kill $P
	wait $P
	bad "swatchd with scan.dir=/proc/scans keeps running"
else
	wait $P
	rc=$?
	sed 's/^/  | /' "$T/start.log"
	check "scan.dir=/proc/scans: swatchd exits 1 at start" [ $rc -eq 1 ]
	check "... naming scan.dir" grep -q '^swatchd: scan.dir.*/proc/scans' "$T/start.log"
fi

# a reload naming such a scan.dir keeps the old configuration
printf '[scan]\ndir = %s\n' "$T/scans-a" >"$T/r.conf"
$SWATCHD --foreground -c "$T/r.conf" -o socket.path="$SOCK" -o camera.replay="$T/replay" \
	-o daemon.state_dir="$T/state" >>"$T/log" 2>&1 &
DPID=$!
wait_for 5 $CTL version
printf '[scan]\ndir = /proc/scans\n' >"$T/r.conf"
kill -HUP $DPID
check "SIGHUP with scan.dir=/proc/scans: refused, logged" wait_for 5 grep -q 'reload: scan.dir.*/proc/scans.*keeping the old configuration' "$T/log"
check "... the old scan.dir is kept" sh -c "$CTL config | grep -q '\"dir\": \"$T/scans-a\"'"
check "... and scans still work" sh -c "$CTL scan --wait >/dev/null"
stop_daemon

# ---- relative config paths are absolute in replies, events and scan.json --------------------
make_replay --no-lights
mkdir -p "$T/state"
python3 - "$T/state/calib.json" <<'EOF'
import json, math, sys
lights = []
for k in range(6):
    a = 2 * math.pi * k / 6
    lights.append({"index": k, "direction": [0.5 * math.cos(a), 0.5 * math.sin(a), 0.8], "intensity": 1.0})
json.dump({"format": "swatch-calib/1", "lights": lights}, open(sys.argv[1], "w"))
EOF
rm -rf "$T/scans"
cd "$T" || exit 1
$SWATCHD --foreground -o socket.path="$SOCK" -o scan.dir=scans -o camera.replay=./replay \
	-o daemon.state_dir=state -o rig.trace=trace -o scan.settle_ms=0 -o scan.solve=false \
	-o daemon.log_level=debug >>"$T/log" 2>&1 &
DPID=$!
wait_for 5 $CTL version
$CTL --json scan --wait >"$T/rel.json" 2>&1
cd - >/dev/null || exit 1
id=$(sed -n 's/.*"event":"done".*"scan":"\([^"]*\)".*/\1/p; s/.*"scan":"\([^"]*\)".*"event":"done".*/\1/p' "$T/rel.json" | head -n 1)
check "relative paths: the scan is done" [ -n "$id" ]
check "scan.json's calibration_from.file is absolute" grep -q "\"file\": \"$T/state/calib.json\"" "$T/scans/$id/scan.json"
check "config shows absolute paths" sh -c "$CTL config | grep -q '\"replay\": \"$T/replay\"' && $CTL config | grep -q '\"dir\": \"$T/scans\"'"
check "no relative path in the events" sh -c "! grep -Eq '\"(dir|material|calibration|file)\":\"[^/\"]' '$T/rel.json'"
stop_daemon

# ---- a calibration is logged as one ---------------------------------------------------------
if "$B/swatch" synth -o "$T/replay-synth" >"$T/synth.log" 2>&1; then
	rm -rf "$T/replay" && mv "$T/replay-synth" "$T/replay"
	cd "$T" || exit 1
	start_daemon -o calibration.file=state/cal.json
	cd - >/dev/null || exit 1
	out=$($CTL --json calibrate --wait 2>&1)
	last=$(echo "$out" | tail -n 1)
	echo "  | $last"
	check "calibrate is done" sh -c "echo '$last' | grep -q '\"event\":\"done\"'"
	check "its calibration path is absolute" sh -c "echo '$last' | grep -q '\"calibration\":\"/'"
	check "the log calls it a calibration" grep -q 'calibration .*-calibration: done .*calibration is now /' "$T/log"
	check "... and not a material" sh -c "! grep -- '-calibration: done' '$T/log' | grep -q material"
	stop_daemon
else
	echo "note: swatch synth failed ($(tail -n 1 "$T/synth.log")): calibration log checks skipped"
fi
finish
