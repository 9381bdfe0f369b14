#!/bin/sh
# test_socket_activation.sh: swatchd under systemd's protocols without systemd. The daemon is
# started by systemd-socket-activate on a socket it did not bind and swatchctl talks to it
# through that socket; the sd_notify messages (READY=1, STATUS=, WATCHDOG=1, STOPPING=1) are
# read from a NOTIFY_SOCKET this test listens on, with the sender's pid from SCM_CREDENTIALS.
# Then the daemon runs without socket activation and binds socket.path itself.
# Needs systemd-socket-activate and python3 (make deps installs both).
set -u
: "${SWATCH_BUILD:?}" "${SWATCH_SRC:?}" "${SWATCH_TMP:?}"
T=$SWATCH_TMP/sockact
rm -rf "$T" && mkdir -p "$T/state" "$T/scans"
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
ok() { echo "ok: $*"; }
for c in systemd-socket-activate python3; do
	command -v $c >/dev/null || { echo "skip: $c is not installed (make deps installs it)"; exit 77; }
done
CTL=$SWATCH_BUILD/swatchctl
DAEMON=$SWATCH_BUILD/swatchd
if "$DAEMON" --help 2>&1 | grep -q 'not implemented yet'; then
	echo "skip: this tree's swatchd is still the placeholder (issue 6)"
	exit 77
fi

pids=""
cleanup() {
	for p in $pids; do kill "$p" 2>/dev/null; done
	wait 2>/dev/null
}
trap cleanup EXIT

# wait_for SECONDS COMMAND...: polls every 0.1 s until COMMAND succeeds
wait_for() {
	n=$(($1 * 10)); shift
	while [ $n -gt 0 ]; do
		"$@" && return 0
		sleep 0.1
		n=$((n - 1))
	done
	return 1
}

# The NOTIFY_SOCKET listener: one line per message field, "PID FIELD", in arrival order.
cat >"$T/notify.py" <<'PY'
import os, socket, struct, sys
path, log = sys.argv[1], sys.argv[2]
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
s.bind(path)
with open(log, "a", buffering=1) as out:
    while True:
        msg, anc, _, _ = s.recvmsg(4096, socket.CMSG_SPACE(12))
        pid = 0
        for level, kind, data in anc:
            if level == socket.SOL_SOCKET and kind == socket.SCM_CREDENTIALS:
                pid = struct.unpack("iII", data[:12])[0]
        for field in msg.decode("utf-8", "replace").split("\n"):
            if field:
                out.write("%d %s\n" % (pid, field))
PY
NOTIFY=$T/notify.sock
NLOG=$T/notify.log
: >"$NLOG"
python3 "$T/notify.py" "$NOTIFY" "$NLOG" &
pids="$pids $!"
wait_for 15 test -S "$NOTIFY" || { echo "FAIL: the notify listener did not start"; exit 1; }

# A mock rig with every path in the test's folder; the camera replays a stored scan made by
# the tests' mkscan (or, without it, by `swatch synth`, whose frames the checks would refuse).
: >"$T/swatchd.conf"
REPLAY=""
CHECK=true
if [ -x "$SWATCH_BUILD/tests/tools/mkscan" ] && "$SWATCH_BUILD/tests/tools/mkscan" -o "$T/replay" >"$T/mkscan.log" 2>&1; then
	REPLAY=$T/replay
elif "$SWATCH_BUILD/swatch" synth -o "$T/replay" --weave plain >"$T/synth.log" 2>&1 && [ -f "$T/replay/scan.json" ]; then
	REPLAY=$T/replay
	CHECK=false
else
	echo "note: neither mkscan nor swatch synth made a scan: no scan through the activated socket"
fi
set -- -c "$T/swatchd.conf" -o lights.backend=mock -o camera.backend=mock -o button.backend=none \
	-o daemon.state_dir="$T/state" -o scan.dir="$T/scans" -o scan.solve=false -o scan.settle_ms=0 \
	-o scan.check_frames=$CHECK -o camera.replay="$REPLAY" --foreground

