/* fuzz_codec.c: libFuzzer entry point for the rigfw codec (and the core behind it). Any
 * input is (1) parsed as one whole frame, (2) cut into chunks and fed to the stream framer,
 * and (3) fed to a firmware core. It traps when a property breaks: a frame that decodes
 * must encode back to the same bytes, every frame the framer cuts must be valid, the core
 * must never switch two lights on and every reply it sends must itself decode. Built with
 * clang -fsanitize=fuzzer by `make fuzz`; `make check` replays fuzz/corpus through it. */
#include <stdint.h>
#include <string.h>

#include "rigfw_core.h"
#include "rigfw_proto.h"

#define REQUIRE(c) do { if (!(c)) __builtin_trap(); } while (0)

static void roundtrip_msg(const struct rigfw_frame *f)
{
	struct rigfw_msg m;
	if (rigfw_decode(f, &m) != 0)
		return;
	uint8_t out[RIGFW_MAX_FRAME];
	int n = rigfw_encode(&m, out, sizeof out);
	REQUIRE(n == RIGFW_HDR_LEN + f->len + RIGFW_CRC_LEN);
	REQUIRE(out[2] == f->seq && out[3] == f->cmd && out[4] == f->len);
	REQUIRE(memcmp(out + RIGFW_HDR_LEN, f->payload, f->len) == 0);
	/* The short buffer case must fail cleanly. */
	REQUIRE(rigfw_encode(&m, out, (size_t)n - 1) == RIGFW_ERR_SPACE);
}

static void fuzz_outputs(void *ctx, uint32_t lights, uint8_t flags)
{
	(void)ctx;
	REQUIRE((lights & (lights - 1)) == 0);
	REQUIRE((flags & ~(RIGFW_OUT_BACKLIGHT | RIGFW_OUT_SHUTTER)) == 0);
}

static int fuzz_tx(void *ctx, const uint8_t *frame, size_t len)
{
	(void)ctx;
	struct rigfw_frame f;
	REQUIRE(rigfw_frame_parse(frame, len, &f) == 0);
	REQUIRE(f.version == RIGFW_PROTO_VERSION && (f.cmd & RIGFW_REPLY));
	struct rigfw_msg m;
	int err = rigfw_decode(&f, &m);
	/* Error replies to unknown commands carry a code the codec does not know. */
	REQUIRE(err == 0 || (err == RIGFW_ERR_CMD && len == RIGFW_HDR_LEN + 1 + RIGFW_CRC_LEN));
	return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	/* (1) one whole frame */
	struct rigfw_frame f;
	int err = rigfw_frame_parse(data, size, &f);
	if (err == 0) {
		REQUIRE(size == (size_t)RIGFW_HDR_LEN + f.len + RIGFW_CRC_LEN);
		struct rigfw_msg m;
		if (rigfw_decode(&f, &m) == 0) {
			uint8_t out[RIGFW_MAX_FRAME];
			int n = rigfw_encode(&m, out, sizeof out);
			REQUIRE(n == (int)size && memcmp(out, data, size) == 0);
		}
	} else {
		REQUIRE(err < 0 && err >= RIGFW_ERR_SPACE);
	}

	/* (2) the stream framer, fed in chunks whose sizes come from the data itself */
	struct rigfw_framer fr;
	rigfw_framer_init(&fr);
	size_t off = 0, frames = 0, step = 1;
	while (off < size) {
		size_t chunk = 1 + (data[off] + step) % 67;
		step++;
		if (chunk > size - off)
			chunk = size - off;
		size_t used = 0;
		for (;;) {
			int got;
			used += rigfw_framer_feed(&fr, data + off + used, chunk - used, &f, &got);
			REQUIRE(fr.pos <= fr.fill && fr.fill <= RIGFW_MAX_FRAME);
			if (!got)
				break;
			frames++;
			uint8_t out[RIGFW_MAX_FRAME];
			int n = rigfw_frame_build(f.version, f.seq, f.cmd, f.payload, f.len, out, sizeof out);
			struct rigfw_frame g;
			REQUIRE(n > 0 && rigfw_frame_parse(out, (size_t)n, &g) == 0);
			roundtrip_msg(&f);
		}
		REQUIRE(used == chunk);
		off += chunk;
	}
	REQUIRE(frames <= size / (RIGFW_HDR_LEN + RIGFW_CRC_LEN));

	/* (3) the firmware core; time advances with the data */
	struct rigfw_core core;
	struct rigfw_hal hal = { .outputs = fuzz_outputs, .tx = fuzz_tx };
	struct rigfw_board board = { .nlights = 6, .backlight = 1 };
	uint32_t now = 0xFFFF0000u; /* wraps inside long inputs */
	rigfw_core_init(&core, &hal, &board, now);
	for (off = 0; off < size;) {
		size_t chunk = 1 + data[off] % 31;
		if (chunk > size - off)
			chunk = size - off;
		rigfw_core_rx(&core, data + off, chunk, now);
		now += (uint32_t)data[off] * 997u;
		rigfw_core_tick(&core, now);
		off += chunk;
	}
	return 0;
}
