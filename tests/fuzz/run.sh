#!/bin/sh
# run.sh [--into DIR]: `make fuzz`: builds every libFuzzer target (tests/fuzz/fuzz_*.c, and
# the firmware codec's) with clang, ASan and UBSan into build-fuzz/, and runs each for
# FUZZ_SECONDS (default 60) from its corpus in tests/fuzz/corpus/NAME. New inputs that grow
# coverage are kept in the corpus; a crash leaves its input in tests/fuzz/crashes/NAME/ and
# fails the run (fix it, and keep the input: `make check` replays that folder).
# With --into DIR (the fuzz test in `make check`, tests/integration/test_fuzz_build.sh) the
# tree is only read: new inputs go to DIR/NAME/corpus and a crash's input to DIR/NAME/.
# Exit status: 0, or 1 when a target crashed (or did not build: make's error is shown).
set -eu
cd "$(dirname "$0")/../.."
SECS=${FUZZ_SECONDS:-60}
INTO=
if [ $# -ge 2 ] && [ "$1" = --into ]; then
	INTO=$2
elif [ $# -gt 0 ]; then
	echo "usage: tests/fuzz/run.sh [--into DIR]" >&2
	exit 2
fi
make -j2 FUZZ=1 fuzz-build >/dev/null
status=0
for bin in build-fuzz/fuzz/fuzz_*; do
	name=$(basename "$bin")
	corpus=tests/fuzz/corpus/$name
	if [ -n "$INTO" ]; then
		crashes=$INTO/$name
		newdir=$INTO/$name/corpus
		mkdir -p "$newdir"
		dirs="$newdir $corpus"
	else
		crashes=tests/fuzz/crashes/$name
		mkdir -p "$corpus"
		dirs=$corpus
	fi
	mkdir -p "$crashes"
	log=build-fuzz/$name.log
	echo "fuzz: $name for ${SECS}s (corpus $(ls "$corpus" | wc -l) inputs)"
	# shellcheck disable=SC2086 # $dirs: one or two folders, no spaces (ours)
	if ! "$bin" -max_total_time="$SECS" -max_len=65536 -timeout=10 -rss_limit_mb=4096 \
		-artifact_prefix="$crashes/" -print_final_stats=1 $dirs >"$log" 2>&1; then
		echo "fuzz: $name FAILED; input kept in $crashes; log: $log"
		tail -n 30 "$log"
		status=1
	else
		grep -E '^stat::number_of_executed_units|^stat::new_units_added' "$log" | tr '\n' ' '
		echo
	fi
done
if [ -f firmware-proto/Makefile ] && grep -q '^fuzz:' firmware-proto/Makefile; then
	if [ -n "$INTO" ]; then
		# the firmware's run works on a copy of its corpus already; its build, its crash
		# inputs and its log go under DIR
		fwlog=$INTO/firmware.log
		echo "fuzz: fuzz_codec (firmware-proto) for ${SECS}s"
		if ! FUZZ_SECONDS=$SECS make -C firmware-proto BUILD="$(cd "$INTO" && pwd)/firmware" fuzz >"$fwlog" 2>&1; then
			echo "fuzz: fuzz_codec FAILED; input kept in $INTO/firmware/fw/fuzz; log:"
			tail -n 30 "$fwlog"
			status=1
		else
			grep -E '^Done [0-9]+ runs' "$fwlog"
		fi
	else
		FUZZ_SECONDS=$SECS make -C firmware-proto fuzz || status=1
	fi
fi
exit $status
