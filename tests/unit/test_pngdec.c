/* test_pngdec.c: our PNG decoder (src/img/pngdec.c) against OpenCV's imdecode, byte for byte:
 * every supported depth and colour type at several sizes, from OpenCV's writer at several
 * levels, mapio's stored-deflate writer, and files made here with each filter type, IDAT
 * split every which way and ancillary chunks; on one thread and two, in both channel orders,
 * into a reused buffer. Every PNG in the fuzz corpus and in the shared captures that we accept
 * must match too. The zlib stream in IDAT chunks of 1 byte and odd sizes (inflate.h hops from
 * chunk to chunk), ending with empty blocks, with more or less data than the image, bytes after
 * the Adler-32, a window smaller than the header says. Bad files (CRC, truncation at every
 * offset, bad IHDR, huge dimensions, zlib garbage, Adler-32) are errors naming the file, also
 * when pngdec_decode_rows has handed bands over; what we decline still decodes through OpenCV
 * as before. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <dirent.h>
#include <limits.h>
#include <pthread.h>
#include <unistd.h>
#include <sys/stat.h>
#include <cmocka.h>
#include <zlib.h>

#include "img/cv.h"
#include "img/img.h"
#include "img/pngdec.h"
#include "maps/mapio.h"
#include "testutil.h"
#include "base/flow.h"
#include "base/fs.h"

/* ---- a small PNG writer with every knob -------------------------------------------------- */

struct buf {
	unsigned char *p;
	size_t n, cap;
};

static void put(struct buf *b, const void *d, size_t n)
{
	if (b->n + n > b->cap) {
		b->cap = (b->n + n) * 2 + 64;
		b->p = realloc(b->p, b->cap);
		assert_non_null(b->p);
	}
	if (n)
		memcpy(b->p + b->n, d, n);
	b->n += n;
}

static void put32(struct buf *b, uint32_t v)
{
	unsigned char q[4] = { (unsigned char)(v >> 24), (unsigned char)(v >> 16), (unsigned char)(v >> 8),
			       (unsigned char)v };
	put(b, q, 4);
}

static void put_chunk(struct buf *b, const char *type, const void *data, uint32_t len)
{
	put32(b, len);
	size_t at = b->n;
	put(b, type, 4);
	put(b, data, len);
	put32(b, (uint32_t)crc32(0L, b->p + at, len + 4));
}

struct spec {
	int w, h, depth, ctype;
	int filter;      /* 0..4: that filter on every row; 5: row y uses y % 5; 6: pseudo-random */
	int level;       /* zlib level */
	size_t idat_max; /* split the zlib stream into IDAT chunks of at most this (0: one) */
	int extras;      /* ancillary chunks before and after the data, empty IDATs in the run */
	int interlace;   /* the IHDR's interlace byte (the data is not interlaced: declined first) */
	int bad_row;     /* > 0: that row's filter byte is 9 */
};

static int chans_of(int ctype)
{
	static const int c[7] = { 1, 0, 3, 1, 2, 0, 4 };
	return c[ctype];
}

static unsigned pred(int f, unsigned a, unsigned b, unsigned c)
{
	switch (f) {
	case 1: return a;
	case 2: return b;
	case 3: return (a + b) / 2;
	case 4: {
		int p = (int)a + (int)b - (int)c, pa = abs(p - (int)a), pb = abs(p - (int)b), pc = abs(p - (int)c);
		return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
	}
	default: return 0;
	}
}

static uint32_t rng_next(uint32_t *s)
{
	*s ^= *s << 13;
	*s ^= *s >> 17;
	*s ^= *s << 5;
	return *s;
}

/* Samples in file order (big-endian), smooth enough that filters have work, with noise. */
static unsigned char *make_raw(const struct spec *s, uint32_t seed)
{
	size_t rowbytes = (size_t)s->w * (size_t)chans_of(s->ctype) * (size_t)(s->depth / 8);
	unsigned char *raw = malloc(rowbytes * (size_t)s->h + 1);
	assert_non_null(raw);
	uint32_t r = seed | 1;
	for (int y = 0; y < s->h; y++)
		for (size_t i = 0; i < rowbytes; i++)
			raw[(size_t)y * rowbytes + i] = (unsigned char)((i * 7 + (size_t)y * 13) / 5 + (rng_next(&r) % 9));
	return raw;
}

/* The rows of raw with their filter bytes, filtered as s says (malloc'd, *n bytes). */
static unsigned char *filter_rows(const struct spec *s, const unsigned char *raw, size_t *n)
{
	int bpp = chans_of(s->ctype) * s->depth / 8;
	size_t rowbytes = (size_t)s->w * (size_t)bpp, stride = rowbytes + 1;
	unsigned char *filt = malloc(stride * (size_t)s->h);
	assert_non_null(filt);
	uint32_t r = 12345;
	for (int y = 0; y < s->h; y++) {
		int f = s->filter < 5 ? s->filter : s->filter == 5 ? y % 5 : (int)(rng_next(&r) % 5);
		const unsigned char *cur = raw + (size_t)y * rowbytes, *up = y ? cur - rowbytes : NULL;
		unsigned char *o = filt + (size_t)y * stride;
		o[0] = (unsigned char)f;
		for (size_t i = 0; i < rowbytes; i++) {
			unsigned a = i >= (size_t)bpp ? cur[i - bpp] : 0, b = up ? up[i] : 0;
			unsigned c = up && i >= (size_t)bpp ? up[i - bpp] : 0;
			o[1 + i] = (unsigned char)(cur[i] - pred(f, a, b, c));
		}
		if (s->bad_row && y == s->bad_row)
			o[0] = 9;
	}
	*n = stride * (size_t)s->h;
	return filt;
}

/* A PNG of s's header around the zlib stream z, in IDAT chunks of idat[k % nidat] bytes (0:
 * an empty chunk; nidat 0: one chunk), with s->extras' ancillary chunks. */
