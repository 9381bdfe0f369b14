/* test_mapio.c: the material's map files read back by other readers equal the arrays written,
 * within each format's precision (docs/MAPS.md "Precision"): the PNGs by our decoder
 * (img/pngdec.c) and by OpenCV's imgcodecs (libpng), sample for sample the same, the EXRs by
 * OpenEXR's own reader and by OpenCV's; the compressed PNG the same at any thread count and
 * across row bands, with our deflate coder and with zlib's; bad requests refused with the
 * path named. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include <cmocka.h>

#include "base/fs.h"
#include "base/json.h"
#include "fabgen.h"
#include "img/cv.h"
#include "img/img.h"
#include "maps/exrio.h"
#include "maps/mapio.h"
#include "maps/material.h"
#include "solve/height.h"
#include "testutil.h"

/* A noisy woven material of w x h with its height: what a solve hands export_maps. */
static void make_material(int w, int h, struct material *m)
{
	struct fab_spec s = { .w = w, .h = h, .period = 9, .weave = FAB_TWILL, .amp = 3.0, .noise = 0.01,
			      .holes = 1, .seed = 7 };
	memset(m, 0, sizeof *m);
	assert_int_equal(fab_make(&s, m, NULL, NULL), 0);
	struct sw_err err;
	assert_int_equal(height_from_normals_threads(&m->normal, 2, &m->height, &err), 0);
	/* albedo past 1 and below 0 here and there: the PNG clamps, the EXR keeps */
	float *a = m->albedo.data;
	a[0] = 1.7f;
	a[4] = -0.01f;
}

