#!/bin/sh
# A full scan on the mock rig over the real socket: swatchctl scan --wait, the frames, the
# trace (the right light for every frame, all off at the end), scans, show, status, manual
# lights, busy while a scan runs, and a clean SIGTERM when idle.
. "$(dirname "$0")/lib.sh"

make_replay --perforated
start_daemon -o camera.latency_ms=20

out=$($CTL scan --label linen --wait 2>&1)
rc=$?
echo "$out" | sed 's/^/  | /'
check "scan --wait exits 0" [ $rc -eq 0 ]
id=$(echo "$out" | sed -n 's/^done: //p')
check "the scan id carries the label" sh -c "echo '$id' | grep -q -- '-linen\$'"
check "scan.json says done" status_is "$id" done
check "7 frames were written (dark + 6 lights)" [ "$(ls "$T/scans/$id/frames" | wc -l)" -eq 7 ]
check "the trace has 7 captures" [ "$(captures "$T/trace")" -eq 7 ]
check "the trace: the right light for every frame, all off at the end" trace_ok "$T/trace"
check "plain progress lines when not a terminal" sh -c "echo '$out' | grep -q '^capture 7/7'"
check "scans lists it as done" sh -c "$CTL scans | grep '$id' | grep -q done"
check "show gives its folder" sh -c "$CTL show '$id' | grep -q 'dir: $T/scans/$id'"
check "show --json has the manifest" sh -c "$CTL --json show '$id' | grep -q '\"format\":\"swatch-scan/1\"'"
check "status is idle, last scan done" sh -c "$CTL status | grep -q 'last: $id done'"

check "lights 3 switches light 3 alone on" sh -c "$CTL lights 3 | grep -qx 'light 3 on (others off)'"
check "the trace shows it" [ "$(tail -n 1 "$T/trace")" = "lights 8" ]
check "lights off" sh -c "$CTL lights off | grep -qx 'all lights off'"
check "lights 6 does not exist" sh -c "! $CTL lights 6 2>/dev/null"

# While a scan runs (parked deterministically: a perforated scan waits for the operator):
# a second scan is busy, manual lights are refused, status tells the step; cancel ends it.
id2=$($CTL scan --perforated)
check "the perforated scan waits for the operator" wait_for 10 state_is waiting
check "a second scan while one runs is refused with busy" sh -c "$CTL scan 2>&1 | grep -q '^swatchctl: busy'"
check "swatchctl exits 1 on busy" sh -c "$CTL scan 2>/dev/null; [ \$? -eq 1 ]"
check "calibrate is busy too" sh -c "$CTL calibrate 2>&1 | grep -q busy"
check "manual lights are refused while scanning" sh -c "$CTL lights 1 2>&1 | grep -q busy"
check "status shows the scan and its step" sh -c "$CTL status | grep -q 'scan: $id2 (capture 7/9)'"
check "cancel while waiting" $CTL cancel
check "the scan ends cancelled" wait_for 10 status_is "$id2" cancelled
check "its 7 frames are kept" [ "$(grep -c '"role"' "$T/scans/$id2/scan.json")" -eq 7 ]
check "the trace is still right" trace_ok "$T/trace"
check "the json stream ends with a done event" sh -c "$CTL --json scan --wait | tail -n 1 | grep -q '\"event\":\"done\"'"
check "version" sh -c "$CTL version | grep -q 'protocol 1'"
check "config is readable" sh -c "$CTL config | grep -q '\"replay\": \"$T/replay\"'"

stop_daemon
check "SIGTERM when idle: exit 0" [ $? -eq 0 ]
check "the socket is removed" [ ! -e "$SOCK" ]
check "swatchctl without a daemon exits 3" sh -c "$CTL status 2>/dev/null; [ \$? -eq 3 ]"
finish
