/* test_img.c: image round trips at 8 bit, 16 bit and float through PNG, TIFF and EXR; bad
 * files (truncated, text named .png, empty, corrupt RAW) give errors naming the file; a real
 * DNG (tests/lib/dngwrite) loads as linear 16-bit RGB of its size. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <limits.h>
#include <string.h>
#include <cmocka.h>

#include "dngwrite.h"
#include "img/img.h"
#include "testutil.h"
#include "base/fs.h"

static void fill(struct img *im)
{
	size_t n = (size_t)im->w * im->h * im->c;
	for (size_t i = 0; i < n; i++) {
		unsigned v = (unsigned)(i * 2654435761u >> 7);
		if (im->type == IMG_U8)
			((uint8_t *)im->data)[i] = (uint8_t)v;
		else if (im->type == IMG_U16)
			((uint16_t *)im->data)[i] = (uint16_t)v;
		else
			((float *)im->data)[i] = (float)(v % 100000) / 1000.0f - 20.0f;
	}
}

static void round_trip(const char *dir, const char *name, int c, enum img_type t)
{
	struct img a, b;
	struct sw_err err = { 0 };
	char path[4096];
	snprintf(path, sizeof path, "%s/%s", dir, name);
	assert_int_equal(img_alloc(&a, 37, 23, c, t, &err), 0);
	fill(&a);
	if (img_write(path, &a, &err))
		fail_msg("%s", err.msg);
	if (img_load(path, &b, NULL, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(b.w, 37);
	assert_int_equal(b.h, 23);
	assert_int_equal(b.c, c);
	assert_int_equal(b.type, t);
	assert_memory_equal(a.data, b.data, img_bytes(&a));
	printf("  %s: %dx%dx%d %s bit-exact\n", name, b.w, b.h, b.c,
	       t == IMG_U8 ? "u8" : t == IMG_U16 ? "u16" : "f32");
	img_free(&a);
	img_free(&b);
}

static void test_round_trips(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("img");
	round_trip(dir, "g8.png", 1, IMG_U8);
	round_trip(dir, "rgb8.png", 3, IMG_U8);
	round_trip(dir, "rgba8.png", 4, IMG_U8);
	round_trip(dir, "g16.png", 1, IMG_U16);
	round_trip(dir, "rgb16.png", 3, IMG_U16);
	round_trip(dir, "rgb16.tif", 3, IMG_U16);
	round_trip(dir, "f1.exr", 1, IMG_F32);
	round_trip(dir, "f3.exr", 3, IMG_F32);
	round_trip(dir, "f4.exr", 4, IMG_F32);
}

static void expect_error(const char *path, const char *what)
{
	struct img im;
	struct sw_err err = { 0 };
	assert_int_equal(img_load(path, &im, NULL, &err), -1);
	assert_null(im.data);
	printf("  %s: %s\n", what, err.msg);
	assert_non_null(strstr(err.msg, path));
}

static void test_bad_files(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("imgbad");
	struct img a;
	struct sw_err err = { 0 };
	char path[4096], full[4096];
	assert_int_equal(img_alloc(&a, 64, 64, 3, IMG_U16, &err), 0);
	fill(&a);
	snprintf(full, sizeof full, "%s/full.png", dir);
	assert_int_equal(img_write(full, &a, &err), 0);
	img_free(&a);
	char *buf;
	size_t len;
	assert_int_equal(sw_read_file(full, 1 << 24, &buf, &len, &err), 0);
	/* Truncated at several points: header only, mid-IDAT, missing IEND. */
	size_t cuts[] = { 8, 33, len / 2, len - 12 };
	for (size_t i = 0; i < sizeof cuts / sizeof *cuts; i++) {
		char name[64];
		snprintf(name, sizeof name, "trunc%zu.png", i);
		tu_write(dir, name, buf, cuts[i]);
		snprintf(path, sizeof path, "%s/%s", dir, name);
		expect_error(path, "truncated png");
	}
	/* A flipped byte inside the compressed data. */
	buf[len / 2] ^= 0x5a;
	tu_write(dir, "flipped.png", buf, len);
	snprintf(path, sizeof path, "%s/flipped.png", dir);
	struct img im;
	if (img_load(path, &im, NULL, &err) == 0) /* a CRC-valid decode is allowed, not a crash */
		img_free(&im);
	free(buf);
	tu_write_str(dir, "text.png", "this is not an image\n");
	snprintf(path, sizeof path, "%s/text.png", dir);
	expect_error(path, "text named .png");
	tu_write(dir, "empty.jpg", "", 0);
	snprintf(path, sizeof path, "%s/empty.jpg", dir);
	expect_error(path, "empty jpg");
	tu_write_str(dir, "fake.cr2", "II*\0 not really a canon raw file");
	snprintf(path, sizeof path, "%s/fake.cr2", dir);
	expect_error(path, "corrupt raw");
	snprintf(path, sizeof path, "%s/missing.png", dir);
	expect_error(path, "missing file");
}

