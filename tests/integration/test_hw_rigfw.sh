#!/bin/sh
# swatchd with lights.backend=rigfw against build/rigfw-sim (the board's firmware core behind a
# Unix socket, tracing its outputs) and the mock camera: a scan (the board's own trace: one
# light per capture, in order, all off at the end), manual lights, captures longer than the
# board's watchdog (the scan's heartbeat keeps it from tripping), the simulator killed
# mid-scan (a clean failure naming the board, lights reported failed, the daemon serving) and
# a restarted simulator picked up by the next scan.
. "$(dirname "$0")/lib.sh"

SIM=$B/rigfw-sim
if [ ! -x "$SIM" ]; then
	echo "SKIP: $SIM is not built (make all)"
	exit 77
fi

SPID=
FW=$T/rigfw.sock
stop_sim() {
	if [ -n "$SPID" ]; then
		kill "${1:--TERM}" "$SPID" 2>/dev/null
		wait "$SPID" 2>/dev/null
	fi
	SPID=
}
trap 'stop_sim; cleanup' EXIT
trap 'stop_sim; cleanup; exit 1' INT TERM

start_sim() {
	"$SIM" --socket "$FW" --trace "$T/fw.trace" "$@" 2>>"$T/sim.log" &
	SPID=$!
	wait_for 5 grep -q "listening on $FW" "$T/sim.log" || { echo "FAIL - rigfw-sim did not start"; cat "$T/sim.log"; exit 1; }
}

fw_daemon() {
	start_daemon -o lights.backend=rigfw -o lights.device="unix:$FW" "$@"
}

# The simulator traces "MS lights=0xMASK backlight=B shutter=S"; hex() reads the mask (any awk).
HEX='function hex(s,  v, i, c) { sub(/^lights=0x/, "", s); v = 0
	for (i = 1; i <= length(s); i++) { c = index("0123456789abcdef", tolower(substr(s, i, 1))) - 1; v = v * 16 + c }
	return v }'

# fw_trace_ok FILE LIGHTS: the board switched lights 0..LIGHTS-1 on one at a time, in order,
# each exactly once, never two at once, and ended with everything off.
fw_trace_ok() {
	awk -v n="$2" "$HEX"'
	{ m = hex($2); last = m; lastbl = $3 }
	m != 0 { if (m != 2 ^ k) { print "  expected light " k " alone: " $0; bad = 1 } k++ }
	END { if (k != n) { print "  " k " lights switched on, expected " n; bad = 1 }
	      if (last != 0 || lastbl != "backlight=0") { print "  left on: " last " " lastbl; bad = 1 }
	      exit bad }' "$1"
}

# on_times FILE: how long each light stayed on, in ms, one a line.
on_times() {
	awk "$HEX"'{ t = $1; m = hex($2) }
	     on { printf "%d\n", t - since; on = 0 }
	     m != 0 { on = 1; since = t }' "$1"
}


# ---- 1. a scan on the board ------------------------------------------------------------
make_replay
start_sim
fw_daemon -o camera.latency_ms=20
check "the daemon speaks to the board (HELLO, watchdog 2000 ms)" wait_for 5 grep -q 'rigfw board at unix:.*watchdog 2000 ms' "$T/log"
$CTL scan --wait >"$T/out" 2>&1
check "a scan on the rigfw board completes" [ $? -eq 0 ]
check "the rig trace: the right light for every frame, all off at the end" trace_ok "$T/trace"
check "the board's trace: one light at a time, 0..5 in order, all off at the end" fw_trace_ok "$T/fw.trace" 6
check "status: lights ok" sh -c "$CTL status | grep -q 'lights  rigfw    ok: all lights off'"
: >"$T/fw.trace"
check "manual lights 2 reaches the board" sh -c "$CTL lights 2 | grep -qx 'light 2 on (others off)'"
check "the board shows light 2" grep -q 'lights=0x4 ' "$T/fw.trace"
check "lights off" sh -c "$CTL lights off | grep -qx 'all lights off'"
check "the board is off" sh -c "tail -n 1 '$T/fw.trace' | grep -q 'lights=0x0 backlight=0'"
stop_daemon
check "exit 0" [ $? -eq 0 ]

# ---- 2. captures longer than the board's watchdog ---------------------------------------
# 3 s a capture against the 2 s watchdog: only the scan's heartbeat thread, running while the
# sequencer is blocked in the camera, keeps the board from tripping and failing the scan.
make_replay -n 3 --no-dark
rm -f "$T/trace"
: >"$T/fw.trace"
fw_daemon -o lights.count=3 -o scan.dark_frame=false -o camera.latency_ms=3000
$CTL scan --wait >"$T/out" 2>&1
rc=$?
[ $rc -eq 0 ] || sed 's/^/  | /' "$T/out" | tail -n 2
check "3 s captures under a 2 s watchdog: the scan completes" [ $rc -eq 0 ]
check "no heartbeat failed" sh -c "! grep -q 'lights heartbeat' '$T/log'"
on_times "$T/fw.trace" >"$T/on"
check "every light stayed on through its capture ($(tr '\n' ' ' <"$T/on")ms)" \
	sh -c "[ \$(wc -l <'$T/on') -eq 3 ] && awk '\$1 < 2900 { exit 1 }' '$T/on'"
check "the board's trace: lights 0..2, all off at the end" fw_trace_ok "$T/fw.trace" 3
stop_daemon

# ---- 3. the simulator dies mid-scan; a restarted one is picked up -----------------------
make_replay
rm -f "$T/trace"
fw_daemon -o camera.latency_ms=400
id=$($CTL scan)
check "scan starts" [ -n "$id" ]
wait_for 10 sh -c "$CTL status | grep -q 'capture [2-4]/'"
stop_sim -KILL
wait_for 10 sh -c "$CTL status | grep -q '^state: idle'"
check "the scan failed" status_is "$id" failed
check "with code lights" grep -q '"code": "lights"' "$T/scans/$id/scan.json"
check "the error names the light controller" grep -q '"message": ".*rigfw board at unix:' "$T/scans/$id/scan.json"
n=$(grep -c '"role"' "$T/scans/$id/scan.json")
check "the frames taken are kept ($n)" [ "$n" -ge 2 ] && [ "$n" -lt 7 ]
check "status: lights NOT OK (failed), naming the board" sh -c "$CTL status | grep -q 'lights  rigfw    NOT OK (failed).*rigfw board at unix:'"
check "status keeps the scan's error" sh -c "$CTL status | grep -q \"last: $id failed (lights\""
check "the daemon is serving" sh -c "$CTL version | grep -q 'protocol 1'"
$CTL scan --wait >"$T/out" 2>&1
check "a scan without the board fails cleanly" [ $? -eq 1 ]
check "naming the board" grep -q 'lights: .*rigfw board at unix:' "$T/out"
start_sim
: >"$T/fw.trace"
$CTL scan --wait >"$T/out" 2>&1
rc=$?
[ $rc -eq 0 ] || sed 's/^/  | /' "$T/out" | tail -n 2
check "the restarted simulator is picked up by the next scan" [ $rc -eq 0 ]
check "the daemon said so" grep -q 'rigfw board at unix:.*connected again' "$T/log"
check "status: lights ok again" sh -c "$CTL status | grep -q 'lights  rigfw    ok: all lights off'"
check "the new board's trace: one light at a time, all off at the end" fw_trace_ok "$T/fw.trace" 6
stop_daemon
check "exit 0" [ $? -eq 0 ]
stop_sim
finish
