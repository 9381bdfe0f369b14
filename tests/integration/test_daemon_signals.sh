#!/bin/sh
# Signals: SIGTERM mid-scan (lights off, the scan marked interrupted, exit 0), SIGKILL
# mid-scan and a restart (the scan is listed as interrupted), SIGHUP reloads the config.
. "$(dirname "$0")/lib.sh"

make_replay
start_daemon -o camera.latency_ms=400
id=$($CTL scan)
wait_for 5 sh -c "$CTL status | grep -q 'capture [2-5]/'"
stop_daemon TERM
check "SIGTERM mid-scan: exit 0" [ $? -eq 0 ]
check "the scan is marked interrupted" status_is "$id" interrupted
check "scan.json records why" grep -q '"code": "interrupted"' "$T/scans/$id/scan.json"
check "all lights off" trace_ok "$T/trace"
check "the socket is gone" [ ! -e "$SOCK" ]

start_daemon -o camera.latency_ms=400
id2=$($CTL scan)
wait_for 5 sh -c "$CTL status | grep -q 'capture [2-5]/'"
stop_daemon KILL
check "scan.json still says capturing after SIGKILL" status_is "$id2" capturing
start_daemon
check "after a restart, the killed scan is listed interrupted" sh -c "$CTL scans | grep '$id2' | grep -q interrupted"
check "and its scan.json says so" status_is "$id2" interrupted
check "the earlier interrupted scan stays interrupted" status_is "$id" interrupted
check "a new scan works" sh -c "$CTL scan --wait >/dev/null"
stop_daemon
check "exit 0" [ $? -eq 0 ]

# SIGHUP: the file is read again (and -o overrides applied again).
cat >"$T/swatchd.conf" <<CONF
[rig]
name = first
CONF
start_daemon -c "$T/swatchd.conf"
check "rig.name from the file" sh -c "$CTL status | grep -q '^rig: first'"
sed -i 's/first/second/' "$T/swatchd.conf"
kill -HUP "$DPID"
check "SIGHUP reloads it" wait_for 3 sh -c "$CTL status | grep -q '^rig: second'"
echo "[nonsense" >>"$T/swatchd.conf"
kill -HUP "$DPID"
sleep 0.3
check "a broken file keeps the old config" sh -c "$CTL status | grep -q '^rig: second'"
check "and says why in the log" wait_for 2 grep -q 'keeping the old configuration' "$T/log"
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