/* The reader decodes in place into the buffer of the image before when the size fits, gives
 * what img_load gives (channels in file order), and a bad file after a good one is an error,
 * not the old pixels again. */
/* A reader lent a buffer reads into it while the file fits (and never frees it), and into a
 * buffer of its own when it does not; sw_read_file_fixed says which, to the byte. */
static void test_reader_lent(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("imglent");
	struct sw_err err = { 0 };
	struct img a;
	assert_int_equal(img_alloc(&a, 40, 30, 3, IMG_U16, &err), 0);
	for (size_t i = 0; i < (size_t)40 * 30 * 3; i++)
		((uint16_t *)a.data)[i] = (uint16_t)(i * 613u);
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/a.png", dir);
	assert_int_equal(img_write_png(path, &a, 1, &err), 0);
	char *bytes;
	size_t size;
	assert_int_equal(sw_read_file(path, 1 << 24, &bytes, &size, &err), 0);
	/* the boundary: size + 1 bytes fit, size do not */
	char *buf = malloc(size + 1);
	size_t len = 0;
	assert_int_equal(sw_read_file_fixed(path, buf, size + 1, &len, &err), 0);
	assert_int_equal(len, size);
	assert_memory_equal(buf, bytes, size);
	assert_int_equal(sw_read_file_fixed(path, buf, size, &len, &err), 1);
	char missing[PATH_MAX + 16];
	snprintf(missing, sizeof missing, "%s/none.png", dir);
	assert_int_equal(sw_read_file_fixed(missing, buf, size + 1, &len, &err), -1);
	assert_non_null(strstr(err.msg, "none.png"));
	/* a kept buffer: made of the file's size and a NUL, not more; refused over max */
	char *kept = NULL;
	size_t kcap = 0, klen = 0;
	assert_int_equal(sw_read_file_into(path, 1 << 24, &kept, &kcap, &klen, &err), 0);
	assert_int_equal(klen, size);
	assert_int_equal(kcap, size + 1);
	assert_memory_equal(kept, bytes, size);
	assert_int_equal(kept[size], '\0');
	assert_int_equal(sw_read_file_into(path, size - 1, &kept, &kcap, &klen, &err), -1);
	assert_non_null(strstr(err.msg, "too large"));
	free(kept);
	/* lent and big enough: read into, decoded, not freed */
	struct img_reader r = { 0 };
	r.file = buf;
	r.cap = size + 1;
	r.lent = 1;
	assert_int_equal(img_reader_load(&r, path, NULL, &err), 0);
	assert_ptr_equal(r.file, buf);
	assert_int_equal(r.im.w, 40);
	assert_memory_equal(r.im.data, a.data, img_bytes(&a));
	img_reader_free(&r);
	/* lent and too small: a buffer of its own, the same image */
	r.file = buf;
	r.cap = size / 2;
	r.lent = 1;
	assert_int_equal(img_reader_load(&r, path, NULL, &err), 0);
	assert_true(r.file != buf);
	assert_false(r.lent);
	assert_memory_equal(r.im.data, a.data, img_bytes(&a));
	img_reader_free(&r);
	free(buf); /* still ours: ASan would see a double free */
	free(bytes);
	img_free(&a);
}

