#!/bin/sh
# swatchctl as an operator meets it: every command's --help without the daemon; unknown
# options named with their command; prompts reaching a pipe while the scan waits; version
# with and without the daemon; lights in the operator's words; cancel saying what it
# cancelled; an end said once, plurals right; Ctrl-C on `scan --wait` on a real terminal
# (script(1) gives it one): the first cancels and waits for the daemon (lights off), the
# second detaches; watch's progress line on a terminal and its exit when the daemon stops;
# the man page's jq example, run.
. "$(dirname "$0")/lib.sh"

MAN=$S/man/swatchctl.1
# on_tty OUT COMMAND: runs COMMAND on a pseudo-terminal in the background ($TTYPID), its
# output in OUT; `key C` types C on that terminal (\003 is Ctrl-C). SIGINT is reset to its
# default: a background job of this shell starts with it ignored, and swatchctl leaves an
# ignored SIGINT ignored.
[ -p "$T/keys" ] || mkfifo "$T/keys"
exec 3<>"$T/keys"
on_tty() {
	out=$1
	shift
	env --default-signal=INT script -qfec "exec $*" /dev/null <"$T/keys" >"$out" 2>&1 &
	TTYPID=$!
}
key() { printf "$1" >&3; }
# plain FILE: FILE.txt, FILE without the terminal's carriage returns and erase-line sequences.
plain() { tr '\r' '\n' <"$1" | sed 's/\x1b\[K//g; /^$/d' >"$1.txt"; }

# ---- --help, -h, bad options: no daemon is asked (there is none yet: a request would exit 3)
for cmd in status scan calibrate cancel continue lights scans show watch config version raw; do
	for h in --help -h; do
		$CTL $cmd $h >"$T/help.out" 2>"$T/help.err"
		rc=$?
		check "$cmd $h: exit 0, its usage on stdout, nothing on stderr" \
			sh -c "[ $rc -eq 0 ] && grep -q '^usage: swatchctl .* $cmd' '$T/help.out' && [ ! -s '$T/help.err' ]"
	done
done
$CTL scan --help >"$T/help.out"
for o in --label --perforated --wait -h; do
	check "scan --help lists $o" grep -q -- "^  $o" "$T/help.out"
done
check "scan --help says what Ctrl-C does" grep -q 'Ctrl-C cancels the scan' "$T/help.out"
check "calibrate --help lists --wait" sh -c "$CTL calibrate --help | grep -q -- '^  --wait'"
check "show x --help: the help wins, exit 0" sh -c "$CTL show x --help | grep -q '^usage: .* show SCAN'"
$CTL scan --bogus >"$T/bad.out" 2>"$T/bad.err"
check "scan --bogus: exit 2" [ $? -eq 2 ]
check "and the error names the option and the command" grep -q "^swatchctl: scan: unknown option '--bogus'" "$T/bad.err"
check "and nothing on stdout" [ ! -s "$T/bad.out" ]
check "show --frobnicate=1: names the option" sh -c "$CTL show --frobnicate=1 2>&1 >/dev/null | grep -q \"^swatchctl: show: unknown option '--frobnicate'\""
check "scan --label without a value: says so" sh -c "$CTL scan --label 2>&1 | grep -q \"scan: option '--label' needs a value\""
check "lights x: names the value" sh -c "$CTL lights x 2>&1 | grep -q \"lights: 'x' is not a light number\""
check "status extra: names the argument" sh -c "$CTL status extra 2>&1 | grep -q \"status: takes no argument, got 'extra'\""

# bash completion offers, after each command, the options its --help lists
if command -v bash >/dev/null; then
	for cmd in status scan calibrate cancel continue lights scans show watch config version raw; do
		want=$($CTL $cmd --help | awk '/^  -/ { sub(/^  /, ""); sub(/  .*/, ""); n = split($0, o, ", ");
			for (i = 1; i <= n; i++) { split(o[i], w, " "); print w[1] } }' | sort | tr '\n' ' ')
		got=$(bash -c '. "$1"; COMP_WORDS=(swatchctl "$2" -); COMP_CWORD=2; _swatchctl; printf "%s\n" "${COMPREPLY[@]}"' \
			sh "$S/completion/swatchctl.bash" "$cmd" | sort | tr '\n' ' ')
		check "completion of '$cmd -': $want" [ "$got" = "$want" ]
	done
fi

# ---- version without the daemon: the client's, exit 3
out=$($CTL version 2>"$T/ver.err")
rc=$?
check "version, no daemon: exit 3" [ $rc -eq 3 ]
check "still prints swatchctl's version" sh -c "echo '$out' | grep -qx 'swatchctl [0-9][0-9.]*, protocol 1'"
check "and says it cannot connect" grep -q '^swatchctl: cannot connect to swatchd' "$T/ver.err"

# ---- the daemon: a perforated replay, a slow camera (cancels land mid-capture)
make_replay --perforated
start_daemon -o camera.latency_ms=250 -o button.backend=mock -o button.fifo="$T/button"

