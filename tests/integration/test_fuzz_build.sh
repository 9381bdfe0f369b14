#!/bin/sh
# test_fuzz_build.sh: the libFuzzer targets build and run, so that they cannot rot unseen.
# Builds every target with clang (-fsanitize=fuzzer, ASan, UBSan; build-fuzz/ in the tree,
# from scratch on a fresh clone) and runs each, and the firmware codec's, for
# SWATCH_FUZZ_SECONDS (default 3) from its corpus (tests/fuzz/run.sh --into: the tree's
# corpus is read, not written). A target that does not build, or crashes, fails the test;
# a crash's input is copied to BUILD/fuzz-crashes/ to be kept (tests/fuzz/README).
set -u
: "${SWATCH_BUILD:?}" "${SWATCH_SRC:?}" "${SWATCH_TMP:?}"
command -v clang >/dev/null || { echo "skip: clang is not installed (make deps installs it)"; exit 77; }
SECS=${SWATCH_FUZZ_SECONDS:-3}
OUT=$SWATCH_TMP/fuzz-run
rm -rf "$OUT" && mkdir -p "$OUT"
# Run from `make test` or `make check`: this make is not one of theirs (no jobserver here).
unset MAKEFLAGS MFLAGS MAKELEVEL
start=$(date +%s)
FUZZ_SECONDS=$SECS sh "$SWATCH_SRC/tests/fuzz/run.sh" --into "$OUT"
rc=$?
echo "fuzz build and runs: $(( $(date +%s) - start )) s (${SECS} s a target)"
crashes=$(find "$OUT" -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' \
	-o -name 'oom-*' -o -name 'slow-unit-*' \) 2>/dev/null)
if [ -n "$crashes" ]; then
	mkdir -p "$SWATCH_BUILD/fuzz-crashes"
	for c in $crashes; do
		keep=$SWATCH_BUILD/fuzz-crashes/$(basename "$(dirname "$c")")-$(basename "$c")
		cp "$c" "$keep"
		echo "kept $keep"
	done
fi
[ $rc -eq 0 ] || { echo "FAIL: a fuzz target did not build or crashed (above)"; exit 1; }
n=$(ls "$SWATCH_SRC"/tests/fuzz/fuzz_*.c | wc -l)
ran=$(grep -c '^stat::number_of_executed_units' "$SWATCH_SRC"/build-fuzz/fuzz_*.log)
ran=$(echo "$ran" | grep -c ':[1-9]')
[ "$ran" -eq "$n" ] || { echo "FAIL: $n fuzz targets in tests/fuzz, $ran of them ran"; exit 1; }
echo "ok: $n targets built with clang and run for ${SECS} s each, and the firmware codec's"
exit 0
