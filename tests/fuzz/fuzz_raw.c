/* fuzz_raw.c: libFuzzer target for RAW decoding through LibRaw (the input is written to a
 * scratch .dng, since img_load_raw reads files). The kind of TIFF the input claims to be,
 * and which step refused it (and LibRaw's reason) or what it developed to, are reported as
 * coverage (outcome.h): LibRaw is not instrumented. Seeds: tests/tools/mkseeds (tiny DNGs
 * from tests/lib/dngwrite). */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "img/img.h"
#include "outcome.h"

/* The step img_load_raw names in its message: 0 open, 1 unpack, 2 develop, 3 anything else;
 * then 16 classes of LibRaw's reason (the text after the last ": "). */
static unsigned failure_class(const char *msg)
{
	static const char *const steps[] = { "not a readable RAW file", "cannot unpack", "cannot develop" };
	unsigned step = 3;
	for (unsigned i = 0; i < 3; i++)
		if (strstr(msg, steps[i]))
			step = i;
	const char *why = strrchr(msg, ':');
	return step * 16 + fuzz_text_class(why ? why + 1 : msg, 16);
}

static unsigned rd16(const uint8_t *p, int be)
{
	return be ? (unsigned)p[0] << 8 | p[1] : (unsigned)p[1] << 8 | p[0];
}

static uint32_t rd32(const uint8_t *p, int be)
{
	return be ? (uint32_t)rd16(p, 1) << 16 | rd16(p + 2, 1) : (uint32_t)rd16(p + 2, 0) << 16 | rd16(p, 0);
}

/* What kind of TIFF the input claims to be, from its first IFD: byte order, BitsPerSample
 * (8, 12, 16, other) and Compression (1, 7 lossless JPEG, other): 0..23; 31 not a TIFF. */
static unsigned input_kind(const uint8_t *d, size_t n)
{
	if (n < 8 || (memcmp(d, "II", 2) && memcmp(d, "MM", 2)))
		return 31;
	int be = d[0] == 'M';
	uint32_t off = rd32(d + 4, be);
	if (off > n - 2)
		return 30;
	unsigned count = rd16(d + off, be), bits = 0, comp = 0;
	for (unsigned i = 0; i < count && (size_t)off + 2 + 12 * (i + 1) <= n; i++) {
		const uint8_t *e = d + off + 2 + 12 * i;
		unsigned tag = rd16(e, be), type = rd16(e + 2, be);
		unsigned v = type == 3 ? rd16(e + 8, be) : (unsigned)rd32(e + 8, be);
		if (tag == 258)
			bits = v;
		else if (tag == 259)
			comp = v;
	}
	unsigned b = bits == 8 ? 0 : bits == 12 ? 1 : bits == 16 ? 2 : 3;
	unsigned c = comp == 1 ? 0 : comp == 7 ? 1 : 2;
	return (unsigned)be * 12 + b * 3 + c;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	fuzz_outcome(96 + input_kind(data, size));
	char path[64];
	snprintf(path, sizeof path, "/tmp/swatch-fuzz-raw-%d.dng", (int)getpid());
	FILE *f = fopen(path, "wb");
	if (!f)
		return 0;
	fwrite(data, 1, size, f);
	fclose(f);
	struct img im;
	struct img_meta meta;
	struct sw_err err;
	if (img_load_raw(path, &im, &meta, &err) == 0) {
		fuzz_outcome(64 + (unsigned)(im.c - 1) * 4 + (meta.focal_mm > 0) * 2 + (im.w * im.h >= 4096));
		img_free(&im);
	} else {
		fuzz_outcome(failure_class(err.msg));
	}
	unlink(path);
	return 0;
}