static struct img load_float(const char *path)
{
	struct img raw, f;
	struct sw_err err;
	if (img_load(path, &raw, NULL, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(img_to_float(&raw, &f, &err), 0);
	img_free(&raw);
	return f;
}

static float clamp01(float v)
{
	return v < 0 ? 0 : v > 1 ? 1 : v;
}

/* The PNG at path as our decoder reads it and as OpenCV's (libpng) does: the same samples. */
static void same_as_libpng(const char *path)
{
	struct img ours, cv;
	struct sw_err err;
	char *buf = NULL;
	size_t len = 0;
	if (img_load(path, &ours, NULL, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(sw_read_file(path, 1 << 30, &buf, &len, &err), 0);
	memset(&cv, 0, sizeof cv);
	int bgr = 0;
	if (cvw_decode_into(buf, len, path, &cv, &bgr, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(cv.w, ours.w);
	assert_int_equal(cv.h, ours.h);
	/* OpenCV gives grey + alpha as BGRA */
	assert_int_equal(cv.c, ours.c == 2 ? 4 : ours.c);
	assert_int_equal(cv.type, ours.type);
	size_t px = (size_t)ours.w * (size_t)ours.h, c = (size_t)ours.c, cc = (size_t)cv.c;
	size_t bps = ours.type == IMG_U16 ? 2 : 1;
	const unsigned char *a = ours.data, *b = cv.data;
	for (size_t i = 0; i < px; i++)
		for (size_t k = 0; k < c; k++) {
			size_t kb = c == 2 ? 3 * k : bgr && c >= 3 && k < 3 ? 2 - k : k;
			if (memcmp(a + (i * c + k) * bps, b + (i * cc + kb) * bps, bps))
				fail_msg("%s: pixel %zu channel %zu: ours and libpng's differ", path, i, k);
		}
	free(buf);
	img_free(&ours);
	img_free(&cv);
}

/* The significant bits a PNG's sBIT chunk gives its first channel (0: no sBIT). */
static int png_sbit(const char *path)
{
	char *buf = NULL;
	size_t len = 0;
	struct sw_err err;
	assert_int_equal(sw_read_file(path, 1 << 30, &buf, &len, &err), 0);
	int sig = 0;
	for (size_t at = 8; at + 12 <= len;) { /* chunk: length, type, data, CRC */
		const unsigned char *p = (const unsigned char *)buf + at;
		size_t n = (size_t)p[0] << 24 | (size_t)p[1] << 16 | (size_t)p[2] << 8 | p[3];
		if (!memcmp(p + 4, "sBIT", 4) && n >= 1)
			sig = p[8];
		if (!memcmp(p + 4, "IDAT", 4))
			break;
		at += 12 + n;
	}
	free(buf);
	return sig;
}

/* The largest |decoded PNG value - the array's value in the PNG's encoding|, in codes. */
static double png_err_codes(const char *path, const struct img *im, int bits, enum mapio_enc enc, float lo, float scale)
{
	same_as_libpng(path);
	struct img f = load_float(path); /* value / (2^bits - 1) */
	assert_int_equal(f.w, im->w);
	assert_int_equal(f.h, im->h);
	assert_int_equal(f.c, im->c);
	const double full = bits == 16 ? 65535.0 : 255.0;
	const float *s = im->data, *d = f.data;
	double worst = 0;
	for (size_t i = 0, n = (size_t)im->w * im->h * im->c; i < n; i++) {
		float v = s[i];
		switch (enc) {
		case MAPIO_SRGB: v = (im->c == 4 && i % 4 == 3) ? v : linear_to_srgb(clamp01(v)); break;
		case MAPIO_SIGNED: v = (v + 1) * 0.5f; break;
		case MAPIO_RANGE: v = (v - lo) * scale; break;
		case MAPIO_PLAIN: break;
		}
		double e = fabs((double)d[i] - clamp01(v)) * full;
		worst = e > worst ? e : worst;
		/* 0 and 1 (an opaque or open alpha, a clamped albedo) come back exactly */
		if ((clamp01(v) == 0.0f || clamp01(v) == 1.0f) && d[i] != clamp01(v))
			fail_msg("%s: sample %zu: %g reads back as %g", path, i, (double)clamp01(v), (double)d[i]);
	}
	img_free(&f);
	return worst;
}

/* The largest |EXR value - array value| over max(|value|, 2^-14) (half's normal range). */
static double exr_rel_err(const struct img *r, const struct img *im)
{
	assert_int_equal(r->w, im->w);
	assert_int_equal(r->h, im->h);
	assert_int_equal(r->c, im->c);
	const float *s = im->data, *d = r->data;
	double worst = 0;
	for (size_t i = 0, n = (size_t)im->w * im->h * im->c; i < n; i++) {
		double e = fabs((double)d[i] - s[i]) / fmax(fabs(s[i]), 1.0 / 16384);
		worst = e > worst ? e : worst;
	}
	return worst;
}

static void test_material_read_back(void **state)
{
	(void)state;
	struct material m;
	make_material(700, 520, &m); /* 700 * 6 + 1 bytes a 16-bit RGB row: 3 row bands */
	for (int png_bits = EXPORT_PNG_BITS; png_bits <= 16; png_bits += 16 - EXPORT_PNG_BITS) {
	const char *dir = tu_tmpdir(png_bits == 16 ? "mapio-back-16" : "mapio-back");
	json_t *files = json_object();
	struct sw_err err;
	struct export_opts eo = { EXPORT_PNG | EXPORT_EXR, png_bits };
	assert_int_equal(export_maps_as(dir, &m, &eo, files, &err), 0);
	printf(" export.png_bits = %d:\n", png_bits);
	double lo = 0, hi = 0;
	height_range_threads(&m.height, 1, &lo, &hi);
	const struct {
		const char *name;
		const struct img *im;
		int bits;
		enum mapio_enc enc;
		int half;
	} maps[] = {
		{ "albedo", &m.albedo, 16, MAPIO_SRGB, 1 },   { "normal", &m.normal, 16, MAPIO_SIGNED, 1 },
		{ "height", &m.height, 16, MAPIO_RANGE, 0 },  { "confidence", &m.confidence, 8, MAPIO_PLAIN, 1 },
		{ "alpha", &m.alpha, 16, MAPIO_PLAIN, 1 },
	};
	for (size_t k = 0; k < sizeof maps / sizeof maps[0]; k++) {
		char path[1024];
		snprintf(path, sizeof path, "%s/%s.png", dir, maps[k].name);
		float flo = (float)lo, fscale = (float)(1.0 / (hi - lo));
		double pe = png_err_codes(path, maps[k].im, maps[k].bits, maps[k].enc, flo, fscale);
		/* 16 bits: half a code of rounding. Fewer: half a step of rounding and half a step
		 * for the low bits' constant fill. The sRGB table adds under a tenth of a code. */
		const int sig = maps[k].bits == 16 ? png_bits : 8;
		const double step = maps[k].bits == 16 ? 65535.0 / ((1 << sig) - 1) : 1.0;
		printf("  %-10s PNG %2d-bit, %2d significant: within %.3f codes, %.3f steps (ours and libpng)\n",
		       maps[k].name, maps[k].bits, sig, pe, pe / step);
		assert_true(pe <= (sig < 16 ? step : 0.5 + 1e-3) + (maps[k].enc == MAPIO_SRGB ? 0.1 : 0.0));
		assert_int_equal(png_sbit(path), sig < maps[k].bits ? sig : 0);
		snprintf(path, sizeof path, "%s/%s.exr", dir, maps[k].name);
		struct img r, c;
		assert_int_equal(exrio_read(path, &r, &err), 0);
		double ee = exr_rel_err(&r, maps[k].im);
		printf("  %-10s EXR %s: within %.2g relatively (OpenEXR)\n", maps[k].name, maps[k].half ? "half" : "float", ee);
		assert_true(ee <= (maps[k].half ? 1.0 / 2048 : 0.0));
		/* OpenCV's EXR reader sees the same samples */
		c = load_float(path);
		assert_int_equal(c.c, r.c);
		assert_int_equal(memcmp(c.data, r.data, img_bytes(&r)), 0);
		img_free(&c);
		img_free(&r);
		/* material.json's entry for each file */
		json_t *fl = json_object_get(json_object_get(files, maps[k].name), "files");
		assert_int_equal(json_array_size(fl), 2);
		json_t *p = json_array_get(fl, 0), *e = json_array_get(fl, 1);
		assert_string_equal(json_string_value(json_object_get(p, "format")), "png");
		assert_int_equal(json_integer_value(json_object_get(p, "bits")), maps[k].bits);
		assert_int_equal(json_integer_value(json_object_get(p, "significant_bits")), sig);
		assert_non_null(strstr(json_string_value(json_object_get(p, "compression")), "deflate-huffman"));
		assert_string_equal(json_string_value(json_object_get(e, "sample")), maps[k].half ? "half" : "float");
		assert_non_null(strstr(json_string_value(json_object_get(e, "compression")), "zip"));
		assert_true(json_integer_value(json_object_get(e, "bytes")) > 0);
	}
	/* compressed: the folder well under the raw samples (16-bit, 8-bit confidence) */
	long long raw = (long long)700 * 520 * (3 * 2 + 3 * 2 + 2 + 1 + 2);
	long long png = 0;
	for (size_t k = 0; k < sizeof maps / sizeof maps[0]; k++)
		png += json_integer_value(json_object_get(json_array_get(json_object_get(json_object_get(files, maps[k].name), "files"), 0), "bytes"));
	printf("  PNGs %lld bytes, %.0f%% of their raw samples\n", png, 100.0 * png / raw);
	assert_true(png < raw * 0.8);
	assert_true(export_folder_bytes(dir, NULL) > png);
	json_decref(files);
	}
	/* a depth out of range is refused, naming the key */
	struct export_opts bad = { EXPORT_PNG, 7 };
	struct sw_err err;
	assert_int_equal(export_maps_as(tu_tmpdir("mapio-bad-bits"), &m, &bad, NULL, &err), -1);
	printf("  export.png_bits 7: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "export.png_bits"));
	material_free(&m);
}

/* The same file at 1, 2 and 3 threads, for both coders, every filter and both depths; and
 * libpng reads each (the bands' streams joined are one zlib stream, its Adler-32 right). */
static void test_png_threads_bands(void **state)
{
	(void)state;
	struct material m;
	make_material(300, 900, &m); /* 16-bit RGB: 1801 bytes a row, 582 rows a band: 2 bands */
	const char *dir = tu_tmpdir("mapio-bands");
	static const enum mapio_filter filters[] = { MAPIO_FILTER_NONE, MAPIO_FILTER_SUB, MAPIO_FILTER_UP, MAPIO_FILTER_PAETH };
	static const int strategies[] = { Z_DEFAULT_STRATEGY, Z_RLE, Z_HUFFMAN_ONLY, Z_DEFAULT_STRATEGY };
	for (int coder = 0; coder < 2; coder++)
	for (int bits = 8; bits <= 16; bits += 8)
		for (int f = 0; f < 4; f++) {
			char ref[1024];
			size_t ref_len = 0;
			char *ref_data = NULL;
			for (int t = 1; t <= 3; t++) {
				struct mapio_png o;
				mapio_png_default(&o);
				o.bits = bits;
				o.enc = MAPIO_SIGNED;
				o.coder = coder ? MAPIO_CODER_ZLIB : MAPIO_CODER_OURS;
				o.filter = filters[f];
				o.strategy = strategies[f];
				o.threads = t;
				char path[1024];
				snprintf(path, sizeof path, "%s/n%d-%d-%d-%d.png", dir, coder, bits, f, t);
				struct sw_err err;
				assert_int_equal(mapio_write_png(path, &m.normal, &o, &err), 0);
				double e = png_err_codes(path, &m.normal, bits, MAPIO_SIGNED, 0, 1);
				assert_true(e <= 0.5 + 1e-3);
				size_t len;
				char *data = NULL;
				assert_int_equal(sw_read_file(path, 64 << 20, &data, &len, &err), 0);
				if (t == 1) {
					snprintf(ref, sizeof ref, "%s", path);
					ref_data = data;
					ref_len = len;
				} else {
					assert_int_equal(len, ref_len);
					assert_int_equal(memcmp(data, ref_data, len), 0);
					free(data);
				}
			}
			free(ref_data);
		}
	material_free(&m);
}

/* Small and odd shapes (1x1, one row, one column, odd widths; grey, RGB, RGBA) at both
 * depths, every filter and both coders, read back by ours and libpng within half a code. */
static void test_png_shapes(void **state)
{
	(void)state;
	static const struct { int w, h, c; } dims[] = { { 1, 1, 1 }, { 2, 1, 1 }, { 1, 1, 3 }, { 1, 1, 4 },
							{ 7, 1, 3 }, { 1, 9, 1 }, { 333, 5, 4 }, { 1001, 3, 1 } };
	const char *dir = tu_tmpdir("mapio-shapes");
	uint32_t r = 12345;
	for (size_t k = 0; k < sizeof dims / sizeof dims[0]; k++) {
		struct img im;
		struct sw_err err;
		assert_int_equal(img_alloc(&im, dims[k].w, dims[k].h, dims[k].c, IMG_F32, &err), 0);
		float *d = im.data;
		for (size_t i = 0, n = (size_t)im.w * im.h * im.c; i < n; i++) {
			r = r * 1664525u + 1013904223u;
			d[i] = (i / 5) % 3 ? (float)(r >> 8) / 16777216.0f : 0.25f; /* noise and flat runs */
		}
		for (int coder = 0; coder < 2; coder++)
			for (int bits = 8; bits <= 16; bits += 8)
				for (int f = 0; f < 4; f++) {
					struct mapio_png o;
					mapio_png_default(&o);
					o.coder = coder ? MAPIO_CODER_ZLIB : MAPIO_CODER_OURS;
					o.bits = bits;
					o.filter = (enum mapio_filter)f;
					o.threads = 2;
					char path[1024];
					snprintf(path, sizeof path, "%s/s%zu-%d-%d-%d.png", dir, k, coder, bits, f);
					assert_int_equal(mapio_write_png(path, &im, &o, &err), 0);
					assert_true(png_err_codes(path, &im, bits, MAPIO_PLAIN, 0, 1) <= 0.5 + 1e-3);
				}
		/* sRGB at all 16 bits: row lengths off the vectors' 8 samples and over the 512 of a
		 * chunk, a fourth channel kept linear; within a tenth of a code of linear_to_srgb */
		struct mapio_png o;
		mapio_png_default(&o);
		o.enc = MAPIO_SRGB;
		o.threads = 2;
		char path[1024];
		snprintf(path, sizeof path, "%s/s%zu-srgb.png", dir, k);
		assert_int_equal(mapio_write_png(path, &im, &o, &err), 0);
		assert_true(png_err_codes(path, &im, 16, MAPIO_SRGB, 0, 1) <= 0.5 + 0.1);
		img_free(&im);
	}
}

static void test_bad_requests(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("mapio-bad");
	char path[1024];
	snprintf(path, sizeof path, "%s/x.png", dir);
	struct img im;
	struct sw_err err;
	assert_int_equal(img_alloc(&im, 8, 8, 2, IMG_F32, &err), 0);
	struct mapio_png o;
	mapio_png_default(&o);
	o.bits = 12;
	assert_int_equal(mapio_write_png(path, &im, &o, &err), -1);
	assert_non_null(strstr(err.msg, path));
	assert_non_null(strstr(err.msg, "12"));
	o.bits = 16;
	o.coder = MAPIO_CODER_ZLIB;
	o.level = 11;
	assert_int_equal(mapio_write_png(path, &im, &o, &err), -1);
	assert_non_null(strstr(err.msg, "11"));
	o.level = 1;
	o.filter = (enum mapio_filter)7;
	assert_int_equal(mapio_write_png(path, &im, &o, &err), -1);
	assert_non_null(strstr(err.msg, "filter 7"));
	mapio_png_default(&o);
	o.coder = (enum mapio_coder)5;
	assert_int_equal(mapio_write_png(path, &im, &o, &err), -1);
	assert_non_null(strstr(err.msg, "coder 5"));
	assert_false(sw_exists(path));
	snprintf(path, sizeof path, "%s/x.exr", dir);
	struct exrio_opts eo;
	exrio_opts_default(&eo);
	assert_int_equal(exrio_write(path, &im, &eo, &err), -1); /* two channels: no map has two */
	assert_non_null(strstr(err.msg, path));
	assert_false(sw_exists(path));
	/* a folder that is not there: the error names the file, nothing is left behind */
	snprintf(path, sizeof path, "%s/missing/x.exr", dir);
	img_free(&im);
	assert_int_equal(img_alloc(&im, 8, 8, 3, IMG_F32, &err), 0);
	assert_int_equal(exrio_write(path, &im, &eo, &err), -1);
	printf("  missing folder: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "missing/x.exr"));
	/* reading: not an EXR */
	tu_write_str(dir, "not.exr", "not an image\n");
	snprintf(path, sizeof path, "%s/not.exr", dir);
	struct img r;
	assert_int_equal(exrio_read(path, &r, &err), -1);
	printf("  not an EXR: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "not.exr"));
	unsigned f;
	assert_int_equal(export_formats_parse("png,tiff", &f, &err), -1);
	assert_non_null(strstr(err.msg, "png,tiff"));
	assert_int_equal(export_formats_parse("png,exr", &f, &err), 0);
	assert_int_equal(f, EXPORT_PNG | EXPORT_EXR);
	img_free(&im);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_material_read_back),
		cmocka_unit_test(test_png_threads_bands),
		cmocka_unit_test(test_png_shapes),
		cmocka_unit_test(test_bad_requests),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