static void png_around(const struct spec *s, const unsigned char *z, size_t zlen, const size_t *idat,
		       size_t nidat, struct buf *out)
{
	out->n = 0;
	put(out, "\x89PNG\r\n\x1a\n", 8);
	unsigned char ihdr[13] = { 0 };
	ihdr[0] = (unsigned char)(s->w >> 24);
	ihdr[1] = (unsigned char)(s->w >> 16);
	ihdr[2] = (unsigned char)(s->w >> 8);
	ihdr[3] = (unsigned char)s->w;
	ihdr[4] = (unsigned char)(s->h >> 24);
	ihdr[5] = (unsigned char)(s->h >> 16);
	ihdr[6] = (unsigned char)(s->h >> 8);
	ihdr[7] = (unsigned char)s->h;
	ihdr[8] = (unsigned char)s->depth;
	ihdr[9] = (unsigned char)s->ctype;
	ihdr[12] = (unsigned char)s->interlace;
	put_chunk(out, "IHDR", ihdr, 13);
	if (s->extras) {
		put_chunk(out, "tEXt", "Software\0swatch test", 20);
		put_chunk(out, "swTz", "private", 7);
	}
	for (size_t at = 0, k = 0; at < zlen; k++) {
		size_t step = nidat ? idat[k % nidat] : zlen;
		size_t n = zlen - at < step ? zlen - at : step;
		put_chunk(out, "IDAT", z + at, (uint32_t)n);
		at += n;
		if (s->extras)
			put_chunk(out, "IDAT", "", 0);
	}
	if (s->extras)
		put_chunk(out, "tEXt", "Comment\0after the data", 22);
	put_chunk(out, "IEND", "", 0);
}

static void make_png(const struct spec *s, const unsigned char *raw, struct buf *out)
{
	size_t n;
	unsigned char *filt = filter_rows(s, raw, &n);
	uLongf zlen = compressBound(n);
	unsigned char *z = malloc(zlen);
	assert_non_null(z);
	assert_int_equal(compress2(z, &zlen, filt, n, s->level), Z_OK);
	png_around(s, z, zlen, &s->idat_max, s->idat_max ? 1 : 0, out);
	free(z);
	free(filt);
}

/* ---- comparison with OpenCV -------------------------------------------------------------- */

static int g_compared;

/* Ours (both orders, one and two threads, fresh and reused buffers) equals OpenCV. Returns 0
 * when we decoded, PNGDEC_DECLINED when we declined (then img_decode must still equal
 * OpenCV), -1 when we refused (then OpenCV must refuse too). */
static int compare(const unsigned char *p, size_t n, const char *name)
{
	struct sw_err err = { 0 }, cerr = { 0 };
	struct img cv_bgr = { 0 }, cv_rgb = { 0 };
	int bgr = 0;
	int cv_ok = cvw_decode_into(p, n, name, &cv_bgr, &bgr, &cerr) == 0;
	if (!cv_ok)
		img_free(&cv_bgr);
	if (cv_ok)
		assert_int_equal(cvw_decode(p, n, name, &cv_rgb, &cerr), 0);
	int result = 0;
	for (int threads = 1; threads <= 2; threads++) {
		for (int order = 0; order < 2; order++) {
			struct img ours = { 0 };
			int rc = pngdec_decode_into(p, n, name, &ours, order, threads, &err);
			if (rc == -1 || rc == PNGDEC_DECLINED) {
				assert_null(ours.data);
				assert_non_null(strstr(err.msg, name));
				result = rc;
				continue;
			}
			assert_int_equal(rc, 0);
			if (!cv_ok)
				fail_msg("%s: we decoded what OpenCV refuses (%s)", name, cerr.msg);
			const struct img *want = order ? &cv_bgr : &cv_rgb;
			if (ours.w != want->w || ours.h != want->h || ours.c != want->c || ours.type != want->type)
				fail_msg("%s: ours %dx%dx%d type %d, OpenCV %dx%dx%d type %d", name, ours.w, ours.h,
					 ours.c, ours.type, want->w, want->h, want->c, want->type);
			assert_memory_equal(ours.data, want->data, img_bytes(want));
			if (order == 1 && bgr != (want->c >= 3))
				fail_msg("%s: OpenCV's order flag", name);
			/* again into the same buffer: decoded in place, same bytes */
			void *at = ours.data;
			memset(ours.data, 0xa5, img_bytes(&ours));
			assert_int_equal(pngdec_decode_into(p, n, name, &ours, order, threads, &err), 0);
			assert_ptr_equal(ours.data, at);
			assert_memory_equal(ours.data, want->data, img_bytes(want));
			img_free(&ours);
			g_compared++;
		}
	}
	if (result == -1 && cv_ok)
		fail_msg("%s: we refuse what OpenCV decodes: %s", name, err.msg);
	if (result == PNGDEC_DECLINED || result == 0) {
		/* what img_decode gives is what OpenCV gives, whoever decoded */
		struct img viaimg;
		int rc = img_decode(p, n, name, &viaimg, &err);
		assert_int_equal(rc == 0, cv_ok);
		if (cv_ok) {
			assert_int_equal(img_bytes(&viaimg), img_bytes(&cv_rgb));
			assert_memory_equal(viaimg.data, cv_rgb.data, img_bytes(&cv_rgb));
			img_free(&viaimg);
		}
	}
	img_free(&cv_bgr);
	img_free(&cv_rgb);
	return result;
}

static const int sizes[][2] = { { 1, 1 }, { 1, 9 }, { 7, 1 }, { 3, 5 }, { 17, 9 }, { 33, 64 }, { 129, 7 } };
static const int ctypes[] = { 0, 2, 4, 6 };

static void test_crafted_filters(void **state)
{
	(void)state;
	struct buf b = { 0 };
	int n = 0;
	for (int d = 8; d <= 16; d += 8)
		for (size_t ci = 0; ci < 4; ci++)
			for (size_t si = 0; si < sizeof sizes / sizeof *sizes; si++)
				for (int f = 0; f <= 6; f++) {
					struct spec s = { sizes[si][0], sizes[si][1], d, ctypes[ci], f,
							  f % 2 ? 9 : 1, (size_t)(f == 3 ? 1 : f == 5 ? 7 : 0),
							  f >= 4, 0, 0 };
					unsigned char *raw = make_raw(&s, (uint32_t)(n * 7919 + 1));
					make_png(&s, raw, &b);
					char name[96];
					snprintf(name, sizeof name, "crafted-d%d-c%d-%dx%d-f%d.png", d, s.ctype, s.w, s.h, f);
					assert_int_equal(compare(b.p, b.n, name), 0);
					free(raw);
					n++;
				}
	printf("  %d crafted PNGs (filters 0..4, per row, random; IDAT split; ancillary chunks) match OpenCV\n", n);
	free(b.p);
}