# --- 1. socket activation: systemd-socket-activate binds, execs swatchd on the first connection
SOCK=$T/activated.sock
systemd-socket-activate -l "$SOCK" -E NOTIFY_SOCKET="$NOTIFY" -E WATCHDOG_USEC=1000000 \
	"$DAEMON" "$@" -o socket.path="$T/not-used.sock" >"$T/daemon1.log" 2>&1 &
D1=$!
pids="$pids $D1"
wait_for 5 test -S "$SOCK" || fail "systemd-socket-activate did not create $SOCK"
if timeout 20 "$CTL" -s "$SOCK" status >"$T/status1.txt" 2>&1; then
	ok "swatchctl status through the activated socket: $(head -n1 "$T/status1.txt")"
else
	cat "$T/status1.txt"
	fail "swatchctl status through the activated socket"
fi
if timeout 10 "$CTL" -s "$SOCK" --json status >"$T/status1.json" 2>&1 &&
	python3 -c 'import json,sys; [json.loads(l) for l in open(sys.argv[1]) if l.strip()]' "$T/status1.json"; then
	ok "swatchctl --json status: JSON"
else
	cat "$T/status1.json"
	fail "swatchctl --json status"
fi
[ -e "$T/not-used.sock" ] && fail "swatchd bound socket.path although it was given a socket"

wait_for 5 grep -q "^$D1 READY=1\$" "$NLOG" && ok "READY=1 from swatchd (pid $D1)" ||
	fail "no READY=1 from pid $D1"
first_status=$(grep -m1 "^$D1 STATUS=" "$NLOG" | cut -d' ' -f2-)
case $first_status in
STATUS=*idle*) ok "first status: $first_status" ;;
*) fail "first STATUS= is '$first_status', expected one saying idle" ;;
esac
# WATCHDOG_USEC=1 s: a ping every 0.5 s from the event loop
sleep 2.5
pings=$(grep -c "^$D1 WATCHDOG=1\$" "$NLOG")
if [ "$pings" -ge 3 ]; then
	ok "WATCHDOG=1 $pings times in about 2.5 s (WATCHDOG_USEC=1000000)"
else
	fail "WATCHDOG=1 $pings times in 2.5 s, expected 3 or more"
fi

# A scan through the same socket: the status follows the capture.
if [ -n "$REPLAY" ]; then
	if timeout 120 "$CTL" -s "$SOCK" scan --label sockact --wait >"$T/scan.txt" 2>&1; then
		ok "swatchctl scan --wait through the activated socket"
	else
		tail -n 20 "$T/scan.txt"
		fail "swatchctl scan --wait through the activated socket"
	fi
	if grep -q "^$D1 STATUS=capturing frame [0-9]*/[0-9]*" "$NLOG"; then
		ok "statuses during the scan: $(grep "^$D1 STATUS=" "$NLOG" | cut -d' ' -f2- | uniq | tr '\n' ';' | cut -c1-200)"
	else
		grep "^$D1 STATUS=" "$NLOG"
		fail "no STATUS=capturing frame N/M during the scan"
	fi
fi

kill -TERM "$D1"
wait "$D1"
rc=$?
[ $rc -eq 0 ] && ok "SIGTERM: swatchd exited 0" || { tail -n 20 "$T/daemon1.log"; fail "swatchd exited $rc after SIGTERM"; }
if grep -q "^$D1 STOPPING=1\$" "$NLOG"; then
	last=$(grep "^$D1 " "$NLOG" | grep -v WATCHDOG | tail -n 3 | cut -d' ' -f2- | tr '\n' ' ')
	ok "STOPPING=1 at shutdown (last messages: $last)"
else
	fail "no STOPPING=1 from pid $D1"
fi
if [ "$(grep -n "^$D1 READY=1\$" "$NLOG" | head -n1 | cut -d: -f1)" -lt \
	"$(grep -n "^$D1 STOPPING=1\$" "$NLOG" | head -n1 | cut -d: -f1)" ] 2>/dev/null; then
	ok "READY=1 came before STOPPING=1"
