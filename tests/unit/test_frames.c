/* test_frames.c: the solver's frame stack: 16-bit linear codes in blocks of PS_LANES pixels,
 * saturation marked, the dark frame subtracted on reading, float frames sharing one unit
 * (rescaled when a brighter one comes), frames added from two threads at once giving the
 * same stack as one after another, and the errors that name the frame. */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "img/img.h"
#include "pipeline/pipeline.h"
#include "pipeline/stream.h"
#include "scan/scan.h"
#include "solve/frames.h"
#include "synth/synth.h"
#include "testutil.h"
#include "base/flow.h"
#include "base/fs.h"

#define W 13
#define H 7   /* 91 pixels: the last block is partial */

static const char *write_u16(const char *dir, const char *name, uint16_t (*fn)(int i, int c))
{
	static char path[4][512];
	static int slot;
	struct img im;
	struct sw_err err = { 0 };
	assert_int_equal(img_alloc(&im, W, H, 3, IMG_U16, &err), 0);
	for (int i = 0; i < W * H; i++)
		for (int c = 0; c < 3; c++)
			((uint16_t *)im.data)[3 * i + c] = fn(i, c);
	char *p = path[slot++ & 3];
	snprintf(p, 512, "%s/%s", dir, name);
	assert_int_equal(img_write_png(p, &im, 1, &err), 0);
	img_free(&im);
	return p;
}

static uint16_t ramp0(int i, int c) { return (uint16_t)(1000 + i * 300 + c * 17); }
static uint16_t ramp1(int i, int c) { return (uint16_t)(40000 - i * 200 + c * 5); }
static uint16_t ramp2(int i, int c) { return (uint16_t)(i == 5 ? 65535 : 20000 + i * 11 + c); }
static uint16_t dark(int i, int c) { return (uint16_t)(500 + (i % 4) * 100 + c); }