out=$($CTL version)
check "version: swatchctl's line, then the daemon's" sh -c "echo '$out' | sed -n 1p | grep -qx 'swatchctl [0-9][0-9.]*, protocol 1' && echo '$out' | sed -n 2p | grep -qx 'swatchd [0-9][0-9.]*, protocol 1'"
check "version --json: the daemon's reply alone, as it is" sh -c "[ \$($CTL --json version | wc -l) -eq 1 ] && $CTL --json version | grep -q '\"daemon\":\"swatchd '"
check "show --help with the daemon up: the help, no not_found" sh -c "$CTL show --help 2>&1 | grep -q '^usage:' && ! $CTL show --help 2>&1 | grep -q not_found"

check "lights 2: light 2 on (others off)" sh -c "[ \"\$($CTL lights 2)\" = 'light 2 on (others off)' ]"
check "status: the lights in words too" sh -c "$CTL status | grep -q '^  lights .*: light 2 on (others off)'"
check "lights --json keeps the mask" sh -c "$CTL --json lights 2 | grep -q '\"mask\":4'"
check "lights off: all lights off" sh -c "[ \"\$($CTL lights off)\" = 'all lights off' ]"

# ---- prompts reach a pipe while the scan waits for them
($CTL scan --perforated --wait | cat >"$T/pipe.out"; echo done >"$T/pipe.rc") &
check "scan --perforated --wait waits for the black backdrop" wait_for 10 state_is waiting
check "its prompt is in the pipe while it waits" wait_for 2 grep -q '^waiting: put the black backdrop' "$T/pipe.out"
check "with the progress so far" grep -q '^capture [0-9]/' "$T/pipe.out"
out=$($CTL continue)
check "continue says which scan goes on" sh -c "echo '$out' | grep -q '^20.* goes on$'"
check "the white backdrop's prompt too" wait_for 5 grep -q '^waiting: put the white backdrop' "$T/pipe.out"
printf x >"$T/button"
check "the scan ends" wait_for 10 test -s "$T/pipe.rc"
check "its end is in the pipe" grep -q '^done: ' "$T/pipe.out"

# ---- cancel: says what it cancelled; the end said once; nothing running: says so
id=$($CTL scan)
wait_for 5 sh -c "$CTL status | grep -q 'capture [1-5]/'"
out=$($CTL cancel)
check "cancel: exit 0, names the scan" sh -c "[ $? -eq 0 ] && echo '$out' | grep -q '^cancelling $id'"
check "the scan ends cancelled" wait_for 5 status_is "$id" cancelled
wait_for 5 state_is idle
me=$(id -un)
check "status: last: ID cancelled, said once, and who asked" \
	sh -c "$CTL status | grep -qx 'last: $id cancelled (cancel requested by swatchctl, pid [0-9]*, user $me)'"
check "scans: cancelled, said once, and who asked" \
	sh -c "$CTL scans | grep '^$id ' | grep -q 'cancelled *[0-9]* frames  cancel requested by swatchctl, pid [0-9]*, user $me\$'"
check "scan.json: the message says who asked" grep -q "\"message\": \"cancel requested by swatchctl, pid [0-9]*, user $me\"" "$T/scans/$id/scan.json"
check "the trace: all off after cancel" trace_ok "$T/trace"
$CTL cancel >"$T/c.out" 2>"$T/c.err"
check "cancel with nothing running: exit 1, says no scan is running" sh -c "[ $? -eq 1 ] && grep -q 'no scan is running' '$T/c.err'"

# ---- Ctrl-C on scan --wait, on a terminal
on_tty "$T/tty1.out" $CTL scan --wait
check "scan --wait on a terminal captures" wait_for 5 sh -c "$CTL status | grep -q 'capture [1-5]/'"
key '\003'
wait $TTYPID
rc=$?
plain "$T/tty1.out"
O=$T/tty1.out.txt
id=$(sed -n 's/^scan \([^ ]*\) in .*/\1/p' "$O")
check "the first Ctrl-C: exit 5 (cancelled)" [ $rc -eq 5 ]
check "it said it was cancelling, and how to detach" grep -q "^swatchctl: cancelling $id (Ctrl-C again to detach)" "$O"
check "it waited for the daemon: cancelled (Ctrl-C), the frames kept" sh -c "grep -q '^$id cancelled (Ctrl-C)' '$O' && grep -q '^  kept: .* in $T/scans/$id' '$O'"
check "and the lights the daemon reports: all off" grep -q '^  lights: *all lights off' "$O"
check "scan.json says cancelled" status_is "$id" cancelled
check "the daemon is idle when it returns" state_is idle
check "the trace: all off" trace_ok "$T/trace"
check "the daemon's log says it once: scan ID cancelled: cancel requested by ..., N frame(s) kept" \
	grep -Eq "scan $id cancelled: cancel requested by .*; [0-9]+ frames? kept in " "$T/log"