else
	fail "READY=1 and STOPPING=1 out of order"
fi

# --- 2. no socket activation: swatchd binds socket.path itself (still notifying, no watchdog);
# the mock camera unplugs during a scan, and the status says so
OWN=$T/own.sock
NOTIFY_SOCKET=$NOTIFY "$DAEMON" "$@" -o socket.path="$OWN" -o camera.disconnect_at=1 >"$T/daemon2.log" 2>&1 &
D2=$!
pids="$pids $D2"
if wait_for 10 test -S "$OWN" && timeout 10 "$CTL" -s "$OWN" status >"$T/status2.txt" 2>&1; then
	ok "without socket activation: swatchd bound socket.path, swatchctl status works"
else
	tail -n 20 "$T/daemon2.log" "$T/status2.txt"
	fail "swatchd without socket activation"
fi
wait_for 5 grep -q "^$D2 READY=1\$" "$NLOG" && ok "READY=1 without socket activation" ||
	fail "no READY=1 from pid $D2"
grep -q "^$D2 WATCHDOG=1\$" "$NLOG" && fail "WATCHDOG=1 sent although WATCHDOG_USEC is unset"
if [ -n "$REPLAY" ]; then
	timeout 60 "$CTL" -s "$OWN" scan --label unplug --wait >"$T/scan2.txt" 2>&1 &&
		fail "the scan succeeded although the camera unplugged"
	if wait_for 5 grep -q "^$D2 STATUS=idle, camera absent\$" "$NLOG"; then
		ok "camera unplugged mid-scan: STATUS=idle, camera absent"
	else
		grep "^$D2 STATUS=" "$NLOG"
		fail "no STATUS=idle, camera absent after the camera unplugged"
	fi
fi
kill -TERM "$D2"
wait "$D2"
rc=$?
[ $rc -eq 0 ] && ok "SIGTERM: exit 0" || fail "swatchd exited $rc after SIGTERM"
[ -e "$OWN" ] && fail "swatchd left its socket $OWN behind"

# --- 3. outside systemd entirely: no NOTIFY_SOCKET, nothing breaks
env -u NOTIFY_SOCKET -u LISTEN_FDS -u LISTEN_PID "$DAEMON" "$@" -o socket.path="$T/plain.sock" >"$T/daemon3.log" 2>&1 &
D3=$!
pids="$pids $D3"
if wait_for 10 test -S "$T/plain.sock" && timeout 10 "$CTL" -s "$T/plain.sock" status >/dev/null 2>&1; then
	ok "without NOTIFY_SOCKET: serves as usual"
else
	tail -n 20 "$T/daemon3.log"
	fail "swatchd without NOTIFY_SOCKET"
fi
kill -TERM "$D3"
wait "$D3"

# --- 4. two sockets passed: refused with a reason, exit 1, socket.path not bound instead
systemd-socket-activate -l "$T/two-a.sock" -l "$T/two-b.sock" \
	"$DAEMON" "$@" -o socket.path="$T/two.sock" >"$T/daemon4.log" 2>&1 &
D4=$!
pids="$pids $D4"
wait_for 5 test -S "$T/two-a.sock" && "$CTL" -s "$T/two-a.sock" status >/dev/null 2>&1
wait "$D4"
rc=$?
if [ $rc -eq 1 ] && grep -q '2 sockets passed' "$T/daemon4.log" && [ ! -e "$T/two.sock" ]; then
	ok "two passed sockets: $(grep -m1 'sockets passed' "$T/daemon4.log")"
else
	cat "$T/daemon4.log"
	fail "two passed sockets: exit $rc"
fi

echo "notify messages received (watchdog pings left out):"
grep -v 'WATCHDOG=1$' "$NLOG" | sed 's/^/    /'
if [ $failures -ne 0 ]; then
	echo "$failures failure(s)"
	exit 1
fi
echo "all socket-activation checks passed"
