#!/bin/sh
# run.sh BUILD: runs every unit test binary (BUILD/tests/test_*) and every integration test
# (tests/integration/test_*.sh). Exit status 77 from a test means "skipped" (it prints why).
# Ends with the line "N passed, N failed, N skipped"; exits 1 when anything failed.
# Environment given to tests: SWATCH_BUILD (absolute build dir), SWATCH_SRC (repo root),
# SWATCH_SHARED (../shared when present: real captures in data/uw-psm), SWATCH_TMP (scratch).
set -u
BUILD=${1:-build}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SWATCH_BUILD=$(cd "$ROOT/$BUILD" 2>/dev/null && pwd || { cd "$BUILD" && pwd; })
SWATCH_SRC=$ROOT
SWATCH_SHARED=${SWATCH_SHARED:-$ROOT/../shared}
SWATCH_TMP=$(mktemp -d "${TMPDIR:-/tmp}/swatch-tests.XXXXXX")
export SWATCH_BUILD SWATCH_SRC SWATCH_SHARED SWATCH_TMP
# Sanitizer builds: fail on the first report, and keep leak checking on.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
if [ ! -d "$SWATCH_SHARED/data/uw-psm" ]; then
	echo "note: $SWATCH_SHARED/data/uw-psm is absent: tests on the real uw-psm captures will skip"
fi

pass=0; fail=0; skip=0; failed=""
run() {
	name=$1; shift
	log="$SWATCH_TMP/$name.log"
	start=$(date +%s)
	"$@" >"$log" 2>&1
	rc=$?
	secs=$(( $(date +%s) - start ))
	if [ $rc -eq 0 ]; then
		pass=$((pass + 1)); echo "PASS $name (${secs}s)"
	elif [ $rc -eq 77 ]; then
		skip=$((skip + 1)); echo "SKIP $name: $(grep -m1 -i 'skip' "$log" || tail -n1 "$log")"
	else
		fail=$((fail + 1)); failed="$failed $name"
		echo "FAIL $name (exit $rc, ${secs}s); its output:"
		sed 's/^/    /' "$log" | tail -n 60
	fi
}

for t in "$SWATCH_BUILD"/tests/test_*; do
	[ -x "$t" ] || continue
	run "$(basename "$t")" "$t"
done
for t in "$ROOT"/tests/integration/test_*.sh; do
	[ -f "$t" ] || continue
	run "$(basename "$t" .sh)" sh "$t"
done

rm -rf "$SWATCH_TMP"
[ -n "$failed" ] && echo "failed:$failed"
echo "$pass passed, $fail failed, $skip skipped"
[ $fail -eq 0 ]
