#!/bin/sh
# test_fuzz_regress.sh: replays every kept fuzz input (corpus and fixed crashes) through the
# fuzz targets' entry points, built without libFuzzer: no input may crash any parser again.
set -u
status=0
n=0
for bin in "$SWATCH_BUILD"/fuzz-replay/fuzz_*; do
	[ -x "$bin" ] || continue
	name=$(basename "$bin")
	out=$("$bin" "$SWATCH_SRC/tests/fuzz/corpus/$name" "$SWATCH_SRC/tests/fuzz/crashes/$name" 2>&1)
	rc=$?
	echo "$name: $(echo "$out" | tail -n 1)"
	[ $rc -eq 0 ] || { echo "$out" | tail -n 20; status=1; }
	n=$((n + 1))
done
[ $n -gt 0 ] || { echo "no fuzz replay binaries in $SWATCH_BUILD/fuzz-replay"; exit 1; }
exit $status