static void fill_img(struct img *im, uint32_t seed)
{
	size_t n = (size_t)im->w * (size_t)im->h * (size_t)im->c;
	uint32_t r = seed | 1;
	for (size_t i = 0; i < n; i++) {
		unsigned v = (unsigned)(i * 37 / 3) + rng_next(&r) % 17;
		if (im->type == IMG_U8)
			((uint8_t *)im->data)[i] = (uint8_t)v;
		else
			((uint16_t *)im->data)[i] = (uint16_t)(v * 151u);
	}
}

static void test_opencv_written(void **state)
{
	(void)state;
	static const int chans[] = { 1, 3, 4 };
	static const int levels[] = { 0, 1, 3, 6, 9 };
	struct sw_err err = { 0 };
	int n = 0;
	for (int t = 0; t < 2; t++)
		for (size_t ci = 0; ci < 3; ci++)
			for (size_t si = 0; si < sizeof sizes / sizeof *sizes; si++)
				for (size_t li = 0; li < sizeof levels / sizeof *levels; li++) {
					struct img im;
					assert_int_equal(img_alloc(&im, sizes[si][0], sizes[si][1], chans[ci],
								   t ? IMG_U16 : IMG_U8, &err), 0);
					fill_img(&im, (uint32_t)n + 3);
					unsigned char *p;
					size_t len;
					assert_int_equal(cvw_encode(&im, ".png", levels[li], &p, &len, &err), 0);
					char name[96];
					snprintf(name, sizeof name, "opencv-%s-c%d-%dx%d-l%d.png", t ? "u16" : "u8", im.c, im.w,
						 im.h, levels[li]);
					assert_int_equal(compare(p, len, name), 0);
					/* and the samples are the ones written (RGB order through img_decode) */
					struct img back;
					assert_int_equal(img_decode(p, len, name, &back, &err), 0);
					assert_memory_equal(back.data, im.data, img_bytes(&im));
					img_free(&back);
					free(p);
					img_free(&im);
					n++;
				}
	printf("  %d PNGs written by OpenCV (8 and 16 bit; 1, 3, 4 channels; levels 0..9) match\n", n);
}

static void test_mapio_written(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("pngdec-mapio");
	struct sw_err err = { 0 };
	int n = 0;
	for (int c = 1; c <= 4; c++)
		for (size_t si = 0; si < sizeof sizes / sizeof *sizes; si++) {
			struct img im;
			assert_int_equal(img_alloc(&im, sizes[si][0], sizes[si][1], c, IMG_F32, &err), 0);
			float *f = im.data;
			for (size_t i = 0; i < (size_t)im.w * im.h * c; i++)
				f[i] = (float)((i * 2654435761u) % 1000) / 999.0f;
			char path[PATH_MAX];
			snprintf(path, sizeof path, "%s/map-c%d-%dx%d.png", dir, c, im.w, im.h);
			assert_int_equal(mapio_write_png16(path, &im, MAPIO_PLAIN, 0, 1, 2, &err), 0);
			char *p;
			size_t len;
			assert_int_equal(sw_read_file(path, 1 << 26, &p, &len, &err), 0);
			assert_int_equal(compare((unsigned char *)p, len, path), 0);
			free(p);
			img_free(&im);
			n++;
		}
	/* big enough for many bands and several stored blocks per IDAT */
	struct img im;
	assert_int_equal(img_alloc(&im, 1021, 613, 3, IMG_F32, &err), 0);
	float *f = im.data;
	for (size_t i = 0; i < (size_t)im.w * im.h * 3; i++)
		f[i] = (float)((i * 2654435761u) % 4096) / 4095.0f;
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/map-big.png", dir);
	assert_int_equal(mapio_write_png16(path, &im, MAPIO_SRGB, 0, 1, 2, &err), 0);
	char *p;
	size_t len;
	assert_int_equal(sw_read_file(path, 1 << 26, &p, &len, &err), 0);
	assert_int_equal(compare((unsigned char *)p, len, path), 0);
	free(p);
	img_free(&im);
	printf("  %d PNGs from mapio's stored-deflate writer (1..4 channels) match\n", n + 1);
}

/* Big enough for many bands through the two-thread ring, every filter. */
static void test_big_threaded(void **state)
{
	(void)state;
	struct buf b = { 0 };
	const int ct[] = { 2, 6, 0 };
	for (int k = 0; k < 3; k++) {
		struct spec s = { 1543, 1201, k == 2 ? 8 : 16, ct[k], 6, 1, 1 << 15, 0, 0, 0 };
		unsigned char *raw = make_raw(&s, (uint32_t)k + 99);
		make_png(&s, raw, &b);
		char name[64];
		snprintf(name, sizeof name, "big-c%d-d%d.png", s.ctype, s.depth);
		assert_int_equal(compare(b.p, b.n, name), 0);
		free(raw);
	}
	printf("  1543x1201 (RGB16, RGBA16, gray8) through the ring match\n");
	free(b.p);
}

/* ---- files from elsewhere: the fuzz corpus, the shared captures -------------------------- */

static void compare_tree(const char *path, int *matched, int *other)
{
	struct stat st;
	if (stat(path, &st) < 0)
		return;
	if (S_ISDIR(st.st_mode)) {
		DIR *d = opendir(path);
		assert_non_null(d);
		struct dirent *e;
		while ((e = readdir(d))) {
			if (e->d_name[0] == '.')
				continue;
			char sub[PATH_MAX];
			snprintf(sub, sizeof sub, "%s/%s", path, e->d_name);
			compare_tree(sub, matched, other);
		}
		closedir(d);
		return;
	}
	char *p;
	size_t len;
	struct sw_err err = { 0 };
	assert_int_equal(sw_read_file(path, 1 << 28, &p, &len, &err), 0);
	if (len >= 8 && !memcmp(p, "\x89PNG", 4)) {
		int rc = compare((unsigned char *)p, len, path);
		if (rc == 0)
			(*matched)++;
		else
			(*other)++;
	}
	free(p);
}

