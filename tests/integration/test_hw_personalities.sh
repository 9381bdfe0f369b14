#!/bin/sh
# swatchd with camera.backend=gphoto2 against cameras that are not vcam: build/vcam's
# personalities (a Canon EOS, a Nikon, a Sony, a bare PTP camera with no device properties),
# each serving a `swatch synth` scan over PTP/IP to the real libgphoto2. For each, a full scan
# with the frame checks and the solve on, to a material; the bare camera's scan completes with
# "exposure": "unchecked" in scan.json and one warning, and the daemon keeps serving.
# PERSONALITIES (default "canon nikon sony bare") narrows it, e.g. for one run under valgrind.
. "$(dirname "$0")/lib.sh"
. "$(dirname "$0")/vcam.sh"

last_id() { ls "$T/scans" | sort | tail -n 1; }
frames_of() { grep -c '"role"' "$T/scans/$1/scan.json"; }

"$SWATCH" synth -o "$T/synth" >"$T/synth.log" 2>&1 || { echo "FAIL - swatch synth"; cat "$T/synth.log"; exit 1; }
make_replay # lib.sh wants a replay folder; the gphoto2 backend does not read it

for pers in ${PERSONALITIES:-canon nikon sony bare}; do
	echo "--- personality $pers"
	rm -f "$T/trace"
	start_vcam 0 --personality "$pers"
	: >"$T/log"
	start_daemon -o camera.backend=gphoto2 -o camera.model="PTP/IP Camera" \
		-o camera.port="ptpip:127.0.0.1:$VPORT" -o camera.quiet_ms=150 -o scan.dark_frame=true \
		-o scan.check_frames=true -o scan.solve=true
	out=$($CTL scan --label "$pers" --wait 2>&1)
	rc=$?
	echo "$out" | tail -n 2 | sed 's/^/  | /'
	check "$pers: scan --wait exits 0" [ $rc -eq 0 ]
	id=$(last_id)
	check "$pers: scan.json says done" status_is "$id" done
	check "$pers: 7 frames recorded" [ "$(frames_of "$id")" -eq 7 ]
	check "$pers: a material was solved" sh -c "[ -f '$T/scans/$id/material/normal.png' ] && [ -f '$T/scans/$id/material/material.json' ]"
	check "$pers: the trace: the right light for every frame, all off at the end" trace_ok "$T/trace"
	grep '^capture [0-9]*:' "$T/vcam.out" | sed 's/.*frames\///; s/\.png$//' >"$T/served"
	grep '^capture' "$T/trace" | sed 's/^capture light /light-/; s/^capture dark/dark/' >"$T/shot"
	check "$pers: vcam served the frame the sequencer shot, every time" cmp -s "$T/served" "$T/shot"
	case $pers in
	bare)
		check "bare: scan.json records the exposure unchecked" \
			grep -q '"exposure": "unchecked"' "$T/scans/$id/scan.json"
		check "bare: one warning says so" sh -c "[ \$(grep -c 'reports no exposure program and no ISO: the exposure is unchecked' '$T/log') -eq 1 ]"
		check "bare: and one that it has no capture target" grep -q 'has no capture target setting' "$T/log"
		out=$($CTL scan --wait 2>&1)
		check "bare: a second scan succeeds too" [ $? -eq 0 ]
		check "bare: its scan.json records it as well" grep -q '"exposure": "unchecked"' "$T/scans/$(last_id)/scan.json"
		check "bare: the warning is not repeated" sh -c "[ \$(grep -c 'the exposure is unchecked' '$T/log') -eq 1 ]"
		;;
	*)
		check "$pers: the exposure was checked (nothing recorded)" sh -c "! grep -q '\"exposure\"' '$T/scans/$id/scan.json'"
		check "$pers: no warning about the exposure" sh -c "! grep -q 'exposure is unchecked' '$T/log'"
		;;
	esac
	check "$pers: the daemon is serving" sh -c "$CTL status | grep -q '^state: idle'"
	stop_daemon
	check "$pers: swatchd exits 0" [ $? -eq 0 ]
	stop_vcam
done
finish
