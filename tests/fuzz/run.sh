#!/bin/sh
# run.sh: `make fuzz`: builds every libFuzzer target (tests/fuzz/fuzz_*.c, and the firmware
# codec's) with clang, ASan and UBSan into build-fuzz/, and runs each for FUZZ_SECONDS
# (default 60) from its corpus in tests/fuzz/corpus/NAME. New inputs that grow coverage are
# kept in the corpus; a crash leaves its input in tests/fuzz/crashes/NAME/ and fails the run
# (fix it, and keep the input: `make check` replays that folder).
set -eu
cd "$(dirname "$0")/../.."
SECS=${FUZZ_SECONDS:-60}
make -j2 FUZZ=1 fuzz-build >/dev/null
status=0
for bin in build-fuzz/fuzz/fuzz_*; do
	name=$(basename "$bin")
	corpus=tests/fuzz/corpus/$name
	crashes=tests/fuzz/crashes/$name
	mkdir -p "$corpus" "$crashes"
	echo "fuzz: $name for ${SECS}s (corpus $(ls "$corpus" | wc -l) inputs)"
	if ! "$bin" -max_total_time="$SECS" -max_len=65536 -timeout=10 -rss_limit_mb=4096 \
		-artifact_prefix="$crashes/" -print_final_stats=1 "$corpus" >"build-fuzz/$name.log" 2>&1; then
		echo "fuzz: $name FAILED; input kept in $crashes; log: build-fuzz/$name.log"
		tail -n 30 "build-fuzz/$name.log"
		status=1
	else
		grep -E '^stat::number_of_executed_units|^stat::new_units_added' "build-fuzz/$name.log" | tr '\n' ' '
		echo
	fi
done
if [ -f firmware-proto/Makefile ] && grep -q '^fuzz:' firmware-proto/Makefile; then
	FUZZ_SECONDS=$SECS make -C firmware-proto fuzz || status=1
fi
exit $status
