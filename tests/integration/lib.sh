# lib.sh: helpers for the swatchd integration tests (sourced by test_daemon_*.sh, not run).
# Each test gets a scratch folder $T, a replay scan, a daemon on $SOCK started in the
# background with the mock rig, and a trap that kills the daemon whatever happens.
# Under `make valgrind` (tests/valgrind.sh) SWATCH_VALGRIND holds the memcheck command the
# daemon runs under ($SWATCHD), SWATCH_VALGRIND_CLIENTS=1 runs swatchctl ($CTL) under it too,
# and SWATCH_TIME_SCALE stretches every wait (memcheck is some 20 to 50 times slower).
set -u
B=${SWATCH_BUILD:?run through tests/run.sh}
S=${SWATCH_SRC:?run through tests/run.sh}
NAME=$(basename "$0" .sh)
T=$(mktemp -d "${SWATCH_TMP:-/tmp}/$NAME.XXXXXX")
SOCK=$T/swatchd.sock
VG=${SWATCH_VALGRIND:-}
TSCALE=${SWATCH_TIME_SCALE:-1}
SWATCHD="$VG $B/swatchd"
CTL="$B/swatchctl -s $SOCK"
[ "${SWATCH_VALGRIND_CLIENTS:-0}" = 1 ] && CTL="$VG $CTL"
MKSCAN=$B/tests/tools/mkscan
SWARM=$B/tests/tools/swarm
fails=0
DPID=

for p in "$B/swatchd" "$B/swatchctl" "$MKSCAN" "$SWARM"; do
	if [ ! -x "$p" ]; then
		echo "SKIP: $p is not built"
		exit 77
	fi
done

ok() { echo "ok - $*"; }
bad() { echo "FAIL - $*"; fails=$((fails + 1)); }
# check DESCRIPTION COMMAND...: runs the command, reports.
check() {
	desc=$1
	shift
	if "$@"; then ok "$desc"; else bad "$desc"; fi
}

cleanup() {
	if [ -n "$DPID" ] && kill -0 "$DPID" 2>/dev/null; then
		kill -KILL "$DPID" 2>/dev/null
		wait "$DPID" 2>/dev/null
	fi
}
trap cleanup EXIT
trap 'cleanup; exit 1' INT TERM

# make_replay [mkscan options]: the scan the mock camera replays, in $T/replay.
make_replay() {
	rm -rf "$T/replay"
	"$MKSCAN" -o "$T/replay" "$@" || { echo "FAIL - mkscan"; exit 1; }
}

# start_daemon [swatchd options]: starts swatchd in the foreground (in the background of
# this shell), waits for its socket.
start_daemon() {
	echo "--- swatchd $*" >>"$T/log"
	$SWATCHD --foreground -o socket.path="$SOCK" -o scan.dir="$T/scans" \
		-o camera.replay="$T/replay" -o daemon.state_dir="$T/state" -o rig.trace="$T/trace" \
		-o scan.settle_ms=0 -o scan.solve=false -o daemon.log_level=debug "$@" >>"$T/log" 2>&1 &
	DPID=$!
	i=0
	while [ $i -lt $((100 * TSCALE)) ]; do
		if [ -S "$SOCK" ] && $CTL version >/dev/null 2>&1; then
			return 0
		fi
		if ! kill -0 "$DPID" 2>/dev/null; then
			echo "FAIL - swatchd exited at start"
			tail -n 20 "$T/log"
			exit 1
		fi
		sleep 0.05
		i=$((i + 1))
	done
	echo "FAIL - swatchd did not listen on $SOCK within $((5 * TSCALE)) s"
	tail -n 20 "$T/log"
	exit 1
}

# stop_daemon [SIGNAL]: signals the daemon (TERM) and returns its exit status.
stop_daemon() {
	kill -"${1:-TERM}" "$DPID"
	wait "$DPID"
	rc=$?
	DPID=
	return $rc
}

# wait_for SECONDS COMMAND...: polls until the command succeeds, for SECONDS (times
# SWATCH_TIME_SCALE) of wall time however long each try takes.
wait_for() {
	end=$(($(date +%s) + $1 * TSCALE + 1))
	shift
	while :; do
		if "$@" >/dev/null 2>&1; then return 0; fi
		[ "$(date +%s)" -lt $end ] || return 1
		sleep 0.05
	done
}

# trace_ok FILE [BACKDROP_MASK]: every capture had exactly its light on (dark: none;
# backdrop and clean frames: BACKDROP_MASK, default 63) and the last line left all off.
trace_ok() {
	awk -v bm="${2:-63}" '
	/^lights / { m = $2; seen = 1; next }
	/^capture light / { if (m != 2 ^ $3) { print "  " $0 " with lights " m; bad = 1 } next }
	/^capture dark/ { if (m != 0) { print "  " $0 " with lights " m; bad = 1 } next }
	/^capture / { if (m != bm) { print "  " $0 " with lights " m; bad = 1 } next }
	END { if (!seen || m != 0) { print "  lights left at " m; bad = 1 } exit bad }' "$1"
}

captures() { grep -c '^capture' "$1"; }
status_is() { grep -q "\"status\": \"$2\"" "$T/scans/$1/scan.json"; }
state_is() { $CTL status | grep -q "^state: $1"; }

finish() {
	if [ $fails -gt 0 ]; then
		echo "$fails check(s) failed; the daemon's log:"
		tail -n 40 "$T/log"
		exit 1
	fi
	echo "all checks passed"
	exit 0
}