check "the daemon's log has no 'cancelled (cancelled)' and no '1 frames'" \
	sh -c "! grep -Eq 'cancelled \\(cancelled\\)|[^0-9]1 frames' '$T/log'"


# Ctrl-C on `scan --wait | tee log`: the Ctrl-C ends tee too; swatchctl still sees the
# cancel through (its next line to the pipe does not kill it). The shell on that terminal
# survives it (a trap), as an operator's interactive shell does.
on_tty "$T/tty3.out" "sh -c 'trap : INT; $CTL scan --wait 2>$T/tee.err | tee $T/tee.out; wait'"
wait_for 5 sh -c "$CTL status | grep -q 'capture [1-5]/'"
key '\003'
wait $TTYPID
id=$(sed -n 's/^scan \([^ ]*\) in .*/\1/p' "$T/tee.out")
check "| tee, Ctrl-C: swatchctl waited for the cancel" wait_for 5 grep -q "^$id cancelled (Ctrl-C)" "$T/tee.err"
check "| tee, Ctrl-C: the scan ended cancelled" wait_for 5 status_is "$id" cancelled
wait_for 5 state_is idle
# and a reader that goes away by itself still ends swatchctl at its next line, as SIGPIPE
# did: `| head -n 1` returns while the scan goes on
$CTL scan --wait | head -n 1 >"$T/head.out"
check "| head -n 1: returns while the scan still runs" sh -c "$CTL status | grep -q '^state: capturing'"
wait_for 10 state_is idle

# ---- watch: a progress line on a terminal, exit 4 when the daemon stops (pipe and terminal)
on_tty "$T/watch.tty" $CTL watch
wpid=$TTYPID
$CTL watch >"$T/watch.pipe" 2>"$T/watch.err" &
ppid=$!
wait_for 5 sh -c "grep -q '^state idle' '$T/watch.pipe' && grep -q 'state idle' '$T/watch.tty'"
id=$($CTL scan)
wait_for 20 status_is "$id" done
plain "$T/watch.tty"
check "watch on a terminal: the progress line, with the scan" grep -q "\[#*\.*\] capture *[1-7]/7  $id" "$T/watch.tty.txt"
check "watch to a pipe: a progress line each" grep -q "^progress $id capture 7/7" "$T/watch.pipe"
check "and the end" grep -q "^done $id " "$T/watch.pipe"

# ---- the man page's jq example
ex=$(sed -n 's/\\-/-/g; s/^\(swatchctl --json scans | jq .*\)$/\1/p' "$MAN")
check "the man page has the jq example" [ -n "$ex" ]
got=$(sh -c "$(echo "$ex" | sed "s|^swatchctl|$CTL|")" | sort)
want=$(ls "$T/scans" | sort)
check "which prints the scan ids" [ "x$got" = "x$want" ]
check "(there are some)" [ -n "$want" ]

stop_daemon
check "exit 0" [ $? -eq 0 ]
wait $ppid
check "watch to a pipe exits 4 when the daemon stops" [ $? -eq 4 ]
check "saying the daemon closed the connection" grep -q 'swatchd closed the connection' "$T/watch.err"
wait $wpid
check "watch on a terminal exits 4 too" [ $? -eq 4 ]
check "the man page says watch exits 4 when the daemon stops" sh -c "sed -n '/^\.B watch\$/,/^\.TP/p' '$MAN' | grep -q 'status 4'"

# ---- plurals: a scan that kept one frame
rm -f "$T/trace"
start_daemon -o camera.fail_at=1
$CTL scan --wait >/dev/null 2>"$T/one.err"
check "a camera failing at the second shot: exit 1" [ $? -eq 1 ]
check "kept: 1 frame, not 1 frames" sh -c "grep -q '^  kept: *1 frame in ' '$T/one.err'"
check "scans: 1 frame" sh -c "$CTL scans | grep failed | grep -q ' 1 frame  *camera: '"
check "the failure said once: failed (camera: ...)" grep -q ' failed (camera: ' "$T/one.err"
stop_daemon

# ---- a second Ctrl-C: a camera slow enough (1.5 s a shot) that the scan is still stopping
start_daemon -o camera.latency_ms=1500
on_tty "$T/tty2.out" $CTL scan --wait
wait_for 5 sh -c "$CTL status | grep -q 'capture [1-5]/'"
key '\003'
wait_for 5 grep -q 'cancelling' "$T/tty2.out"
key '\003'
wait $TTYPID
rc=$?
check "it returned at once, the scan still stopping" sh -c "$CTL status | grep -q '^state: capturing'"
plain "$T/tty2.out"
O=$T/tty2.out.txt
id=$(sed -n 's/^scan \([^ ]*\) in .*/\1/p' "$O")
check "a second Ctrl-C detaches: exit 130" [ $rc -eq 130 ]
check "saying what becomes of the scan" grep -q "^swatchctl: detached; scan $id is stopping" "$O"
check "which the first one's cancel still stops" wait_for 10 status_is "$id" cancelled
wait_for 10 state_is idle
stop_daemon
finish
