#!/bin/sh
# run.sh BUILD: builds every bench/*_bench.c against BUILD/libswatch.a (with the optimisation
# the top-level Makefile used for BUILD, OPT, and its floating-point flags: `make bench` builds
# build-bench as `make` builds build/, -O2 unless OPT says otherwise, so the figures are those
# of the build users get) and runs each, printing its table. Timings only; nothing here fails
# on a slow machine.
set -eu
BUILD=${1:-build-bench}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"
[ -f "$BUILD/libswatch.a" ] || { echo "bench: $BUILD/libswatch.a is missing (make bench builds it)" >&2; exit 1; }
CC=${CC:-cc}
PKGS="libgphoto2 libgpiod libusb-1.0 libraw jansson inih libsystemd zlib libjpeg"
OPT=${OPT:--O2}
CFLAGS="-std=gnu11 $OPT -g -fno-math-errno -fno-trapping-math -Wall -Wextra -Werror -Wno-format-truncation -pthread -Isrc -Itests/lib -D_GNU_SOURCE $(pkg-config --cflags $PKGS 2>/dev/null)"
LIBS="$(pkg-config --libs $PKGS 2>/dev/null) -lopencv_imgcodecs -lopencv_imgproc -lopencv_core -lOpenEXRCore-3_1 -lstdc++ -lm"
# tests/lib/*_fixture.c: synthetic fixtures the benchmarks share with the tests
FIXTURES=$(ls tests/lib/*_fixture.c 2>/dev/null || true)
# and the tests' DNG writer (decode_bench's RAW stack)
FIXTURES="$FIXTURES tests/lib/dngwrite.c"
mkdir -p "$BUILD/bench"
echo "machine: $(nproc) cores, $(uname -m); $(grep -m1 'model name' /proc/cpuinfo 2>/dev/null | cut -d: -f2- | sed 's/^ *//')"
for src in bench/*_bench.c; do
	[ -f "$src" ] || continue
	name=$(basename "$src" .c)
	$CC $CFLAGS -o "$BUILD/bench/$name" "$src" $FIXTURES "$BUILD/libswatch.a" $LIBS -pthread
	echo "== $name"
	"$BUILD/bench/$name"
done
