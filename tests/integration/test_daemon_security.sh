#!/bin/sh
# Security over the real socket (issue 10): socket.mode and socket.group on the socket file;
# the SO_PEERCRED allow-lists (socket.allow_users, socket.allow_groups) against a client
# running as nobody (setpriv: needs root, those cases skip otherwise); labels and show ids
# that try to leave scan.dir (../, absolute paths, NUL bytes, very long, non-ASCII) refused
# with their error codes and nothing written outside scan.dir.
. "$(dirname "$0")/lib.sh"

# The socket in a folder anyone may traverse, so that the file's own mode is what decides.
SD=$(mktemp -d /tmp/swatch-sec.XXXXXX)
chmod 755 "$SD"
SOCK=$SD/swatchd.sock
CTL="$B/swatchctl -s $SOCK"
trap 'cleanup; rm -rf "$SD"' EXIT
raw() { printf '%s\n' "$@" | $CTL raw; }
expect() { # expect CODE LINE...
	code=$1
	shift
	raw "$@" | grep -q "\"code\":\"$code\""
}

make_replay
mkdir -p "$T/scans"
touch "$T/stamp"
sleep 0.01

# ---- mode and group -----------------------------------------------------------------------
start_daemon -o socket.mode=0640 -o socket.group=nogroup
check "socket.mode=0640 is applied" [ "$(stat -c %a "$SOCK")" = 640 ]
check "socket.group=nogroup is applied" [ "$(stat -c %G "$SOCK")" = nogroup ]
check "it is a socket owned by the daemon's user" [ "$(stat -c '%F %u' "$SOCK")" = "socket $(id -u)" ]
stop_daemon
start_daemon -o socket.mode=0600 -o socket.group=65534
check "socket.mode=0600 is applied" [ "$(stat -c %a "$SOCK")" = 600 ]
check "socket.group by number" [ "$(stat -c %g "$SOCK")" = 65534 ]
stop_daemon
$SWATCHD --foreground -o socket.path="$SOCK" -o scan.dir="$T/scans" -o camera.replay="$T/replay" \
	-o socket.group=no-such-group-here >"$T/bad.log" 2>&1
check "an unknown socket.group: swatchd exits 1" [ $? -eq 1 ]
check "and says why" grep -q "socket.group: no group 'no-such-group-here'" "$T/bad.log"
check "and leaves no socket behind" [ ! -e "$SOCK" ]

# ---- SO_PEERCRED allow-lists ---------------------------------------------------------------
if [ "$(id -u)" -ne 0 ] || ! command -v setpriv >/dev/null; then
	echo "note: not root or no setpriv: the allow-list cases (a client as nobody) are skipped"
else
	NOBODY="setpriv --reuid=nobody --regid=nogroup --clear-groups"
	asnobody() { printf '{"id": 1, "cmd": "status"}\n' | $NOBODY $B/swatchctl -s "$SOCK" raw 2>&1; }
	if ! $NOBODY true 2>/dev/null; then
		echo "note: setpriv cannot switch to nobody here: the allow-list cases are skipped"
	else
		start_daemon -o socket.mode=0600
		out=$(asnobody)
		check "mode 0600: nobody cannot connect (the kernel refuses: EACCES)" sh -c "echo '$out' | grep -qi 'permission denied'"
		stop_daemon

		start_daemon -o socket.mode=0666
		out=$(asnobody)
		check "no allow-lists, mode 0666: nobody gets in" sh -c "echo '$out' | grep -q '\"ok\":true'"
		stop_daemon

		start_daemon -o socket.mode=0666 -o socket.allow_users=root
		from=$(wc -l <"$T/log")
		out=$(asnobody)
		echo "  | $out"
		check "allow_users=root: nobody is refused with code denied" sh -c "echo '$out' | grep -q '\"code\":\"denied\"'"
		check "the refusal is logged with the peer's uid" grep -q "uid 65534 gid 65534 is not allowed" "$T/log"
		check "root still gets in" sh -c "$CTL status | grep -q '^state: idle'"
		$NOBODY $B/swatchctl -s "$SOCK" status >"$T/nobody.out" 2>&1
		check "swatchctl status as nobody exits 1" [ $? -eq 1 ]
		check "and prints the daemon's reason, not a broken pipe" grep -q '^swatchctl: denied: ' "$T/nobody.out"
		check "a refused client never reached the dispatcher" [ "$(tail -n +"$from" "$T/log" | grep -c 'client #[0-9]*: status')" -eq 1 ]
		stop_daemon

		start_daemon -o socket.mode=0666 -o socket.allow_users=nobody
		out=$(asnobody)
		check "allow_users=nobody: nobody's status is answered" sh -c "echo '$out' | grep -q '\"ok\":true'"
		stop_daemon

		start_daemon -o socket.mode=0666 -o socket.allow_users=65534
		out=$(asnobody)
		check "allow_users=65534 (by uid): nobody gets in" sh -c "echo '$out' | grep -q '\"ok\":true'"
		stop_daemon

		start_daemon -o socket.mode=0666 -o socket.allow_groups=nogroup
		out=$(asnobody)
		check "allow_groups=nogroup (nobody's primary group): nobody gets in" sh -c "echo '$out' | grep -q '\"ok\":true'"
		stop_daemon

		start_daemon -o socket.mode=0666 -o socket.allow_users=root -o socket.allow_groups=daemon
		out=$(asnobody)
		check "allow_groups=daemon, allow_users=root: nobody is refused (denied)" sh -c "echo '$out' | grep -q '\"code\":\"denied\"'"
		stop_daemon

		# SIGHUP re-reads the lists.
		cat >"$T/sec.conf" <<CONF
