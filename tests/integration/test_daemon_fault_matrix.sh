#!/bin/sh
# Faults through the daemon (issue 10), beyond test_daemon_faults.sh: the camera failing at
# every shot position in turn; the scan folder removed mid-scan; ENOSPC while a frame and
# while a map is written (scan.dir on a small tmpfs: needs root, skipped otherwise); a
# corrupt frame reaching the solver; SIGKILL mid-capture and mid-solve, a restart, then
# `swatch solve` on the interrupted scans. After each: the error reported, the frames kept,
# all lights off (rig trace) and the daemon serving the next request.
. "$(dirname "$0")/lib.sh"

# last_event OUT: the error or done event of a `scan --wait --json` output.
last_event() { echo "$1" | grep -E '"event":"(error|done)"' | tail -n 1; }
# field EVENT KEY: a string or number member of a one-line event (flat enough for sed).
field() { echo "$1" | sed -n "s/.*\"$2\":\"\{0,1\}\([^\",}]*\).*/\1/p" | head -n 1; }
# frames_listed ID: frames scan.json lists; frames_on_disk ID: files under frames/.
frames_listed() { grep -c '"role"' "$T/scans/$1/scan.json"; }
frames_on_disk() { ls "$T/scans/$1/frames" 2>/dev/null | grep -vc '\.tmp\.'; }
# frames_intact ID: every frame listed exists and is byte for byte the replayed one.
frames_intact() {
	for f in $(sed -n 's/.*"file": "\(frames\/[^"]*\)".*/\1/p' "$T/scans/$1/scan.json"); do
		cmp -s "$T/scans/$1/$f" "$T/replay/$f" || { echo "  $f differs from the replay"; return 1; }
	done
}
serving() { $CTL status | grep -q '^state: idle'; }
# all_eq WANT A B...: every A, B... equals WANT.
all_eq() { w=$1; shift; for v in "$@"; do [ "$v" = "$w" ] || return 1; done; }

make_replay
nshots=7 # mkscan's default: a dark frame and six lights

# ---- the camera fails at every shot position ---------------------------------------------
for pos in 0 1 2 3 4 5 6; do
	rm -f "$T/trace"
	start_daemon -o camera.fail_at=$pos
	out=$($CTL --json scan --wait 2>&1)
	rc=$?
	ev=$(last_event "$out")
	id=$(field "$ev" scan)
	check "fail_at=$pos: scan --wait exits 1" [ $rc -eq 1 ]
	check "fail_at=$pos: error event, code camera, naming capture $pos" \
		sh -c "echo '$ev' | grep -q '\"code\":\"camera\"' && echo '$ev' | grep -q 'capture $pos)'"
	check "fail_at=$pos: $pos frames kept (event, scan.json, disk)" \
		all_eq $pos "$(field "$ev" frames)" "$(frames_listed "$id")" "$(frames_on_disk "$id")"
	check "fail_at=$pos: the kept frames are intact" frames_intact "$id"
	check "fail_at=$pos: scan.json says failed (camera)" sh -c "grep -q '\"status\": \"failed\"' '$T/scans/$id/scan.json' && grep -q '\"code\": \"camera\"' '$T/scans/$id/scan.json'"
	check "fail_at=$pos: $((pos + 1)) captures tried" [ "$(captures "$T/trace")" -eq $((pos + 1)) ]
	check "fail_at=$pos: all lights off" trace_ok "$T/trace"
	check "fail_at=$pos: the daemon serves the next request" serving
	stop_daemon
done

# ---- the scan folder removed mid-scan ---------------------------------------------------
# (with the solve on, frames are written as they download: the folder is not made again either)
for solve in false true; do
	rm -f "$T/trace"
	start_daemon -o camera.latency_ms=300 -o scan.solve=$solve -o solve.preview=false
	id=$($CTL scan)
	wait_for 5 sh -c "$CTL status | grep -q 'capture [2-4]/'"
	rm -rf "$T/scans/$id"
	check "folder removed (solve $solve): the scan ends" wait_for 10 serving
	st=$($CTL --json status)
	check "folder removed: status reports failed with code io" sh -c "echo '$st' | grep -q '\"status\":\"failed\",\"error\":{\"code\":\"io\"'"
	check "folder removed: the error says the folder was removed" sh -c "echo '$st' | grep -q 'was removed during the scan'"
	check "folder removed: the folder is not re-created" [ ! -e "$T/scans/$id" ]
	check "folder removed: all lights off" trace_ok "$T/trace"
	check "folder removed: the next scan works" sh -c "$CTL scan --wait >/dev/null"
	stop_daemon
