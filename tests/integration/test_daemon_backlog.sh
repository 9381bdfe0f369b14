#!/bin/sh
# test_daemon_backlog.sh: bursts of connections queue in the listen backlog instead of
# failing. The client is Python with socket timeouts (connect_burst.py): its connect does not
# wait for room in a full backlog, it fails at once with EAGAIN. 500 connect/close as fast as
# they go; then 500 connections (each sending a request) made while the daemon is stopped, so
# that none is accepted until it runs again: all must connect, and all be answered.
. "$(dirname "$0")/lib.sh"
command -v python3 >/dev/null || { echo "SKIP: python3 is not installed (make deps installs it)"; exit 77; }
BURST="python3 $S/tests/integration/connect_burst.py"

make_replay
start_daemon -o socket.max_clients=600 -o daemon.log_level=info

# ---- 500 connect/close --------------------------------------------------------------------
out=$($BURST "$SOCK" 500 --connect-close 2>&1)
echo "$out" | sed 's/^/  | /'
check "500 connect/close with a timeout socket: none refused" [ "$(echo "$out" | head -n 1)" = "connected 500 failed 0" ]
check "the daemon answers after them" sh -c "$CTL status | grep -q '^state: idle'"

# ---- 500 connections while the daemon accepts none ----------------------------------------
mkfifo "$T/go"
kill -STOP "$DPID"
$BURST "$SOCK" 500 --hold <"$T/go" >"$T/hold.out" 2>&1 &
bpid=$!
exec 3>"$T/go"
wait_for 30 grep -q '^held ' "$T/hold.out"
kill -CONT "$DPID"
echo >&3
exec 3>&-
wait $bpid
rc=$?
sed 's/^/  | /' "$T/hold.out"
check "500 connections made while swatchd was stopped: all queued" grep -q '^held 500 failed 0$' "$T/hold.out"
check "and each answered once it ran again" grep -q '^answered 500 of 500$' "$T/hold.out"
check "connect_burst exit 0" [ $rc -eq 0 ]
check "the daemon answers after them" sh -c "$CTL status | grep -q '^state: idle'"

stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
