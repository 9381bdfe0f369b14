/* fuzz_image.c: libFuzzer target for the image decoders behind img_decode (PNG, JPEG, TIFF,
 * EXR, ... through OpenCV), then a float conversion of what decoded. The input's format and
 * what it decoded to are reported as coverage (outcome.h): OpenCV's codecs are not
 * instrumented. Seeds: tests/tools/mkseeds. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "img/img.h"
#include "outcome.h"

/* 0 PNG, 1 JPEG, 2 TIFF (little-endian), 3 TIFF (big-endian), 4 EXR, 5 anything else. */
static unsigned format_of(const uint8_t *d, size_t n)
{
	if (n >= 8 && !memcmp(d, "\x89PNG\r\n\x1a\n", 8))
		return 0;
	if (n >= 3 && d[0] == 0xff && d[1] == 0xd8 && d[2] == 0xff)
		return 1;
	if (n >= 4 && !memcmp(d, "II*\0", 4))
		return 2;
	if (n >= 4 && !memcmp(d, "MM\0*", 4))
		return 3;
	if (n >= 4 && !memcmp(d, "\x76\x2f\x31\x01", 4))
		return 4;
	return 5;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct img im, f;
	struct sw_err err;
	unsigned cls = format_of(data, size) * 16;
	if (img_decode(data, size, "fuzz", &im, &err) == 0) {
		cls += 1 + (unsigned)im.type * 4 + (unsigned)(im.c - 1);
		if (img_to_float(&im, &f, &err) == 0)
			img_free(&f);
		img_free(&im);
	}
	fuzz_outcome(cls);
	return 0;
}