static void test_corpus(void **state)
{
	(void)state;
	const char *src = getenv("SWATCH_SRC");
	char path[PATH_MAX];
	int matched = 0, other = 0;
	snprintf(path, sizeof path, "%s/tests/fuzz/corpus", src ? src : ".");
	compare_tree(path, &matched, &other);
	snprintf(path, sizeof path, "%s/tests/fuzz/crashes", src ? src : ".");
	compare_tree(path, &matched, &other);
	printf("  fuzz corpus: %d PNGs decoded and match OpenCV, %d refused or declined\n", matched, other);
	assert_true(matched >= 5);
	const char *uw = tu_uwpsm("");
	if (uw) {
		matched = other = 0;
		compare_tree(uw, &matched, &other);
		printf("  shared captures (%s): %d PNGs match OpenCV, %d refused or declined\n", uw, matched, other);
	}
}

/* ---- bad files ----------------------------------------------------------------------------- */

static void small_png(struct buf *b, int ctype, int depth)
{
	struct spec s = { 13, 11, depth, ctype, 5, 6, 40, 1, 0, 0 };
	unsigned char *raw = make_raw(&s, 77);
	make_png(&s, raw, b);
	free(raw);
}

/* Ours refuses with the name in the message; never decodes what OpenCV refuses. */
static void expect_refused(const unsigned char *p, size_t n, const char *name, const char *what,
			   const char *must)
{
	struct sw_err err = { 0 };
	struct img im = { 0 };
	int rc = pngdec_decode_into(p, n, name, &im, 0, 1, &err);
	if (rc != -1)
		fail_msg("%s: %s: expected an error, got %d", name, what, rc);
	assert_null(im.data);
	assert_non_null(strstr(err.msg, name));
	if (must && !strstr(err.msg, must))
		fail_msg("%s: '%s' does not say '%s'", name, err.msg, must);
	assert_int_equal(img_decode(p, n, name, &im, &err), -1);
	assert_null(im.data);
	assert_non_null(strstr(err.msg, name));
	printf("  %s: %s\n", what, err.msg);
}

static size_t find_chunk(const struct buf *b, const char *type)
{
	for (size_t at = 8; at + 12 <= b->n;) {
		uint32_t len = (uint32_t)b->p[at] << 24 | (uint32_t)b->p[at + 1] << 16 | (uint32_t)b->p[at + 2] << 8 |
			       b->p[at + 3];
		if (!memcmp(b->p + at + 4, type, 4))
			return at;
		at += 12 + len;
	}
	fail_msg("no %s chunk", type);
	return 0;
}

static void refix_crc(struct buf *b, size_t at)
{
	uint32_t len = (uint32_t)b->p[at] << 24 | (uint32_t)b->p[at + 1] << 16 | (uint32_t)b->p[at + 2] << 8 | b->p[at + 3];
	uint32_t crc = (uint32_t)crc32(0L, b->p + at + 4, len + 4);
	unsigned char *q = b->p + at + 8 + len;
	q[0] = (unsigned char)(crc >> 24);
	q[1] = (unsigned char)(crc >> 16);
	q[2] = (unsigned char)(crc >> 8);
	q[3] = (unsigned char)crc;
}

