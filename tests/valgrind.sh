#!/bin/sh
# valgrind.sh BUILD: `make valgrind`: valgrind's memcheck over the unit tests and over the
# integration tests that start swatchd. Invalid reads and writes, uses of uninitialised
# values, and leaks that are definitely lost fail the run (--error-exitcode).
# tests/valgrind.supp silences only third-party libraries' own one-time allocations (OpenCV,
# libgphoto2, libraw ...).
#  - unit: every BUILD/tests/test_* under memcheck.
#  - integration: every tests/integration/test_*.sh that sources lib.sh, with the daemon under
#    memcheck (lib.sh's $SWATCHD: SWATCH_VALGRIND) and every wait stretched
#    SWATCH_TIME_SCALE (default 10) times; in the tests listed in VALGRIND_CLIENT_TESTS
#    swatchctl runs under memcheck too. A test fails when it fails, or when any memcheck log
#    it left (one per process: SWATCH_TMP/NAME/PID.vg) reports an error.
# VALGRIND_PARTS (default "unit integration") picks the parts; VALGRIND_TESTS (names without
# .sh) the integration tests; VALGRIND_KEEP=1 keeps the logs. Prints one line per test and
# "N passed, N failed, N skipped".
set -u
BUILD=${1:-build}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
command -v valgrind >/dev/null || { echo "SKIP: valgrind is not installed"; exit 77; }
SWATCH_TMP=$(mktemp -d "${TMPDIR:-/tmp}/swatch-valgrind.XXXXXX")
SWATCH_SRC=$ROOT
SWATCH_BUILD=$ROOT/$BUILD
SWATCH_SHARED=${SWATCH_SHARED:-$ROOT/../shared}
export SWATCH_TMP SWATCH_SRC SWATCH_SHARED SWATCH_BUILD
PARTS=${VALGRIND_PARTS:-unit integration}
# The daemon tests that are mostly swatchctl calls: there it runs under memcheck as well.
CLIENT_TESTS=${VALGRIND_CLIENT_TESTS:-test_daemon_protocol test_daemon_scan test_daemon_perforated}
# One line: the tests paste $CTL into `sh -c "..."` strings.
MEMCHECK="valgrind --quiet --leak-check=full --errors-for-leak-kinds=definite --show-leak-kinds=definite"
MEMCHECK="$MEMCHECK --suppressions=$ROOT/tests/valgrind.supp"
pass=0; fail=0; skip=0; failed=""

result() { # NAME RC SECS LOG...: 0 passed, 77 skipped (the first LOG says why), else failed
	name=$1 rc=$2 secs=$3
	shift 3
	if [ "$rc" -eq 77 ]; then
		skip=$((skip + 1)); echo "SKIP $name: $(grep -m1 -i skip "${1:-/dev/null}")"
	elif [ "$rc" -eq 0 ]; then
		pass=$((pass + 1)); echo "PASS $name (${secs}s)"
	else
		fail=$((fail + 1)); failed="$failed $name"
		echo "FAIL $name (exit $rc, ${secs}s)"
		for f in "$@"; do
			[ -s "$f" ] && sed 's/^/    /' "$f" | head -n 60
		done
	fi
}

case " $PARTS " in *" unit "*)
for t in "$ROOT/$BUILD"/tests/test_*; do
	[ -x "$t" ] || continue
	name=$(basename "$t")
	log=$SWATCH_TMP/$name.vg
	start=$(date +%s)
	$MEMCHECK --error-exitcode=1 --track-origins=yes --log-file="$log" "$t" >"$SWATCH_TMP/$name.out" 2>&1
	rc=$?
	[ $rc -ne 0 ] && tail -n 5 "$SWATCH_TMP/$name.out" >>"$log"
	[ $rc -eq 77 ] && log=$SWATCH_TMP/$name.out
	result "$name" $rc $(( $(date +%s) - start )) "$log"
done
;; esac

# A memcheck log with an error in it: its summary counts one (a process that ran to its end),
# or an error record was written before the process was killed (SIGKILL tests).
vg_errors() {
	grep -lE 'ERROR SUMMARY: [1-9]|^==[0-9]+== (Invalid |Conditional jump|Use of uninitialised|Syscall param|Mismatched |Source and destination overlap|.* definitely lost in )' "$@" 2>/dev/null
}

case " $PARTS " in *" integration "*)
for t in "$ROOT"/tests/integration/test_*.sh; do
	grep -q 'lib\.sh' "$t" || continue
	name=$(basename "$t" .sh)
	if [ -n "${VALGRIND_TESTS:-}" ]; then
		case " $VALGRIND_TESTS " in *" $name "*) ;; *) continue ;; esac
	fi
	logs=$SWATCH_TMP/$name
	mkdir -p "$logs"
	clients=0
	case " $CLIENT_TESTS " in *" $name "*) clients=1 ;; esac
	start=$(date +%s)
	SWATCH_VALGRIND="$MEMCHECK --error-exitcode=99 --log-file=$logs/%p.vg" \
		SWATCH_VALGRIND_CLIENTS=$clients SWATCH_TIME_SCALE=${SWATCH_TIME_SCALE:-10} \
		sh "$t" >"$logs/out" 2>&1
	rc=$?
	bad=$(vg_errors "$logs"/*.vg)
	if [ -n "$bad" ] && [ $rc -eq 0 ]; then
		rc=99
	fi
	[ $rc -ne 0 ] && { grep -E '^FAIL|^SKIP' "$logs/out"; tail -n 5 "$logs/out"; } >"$logs/summary"
	secs=$(( $(date +%s) - start ))
	nvg=$(ls "$logs" | grep -c '\.vg$')
	extra=""
	[ $clients -eq 1 ] && extra=", swatchctl too"
	result "$name ($nvg processes under memcheck$extra)" $rc $secs "$logs/summary" $bad
done
;; esac

[ -n "${VALGRIND_KEEP:-}" ] && echo "logs kept in $SWATCH_TMP" || rm -rf "$SWATCH_TMP"
[ -n "$failed" ] && echo "failed:$failed"
echo "$pass passed, $fail failed, $skip skipped"
[ $fail -eq 0 ]