done

# ---- a corrupt frame reaching the solver -------------------------------------------------
rm -f "$T/trace"
start_daemon -o camera.corrupt_at=3 -o scan.check_frames=false -o scan.solve=true
out=$($CTL --json scan --wait 2>&1)
rc=$?
ev=$(last_event "$out")
id=$(field "$ev" scan)
check "corrupt frame: the scan fails (exit 1)" [ $rc -eq 1 ]
check "corrupt frame: code solve, naming the frame" sh -c "echo '$ev' | grep -q '\"code\":\"solve\"' && echo '$ev' | grep -q 'light-2'"
check "corrupt frame: all $nshots frames kept" all_eq $nshots "$(field "$ev" frames)" "$(frames_listed "$id")" "$(frames_on_disk "$id")"
check "corrupt frame: no half-written material" [ ! -e "$T/scans/$id/material" ]
check "corrupt frame: all lights off" trace_ok "$T/trace"
check "corrupt frame: the daemon serves the next request" serving
stop_daemon

# ---- SIGKILL mid-capture, restart, swatch solve -------------------------------------------
rm -f "$T/trace"
start_daemon -o camera.latency_ms=300
id=$($CTL scan)
wait_for 5 sh -c "$CTL status | grep -q 'capture [3-5]/'"
stop_daemon KILL
start_daemon
check "killed mid-capture: listed interrupted after the restart" sh -c "$CTL scans | grep '$id' | grep -q interrupted"
nk=$(frames_listed "$id")
check "killed mid-capture: $nk frames listed, on disk" sh -c "[ $nk -ge 3 ] && [ $nk -lt $nshots ] && [ $(frames_on_disk "$id") -ge $nk ]"
check "killed mid-capture: and intact" frames_intact "$id"
check "killed mid-capture: lights off after the restart" sh -c "[ \"\$(tail -n 1 '$T/trace')\" = 'lights 0' ]"
"$B/swatch" solve "$T/scans/$id" >"$T/solve.out" 2>&1
check "killed mid-capture: swatch solve refuses the incomplete scan (exit 1)" [ $? -eq 1 ]
check "and says which frame is missing" grep -q 'light' "$T/solve.out"
check "killed mid-capture: the daemon serves" serving
stop_daemon

# A bigger replay so that the solve lasts long enough to be killed in.
rm -rf "$T/replay"
"$MKSCAN" -o "$T/replay" -w 320 -h 240 || { bad "mkscan 320x240"; finish; }
rm -f "$T/trace"
start_daemon -o scan.solve=true
id=$($CTL scan)
if wait_for 20 sh -c "$CTL status | grep -q '^state: solving'"; then
	stop_daemon KILL
	start_daemon
	check "killed mid-solve: listed interrupted after the restart" sh -c "$CTL scans | grep '$id' | grep -q interrupted"
	check "killed mid-solve: all $nshots frames kept" all_eq $nshots "$(frames_listed "$id")" "$(frames_on_disk "$id")"
	check "killed mid-solve: and intact" frames_intact "$id"
	check "killed mid-solve: lights off" trace_ok "$T/trace"
	check "killed mid-solve: swatch solve solves the interrupted scan" "$B/swatch" solve "$T/scans/$id"
	check "and writes its maps" sh -c "[ -f '$T/scans/$id/material/normal.png' ] && [ -f '$T/scans/$id/material/material.json' ]"
	check "killed mid-solve: the daemon serves" serving
	stop_daemon
else
	bad "the scan never reached solving"
	stop_daemon KILL
fi

