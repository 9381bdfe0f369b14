#!/bin/sh
# The whole path on the mock rig: capture, then the in-process solver on a worker: the done
# event gives absolute scan and material paths and the maps exist. Replays `swatch synth`'s
# scan when synth works (else mkscan's). Skips (77) while the solver is not implemented.
# Then calibrate: the result becomes the rig's calibration and later scans record it.
. "$(dirname "$0")/lib.sh"

if "$B/swatch" synth -o "$T/replay" >"$T/synth.log" 2>&1; then
	echo "replaying swatch synth's scan"
else
	echo "note: swatch synth failed ($(tail -n 1 "$T/synth.log")); replaying mkscan's scan"
	make_replay
fi
start_daemon -o scan.solve=true -o solve.threads=2
out=$($CTL --json scan --wait)
rc=$?
last=$(echo "$out" | tail -n 1)
echo "  | $last"
if [ $rc -ne 0 ] && echo "$last" | grep -q 'not implemented'; then
	echo "SKIP: the solver is not implemented yet (the capture path is covered by test_daemon_scan)"
	exit 77
fi
check "scan --wait exits 0" [ $rc -eq 0 ]
check "a done event" sh -c "echo '$last' | grep -q '\"event\":\"done\"'"
mat=$(echo "$last" | sed -n 's/.*"material":"\([^"]*\)".*/\1/p')
dir=$(echo "$last" | sed -n 's/.*"dir":"\([^"]*\)".*/\1/p')
check "the material path is absolute" sh -c "case '$mat' in /*) true ;; *) false ;; esac"
check "the scan path is absolute" sh -c "case '$dir' in /*) true ;; *) false ;; esac"
for f in albedo.png normal.png height.png material.json preview.png; do
	check "material/$f exists" [ -f "$mat/$f" ]
done
# the frames were decoded into the solve as they came (pipeline/stream.h), not read again
check "the solve started from the streamed frames" sh -c "tr -d ' \n' <'$mat/material.json' | grep -q '\"streamed\":true'"
check "scan.json says done and names the material" sh -c "grep -q '\"status\": \"done\"' '$dir/scan.json' && grep -q '\"material\": \"material\"' '$dir/scan.json'"
check "the trace is right" trace_ok "$T/trace"
check "scan --wait prints the maps and preview" sh -c "$CTL scan --wait | grep -q '^  preview: '"

# Calibration: shoots the sphere and keeps the result as the rig's calibration.
out=$($CTL --json calibrate --wait)
rc=$?
last=$(echo "$out" | tail -n 1)
if [ $rc -ne 0 ] && echo "$last" | grep -q 'not implemented'; then
	echo "note: calibrate_scan is not implemented yet: calibration checks skipped"
else
	check "calibrate --wait exits 0" [ $rc -eq 0 ]
	check "the calibration is saved" [ -f "$T/state/calib.json" ]
	stop_daemon
	make_replay --no-lights
	start_daemon -o scan.solve=false
	id=$($CTL scan)
	wait_for 10 state_is idle
	check "a later scan records the calibration it used" grep -q '"calibration": "calib.json"' "$T/scans/$id/scan.json"
fi
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