static void test_bad_files(void **state)
{
	(void)state;
	struct buf b = { 0 }, m = { 0 };
	small_png(&b, 2, 16);
	assert_int_equal(compare(b.p, b.n, "good.png"), 0);
	/* a flipped bit in each critical chunk's data, CRC left as it was */
	const char *crit[] = { "IHDR", "IDAT", "IEND" };
	for (int k = 0; k < 3; k++) {
		m.n = 0;
		put(&m, b.p, b.n);
		size_t at = find_chunk(&m, crit[k]);
		m.p[at + 9] ^= 0x10; /* a data byte; IEND has none: a CRC byte */
		char name[32];
		snprintf(name, sizeof name, "crc-%s.png", crit[k]);
		expect_refused(m.p, m.n, name, "bad CRC", "CRC");
		assert_int_equal(compare(m.p, m.n, name), -1); /* OpenCV refuses too */
	}
	/* truncated at every offset: an error, never a crash, never a decode */
	for (size_t cut = 0; cut < b.n; cut++) {
		struct sw_err err = { 0 };
		struct img im = { 0 };
		char name[32];
		snprintf(name, sizeof name, "cut-%zu.png", cut);
		int rc = pngdec_decode_into(b.p, cut, name, &im, 0, 1, &err);
		assert_int_equal(rc, cut < 8 ? PNGDEC_DECLINED : -1);
		assert_non_null(strstr(err.msg, name));
		if (cut >= 8)
			assert_int_equal(compare(b.p, cut, name), -1); /* OpenCV refuses too */
	}
	printf("  truncated at each of %zu offsets: refused, as OpenCV does\n", b.n);
	/* bad IHDR fields (CRC fixed, so the fields themselves are judged) */
	struct { int off; unsigned char v; const char *what; } ihdr[] = {
		{ 0, 0, "width 0 (high byte)" }, { 8 + 8, 7, "bit depth 7" }, { 8 + 9, 5, "colour type 5" },
		{ 8 + 10, 1, "compression method 1" }, { 8 + 11, 1, "filter method 1" },
		{ 8 + 12, 2, "interlace method 2" }, { 8 + 9, 3, "palette at 16 bits" },
	};
	for (size_t k = 0; k < sizeof ihdr / sizeof *ihdr; k++) {
		m.n = 0;
		put(&m, b.p, b.n);
		if (ihdr[k].off == 0)
			memset(m.p + 16, 0, 4);
		else
			m.p[8 + ihdr[k].off] = ihdr[k].v;
		refix_crc(&m, 8);
		expect_refused(m.p, m.n, "ihdr.png", ihdr[k].what, NULL);
		assert_int_equal(compare(m.p, m.n, "ihdr.png"), -1);
	}
	/* too large: 2^28 pixels and more, a width over a million, 2^31 */
	const uint32_t dims[][2] = { { 20000, 20000 }, { 1000001, 1 }, { 0x80000000u, 1 }, { 16385, 16385 } };
	for (size_t k = 0; k < sizeof dims / sizeof *dims; k++) {
		m.n = 0;
		put(&m, b.p, b.n);
		for (int i = 0; i < 2; i++)
			for (int j = 0; j < 4; j++)
				m.p[16 + 4 * i + j] = (unsigned char)(dims[k][i] >> (24 - 8 * j));
		refix_crc(&m, 8);
		expect_refused(m.p, m.n, "huge.png", "huge dimensions", NULL);
	}
	/* zlib garbage: IDAT data replaced, CRC fixed */
	uint32_t r = 4242;
	for (int k = 0; k < 20; k++) {
		m.n = 0;
		put(&m, b.p, b.n);
		size_t at = find_chunk(&m, "IDAT");
		uint32_t len = (uint32_t)m.p[at + 2] << 8 | m.p[at + 3];
		for (uint32_t i = k < 10 ? 0 : 2; i < len; i++)
			m.p[at + 8 + i] = (unsigned char)rng_next(&r);
		refix_crc(&m, at);
		struct sw_err err = { 0 };
		struct img im = { 0 };
		int rc = pngdec_decode_into(m.p, m.n, "garbage.png", &im, 0, 1, &err);
		assert_int_equal(rc, -1);
		assert_int_equal(compare(m.p, m.n, "garbage.png"), -1);
		assert_non_null(strstr(err.msg, "garbage.png"));
		if (k == 0)
			printf("  zlib garbage: %s\n", err.msg);
	}
	/* a wrong Adler-32: the last four bytes of the zlib stream */
	{
		struct spec s = { 13, 11, 8, 0, 5, 6, 0, 0, 0, 0 };
		unsigned char *raw = make_raw(&s, 5);
		make_png(&s, raw, &m);
		free(raw);
		size_t at = find_chunk(&m, "IDAT");
		uint32_t len = (uint32_t)m.p[at + 2] << 8 | m.p[at + 3];
		m.p[at + 8 + len - 1] ^= 1;
		refix_crc(&m, at);
		struct sw_err err = { 0 };
		struct img im = { 0 };
		assert_int_equal(pngdec_decode_into(m.p, m.n, "adler.png", &im, 0, 1, &err), -1);
		assert_non_null(strstr(err.msg, "adler.png"));
		assert_non_null(strstr(err.msg, "Adler"));
		/* what OpenCV (libpng) makes of it, for the record */
		struct img cv = { 0 };
		int cv_rc = cvw_decode(m.p, m.n, "adler.png", &cv, &err);
		img_free(&cv);
		printf("  bad Adler-32: refused (OpenCV: %s)\n", cv_rc ? "refused too" : "decoded");
	}
	/* a bad filter type byte, on one thread and on two */
	{
		struct spec s = { 700, 900, 16, 2, 4, 1, 0, 0, 0, 800 };
		unsigned char *raw = make_raw(&s, 6);
		make_png(&s, raw, &m);
		free(raw);
		for (int threads = 1; threads <= 2; threads++) {
			struct sw_err err = { 0 };
			struct img im = { 0 };
			assert_int_equal(pngdec_decode_into(m.p, m.n, "filter.png", &im, 0, threads, &err), -1);
			assert_non_null(strstr(err.msg, "filter type 9"));
			assert_null(im.data);
		}
		printf("  bad filter type: refused on one thread and two\n");
	}
	/* a bad CRC on an IDAT chunk whose data inflates fine: in the middle, and the last one */
	{
		struct spec s = { 700, 900, 16, 2, 6, 1, 1 << 14, 0, 0, 0 };
		unsigned char *raw = make_raw(&s, 8);
		make_png(&s, raw, &m);
		free(raw);
		size_t idats[4096], ni = 0;
		for (size_t at = 8; at + 12 <= m.n && ni < 4096;) {
			uint32_t len = (uint32_t)m.p[at] << 24 | (uint32_t)m.p[at + 1] << 16 |
				       (uint32_t)m.p[at + 2] << 8 | m.p[at + 3];
			if (!memcmp(m.p + at + 4, "IDAT", 4))
				idats[ni++] = at;
			at += 12 + len;
		}
		assert_true(ni > 8);
		size_t pick[2] = { idats[ni / 2], idats[ni - 1] };
		for (int k = 0; k < 2; k++) {
			size_t at = pick[k];
			uint32_t len = (uint32_t)m.p[at] << 24 | (uint32_t)m.p[at + 1] << 16 | (uint32_t)m.p[at + 2] << 8 |
				       m.p[at + 3];
			m.p[at + 8 + len] ^= 0x80;
			for (int threads = 1; threads <= 2; threads++) {
				struct sw_err err = { 0 };
				struct img im = { 0 };
				assert_int_equal(pngdec_decode_into(m.p, m.n, "idatcrc.png", &im, 0, threads, &err), -1);
				assert_non_null(strstr(err.msg, "CRC"));
				assert_null(im.data);
			}
			m.p[at + 8 + len] ^= 0x80;
		}
		assert_int_equal(compare(m.p, m.n, "idatcrc-fixed.png"), 0);
		printf("  bad CRC on a sound IDAT (middle, last): refused on one thread and two\n");
	}
	free(m.p);
	free(b.p);
}

/* ---- the zlib stream, read by inflate.h from the chunks where they lie -------------------- */

/* A zlib stream of n bytes from deflate with these knobs; `flush_at` > 0: a Z_SYNC_FLUSH after
 * that many bytes (an empty stored block), and a Z_FULL_FLUSH at the end before Z_FINISH. */
static unsigned char *zstream(const unsigned char *p, size_t n, int level, int wbits, size_t flush_at,
			      size_t *zn)
{
	z_stream zs;
	memset(&zs, 0, sizeof zs);
	assert_int_equal(deflateInit2(&zs, level, Z_DEFLATED, wbits, 8, Z_DEFAULT_STRATEGY), Z_OK);
	size_t cap = deflateBound(&zs, n) + 64;
	unsigned char *z = malloc(cap);
	assert_non_null(z);
	zs.next_out = z;
	zs.avail_out = (uInt)cap;
	zs.next_in = (unsigned char *)p;
	if (flush_at) {
		zs.avail_in = (uInt)flush_at;
		assert_int_equal(deflate(&zs, Z_SYNC_FLUSH), Z_OK);
		zs.avail_in = (uInt)(n - flush_at);
		assert_int_equal(deflate(&zs, Z_FULL_FLUSH), Z_OK);
	} else {
		zs.avail_in = (uInt)n;
	}
	assert_int_equal(deflate(&zs, Z_FINISH), Z_STREAM_END);
	*zn = cap - zs.avail_out;
	deflateEnd(&zs);
	return z;
}