# ---- ENOSPC (a small tmpfs under scan.dir) ----------------------------------------------
if [ "$(id -u)" -ne 0 ]; then
	echo "note: not root: the ENOSPC cases (tmpfs) are skipped"
	finish
fi
make_replay
MNT=$T/scans
rm -rf "$MNT" && mkdir -p "$MNT"
umnt() { mountpoint -q "$MNT" && umount "$MNT"; }
trap 'cleanup; umnt' EXIT
if ! mount -t tmpfs -o size=64k tmpfs "$MNT" 2>"$T/mount.err"; then
	echo "note: cannot mount a tmpfs ($(cat "$T/mount.err")): the ENOSPC cases are skipped"
	finish
fi
# The pre-flight sees there is no room for the frames and maps: refused before any shot.
rm -f "$T/trace"
start_daemon
out=$($CTL --json scan --wait 2>&1)
rc=$?
check "no room: the scan is refused (exit 1)" [ $rc -ne 0 ]
check "no room: code io, the free and needed MB named" \
	sh -c "echo '$out' | grep -q '\"code\":\"io\"' && echo '$out' | grep -q 'MB free; this scan needs about'"
check "no room: nothing created" [ -z "$(ls "$MNT")" ]
stop_daemon
# With scan.check_space off, the writers' own errors. 64 KiB: scan.json and three of the
# ~19 KiB frames fit.
rm -f "$T/trace"
start_daemon -o scan.check_space=false
out=$($CTL --json scan --wait 2>&1)
rc=$?
ev=$(last_event "$out")
id=$(field "$ev" scan)
k=$(field "$ev" frames)
check "ENOSPC on a frame: the scan fails (exit 1)" [ $rc -eq 1 ]
check "ENOSPC on a frame: code io, 'No space left on device', naming the frame" \
	sh -c "echo '$ev' | grep -q '\"code\":\"io\"' && echo '$ev' | grep -q 'frames/[a-z0-9-]*\.png: No space left on device'"
check "ENOSPC on a frame: some frames fit ($k)" sh -c "[ '$k' -ge 1 ] && [ '$k' -lt $nshots ]"
check "ENOSPC on a frame: the $k frames reported are listed and on disk" all_eq "$k" "$(frames_listed "$id")" "$(frames_on_disk "$id")"
check "ENOSPC on a frame: and intact" frames_intact "$id"
check "ENOSPC on a frame: no temporary file left" [ -z "$(find "$MNT" -name '*.tmp.*')" ]
check "ENOSPC on a frame: scan.json says failed" status_is "$id" failed
check "ENOSPC on a frame: all lights off" trace_ok "$T/trace"
check "ENOSPC on a frame: the daemon serves the next request" serving
stop_daemon
umnt

# Room for the frames, not for the maps: the solve fails writing them.
need=$(( $(du -sk "$T/replay/frames" | cut -f1) + 40 ))
mount -t tmpfs -o size=${need}k tmpfs "$MNT"
rm -f "$T/trace"
start_daemon -o scan.solve=true -o scan.check_space=false
out=$($CTL --json scan --wait 2>&1)
rc=$?
ev=$(last_event "$out")
id=$(field "$ev" scan)
check "ENOSPC on a map (${need} KiB tmpfs): the scan fails (exit 1)" [ $rc -eq 1 ]
check "ENOSPC on a map: code solve, 'No space left on device' under material/" \
	sh -c "echo '$ev' | grep -q '\"code\":\"solve\"' && echo '$ev' | grep -q 'material/.*No space left on device'"
check "ENOSPC on a map: all $nshots frames kept" all_eq $nshots "$(field "$ev" frames)" "$(frames_listed "$id")" "$(frames_on_disk "$id")"
check "ENOSPC on a map: and intact" frames_intact "$id"
check "ENOSPC on a map: the partial material is removed" [ ! -e "$MNT/$id/material" ]
check "ENOSPC on a map: scan.json says failed, not solving" status_is "$id" failed
check "ENOSPC on a map: all lights off" trace_ok "$T/trace"
check "ENOSPC on a map: the daemon serves the next request" serving
stop_daemon
umnt
finish
