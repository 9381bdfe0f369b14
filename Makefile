# swatch: top-level build. `make` builds libswatch and the three programs into build/.
# `make check` installs the Debian packages it needs (as root), builds and runs every test.
# Sources are found by wildcard: a new src/**/*.c joins libswatch, a new tests/unit/test_*.c
# becomes a cmocka test binary, a new tests/integration/test_*.sh an integration test.

PREFIX   ?= /usr/local
DESTDIR  ?=
SANITIZE ?=
OPT      ?= -O2

ifeq ($(FUZZ),1)
BUILD    ?= build-fuzz
CC        = clang
CXX       = clang++
SANFLAGS  = -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
WARN_EXTRA = -Wno-unknown-warning-option
else ifeq ($(SANITIZE),1)
BUILD    ?= build-san
SANFLAGS  = -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
else
BUILD    ?= build
SANFLAGS  =
endif

CC      ?= cc
CXX     ?= c++
PKGS     = libgphoto2 libgpiod libusb-1.0 libraw jansson inih libsystemd zlib libjpeg
PKG_CFLAGS := $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
PKG_LIBS   := $(shell pkg-config --libs $(PKGS) 2>/dev/null)
CV_CFLAGS  = -I/usr/include/opencv4
CV_LIBS    = -lopencv_imgcodecs -lopencv_imgproc -lopencv_core
# OpenEXR's C library alone (pkg-config OpenEXR also lists its C++ ones): src/maps/exrio.c
EXR_LIBS   = -lOpenEXRCore-3_1

WARN     = -Wall -Wextra -Werror -Wno-format-truncation $(WARN_EXTRA)
CPPFLAGS += -Isrc -Itests/lib -D_GNU_SOURCE -MMD -MP
# No code here reads errno after a math call or traps on FP exceptions: without these two the
# compiler may not turn sqrtf and float selects into vector instructions (src/solve/photometric.c).
FPFLAGS  = -fno-math-errno -fno-trapping-math
CFLAGS   += -std=gnu11 $(OPT) -g $(WARN) $(FPFLAGS) -pthread $(SANFLAGS) $(PKG_CFLAGS)
CXXFLAGS += -std=gnu++17 $(OPT) -g $(WARN) -pthread $(SANFLAGS) $(CV_CFLAGS)
LDFLAGS  += -pthread -Wl,--as-needed $(SANFLAGS)
LDLIBS   += $(PKG_LIBS) $(CV_LIBS) $(EXR_LIBS) -lstdc++ -lm

LIB_C    := $(sort $(shell find src -name '*.c'))
LIB_C    += firmware-proto/src/proto.c # the rigfw codec, shared with the firmware (issue 8)
LIB_CXX  := $(sort $(shell find src -name '*.cpp'))
LIB_OBJ  := $(LIB_C:%.c=$(BUILD)/obj/%.o) $(LIB_CXX:%.cpp=$(BUILD)/obj/%.o)
LIB      := $(BUILD)/libswatch.a