/* The zlib stream cut into IDAT chunks of 1 byte and of every odd size, through one thread
 * and through the two-thread ring (inflate steps from chunk to chunk in its bit reader). */
static void test_idat_hops(void **state)
{
	(void)state;
	static const size_t ones[] = { 1 };
	static const size_t odd[] = { 1, 2, 0, 3, 5, 8, 13, 8192, 7, 1, 4, 65537, 11 };
	static const size_t png[] = { 8192 };
	struct buf b = { 0 };
	int n = 0;
	for (int k = 0; k < 4; k++) {
		struct spec s = { k == 3 ? 1000 : 301, k == 3 ? 90 : 207, k == 2 ? 8 : 16, k == 1 ? 6 : 2, 6, 1, 0, 0, 0, 0 };
		unsigned char *raw = make_raw(&s, (uint32_t)k + 21);
		size_t fn;
		unsigned char *filt = filter_rows(&s, raw, &fn);
		for (int level = 0; level <= 9; level += 3) {
			size_t zn;
			unsigned char *z = zstream(filt, fn, level, 15, level == 3 ? fn / 3 : 0, &zn);
			const size_t *sizes[3] = { ones, odd, png };
			size_t counts[3] = { 1, sizeof odd / sizeof *odd, 1 };
			for (int c = 0; c < 3; c++) {
				if (c == 0 && level != 6)
					continue; /* one-byte chunks: one stream of each image */
				png_around(&s, z, zn, sizes[c], counts[c], &b);
				char name[64];
				snprintf(name, sizeof name, "hops-%d-l%d-c%d.png", k, level, c);
				assert_int_equal(compare(b.p, b.n, name), 0);
				n++;
			}
			free(z);
		}
		free(filt);
		free(raw);
	}
	printf("  %d PNGs with IDAT chunks of 1 byte and odd sizes, stored to level 9, match OpenCV\n", n);
	free(b.p);
}

/* How the zlib stream ends, and what window it declares: what libpng takes, we take; what it
 * only warns about, or where zlib's answer depends on how output is handed out, we leave to it. */
static void test_stream_edges(void **state)
{
	(void)state;
	struct spec s = { 301, 207, 16, 2, 6, 1, 0, 0, 0, 0 };
	unsigned char *raw = make_raw(&s, 31);
	size_t fn;
	unsigned char *filt = filter_rows(&s, raw, &fn);
	struct buf b = { 0 };
	static const size_t odd[] = { 1, 3, 8192, 5 };
	size_t zn;
	unsigned char *z;
	/* a real small window, declared */
	z = zstream(filt, fn, 6, 9, 0, &zn);
	assert_int_equal(z[0] >> 4, 1);
	png_around(&s, z, zn, odd, 4, &b);
	assert_int_equal(compare(b.p, b.n, "window9.png"), 0);
	free(z);
	/* a header declaring 512 bytes over a stream using 32 KB: left to OpenCV */
	z = zstream(filt, fn, 9, 15, 0, &zn);
	z[0] = 0x18;
	z[1] = 0;
	z[1] = (unsigned char)(31 - ((unsigned)z[0] << 8) % 31);
	png_around(&s, z, zn, odd, 4, &b);
	struct sw_err err = { 0 };
	struct img im = { 0 };
	int wrc = pngdec_decode_into(b.p, b.n, "window-lie.png", &im, 0, 1, &err);
	if (wrc != PNGDEC_DECLINED)
		fail_msg("window-lie: %d %s", wrc, err.msg);
	printf("  %s\n", err.msg);
	assert_int_equal(compare(b.p, b.n, "window-lie.png"), PNGDEC_DECLINED);
	free(z);
	/* empty stored blocks after the rows, before the final one */
	z = zstream(filt, fn, 6, 15, fn, &zn);
	png_around(&s, z, zn, odd, 4, &b);
	assert_int_equal(compare(b.p, b.n, "empty-blocks.png"), 0);
	free(z);
	/* a row's worth more data than the image holds; a byte less */
	unsigned char *more = malloc(fn + 1);
	assert_non_null(more);
	memcpy(more, filt, fn);
	more[fn] = 0;
	z = zstream(more, fn + 1, 6, 15, 0, &zn);
	png_around(&s, z, zn, odd, 4, &b);
	assert_int_equal(pngdec_decode_into(b.p, b.n, "more.png", &im, 0, 2, &err), PNGDEC_DECLINED);
	printf("  %s\n", err.msg);
	assert_int_equal(compare(b.p, b.n, "more.png"), PNGDEC_DECLINED);
	free(z);
	z = zstream(filt, fn - 1, 6, 15, 0, &zn);
	png_around(&s, z, zn, odd, 4, &b);
	expect_refused(b.p, b.n, "less.png", "a byte short", "ends early");
	free(z);
	free(more);
	/* bytes after the Adler-32, in the last IDAT chunk or in one of their own */
	z = zstream(filt, fn, 6, 15, 0, &zn);
	unsigned char *zt = malloc(zn + 3);
	assert_non_null(zt);
	memcpy(zt, z, zn);
	memcpy(zt + zn, "xyz", 3);
	png_around(&s, zt, zn + 3, odd, 4, &b);
	assert_int_equal(compare(b.p, b.n, "after-adler.png"), PNGDEC_DECLINED);
	size_t split[2] = { zn, 3 };
	png_around(&s, zt, zn + 3, split, 2, &b);
	assert_int_equal(compare(b.p, b.n, "after-adler-chunk.png"), PNGDEC_DECLINED);
	/* the stream cut anywhere in its last 40 bytes (the last blocks, the Adler-32) */
	for (size_t cut = zn - 40; cut < zn; cut++) {
		png_around(&s, z, cut, odd, 4, &b);
		char name[32];
		snprintf(name, sizeof name, "cut-stream-%zu.png", zn - cut);
		assert_int_equal(compare(b.p, b.n, name), -1);
	}
	free(zt);
	free(z);
	free(filt);
	free(raw);
	free(b.p);
}

/* pngdec_decode_rows hands bands over before the last CRCs are checked: a decode with a bad
 * CRC in an IDAT chunk fails, whatever its sink saw; a good one gives decode_into's rows. */
struct rows_seen {
	const struct img *whole;
	int bands, next, same;
};

