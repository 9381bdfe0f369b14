#!/bin/sh
# Failures over the real socket: the camera fails at shot 3 (error event, all lights off,
# frames 0-2 kept, scan.json records the error, the daemon still answers), a corrupt
# download, cancel mid-capture, a client that disconnects mid-scan.
. "$(dirname "$0")/lib.sh"

make_replay
start_daemon -o camera.fail_at=3
out=$($CTL --json scan --wait)
rc=$?
echo "$out" | tail -n 1 | sed 's/^/  | /'
check "scan --wait exits 1 on a failed scan" [ $rc -eq 1 ]
ev=$(echo "$out" | grep '"event":"error"')
check "an error event with code camera" sh -c "echo '$ev' | grep -q '\"code\":\"camera\"'"
check "the error names the light (capture 3 = light 2)" sh -c "echo '$ev' | grep -q 'light 2'"
check "the event tells 3 frames were kept" sh -c "echo '$ev' | grep -q '\"frames\":3'"
id=$(echo "$ev" | sed 's/.*"scan":"\([^"]*\)".*/\1/')
check "scan.json says failed" status_is "$id" failed
check "scan.json records the camera error" grep -q '"code": "camera"' "$T/scans/$id/scan.json"
check "frames 0-2 are kept and listed" [ "$(grep -c '"role"' "$T/scans/$id/scan.json")" -eq 3 ]
check "dark, light-0, light-1 on disk" sh -c "cd '$T/scans/$id/frames' && [ -f dark.png ] && [ -f light-0.png ] && [ -f light-1.png ]"
check "all lights off at the end" trace_ok "$T/trace"
check "the daemon still answers" sh -c "$CTL status | grep -q '^state: idle'"
check "status keeps the error" sh -c "$CTL status | grep -q \"last: $id failed (camera\""
check "scans lists it failed" sh -c "$CTL scans | grep '$id' | grep -q failed"
stop_daemon
check "exit 0" [ $? -eq 0 ]

rm -f "$T/trace"
start_daemon -o camera.corrupt_at=2
$CTL scan --wait >/dev/null 2>"$T/err"
check "a corrupt download fails the scan" [ $? -eq 1 ]
check "with code frame, naming light 1" grep -q 'frame: light 1' "$T/err"
check "all lights off" trace_ok "$T/trace"
stop_daemon

rm -f "$T/trace"
start_daemon -o camera.latency_ms=400
id=$($CTL scan)
check "scan starts" [ -n "$id" ]
wait_for 5 sh -c "$CTL status | grep -q 'capture [2-5]/'"
check "cancel mid-capture is accepted" $CTL cancel
check "the scan ends cancelled" wait_for 5 status_is "$id" cancelled
check "the daemon is idle again" wait_for 5 state_is idle
n=$(grep -c '"role"' "$T/scans/$id/scan.json")
check "the frames taken are kept ($n)" [ "$n" -ge 1 ] && [ "$n" -lt 7 ]
check "all lights off after cancel" trace_ok "$T/trace"
check "cancel when idle: not_running, exit 1" sh -c "$CTL cancel 2>&1 | grep -q not_running"

# A client that disconnects mid-scan does not disturb the scan or the daemon.
$CTL scan --wait >/dev/null 2>&1 &
cpid=$!
wait_for 5 sh -c "$CTL status | grep -q 'capture [1-9]/'"
kill -KILL $cpid
wait $cpid 2>/dev/null
check "the daemon answers after the client vanished" sh -c "$CTL status | grep -q '^state: capturing'"
check "the scan still completes" wait_for 10 sh -c "$CTL status | grep -q 'last: .* done'"
check "all lights off" trace_ok "$T/trace"
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