[socket]
allow_users = root
CONF
		start_daemon -c "$T/sec.conf" -o socket.mode=0666
		out=$(asnobody)
		check "from a file: nobody refused" sh -c "echo '$out' | grep -q '\"code\":\"denied\"'"
		sed -i 's/^allow_users = root/allow_users = root, nobody/' "$T/sec.conf"
		kill -HUP "$DPID"
		wait_for 3 grep -q 'configuration reloaded' "$T/log"
		out=$(asnobody)
		check "after SIGHUP adds nobody: nobody gets in" sh -c "echo '$out' | grep -q '\"ok\":true'"
		stop_daemon
	fi
fi

# ---- client data never leaves scan.dir ----------------------------------------------------
start_daemon -o socket.max_line=65536
long=$(head -c 5000 /dev/zero | tr '\0' a)
for label in '/tmp/evil' '/' '../evil' 'a/../../evil' './x' '..' '~root' 'a b' '$(touch evil)' \
	'`touch evil`' 'a;touch evil' 'caf\u00e9' 'a\nb' "$long"; do
	check "label '$(printf '%s' "$label" | cut -c1-24 | sed 's,\\,\\\\,g')' refused: bad_label" \
		expect bad_label "{\"id\": 1, \"cmd\": \"scan\", \"label\": \"$label\"}"
done
check "label with a NUL byte refused (bad_json: NUL is not accepted in strings)" \
	expect bad_json '{"id": 1, "cmd": "scan", "label": "a\u0000/../evil"}'
check "a label that is not a string: bad_argument" expect bad_argument '{"id": 1, "cmd": "scan", "label": ["..", "evil"]}'
for id in '../' '..' '.' '/etc' '/etc/passwd' "../$(basename "$T")" 'a/../../x' '.hidden' '' \
	"$long" 'x%2f..' 'caf\u00e9'; do
	check "show '$(printf '%s' "$id" | cut -c1-24)' refused: bad_argument" \
		expect bad_argument "{\"id\": 2, \"cmd\": \"show\", \"scan\": \"$id\"}"
done
check "show with a NUL byte refused: bad_json" expect bad_json '{"id": 2, "cmd": "show", "scan": "x\u0000"}'
check "show of a number: bad_argument" expect bad_argument '{"id": 2, "cmd": "show", "scan": 7}'
# A scan.json planted one level above scan.dir is out of reach.
echo '{"status": "secret"}' >"$T/scan.json"
check "show cannot read a scan.json outside scan.dir" sh -c "! printf '%s\n' '{\"id\": 3, \"cmd\": \"show\", \"scan\": \"..\"}' | $CTL raw | grep -q secret"
check "no scan folder was created by any refused request" [ -z "$(ls -A "$T/scans")" ]
check "nothing named evil anywhere" [ -z "$(find "$T" "$SD" /tmp -maxdepth 3 -name 'evil*' -newer "$T/stamp" 2>/dev/null)" ]
check "nothing new outside scan.dir but the daemon's own files" \
	[ -z "$(find "$T" -newer "$T/stamp" ! -path "$T/scans*" ! -path "$T/log" ! -path "$T/trace" ! -path "$T/state*" ! -path "$T" ! -name scan.json ! -name 'bad.log' ! -name 'sec.conf' ! -name nobody.out ! -path "$T/replay*")" ]
id=$($CTL scan --label linen.v2_a-b)
check "a good label still works, inside scan.dir" sh -c "[ -d '$T/scans/$id' ] && case '$id' in *-linen.v2_a-b) true;; *) false;; esac"
wait_for 10 state_is idle
check "the daemon serves after all that" sh -c "$CTL status | grep -q '^state: idle'"
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