static int rows_sink(void *ctx, const struct img *band, int y0, int h, struct sw_err *err)
{
	(void)err;
	struct rows_seen *r = ctx;
	size_t row = (size_t)band->w * (size_t)band->c * img_type_size(band->type);
	assert_int_equal(y0, r->next);
	assert_int_equal(h, r->whole->h);
	if (memcmp((const unsigned char *)r->whole->data + (size_t)y0 * row, band->data, (size_t)band->h * row))
		r->same = 0;
	r->next += band->h;
	r->bands++;
	return 0;
}

static void test_rows_trust(void **state)
{
	(void)state;
	struct spec s = { 700, 900, 16, 2, 6, 1, 8192, 0, 0, 0 };
	unsigned char *raw = make_raw(&s, 13);
	struct buf b = { 0 };
	make_png(&s, raw, &b);
	free(raw);
	struct sw_err err = { 0 };
	struct img whole = { 0 };
	assert_int_equal(pngdec_decode_into(b.p, b.n, "rows.png", &whole, 0, 2, &err), 0);
	for (int threads = 1; threads <= 2; threads++) {
		struct rows_seen r = { &whole, 0, 0, 1 };
		assert_int_equal(pngdec_decode_rows(b.p, b.n, "rows.png", 0, threads, rows_sink, &r, &err), 0);
		assert_int_equal(r.next, whole.h);
		assert_true(r.same);
		assert_true(r.bands > 4);
	}
	/* a bad CRC on the first IDAT chunk, one in the middle, the last one */
	size_t idats[4096], ni = 0;
	for (size_t at = 8; at + 12 <= b.n && ni < 4096;) {
		uint32_t len = (uint32_t)b.p[at] << 24 | (uint32_t)b.p[at + 1] << 16 | (uint32_t)b.p[at + 2] << 8 | b.p[at + 3];
		if (!memcmp(b.p + at + 4, "IDAT", 4))
			idats[ni++] = at;
		at += 12 + len;
	}
	assert_true(ni > 8);
	size_t pick[3] = { idats[0], idats[ni / 2], idats[ni - 1] };
	for (int k = 0; k < 3; k++) {
		size_t at = pick[k];
		uint32_t len = (uint32_t)b.p[at] << 24 | (uint32_t)b.p[at + 1] << 16 | (uint32_t)b.p[at + 2] << 8 | b.p[at + 3];
		b.p[at + 8 + len + 1] ^= 0x04;
		for (int threads = 1; threads <= 2; threads++) {
			struct rows_seen r = { &whole, 0, 0, 1 };
			assert_int_equal(pngdec_decode_rows(b.p, b.n, "rows-crc.png", 0, threads, rows_sink, &r, &err), -1);
			assert_non_null(strstr(err.msg, "CRC"));
			assert_non_null(strstr(err.msg, "rows-crc.png"));
			if (k == 1 && threads == 2)
				printf("  bad CRC in the middle: %d bands handed over, then: %s\n", r.bands, err.msg);
		}
		b.p[at + 8 + len + 1] ^= 0x04;
	}
	img_free(&whole);
	free(b.p);
}

/* What we leave to OpenCV still decodes as before. */
static void test_declined(void **state)
{
	(void)state;
	struct buf b = { 0 };
	struct sw_err err = { 0 };
	struct img im = { 0 };
	/* tRNS in an RGB image: OpenCV makes it 4 channels */
	small_png(&b, 2, 8);
	struct buf m = { 0 };
	put(&m, b.p, 33);
	put_chunk(&m, "tRNS", "\0\1\0\2\0\3", 6);
	put(&m, b.p + 33, b.n - 33);
	assert_int_equal(pngdec_decode_into(m.p, m.n, "trns.png", &im, 0, 1, &err), PNGDEC_DECLINED);
	printf("  %s\n", err.msg);
	assert_int_equal(compare(m.p, m.n, "trns.png"), PNGDEC_DECLINED);
	/* an ancillary chunk with a bad CRC: libpng warns and goes on */
	m.n = 0;
	put(&m, b.p, b.n);
	size_t at = find_chunk(&m, "tEXt");
	m.p[at + 9] ^= 1;
	assert_int_equal(compare(m.p, m.n, "anc-crc.png"), PNGDEC_DECLINED);
	/* palette and 1-bit images, interlaced ones: OpenCV writes none of these; make them */
	struct img g;
	assert_int_equal(img_alloc(&g, 9, 5, 1, IMG_U8, &err), 0);
	unsigned char plte[6] = { 0, 0, 0, 255, 128, 7 };
	m.n = 0;
	put(&m, "\x89PNG\r\n\x1a\n", 8);
	unsigned char ihdr[13] = { 0, 0, 0, 9, 0, 0, 0, 5, 8, 3, 0, 0, 0 };
	put_chunk(&m, "IHDR", ihdr, 13);
	put_chunk(&m, "PLTE", plte, 6);
	unsigned char rows[5 * 10] = { 0 };
	for (int i = 0; i < 50; i++)
		rows[i] = i % 10 ? (unsigned char)(i % 2) : 0;
	unsigned char z[128];
	uLongf zl = sizeof z;
	assert_int_equal(compress2(z, &zl, rows, sizeof rows, 6), Z_OK);
	put_chunk(&m, "IDAT", z, (uint32_t)zl);
	put_chunk(&m, "IEND", "", 0);
	assert_int_equal(compare(m.p, m.n, "palette.png"), PNGDEC_DECLINED);
	struct spec s = { 9, 5, 8, 0, 0, 6, 0, 0, 1, 0 };
	unsigned char *raw = make_raw(&s, 3);
	make_png(&s, raw, &m);
	free(raw);
	assert_int_equal(pngdec_decode_into(m.p, m.n, "interlaced.png", &im, 0, 1, &err), PNGDEC_DECLINED);
	printf("  %s\n", err.msg);
	/* not a PNG at all */
	assert_int_equal(pngdec_decode_into("GIF89a......", 12, "gif", &im, 0, 1, &err), PNGDEC_DECLINED);
	img_free(&g);
	free(m.p);
	free(b.p);
}

/* ---- a file decoded as it arrives (pngdec_decode_arriving) ------------------------------- */

/* A download: the file's bytes into a flow in uneven steps (1 byte to 64 KB, now and then a
 * pause), cut at stop (ending as ok says there) or going on to the end. */
struct dribble {
	struct sw_flow *f;
	const unsigned char *src;
	size_t n, stop;
	int ok;
	uint32_t seed;
};