DAEMON_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(sort $(wildcard daemon/*.c)))
CTL_OBJ    := $(BUILD)/obj/client/swatchctl.o
TOOL_OBJ   := $(patsubst %.c,$(BUILD)/obj/%.o,$(filter-out client/swatchctl.c,$(sort $(wildcard client/*.c))))

PROGS    := $(BUILD)/swatchd $(BUILD)/swatchctl $(BUILD)/swatch
UNIT_SRC := $(sort $(wildcard tests/unit/test_*.c))
UNIT_BIN := $(UNIT_SRC:tests/unit/%.c=$(BUILD)/tests/%)
TESTLIB_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(sort $(wildcard tests/lib/*.c)))
# Helper programs the integration tests run (not tests themselves): tests/tools/NAME.c.
TESTTOOL_BIN := $(patsubst tests/tools/%.c,$(BUILD)/tests/tools/%,$(sort $(wildcard tests/tools/*.c)))
TEST_TOOLS := $(BUILD)/vcam $(TESTTOOL_BIN)

.SECONDARY:
.PHONY: all deps check test unit integration demo bench fuzz fuzz-build fuzz-replay install clean firmware valgrind \
	scenes accuracy
all: $(PROGS) firmware

$(BUILD)/obj/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

$(BUILD)/obj/%.o: %.cpp
	@mkdir -p $(@D)
	$(CXX) $(CPPFLAGS) $(CXXFLAGS) -c $< -o $@

$(LIB): $(LIB_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(BUILD)/swatchd: $(DAEMON_OBJ) $(LIB)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

$(BUILD)/swatchctl: $(CTL_OBJ) $(LIB)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

$(BUILD)/swatch: $(TOOL_OBJ) $(LIB)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

# A unit test may list extra linker flags (e.g. -Wl,--wrap=...) in tests/unit/NAME.ldflags.
$(BUILD)/tests/%: $(BUILD)/obj/tests/unit/%.o $(TESTLIB_OBJ) $(LIB)
	@mkdir -p $(@D)
	$(CC) $(LDFLAGS) -o $@ $< $(TESTLIB_OBJ) $(shell cat tests/unit/$*.ldflags 2>/dev/null) $(LIB) $(LDLIBS) -lcmocka

$(BUILD)/tests/tools/%: $(BUILD)/obj/tests/tools/%.o $(TESTLIB_OBJ) $(LIB)
	@mkdir -p $(@D)
	$(CC) $(LDFLAGS) -o $@ $< $(TESTLIB_OBJ) $(LIB) $(LDLIBS)

firmware:
	$(MAKE) -C firmware-proto BUILD=$(abspath $(BUILD)) SANITIZE=$(SANITIZE) all

deps:
	@sh scripts/deps.sh

# check: deps, build, every test (unit, then integration). The runner prints "N passed, N failed".
check: deps
	$(MAKE) all $(UNIT_BIN) $(TEST_TOOLS) fuzz-replay
	$(MAKE) -C firmware-proto BUILD=$(abspath $(BUILD)) SANITIZE=$(SANITIZE) check
	sh tests/run.sh $(BUILD)

test: all $(UNIT_BIN) $(TEST_TOOLS) fuzz-replay
	sh tests/run.sh $(BUILD)

demo: deps
	$(MAKE) all
	sh scripts/demo.sh $(BUILD)

# the build users get (`make`, `make install`: OPT, -O2 unless told), in a folder of its own
# for the benches' cached scans; bench/run.sh compiles the benches with the same OPT (and vcam,
# the PTP/IP camera daemon_latency_bench shoots through libgphoto2)
bench: deps
	$(MAKE) OPT="$(OPT)" BUILD=build-bench all build-bench/vcam
	OPT="$(OPT)" sh bench/run.sh build-bench

fuzz: deps
	sh tests/fuzz/run.sh

# valgrind: every unit test, and the integration tests with swatchd (and in some swatchctl)
# under memcheck (tests/valgrind.sh; suppressions for third-party libraries only in
# tests/valgrind.supp), on the plain build. Too slow for check: run on its own.
valgrind: all $(UNIT_BIN) $(TEST_TOOLS)
	sh tests/valgrind.sh $(BUILD)

# scenes: re-renders tests/scenes/ with Blender Cycles (tests/scenes/rig.py; Blender is not
# a dependency of check: the renders are committed). accuracy: swatch against their truth, one
# table and "N passed, N failed" (tests/tools/accuracy.py, docs/ACCURACY.md).
SCENES  ?= plain-plaid twill-stripe burlap-holes nonflat-unequal white-card jersey-knit satin-silk two-beads
NUMPY_PY = $(shell for p in python3 /usr/bin/python3; do $$p -c 'import numpy' 2>/dev/null && echo $$p && break; done)
scenes:
	for s in $(SCENES); do nice -n 19 blender -b --factory-startup --python tests/scenes/rig.py -- \
		--scene $$s --out tests/scenes || exit 1; done

accuracy: all
	$(NUMPY_PY) tests/tools/accuracy.py --swatch $(BUILD)/swatch

install: all
	sh scripts/install.sh "$(DESTDIR)" "$(PREFIX)" "$(BUILD)"

clean:
	rm -rf build build-san build-bench build-fuzz
	$(MAKE) -C firmware-proto clean

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)

# ---- fuzzing ------------------------------------------------------------------------------
# tests/fuzz/fuzz_NAME.c is a libFuzzer target. `make fuzz` builds each with clang into
# build-fuzz/ and runs it for FUZZ_SECONDS from tests/fuzz/corpus/NAME; `make check` and
# `make test` build them the same way and run each for a few seconds without writing the
# corpus (tests/integration/test_fuzz_build.sh), and replay every kept input through the same
# entry point linked with tests/fuzz/replay.c instead (test_fuzz_regress.sh).
FUZZ_SRC  := $(sort $(wildcard tests/fuzz/fuzz_*.c))
FUZZ_RPL  := $(FUZZ_SRC:tests/fuzz/%.c=$(BUILD)/fuzz-replay/%)
FUZZ_BIN  := $(FUZZ_SRC:tests/fuzz/%.c=$(BUILD)/fuzz/%)

$(BUILD)/fuzz-replay/%: $(BUILD)/obj/tests/fuzz/%.o $(BUILD)/obj/tests/fuzz/replay.o $(LIB)
	@mkdir -p $(@D)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

$(BUILD)/fuzz/%: $(BUILD)/obj/tests/fuzz/%.o $(LIB)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -fsanitize=fuzzer -o $@ $^ $(LDLIBS)

fuzz-replay: $(FUZZ_RPL)
fuzz-build: $(FUZZ_BIN)

# swatch-lights-off: all lights off, for swatchd.service's ExecStopPost (client/lights_off/).
$(BUILD)/swatch-lights-off: $(BUILD)/obj/client/lights_off/main.o $(LIB)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)
all: $(BUILD)/swatch-lights-off

# vcam: the virtual PTP/IP camera the gphoto2 backend's tests talk to (tests/ptpip).
$(BUILD)/vcam: tests/ptpip/vcam.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS) $(CFLAGS) -o $@ $< $(LDFLAGS) -ljansson
