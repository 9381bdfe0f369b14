#!/bin/sh
# Load over the real socket (issue 10; the timings are in `make bench`, not here): 200
# clients subscribed during a scan, with a client that never reads; a 4 MiB line with no
# newline; 500 connect/close in a row; 20 scan/cancel pairs. The daemon answers throughout,
# its memory stays bounded, no file descriptor leaks (/proc/PID/fd before and after) and
# the lights end off.
. "$(dirname "$0")/lib.sh"

fds() { ls "/proc/$DPID/fd" | wc -l; }
# ASan keeps freed memory in quarantine, and memcheck (make valgrind) its own: RSS says
# nothing there (LeakSanitizer or memcheck check leaks when the daemon exits instead).
asan=0
ldd "$B/swatchd" 2>/dev/null | grep -q libasan && asan=1
[ -n "$VG" ] && asan=1
bounded() { [ $asan -eq 1 ] || [ "$1" -lt "$2" ]; }
kib() { sed -n "s/^$1:[[:space:]]*\([0-9]*\) kB/\1/p" "/proc/$DPID/status"; }

make_replay
# 100 ms a capture: a whole scan lasts 0.7 s, so a cancel sent right after the scan lands
# mid-capture even on a loaded machine or a sanitizer build.
start_daemon -o socket.max_clients=300 -o socket.max_queue=65536 -o camera.latency_ms=100 \
	-o daemon.log_level=info
# Let the first connections' one-time allocations settle, then take the baseline.
$CTL status >/dev/null
fd0=$(fds)
rss0=$(kib VmRSS)
echo "  | baseline: $fd0 fds, VmRSS $rss0 KiB"

# ---- 200 subscribers during a scan, one client that never reads ---------------------------
"$SWARM" "$SOCK" 200 --subscribe >"$T/subs.out" 2>&1 &
spid=$!
check "200 clients subscribe" wait_for 20 grep -q '^subscribed 200$' "$T/subs.out"
"$SWARM" "$SOCK" 2000 --noread >"$T/noread.out" 2>&1 &
npid=$!
out=$($CTL scan --wait 2>&1)
check "the scan completes under that load" [ $? -eq 0 ]
wait $spid
check "all 200 subscribers saw it end" grep -q '^subscribed 200 ended 200$' "$T/subs.out"
wait $npid
check "the client that never reads is dropped" grep -q '^dropped$' "$T/noread.out"
check "all lights off" trace_ok "$T/trace"

# ---- a 4 MiB line with no newline ---------------------------------------------------------
out=$("$SWARM" "$SOCK" 4194304 --longline 2>&1)
echo "  | $out"
check "a 4 MiB line without newline: line_too_long while open, the next request answered" [ "$out" = "refused answered" ]
hwm=$(kib VmHWM)
check "memory stays bounded (VmHWM $hwm KiB < VmRSS at start + 32 MiB; not checked under ASan or valgrind)" bounded "$hwm" $((rss0 + 32768))

# ---- 500 connect/close in a row -----------------------------------------------------------
out=$("$SWARM" "$SOCK" 500 --connect-close 2>&1)
echo "  | $out"
check "500 connect/close" [ "$out" = "connected 500 failed 0" ]
check "the daemon answers after them" sh -c "$CTL status | grep -q '^state: idle'"

# ---- scan/cancel pairs --------------------------------------------------------------------
from=$(($(wc -l <"$T/trace") + 1))
bad_pairs=0
for k in 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20; do
	id=$($CTL scan 2>>"$T/pairs.err") || { bad_pairs=$((bad_pairs + 1)); continue; }
	$CTL cancel >/dev/null 2>>"$T/pairs.err" || bad_pairs=$((bad_pairs + 1))
	wait_for 5 state_is idle || bad_pairs=$((bad_pairs + 1))
	status_is "$id" cancelled || { echo "  $id: $(grep '"status"' "$T/scans/$id/scan.json")"; bad_pairs=$((bad_pairs + 1)); }
done
check "20 scan/cancel pairs: each started, cancelled, recorded cancelled" [ $bad_pairs -eq 0 ]
tail -n +$from "$T/trace" >"$T/trace.pairs"
check "lights off after each cancel" trace_ok "$T/trace.pairs"
check "the daemon answers after them" sh -c "$CTL status | grep -q '^state: idle'"

# ---- nothing leaked -----------------------------------------------------------------------
wait_for 5 sh -c "[ \$(ls /proc/$DPID/fd | wc -l) -le $fd0 ]"
fd1=$(fds)
rss1=$(kib VmRSS)
hwm=$(kib VmHWM)
echo "  | after: $fd1 fds, VmRSS $rss1 KiB, VmHWM $hwm KiB"
check "no file descriptor leaked ($fd0 before, $fd1 after)" [ "$fd1" -eq "$fd0" ]
check "memory bounded after the load (VmRSS $rss1 KiB < $rss0 + 32 MiB; not checked under ASan or valgrind)" bounded "$rss1" $((rss0 + 32768))
check "the daemon's own count: no clients left" sh -c "$CTL --json status | grep -q '\"clients\":1,'"
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