static void test_codes_dark_saturation(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("frames");
	char p[4][512];
	snprintf(p[0], 512, "%s", write_u16(dir, "l0.png", ramp0));
	snprintf(p[1], 512, "%s", write_u16(dir, "l1.png", ramp1));
	snprintf(p[2], 512, "%s", write_u16(dir, "l2.png", ramp2));
	snprintf(p[3], 512, "%s", write_u16(dir, "dark.png", dark));
	struct ps_frames f;
	struct sw_err err = { 0 };
	assert_int_equal(frames_begin(&f, 3, 1, 0, 0.98, &err), 0);
	assert_int_equal(frames_add(&f, NULL, 2, p[2], "l2.png", &err), 0);
	assert_int_equal(frames_add(&f, NULL, FRAMES_DARK, p[3], "dark.png", &err), 0);
	assert_int_equal(frames_add(&f, NULL, 0, p[0], "l0.png", &err), 0);
	assert_false(frames_complete(&f, 1));
	assert_int_equal(frames_add(&f, NULL, 1, p[1], "l1.png", &err), 0);
	assert_true(frames_complete(&f, 1));
	assert_int_equal(frames_end(&f, NULL, &err), 0);
	assert_int_equal(f.w, W);
	assert_int_equal(f.h, H);
	assert_true(f.dark);
	uint16_t (*fn[3])(int, int) = { ramp0, ramp1, ramp2 };
	for (int k = 0; k < 3; k++)
		for (int i = 0; i < W * H; i++) {
			int sat = fn[k](i, 0) >= 0.98 * 65535 || fn[k](i, 1) >= 0.98 * 65535 || fn[k](i, 2) >= 0.98 * 65535;
			assert_int_equal(ps_sample_sat(&f, k, (size_t)i), sat);
			if (sat)
				continue;
			for (int c = 0; c < 3; c++) {
				int want = fn[k](i, c) - dark(i, c);
				assert_true(fabsf(ps_sample(&f, k, c, (size_t)i) - (float)(want > 0 ? want : 0) / 65535.0f) < 1e-7f);
			}
		}
	/* the partial last block's extra lanes are black */
	for (size_t i = (size_t)W * H; i < f.nblocks * PS_LANES; i++)
		for (int k = 0; k < 3; k++)
			assert_int_equal(*ps_at(&f, k, 0, i), 0);
	assert_true(ps_sample_sat(&f, 2, 5));
	/* adding a frame twice, or one of another size, names it */
	assert_int_equal(frames_add(&f, NULL, 1, p[1], "l1.png", &err), -1);
	printf("  twice: %s\n", err.msg);
	frames_free(&f);

	struct img small;
	assert_int_equal(img_alloc(&small, 5, 5, 3, IMG_U16, &err), 0);
	char ps[512];
	snprintf(ps, sizeof ps, "%s/small.png", dir);
	assert_int_equal(img_write_png(ps, &small, 1, &err), 0);
	img_free(&small);
	assert_int_equal(frames_begin(&f, 3, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_add(&f, NULL, 0, p[0], "l0.png", &err), 0);
	assert_int_equal(frames_add(&f, NULL, 1, ps, "small.png", &err), -1);
	printf("  size: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "small.png"));
	assert_non_null(strstr(err.msg, "l0.png"));
	/* the end names a missing light */
	assert_int_equal(frames_end(&f, NULL, &err), -1);
	printf("  missing: %s\n", err.msg);
	frames_free(&f);
}

static void write_f32(const char *path, float scale)
{
	struct img im;
	struct sw_err err = { 0 };
	assert_int_equal(img_alloc(&im, W, H, 3, IMG_F32, &err), 0);
	for (int i = 0; i < W * H; i++)
		for (int c = 0; c < 3; c++)
			((float *)im.data)[3 * i + c] = scale * (float)(i + 1 + c) / (float)(W * H + 3);
	assert_int_equal(img_write_exr(path, &im, &err), 0);
	img_free(&im);
}

/* Float frames share one unit: a frame brighter than full scale halves the codes of those
 * before it; the values read back within the quantisation step either way round. */
static void test_float_unit(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("framesf");
	const float scale[3] = { 0.5f, 3.0f, 1.5f };
	char p[3][512];
	for (int k = 0; k < 3; k++) {
		snprintf(p[k], 512, "%s/f%d.exr", dir, k);
		write_f32(p[k], scale[k]);
	}
	const int orders[2][3] = { { 0, 1, 2 }, { 1, 2, 0 } };
	for (int o = 0; o < 2; o++) {
		struct ps_frames f;
		struct sw_err err = { 0 };
		assert_int_equal(frames_begin(&f, 3, 0, 0, 0.98, &err), 0);
		for (int j = 0; j < 3; j++)
			assert_int_equal(frames_add(&f, NULL, orders[o][j], p[orders[o][j]], "f.exr", &err), 0);
		assert_int_equal(frames_end(&f, NULL, &err), 0);
		assert_int_equal(f.unit_exp, 2); /* 3.0 needs 2^2 */
		assert_false(f.saturation_checked);
		double worst = 0;
		for (int k = 0; k < 3; k++)
			for (int i = 0; i < W * H; i++)
				for (int c = 0; c < 3; c++) {
					double want = scale[k] * (double)(i + 1 + c) / (double)(W * H + 3);
					double e = fabs(ps_sample(&f, k, c, (size_t)i) - want);
					worst = e > worst ? e : worst;
				}
		printf("  order %d: unit %.3g, worst error %.3g\n", o, (double)f.unit, worst);
		assert_true(worst <= 1.01 * f.unit); /* half a step, twice rounded at most */
		frames_free(&f);
	}
	/* float and integer frames do not mix */
	struct ps_frames f;
	struct sw_err err = { 0 };
	const char *pi = write_u16(dir, "int.png", ramp0);
	assert_int_equal(frames_begin(&f, 3, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_add(&f, NULL, 0, p[0], "f0.exr", &err), 0);
	assert_int_equal(frames_add(&f, NULL, 1, pi, "int.png", &err), -1);
	printf("  kinds: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "int.png"));
	frames_free(&f);
}

struct adder {
	struct ps_frames *f;
	const char *path[3];
	int k0;
	int rc;
};

static void *add_some(void *arg)
{
	struct adder *a = arg;
	struct img_reader r = { 0 };
	struct sw_err err = { 0 };
	for (int k = a->k0; k < 3; k += 2)
		a->rc |= frames_add(a->f, &r, k, a->path[k], "frame", &err);
	img_reader_free(&r);
	return NULL;
}

/* A PNG big enough to decode in bands (several, on two threads, a width that is no multiple
 * of the block's 8, so blocks straddle bands) goes into the stack band by band; the codes
 * and the brightest are those of the frame decoded whole, 16-bit and 8-bit, sRGB or not, a
 * dark frame too; a truncated one fails naming the file and leaves the light out. */
static void test_banded(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("framesb");
	const int w = 1201, h = 700;
	for (int depth = 8; depth <= 16; depth += 8)
		for (int srgb = 0; srgb <= 1; srgb++) {
			struct img im;
			struct sw_err err = { 0 };
			assert_int_equal(img_alloc(&im, w, h, 3, depth == 16 ? IMG_U16 : IMG_U8, &err), 0);
			for (int i = 0; i < w * h; i++)
				for (int c = 0; c < 3; c++) {
					unsigned v = (unsigned)(i * 7 + c * 1000 + (i / w) * 13) % 70000u;
					v = v > 65535 ? 65535 : v; /* some saturate */
					if (depth == 16)
						((uint16_t *)im.data)[3 * i + c] = (uint16_t)v;
					else
						((uint8_t *)im.data)[3 * i + c] = (uint8_t)(v >> 8);
				}
			char path[600], bad[600];
			snprintf(path, sizeof path, "%s/big%d%d.png", dir, depth, srgb);
			assert_int_equal(img_write_png(path, &im, 1, &err), 0);
			struct ps_frames f;
			assert_int_equal(frames_begin(&f, 3, 1, srgb, 0.98, &err), 0);
			assert_int_equal(frames_add(&f, NULL, 0, path, "big.png", &err), 0);
			assert_int_equal(frames_add(&f, NULL, FRAMES_DARK, path, "big.png", &err), 0);
			struct img back;
			struct img_meta meta;
			assert_int_equal(img_load(path, &back, &meta, &err), 0);
			assert_int_equal(frames_add_image(&f, 1, &back, 0, &meta, "big.png", &err), 0);
			img_free(&back);
			size_t np = (size_t)w * (size_t)h;
			for (size_t i = 0; i < np; i++)
				for (int c = 0; c < 3; c++)
					assert_int_equal(*ps_at(&f, 0, c, i), *ps_at(&f, 1, c, i));
			assert_true(f.lum_max[0] == f.lum_max[1]);
			assert_true(f.lum_max[0] > 0);
			assert_true(f.dark);
			/* the dark frame's codes too (no saturation there) */
			for (size_t i = 0; i < np; i += 97)
				assert_int_equal(*ps_at(&f, f.dark_slot, 0, i) == PS_SAT16, 0);
			/* truncated: named, and light 2 stays out */
			size_t len;
			char *bytes;
			assert_int_equal(sw_read_file(path, (size_t)1 << 30, &bytes, &len, &err), 0);
			snprintf(bad, sizeof bad, "%s/cut%d%d.png", dir, depth, srgb);
			assert_int_equal(sw_write_file_atomic(bad, bytes, len * 2 / 3, &err), 0);
			free(bytes);
			assert_int_equal(frames_add(&f, NULL, 2, bad, "cut.png", &err), -1);
			printf("  cut: %s\n", err.msg);
			assert_non_null(strstr(err.msg, "cut"));
			assert_false(frames_complete(&f, 1));
			frames_free(&f);
			img_free(&im);
		}
}

/* Every code and the brightest luminance against the rule (saturated when any channel
 * reaches the saturation code: all three marked; else the code, clamped below PS_SAT16), for
 * RGB and BGR sources, with three channels (eight pixels at a time where the CPU can) and
 * four (lane by lane), on a width that leaves blocks straddling rows. */
static void test_codes_rule(void **state)
{
	(void)state;
	const int w = 37, h = 11, np = w * h;
	uint32_t r = 12345;
	struct sw_err err = { 0 };
	struct img im3, im4;
	assert_int_equal(img_alloc(&im3, w, h, 3, IMG_U16, &err), 0);
	assert_int_equal(img_alloc(&im4, w, h, 4, IMG_U16, &err), 0);
	uint16_t *s3 = im3.data, *s4 = im4.data;
	for (int i = 0; i < np; i++)
		for (int c = 0; c < 4; c++) {
			r = r * 1664525u + 1013904223u;
			unsigned v = r >> 16;
			if ((r >> 8 & 7) == 0) /* a few at the edges that matter */
				v = (unsigned[]){ 64224, 64225, 65534, 65535, 0 }[(r >> 4) % 5];
			else if (c < 3 && (r & 3) != 0)
				v %= 64225; /* most pixels unsaturated at 0.98 */
			if (c < 3)
				s3[3 * i + c] = (uint16_t)v;
			s4[4 * i + c] = c < 3 ? s3[3 * i + c] : (uint16_t)v;
		}
	/* saturation 0.98: from code 64225 on; 1: only 65535; 1.5: none, 65535 clamped */
	const double level[3] = { 0.98, 1.0, 1.5 };
	const unsigned first[3] = { 64225, 65535, 65536 };
	for (int run = 0; run < 6; run++) {
		const int bgr = run & 1;
		const unsigned sat = first[run / 2];
		struct ps_frames f;
		struct img_meta meta = { 0 };
		assert_int_equal(frames_begin(&f, 3, 0, 0, level[run / 2], &err), 0);
		assert_int_equal(frames_add_image(&f, 0, &im3, bgr, &meta, "three", &err), 0);
		assert_int_equal(frames_add_image(&f, 1, &im4, bgr, &meta, "four", &err), 0);
		unsigned ymax = 0;
		int nsat = 0;
		for (int i = 0; i < np; i++) {
			unsigned v[3];
			int is_sat = 0;
			for (int c = 0; c < 3; c++) {
				v[c] = s3[3 * i + (bgr ? 2 - c : c)];
				is_sat |= v[c] >= sat;
				v[c] = v[c] > 65534 ? 65534 : v[c];
			}
			nsat += is_sat;
			for (int k = 0; k < 2; k++)
				for (int c = 0; c < 3; c++)
					assert_int_equal(*ps_at(&f, k, c, (size_t)i),
							 is_sat ? PS_SAT16 : v[c]);
			unsigned y = is_sat ? 65535u << 16 : 13933u * v[0] + 46871u * v[1] + 4732u * v[2];
			ymax = y > ymax ? y : ymax;
		}
		assert_true(sat > 65535 ? nsat == 0 : nsat > 0 && nsat < np);
		assert_true(f.lum_max[0] == (float)ymax / (65535.0f * 65536.0f));
		assert_true(f.lum_max[1] == f.lum_max[0]);
		frames_free(&f);
	}
	img_free(&im3);
	img_free(&im4);
}

/* What frames_add_bytes' observer is shown: every row once, top to bottom, in the decoded
 * samples' type; a frame fed from its bytes makes the stack its file makes. */
struct seen {
	int rows, h, bands, type, bad;
	double sum;
};

static void observe(void *ctx, const struct img *band, int y0, int h)
{
	struct seen *s = ctx;
	if (y0 == 0)
		s->rows = 0, s->sum = 0;
	s->bad |= y0 != s->rows || (s->h && h != s->h);
	s->h = h;
	s->type = band->type;
	s->rows += band->h;
	s->bands++;
	for (size_t i = 0; i < (size_t)band->w * band->h * band->c; i++)
		s->sum += band->type == IMG_U16 ? ((const uint16_t *)band->data)[i] : ((const float *)band->data)[i];
}

static void test_add_bytes(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("framesy");
	struct sw_err err = { 0 };
	const int w = 700, h = 900;
	struct img im;
	assert_int_equal(img_alloc(&im, w, h, 3, IMG_U16, &err), 0);
	double want = 0;
	for (int i = 0; i < w * h * 3; i++)
		want += ((uint16_t *)im.data)[i] = (uint16_t)(i * 2654435761u >> 16);
	char png[600], exr[600];
	snprintf(png, sizeof png, "%s/f.png", dir);
	snprintf(exr, sizeof exr, "%s/f.exr", dir);
	assert_int_equal(img_write_png(png, &im, 1, &err), 0);
	struct img fl;
	assert_int_equal(img_alloc(&fl, w, h, 3, IMG_F32, &err), 0);
	for (int i = 0; i < w * h * 3; i++)
		((float *)fl.data)[i] = (float)((uint16_t *)im.data)[i] / 65535.0f;
	assert_int_equal(img_write_exr(exr, &fl, &err), 0);
	const char *files[2] = { png, exr };
	for (int t = 0; t < 2; t++) {
		char *bytes;
		size_t len;
		assert_int_equal(sw_read_file(files[t], (size_t)1 << 30, &bytes, &len, &err), 0);
		struct ps_frames a, b;
		assert_int_equal(frames_begin(&a, 3, 0, 0, 0.98, &err), 0);
		assert_int_equal(frames_begin(&b, 3, 0, 0, 0.98, &err), 0);
		struct seen s = { 0 };
		assert_int_equal(frames_add_bytes(&a, 0, bytes, len, "f", observe, &s, &err), 0);
		assert_int_equal(frames_add(&b, NULL, 0, files[t], "f", &err), 0);
		assert_false(s.bad);
		assert_int_equal(s.rows, h);
		assert_int_equal(s.h, h);
		printf("  %s: %d band%s\n", t ? "EXR" : "PNG", s.bands, s.bands == 1 ? "" : "s");
		if (t == 0) {
			assert_true(s.bands > 1); /* a PNG goes band by band */
			assert_int_equal(s.type, IMG_U16);
			assert_true(s.sum == want);
		} else {
			assert_int_equal(s.type, IMG_F32);
		}
		for (size_t i = 0; i < (size_t)w * h; i++)
			for (int c = 0; c < 3; c++)
				assert_int_equal(*ps_at(&a, 0, c, i), *ps_at(&b, 0, c, i));
		assert_true(a.lum_max[0] == b.lum_max[0]);
		/* a corrupt file: named, the stack untouched */
		bytes[len / 2] ^= 0x55;
		assert_int_equal(frames_add_bytes(&a, 1, bytes, len, "bad.png", NULL, NULL, &err), -1);
		assert_non_null(strstr(err.msg, "bad.png"));
		assert_false(frames_complete(&a, 0));
		free(bytes);
		frames_free(&a);
		frames_free(&b);
	}
	img_free(&im);
	img_free(&fl);
}

/* A PNG as it arrives (frames_add_arriving), with its bytes given back behind the decode: the
 * stack frames_add_bytes makes; and one pngdec leaves to OpenCV only at its end (an ancillary
 * chunk with a bad CRC after the image data) is FRAMES_GONE once its bytes went back, or
 * decoded through OpenCV when they are all there. */
static void test_add_arriving(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("framesa");
	struct sw_err err = { 0 };
	const int w = 640, h = 480;
	struct img im;
	assert_int_equal(img_alloc(&im, w, h, 3, IMG_U16, &err), 0);
	for (int i = 0; i < w * h * 3; i++)
		((uint16_t *)im.data)[i] = (uint16_t)(i * 2654435761u >> 16);
	char png[600];
	snprintf(png, sizeof png, "%s/f.png", dir);
	assert_int_equal(img_write_png(png, &im, 1, &err), 0);
	char *bytes;
	size_t len;
	assert_int_equal(sw_read_file(png, (size_t)1 << 30, &bytes, &len, &err), 0);
	/* the same PNG with a tEXt chunk whose CRC is wrong before its IEND */
	static const unsigned char text[] = { 0, 0, 0, 2, 't', 'E', 'X', 't', 'a', 0, 0, 0, 0, 0 };
	unsigned char *odd = malloc(len + sizeof text);
	assert_non_null(odd);
	memcpy(odd, bytes, len - 12);
	memcpy(odd + len - 12, text, sizeof text);
	memcpy(odd + len - 12 + sizeof text, bytes + len - 12, 12);
	struct ps_frames want;
	assert_int_equal(frames_begin(&want, 3, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_add_bytes(&want, 0, bytes, len, "f", NULL, NULL, &err), 0);
	for (int t = 0; t < 3; t++) {
		/* 0: the PNG, given back; 1: the odd one, given back; 2: the odd one, kept whole */
		const unsigned char *src = t ? odd : (unsigned char *)bytes;
		size_t n = t ? len + sizeof text : len;
		struct sw_flow f;
		assert_int_equal(sw_flow_init(&f, n, &err), 0);
		if (t < 2) {
			sw_flow_readers(&f, 2);
			sw_flow_done(&f, sw_flow_claim(&f), SIZE_MAX); /* the writer, done */
		}
		memcpy(f.data, src, n);
		sw_flow_arrived(&f, n);
		sw_flow_end(&f, 1);
		struct ps_frames a;
		assert_int_equal(frames_begin(&a, 3, 0, 0, 0.98, &err), 0);
		int rc = frames_add_arriving(&a, 0, &f, "odd.png", NULL, NULL, &err);
		if (t == 1) {
			assert_int_equal(rc, FRAMES_GONE);
			assert_non_null(strstr(err.msg, "odd.png"));
			printf("  %s\n", err.msg);
		} else {
			assert_int_equal(rc, 0);
			assert_int_equal(sw_flow_released(&f), t == 0);
			for (size_t i = 0; i < (size_t)w * h; i++)
				for (int c = 0; c < 3; c++)
					assert_int_equal(*ps_at(&a, 0, c, i), *ps_at(&want, 0, c, i));
		}
		frames_free(&a);
		sw_flow_destroy(&f);
	}
	frames_free(&want);
	free(odd);
	free(bytes);
	img_free(&im);
}

/* Two threads adding lights at once build the stack one thread builds. */
static void test_threads(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("framest");
	char p[3][512];
	snprintf(p[0], 512, "%s", write_u16(dir, "l0.png", ramp0));
	snprintf(p[1], 512, "%s", write_u16(dir, "l1.png", ramp1));
	snprintf(p[2], 512, "%s", write_u16(dir, "l2.png", ramp2));
	struct ps_frames one, two;
	struct sw_err err = { 0 };
	assert_int_equal(frames_begin(&one, 3, 0, 0, 0.98, &err), 0);
	for (int k = 0; k < 3; k++)
		assert_int_equal(frames_add(&one, NULL, k, p[k], "frame", &err), 0);
	assert_int_equal(frames_begin(&two, 3, 0, 0, 0.98, &err), 0);
	struct adder a[2] = { { &two, { p[0], p[1], p[2] }, 0, 0 }, { &two, { p[0], p[1], p[2] }, 1, 0 } };
	pthread_t th;
	assert_int_equal(pthread_create(&th, NULL, add_some, &a[1]), 0);
	add_some(&a[0]);
	pthread_join(th, NULL);
	assert_int_equal(a[0].rc | a[1].rc, 0);
	assert_int_equal(frames_end(&two, NULL, &err), 0);
	assert_int_equal(memcmp(one.q, two.q, one.nblocks * (size_t)one.slots * 3 * PS_LANES * sizeof(uint16_t)), 0);
	frames_free(&one);
	frames_free(&two);
}

static int same_file_content(const char *a, const char *b)
{
	struct img x, y;
	struct sw_err err = { 0 };
	assert_int_equal(img_load(a, &x, NULL, &err), 0);
	assert_int_equal(img_load(b, &y, NULL, &err), 0);
	int same = x.w == y.w && x.h == y.h && x.c == y.c && x.type == y.type &&
		   memcmp(x.data, y.data, img_bytes(&x)) == 0;
	img_free(&x);
	img_free(&y);
	return same;
}

/* A scan streamed frame by frame (some files, some images already decoded, out of order)
 * solves to the very maps the scan read from disk gives; a frame that fails in the stream is
 * reported by finish, naming it; a stream freed half-way leaks nothing. */
static void test_stream_solve(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("stream");
	char scandir[512];
	snprintf(scandir, sizeof scandir, "%s/scan", dir);
	struct synth_opts so;
	synth_opts_default(&so);
	so.w = 576;
	so.h = 384;
	so.dark = 1;
	struct sw_err err = { 0 };
	assert_int_equal(synth_scan(scandir, &so, &err), 0);
	struct scan s;
	assert_int_equal(scan_load(scandir, &s, 0, &err), 0);
	struct solve_opts o;
	solve_opts_default(&o);
	o.preview = 0;
	o.tile = 0;
	struct ps_stream *st = ps_stream_new(s.nlights, 1, s.srgb, o.saturation, 0, &err);
	assert_non_null(st);
	char path[PATH_MAX];
	const struct scan_frame *df = scan_role_frame(&s, ROLE_DARK, BACKDROP_NONE);
	assert_non_null(df);
	for (int j = s.nlights - 1; j >= -1; j--) {
		const struct scan_frame *fr = j < 0 ? df : scan_light_frame(&s, j);
		assert_int_equal(scan_path(&s, fr->file, path, sizeof path), 0);
		if (j % 2) {
			ps_stream_add(st, j < 0 ? FRAMES_DARK : j, path, fr->file, NULL);
		} else {
			struct img im;
			assert_int_equal(img_load(path, &im, NULL, &err), 0);
			ps_stream_add(st, j, path, fr->file, &im);
			assert_null(im.data); /* taken over */
		}
	}
	struct solve_prepared prep;
	assert_int_equal(ps_stream_finish(st, &prep, &err), 0);
	ps_stream_free(st);
	assert_non_null(prep.normal.data);
	char out_a[600], out_b[600];
	snprintf(out_a, sizeof out_a, "%s/streamed", dir);
	snprintf(out_b, sizeof out_b, "%s/disk", dir);
	struct solve_result ra, rb;
	o.outdir = out_a;
	o.prepared = &prep;
	assert_int_equal(solve_scan(scandir, &o, &ra, &err), 0);
	assert_null(prep.f.q); /* taken over */
	assert_true(json_is_true(json_object_get(json_object_get(ra.material, "inputs"), "streamed")));
	solve_prepared_free(&prep);
	o.outdir = out_b;
	o.prepared = NULL;
	assert_int_equal(solve_scan(scandir, &o, &rb, &err), 0);
	assert_true(json_is_false(json_object_get(json_object_get(rb.material, "inputs"), "streamed")));
	const char *maps[] = { "normal.png", "albedo.png", "confidence.png" };
	for (int i = 0; i < 3; i++) {
		char a[700], b[700];
		snprintf(a, sizeof a, "%s/%s", out_a, maps[i]);
		snprintf(b, sizeof b, "%s/%s", out_b, maps[i]);
		printf("  %s: streamed and from disk %s\n", maps[i], same_file_content(a, b) ? "identical" : "DIFFER");
		assert_true(same_file_content(a, b));
	}
	solve_result_free(&ra);
	solve_result_free(&rb);

	/* a corrupt frame: finish names it */
	st = ps_stream_new(s.nlights, 1, s.srgb, o.saturation, 0, &err);
	assert_non_null(st);
	tu_write_str(dir, "bad.png", "not an image\n");
	snprintf(path, sizeof path, "%s/bad.png", dir);
	ps_stream_add(st, 0, path, "frames/bad.png", NULL);
	assert_int_equal(ps_stream_finish(st, &prep, &err), -1);
	printf("  corrupt: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "bad.png"));
	ps_stream_free(st);
	/* missing frames: finish says so; freed with frames queued: nothing leaks */
	st = ps_stream_new(s.nlights, 1, s.srgb, o.saturation, 0, &err);
	assert_int_equal(scan_path(&s, scan_light_frame(&s, 1)->file, path, sizeof path), 0);
	ps_stream_add(st, 1, path, "light 1", NULL);
	assert_int_equal(ps_stream_finish(st, &prep, &err), -1);
	printf("  incomplete: %s\n", err.msg);
	for (int k = 2; k < s.nlights; k++)
		ps_stream_add(st, k, path, "light", NULL);
	ps_stream_free(st);
	scan_free(&s);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_codes_dark_saturation),
		cmocka_unit_test(test_codes_rule),
		cmocka_unit_test(test_float_unit),
		cmocka_unit_test(test_threads),
		cmocka_unit_test(test_banded),
		cmocka_unit_test(test_add_bytes),
		cmocka_unit_test(test_add_arriving),
		cmocka_unit_test(test_stream_solve),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
