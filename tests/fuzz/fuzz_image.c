/* fuzz_image.c: libFuzzer target for the image decoders behind img_decode (our PNG decoder,
 * src/img/pngdec.c, JPEG through libjpeg-turbo, src/img/jpegdec.c, and TIFF, EXR, ... through
 * OpenCV), then a float conversion of what decoded. A JPEG jpegdec decoded is decoded again band
 * by band (jpegdec_decode_rows, the frame stack's way), which must give the same rows. A PNG is decoded again by pngdec on two threads in OpenCV's channel order, which
 * must agree with the first decode sample for sample, and once more band by band (the
 * frame stack's way, pngdec_decode_rows), which must give the same rows. The input's format and what it decoded
 * to are reported as coverage (outcome.h): OpenCV's codecs are not instrumented (pngdec is).
 * Seeds: tests/tools/mkseeds. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "img/img.h"
#include "img/jpegdec.h"
#include "img/pngdec.h"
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

/* pngdec_decode_rows' bands against the whole decode */
struct bands {
	const struct img *whole;
	int next;  /* the row the next band must start at */
};

static int band_check(void *ctx, const struct img *band, int y0, int h, struct sw_err *err)
{
	(void)err;
	struct bands *b = ctx;
	const struct img *w = b->whole;
	if (y0 != b->next || h != w->h || band->w != w->w || band->c != w->c || band->type != w->type ||
	    band->h < 1 || y0 + band->h > h)
		__builtin_trap();
	size_t row = (size_t)w->w * (size_t)w->c * img_type_size(w->type);
	if (memcmp((const unsigned char *)w->data + (size_t)y0 * row, band->data, (size_t)band->h * row))
		__builtin_trap();
	b->next = y0 + band->h;
	return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct img im, f;
	struct sw_err err;
	unsigned cls = format_of(data, size) * 16;
	int ok = img_decode(data, size, "fuzz", &im, &err) == 0;
	if (ok) {
		cls += 1 + (unsigned)im.type * 4 + (unsigned)(im.c - 1);
		if (img_to_float(&im, &f, &err) == 0)
			img_free(&f);
	}
	if (cls / 16 == 0) {
		struct img two = { 0 };
		int rc = pngdec_decode_into(data, size, "fuzz", &two, 1, 2, &err);
		if (rc == 0) {
			/* pngdec decoded it, so img_decode did too, through pngdec: the same samples */
			if (!ok || two.w != im.w || two.h != im.h || two.c != im.c || two.type != im.type)
				__builtin_trap();
			size_t px = (size_t)im.w * (size_t)im.h, ss = img_type_size(im.type);
			const unsigned char *a = im.data, *b = two.data;
			for (size_t i = 0; i < px; i++)
				for (int c = 0; c < im.c; c++) {
					int cb = (im.c >= 3 && c < 3) ? 2 - c : c; /* B, G, R */
					if (memcmp(a + (i * (size_t)im.c + (size_t)c) * ss,
						   b + (i * (size_t)im.c + (size_t)cb) * ss, ss))
						__builtin_trap();
				}
			img_free(&two);
			struct bands bs = { &im, 0 };
			if (pngdec_decode_rows(data, size, "fuzz", 0, 0, band_check, &bs, &err) != 0 || bs.next != im.h)
				__builtin_trap();
		}
	}
	if (cls / 16 == 1) {
		struct img whole = { 0 };
		if (jpegdec_decode_into(data, size, "fuzz", &whole, 0, &err) == 0) {
			/* jpegdec decoded it, so img_decode did too, through jpegdec: the same samples */
			if (!ok || whole.w != im.w || whole.h != im.h || whole.c != im.c || whole.type != im.type ||
			    memcmp(whole.data, im.data, img_bytes(&im)))
				__builtin_trap();
			struct bands bs = { &whole, 0 };
			if (jpegdec_decode_rows(data, size, "fuzz", 0, band_check, &bs, &err) != 0 || bs.next != whole.h)
				__builtin_trap();
			img_free(&whole);
		}
	}
	if (ok)
		img_free(&im);
	fuzz_outcome(cls);
	return 0;
}
