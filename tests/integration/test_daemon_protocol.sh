#!/bin/sh
# Protocol hardening over the real socket: malformed JSON, unknown command, missing id,
# bad version, an oversized line, labels with '/' or '..', 100 concurrent clients, the
# client limit, a client that does not read, the socket's mode.
. "$(dirname "$0")/lib.sh"

make_replay
start_daemon -o socket.max_line=1024 -o socket.max_clients=128 -o socket.max_queue=8192
raw() { printf '%s\n' "$@" | $CTL raw; }
expect() { # expect CODE LINE...
	code=$1
	shift
	raw "$@" | grep -q "\"code\":\"$code\""
}
check "malformed JSON: bad_json" expect bad_json 'this is not json'
check "truncated JSON: bad_json" expect bad_json '{"id": 1, "cmd": "status"'
check "an array: bad_request" expect bad_request '[1, 2, 3]'
check "missing id: bad_request" expect bad_request '{"cmd": "status"}'
check "missing cmd: bad_request" expect bad_request '{"id": 3}'
check "unknown command: unknown_command" expect unknown_command '{"id": 4, "cmd": "selfdestruct"}'
check "the reply echoes the id" sh -c "printf '{\"id\": \"abc\", \"cmd\": \"nope\"}\n' | $CTL raw | grep -q '\"id\":\"abc\"'"
check "bad version: bad_version" expect bad_version '{"id": 5, "v": 99, "cmd": "status"}'
check "unknown argument: bad_argument" expect bad_argument '{"id": 6, "cmd": "status", "x": 1}'

long=$(head -c 3000 /dev/zero | tr '\0' a)
out=$(raw "{\"id\": 7, \"cmd\": \"scan\", \"label\": \"$long\"}" '{"id": 8, "cmd": "status"}')
check "an oversized line is refused: line_too_long" sh -c "echo '$out' | grep -q '\"code\":\"line_too_long\"'"
check "and the connection goes on with the next line" sh -c "echo '$out' | grep -q '\"id\":8,\"ok\":true'"

for label in 'a/b' '..' '../../etc' '.hidden' 'x y' 'a\\b' '' \
	'01234567890123456789012345678901234567890123456789012345678901234'; do
	check "label '$label' refused: bad_label" expect bad_label "{\"id\": 9, \"cmd\": \"scan\", \"label\": \"$label\"}"
done
check "swatchctl scan --label a/b exits 1" sh -c "$CTL scan --label a/b 2>/dev/null; [ \$? -eq 1 ]"
check "no scan folder was created" sh -c "[ ! -d '$T/scans' ] || [ -z \"\$(ls '$T/scans')\" ]"
check "nothing was written outside scan.dir" sh -c "[ -z \"\$(find '$T' -newer '$T/replay/scan.json' -name 'etc*' -o -newer '$T/replay/scan.json' -name 'b' -o -newer '$T/replay/scan.json' -name '*hidden*')\" ]"
check "show ../.. refused: bad_argument" expect bad_argument '{"id": 10, "cmd": "show", "scan": "../.."}'
check "show of a missing scan: not_found" expect not_found '{"id": 11, "cmd": "show", "scan": "nope"}'
check "continue when nothing waits: not_waiting" expect not_waiting '{"id": 12, "cmd": "continue"}'
check "many requests on one connection" sh -c "for i in 1 2 3 4 5 6 7 8 9 10; do echo '{\"id\": '\$i', \"cmd\": \"version\"}'; done | $CTL raw | grep -c '\"ok\":true' | grep -qx 10"

out=$("$SWARM" "$SOCK" 100)
echo "  | $out"
check "100 concurrent clients are all answered" [ "$out" = "ok 100 refused 0 failed 0" ]
out=$("$SWARM" "$SOCK" 300 --noread)
check "a client that does not read is dropped" [ "$out" = "dropped" ]
check "the log says so" grep -q 'socket.max_queue: dropped' "$T/log"
check "the daemon still answers" sh -c "$CTL status | grep -q '^state: idle'"
check "the socket has mode 0660" [ "$(stat -c %a "$SOCK")" = 660 ]
stop_daemon
check "exit 0" [ $? -eq 0 ]

start_daemon -o socket.max_clients=5
out=$("$SWARM" "$SOCK" 8)
echo "  | $out"
check "over socket.max_clients: too_many_clients" [ "$out" = "ok 5 refused 3 failed 0" ]
stop_daemon
check "exit 0" [ $? -eq 0 ]
finish