static void test_reader(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("imgreader");
	struct sw_err err = { 0 };
	struct img a, b;
	assert_int_equal(img_alloc(&a, 61, 37, 3, IMG_U16, &err), 0);
	assert_int_equal(img_alloc(&b, 61, 37, 3, IMG_U16, &err), 0);
	for (size_t i = 0; i < (size_t)61 * 37 * 3; i++) {
		((uint16_t *)a.data)[i] = (uint16_t)(i * 977u);
		((uint16_t *)b.data)[i] = (uint16_t)(i * 131u + 7u);
	}
	char pa[PATH_MAX], pb[PATH_MAX], pbad[PATH_MAX], pbig[PATH_MAX];
	snprintf(pa, sizeof pa, "%s/a.png", dir);
	snprintf(pb, sizeof pb, "%s/b.png", dir);
	snprintf(pbad, sizeof pbad, "%s/bad.png", dir);
	snprintf(pbig, sizeof pbig, "%s/big.png", dir);
	assert_int_equal(img_write_png(pa, &a, 1, &err), 0);
	assert_int_equal(img_write_png(pb, &b, 1, &err), 0);
	tu_write_str(dir, "bad.png", "not an image\n");
	struct img big;
	assert_int_equal(img_alloc(&big, 80, 50, 3, IMG_U16, &err), 0);
	assert_int_equal(img_write_png(pbig, &big, 1, &err), 0);

	struct img_reader r = { 0 };
	const struct img *want[2] = { &a, &b };
	const char *paths[2] = { pa, pb };
	void *first = NULL;
	for (int t = 0; t < 4; t++) {
		assert_int_equal(img_reader_load(&r, paths[t & 1], NULL, &err), 0);
		if (!first)
			first = r.im.data;
		assert_ptr_equal(r.im.data, first); /* in place */
		assert_int_equal(r.im.w, 61);
		assert_int_equal(r.bgr, 0); /* our PNG decoder gives R, G, B (OpenCV gave B, G, R) */
		const uint16_t *got = r.im.data, *exp = want[t & 1]->data;
		for (size_t i = 0; i < (size_t)61 * 37; i++)
			for (int c = 0; c < 3; c++)
				assert_int_equal(got[3 * i + (size_t)(r.bgr ? 2 - c : c)], exp[3 * i + (size_t)c]);
	}
	assert_int_equal(img_reader_load(&r, pbad, NULL, &err), -1);
	printf("  bad after good: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "bad.png"));
	/* a bigger image gets a buffer of its own */
	assert_int_equal(img_reader_load(&r, pbig, NULL, &err), 0);
	assert_int_equal(r.im.w, 80);
	assert_int_equal(r.im.h, 50);
	img_reader_free(&r);
	img_free(&a);
	img_free(&b);
	img_free(&big);
}

static void test_srgb(void **state)
{
	(void)state;
	for (int i = 0; i <= 1000; i++) {
		float v = (float)i / 1000.0f;
		float r = linear_to_srgb(srgb_to_linear(v));
		assert_true(fabsf(r - v) < 1e-5f);
	}
	assert_true(fabsf(srgb_to_linear(0.5f) - 0.2140f) < 1e-3f);
	struct img im;
	struct sw_err err;
	assert_int_equal(img_alloc(&im, 256, 1, 1, IMG_F32, &err), 0);
	for (int i = 0; i < 256; i++)
		((float *)im.data)[i] = (float)i / 255.0f;
	img_srgb_to_linear(&im);
	for (int i = 0; i < 256; i++)
		assert_true(fabsf(((float *)im.data)[i] - srgb_to_linear((float)i / 255.0f)) < 2e-5f);
	img_free(&im);
}

static void test_conversions(void **state)
{
	(void)state;
	struct img a, f, b;
	struct sw_err err;
	assert_int_equal(img_alloc(&a, 16, 16, 3, IMG_U16, &err), 0);
	fill(&a);
	assert_int_equal(img_to_float(&a, &f, &err), 0);
	assert_int_equal(img_from_float(&f, IMG_U16, &b, &err), 0);
	assert_memory_equal(a.data, b.data, img_bytes(&a));
	struct img l;
	assert_int_equal(img_luminance(&f, &l, &err), 0);
	assert_int_equal(l.c, 1);
	img_free(&a);
	img_free(&f);
	img_free(&b);
	img_free(&l);
	assert_int_equal(img_alloc(&a, 0, 10, 1, IMG_U8, &err), -1);
	assert_int_equal(img_alloc(&a, 1 << 20, 1 << 20, 1, IMG_U8, &err), -1);
}

/* The mean of channel c over the image. */
static double mean16(const struct img *im, int c)
{
	const uint16_t *d = im->data;
	double s = 0;
	for (int i = 0; i < im->w * im->h; i++)
		s += d[(size_t)i * im->c + c];
	return s / (im->w * im->h);
}

static void load_dng(const char *dir, const char *name, const struct dng_opts *o, struct img *im,
		     struct img_meta *meta)
{
	char path[4200];
	struct sw_err err;
	snprintf(path, sizeof path, "%s/%s", dir, name);
	assert_int_equal(dng_write(path, o, &err), 0);
	if (img_load(path, im, meta, &err))
		fail_msg("%s", err.msg);
}

/* A real DNG (tests/lib/dngwrite: uncompressed Bayer, DNG tags) through LibRaw: linear
 * 16-bit RGB at the sensor's size, a grey scene grey and twice as bright at twice the
 * signal, black level subtracted, every bit depth, byte order and CFA layout. */
static void test_raw_dng(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("img-dng");
	struct dng_opts o;
	dng_opts_default(&o);
	o.level = 0.25;
	struct img a, b;
	struct img_meta meta;
	load_dng(dir, "a.dng", &o, &a, &meta);
	assert_int_equal(a.w, 64);
	assert_int_equal(a.h, 48);
	assert_int_equal(a.c, 3);
	assert_int_equal(a.type, IMG_U16);
	assert_true(meta.raw);
	assert_int_equal(meta.bits, 16);
	assert_true(fabs(meta.focal_mm - 50) < 1e-6);
	assert_non_null(strstr(meta.camera, "mkdng"));
	o.level = 0.5;
	load_dng(dir, "b.dng", &o, &b, &meta);
	for (int c = 0; c < 3; c++) {
		double ma = mean16(&a, c), mb = mean16(&b, c);
		/* linear: no gamma, no auto-brightness; a quarter of full scale is 16384 */
		assert_true(fabs(ma - 0.25 * 65535) < 0.01 * 65535);
		assert_true(fabs(mb / ma - 2.0) < 0.01);
	}
	img_free(&a);
	img_free(&b);

	/* 12 and 8 bits, big-endian, a black level: the same grey. */
	const struct { int bits, be; unsigned black; } var[] = { { 12, 0, 0 }, { 12, 1, 256 }, { 8, 0, 16 }, { 16, 1, 2048 } };
	for (size_t i = 0; i < sizeof var / sizeof *var; i++) {
		dng_opts_default(&o);
		o.bits = var[i].bits;
		o.big_endian = var[i].be;
		o.black = var[i].black;
		o.level = 0.25;
		load_dng(dir, "v.dng", &o, &a, NULL);
		assert_int_equal(a.w, 64);
		assert_int_equal(a.h, 48);
		for (int c = 0; c < 3; c++)
			assert_true(fabs(mean16(&a, c) - 0.25 * 65535) < 0.01 * 65535);
		img_free(&a);
	}

	/* The textured scene is reddest and least blue whatever the CFA layout: each site is
	 * read as its colour. */
	const char *cfa[] = { "RGGB", "BGGR", "GRBG", "GBRG" };
	for (int i = 0; i < 4; i++) {
		dng_opts_default(&o);
		snprintf(o.cfa, sizeof o.cfa, "%s", cfa[i]);
		load_dng(dir, "p.dng", &o, &a, NULL);
		double r = mean16(&a, 0), g = mean16(&a, 1), bl = mean16(&a, 2);
		assert_true(r > 1.15 * g && g > 1.15 * bl);
		img_free(&a);
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_round_trips),
		cmocka_unit_test(test_bad_files),
		cmocka_unit_test(test_reader),
		cmocka_unit_test(test_reader_lent),
		cmocka_unit_test(test_srgb),
		cmocka_unit_test(test_conversions),
		cmocka_unit_test(test_raw_dng),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