static void *dribble_main(void *arg)
{
	struct dribble *d = arg;
	size_t got = 0;
	while (got < d->stop) {
		d->seed = d->seed * 1103515245u + 12345u;
		size_t step = (size_t)1 << ((d->seed >> 16) % 17);
		step = step > d->stop - got ? d->stop - got : step;
		memcpy(d->f->data + got, d->src + got, step);
		got += step;
		sw_flow_arrived(d->f, got);
		if ((d->seed >> 8) % 64 == 0)
			usleep(200);
	}
	sw_flow_end(d->f, d->ok);
	return NULL;
}

struct gather {
	struct img im;
	int rows;
};

static int gather_band(void *ctx, const struct img *band, int y0, int h, struct sw_err *err)
{
	(void)err;
	struct gather *g = ctx;
	if (!g->im.data && img_alloc(&g->im, band->w, h, band->c, band->type, err))
		return -1;
	size_t row = img_bytes(band) / (size_t)band->h;
	memcpy((unsigned char *)g->im.data + (size_t)y0 * row, band->data, row * (size_t)band->h);
	g->rows += band->h;
	return 0;
}

/* Decodes p as it dribbles in (cut at stop, ending ok there or failing). give_back: the flow
 * gives back what the decode is past (with a second reader, done at once, standing for the
 * writer); *released says whether it did. */
static int decode_dribbled(const unsigned char *p, size_t n, size_t stop, int ok, int threads, int give_back,
			   struct gather *g, int *released, struct sw_err *err)
{
	struct sw_flow f;
	assert_int_equal(sw_flow_init(&f, n, err), 0);
	int other = -1;
	if (give_back) {
		sw_flow_readers(&f, 2);
		other = sw_flow_claim(&f);
		sw_flow_done(&f, other, SIZE_MAX);
	}
	struct dribble d = { &f, p, n, stop, ok, (uint32_t)n * 2654435761u };
	pthread_t t;
	assert_int_equal(pthread_create(&t, NULL, dribble_main, &d), 0);
	memset(g, 0, sizeof *g);
	int rc = pngdec_decode_arriving(&f, "arriving.png", 0, threads, gather_band, g, err);
	pthread_join(t, NULL);
	if (released)
		*released = sw_flow_released(&f);
	/* what was given back reads as zeros; the first 4 KiB stay */
	if (give_back && sw_flow_released(&f) && n > 8192)
		assert_memory_equal(f.data, p, 4096);
	sw_flow_destroy(&f);
	return rc;
}

static void test_arriving(void **state)
{
	(void)state;
	struct buf b = { 0 };
	const struct spec specs[] = {
		{ 1543, 1201, 16, 2, 6, 1, 1 << 15, 0, 0, 0 }, /* big: the ring, two threads */
		{ 301, 207, 8, 6, 5, 6, 97, 1, 0, 0 },          /* small IDAT chunks, ancillary ones */
	};
	for (int k = 0; k < 2; k++) {
		unsigned char *raw = make_raw(&specs[k], (uint32_t)k + 5);
		make_png(&specs[k], raw, &b);
		free(raw);
		struct img want = { 0 };
		struct sw_err err = { 0 };
		assert_int_equal(pngdec_decode_into(b.p, b.n, "whole.png", &want, 0, 1, &err), 0);
		for (int threads = 1; threads <= 2; threads++)
			for (int give_back = 0; give_back <= 1; give_back++) {
				struct gather g;
				int released = 0;
				int rc = decode_dribbled(b.p, b.n, b.n, 1, threads, give_back, &g, &released, &err);
				if (rc)
					fail_msg("%dx%d, %d thread(s): %s", want.w, want.h, threads, err.msg);
				assert_int_equal(g.rows, want.h);
				assert_memory_equal(g.im.data, want.data, img_bytes(&want));
				if (give_back && k == 0 && !released)
					fail_msg("%dx%d: nothing was given back as the decode went", want.w, want.h);
				img_free(&g.im);
			}
		printf("  %dx%d (%zu bytes) decoded as it dribbles in: identical, given back as it went%s\n",
		       want.w, want.h, b.n, k == 0 ? "" : " (where whole pages were past)");
		/* a download cut short: ending there (a file shorter than its chunks say), failing */
		for (int ok = 0; ok <= 1; ok++) {
			struct gather g;
			int rc = decode_dribbled(b.p, b.n, b.n / 2, ok, 2, 1, &g, NULL, &err);
			assert_int_equal(rc, -1);
			assert_non_null(strstr(err.msg, "arriving.png"));
			assert_non_null(strstr(err.msg, "truncated"));
			img_free(&g.im);
		}
		img_free(&want);
	}
	free(b.p);
}

/* img_reader_load: R, G, B from our decoder, in the reader's buffer. */
static void test_reader_in_place(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("pngdec-reader");
	struct sw_err err = { 0 };
	struct img a;
	assert_int_equal(img_alloc(&a, 301, 207, 3, IMG_U16, &err), 0);
	fill_img(&a, 9);
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/a.png", dir);
	assert_int_equal(img_write_png(path, &a, 1, &err), 0);
	struct img_reader r = { 0 };
	void *first = NULL;
	for (int t = 0; t < 3; t++) {
		assert_int_equal(img_reader_load(&r, path, NULL, &err), 0);
		if (!first)
			first = r.im.data;
		assert_ptr_equal(r.im.data, first);
		assert_int_equal(r.bgr, 0);
		assert_memory_equal(r.im.data, a.data, img_bytes(&a));
	}
	img_reader_free(&r);
	img_free(&a);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_crafted_filters),
		cmocka_unit_test(test_opencv_written),
		cmocka_unit_test(test_mapio_written),
		cmocka_unit_test(test_big_threaded),
		cmocka_unit_test(test_corpus),
		cmocka_unit_test(test_bad_files),
		cmocka_unit_test(test_idat_hops),
		cmocka_unit_test(test_stream_edges),
		cmocka_unit_test(test_rows_trust),
		cmocka_unit_test(test_declined),
		cmocka_unit_test(test_arriving),
		cmocka_unit_test(test_reader_in_place),
	};
	int rc = cmocka_run_group_tests(tests, NULL, NULL);
	printf("  %d decodes compared byte for byte with OpenCV\n", g_compared);
	return rc;
}
