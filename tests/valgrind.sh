#!/bin/sh
# valgrind.sh BUILD: `make valgrind`: every unit test binary (BUILD/tests/test_*) under
# valgrind's memcheck: invalid reads and writes, uses of uninitialised values, and leaks
# that are definitely lost fail the run (--error-exitcode=1). tests/valgrind.supp silences
# only third-party libraries' own one-time allocations (OpenCV, libgphoto2, libraw ...).
# Prints one line per test and "N passed, N failed".
set -u
BUILD=${1:-build}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
command -v valgrind >/dev/null || { echo "SKIP: valgrind is not installed"; exit 77; }
SWATCH_TMP=$(mktemp -d "${TMPDIR:-/tmp}/swatch-valgrind.XXXXXX")
SWATCH_SRC=$ROOT
SWATCH_BUILD=$ROOT/$BUILD
SWATCH_SHARED=${SWATCH_SHARED:-$ROOT/../shared}
export SWATCH_TMP SWATCH_SRC SWATCH_BUILD SWATCH_SHARED
pass=0; fail=0; failed=""
for t in "$ROOT/$BUILD"/tests/test_*; do
	[ -x "$t" ] || continue
	name=$(basename "$t")
	log=$SWATCH_TMP/$name.vg
	start=$(date +%s)
	valgrind --quiet --error-exitcode=1 --leak-check=full --errors-for-leak-kinds=definite \
		--show-leak-kinds=definite --track-origins=yes --suppressions="$ROOT/tests/valgrind.supp" \
		--log-file="$log" "$t" >"$SWATCH_TMP/$name.out" 2>&1
	rc=$?
	secs=$(( $(date +%s) - start ))
	if [ $rc -eq 0 ] || [ $rc -eq 77 ]; then
		pass=$((pass + 1)); echo "PASS $name (${secs}s)"
	else
		fail=$((fail + 1)); failed="$failed $name"
		echo "FAIL $name (exit $rc, ${secs}s)"
		sed 's/^/    /' "$log" | head -n 60
		tail -n 5 "$SWATCH_TMP/$name.out" | sed 's/^/    | /'
	fi
done
rm -rf "$SWATCH_TMP"
[ -n "$failed" ] && echo "failed:$failed"
echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
