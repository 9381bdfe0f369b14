# firmware-proto: the rigfw codec, firmware core and simulator, built for the host.
#   make [BUILD=DIR] [SANITIZE=1] all     codec + core objects and $(BUILD)/rigfw-sim
#   make ... check                        all, the firmware tests, the corpus replay and a
#                                         freestanding link check of codec + core
#   make fuzz [FUZZ_SECONDS=60]           libFuzzer target (clang), run over a copy of the corpus
#   make cross CROSS=arm-none-eabi- ...   codec + core for the board (see README.md; not in CI)
#   make clean
# The top-level Makefile passes an absolute BUILD; alone, BUILD is ./build (./build-san
# with SANITIZE=1).

SANITIZE ?=
CC       ?= cc
OPT      ?= -O2

# Alone, sanitized objects get their own directory (make does not track flags).
ifeq ($(SANITIZE),1)
BUILD    ?= build-san
SANFLAGS = -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
else
BUILD    ?= build
SANFLAGS =
endif

WARN      = -Wall -Wextra -Werror -Wno-format-truncation
FW_CFLAGS = -std=gnu11 $(OPT) -g $(WARN) $(SANFLAGS) -Iinclude -MMD -MP
# Host-only code (simulator, tests) may use POSIX and GNU calls; codec and core may not.
HOST_CFLAGS = $(FW_CFLAGS) -D_GNU_SOURCE
FW_LDFLAGS = $(SANFLAGS)

O        = $(BUILD)/fw
LIB_SRC  = src/proto.c src/core.c
LIB_OBJ  = $(LIB_SRC:%.c=$(O)/%.o)
SIM      = $(BUILD)/rigfw-sim
SIM_OBJ  = $(O)/sim/rigfw_sim.o
TEST_SRC = tests/main.c tests/test_codec.c tests/test_core.c tests/test_sim.c fuzz/fuzz_codec.c
TEST_OBJ = $(TEST_SRC:%.c=$(O)/%.o)
TEST_BIN = $(O)/fwtest
FREE_OBJ = $(O)/freestanding/rigfw.o

.PHONY: all check fuzz fuzz-build corpus cross clean
all: $(SIM) $(LIB_OBJ)

$(O)/src/%.o: src/%.c
	@mkdir -p $(@D)
	$(CC) $(FW_CFLAGS) -c $< -o $@

$(O)/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -c $< -o $@

$(SIM): $(SIM_OBJ) $(LIB_OBJ)
	@mkdir -p $(@D)
	$(CC) $(FW_LDFLAGS) -o $@ $^

$(TEST_BIN): $(TEST_OBJ) $(LIB_OBJ)
	$(CC) $(FW_LDFLAGS) -o $@ $^

# Codec and core with nothing but the compiler's own headers, linked into one relocatable
# object that may need no symbol beyond memcpy/memset/memmove (what every toolchain has).
FREE_CFLAGS = -std=gnu11 -Os $(WARN) -ffreestanding -nostdinc \
	      -isystem $(shell $(CC) -print-file-name=include) -Iinclude \
	      -fno-stack-protector -fno-asynchronous-unwind-tables
$(FREE_OBJ): $(LIB_SRC) include/rigfw_proto.h include/rigfw_core.h
	@mkdir -p $(@D)
	$(CC) $(FREE_CFLAGS) -c src/proto.c -o $(O)/freestanding/proto.o
	$(CC) $(FREE_CFLAGS) -c src/core.c -o $(O)/freestanding/core.o
	$(CC) -r -nostdlib -o $@ $(O)/freestanding/proto.o $(O)/freestanding/core.o
	@undef=$$(nm -u $@ | awk '{print $$2}' | grep -v -x -E 'memcpy|memset|memmove' || true); \
	if [ -n "$$undef" ]; then echo "firmware core needs libc symbols: $$undef"; rm -f $@; exit 1; fi

check: $(TEST_BIN) $(SIM) $(FREE_OBJ)
	$(TEST_BIN) --corpus fuzz/corpus --sim $(SIM)

# ---- fuzzing (clang, libFuzzer) ---------------------------------------------------------
FUZZ_CC      ?= clang
FUZZ_SECONDS ?= 60
FUZZ_BIN      = $(O)/fuzz/fuzz_codec
fuzz-build: $(FUZZ_BIN)
$(FUZZ_BIN): fuzz/fuzz_codec.c $(LIB_SRC) include/rigfw_proto.h include/rigfw_core.h
	@mkdir -p $(@D)
	$(FUZZ_CC) -std=gnu11 -O1 -g -Wall -Wextra -Werror -Iinclude -fsanitize=fuzzer,address,undefined \
		-o $@ fuzz/fuzz_codec.c src/proto.c src/core.c
fuzz: $(FUZZ_BIN)
	@mkdir -p $(O)/fuzz/corpus
	cp fuzz/corpus/* $(O)/fuzz/corpus/
	$(FUZZ_BIN) -max_total_time=$(FUZZ_SECONDS) -max_len=512 \
		-artifact_prefix=$(O)/fuzz/ $(O)/fuzz/corpus

# Rewrites the seed inputs in fuzz/corpus/ (crash reproducers found later are added by hand).
corpus: $(O)/fuzz/mkcorpus
	$(O)/fuzz/mkcorpus fuzz/corpus
$(O)/fuzz/mkcorpus: $(O)/fuzz/mkcorpus.o $(O)/src/proto.o
	$(CC) $(FW_LDFLAGS) -o $@ $^

# ---- cross build for the board (documented; not part of check) --------------------------
CROSS    ?= arm-none-eabi-
CPU      ?= -mcpu=cortex-m0plus -mthumb
cross:
	@mkdir -p $(O)/cross
	$(CROSS)gcc -std=gnu11 -Os $(WARN) -ffreestanding $(CPU) -Iinclude -c src/proto.c -o $(O)/cross/proto.o
	$(CROSS)gcc -std=gnu11 -Os $(WARN) -ffreestanding $(CPU) -Iinclude -c src/core.c -o $(O)/cross/core.o
	$(CROSS)ar rcs $(O)/cross/librigfw.a $(O)/cross/proto.o $(O)/cross/core.o
	$(CROSS)size $(O)/cross/librigfw.a

clean:
	rm -rf $(O) $(SIM) build build-san

-include $(shell find $(O) -name '*.d' 2>/dev/null)
