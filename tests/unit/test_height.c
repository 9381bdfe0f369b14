/* test_height.c: Frankot-Chellappa on a periodic procedural weave must give back its height
 * (mean removed) within 3% RMS of the height's own RMS; on random normals of even, odd and
 * prime sizes the FFT integration must equal the formula evaluated by the DFT's definition in
 * double (the real part of the inverse) within 1e-5 of its RMS, over 1 to 3 threads, and a
 * fourth channel must change nothing; height_range must give the plain loop's extremes. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "../lib/fabgen.h"
#include "solve/height.h"

static void test_weave_height(void **state)
{
	(void)state;
	/* 128 x 96 px hold whole repeats of the 32 px plain weave cell: the maps are periodic */
	struct fab_spec s = { .w = 128, .h = 96, .period = 16, .weave = FAB_PLAIN, .amp = 3, .seed = 7 };
	struct material m;
	struct img truth, hgt;
	struct sw_err err = { 0 };
	fab_make(&s, &m, &truth, NULL);
	assert_int_equal(height_from_normals(&m.normal, &hgt, &err), 0);
	size_t n = (size_t)s.w * s.h;
	const float *t = truth.data, *g = hgt.data;
	double mt = 0, mg = 0;
	for (size_t i = 0; i < n; i++) {
		mt += t[i];
		mg += g[i];
	}
	mt /= n;
	mg /= n;
	double e2 = 0, t2 = 0;
	for (size_t i = 0; i < n; i++) {
		double d = (g[i] - mg) - (t[i] - mt);
		e2 += d * d;
		t2 += (t[i] - mt) * (t[i] - mt);
	}
	double rel = sqrt(e2 / t2);
	double lo, hi;
	height_range(&hgt, &lo, &hi);
	printf("height: rms error %.4f px of rms %.4f px (%.2f%%), range %.3f..%.3f px\n", sqrt(e2 / n),
	       sqrt(t2 / n), 100 * rel, lo, hi);
	assert_true(rel < 0.03);
	assert_true(fabs(mg) < 1e-3);
	img_free(&truth);
	img_free(&hgt);
	material_free(&m);
}

/* The real part of the inverse DFT of H = -i (wx P + wy Q) / (wx^2 + wy^2), in double, by the
 * definitions (small maps only). */
static void fc_reference(const struct img *n, double *out)
{
	int w = n->w, h = n->h;
	size_t np = (size_t)w * h;
	double *p = malloc(np * sizeof *p), *q = malloc(np * sizeof *q);
	double *hr = malloc(np * sizeof *hr), *hi = malloc(np * sizeof *hi);
	for (size_t i = 0; i < np; i++) {
		const float *v = (const float *)n->data + 3 * i;
		double nz = v[2] > 0.1 ? v[2] : 0.1, sx = -v[0] / nz, sr = v[1] / nz;
		p[i] = sx > 10 ? 10 : sx < -10 ? -10 : sx;
		q[i] = sr > 10 ? 10 : sr < -10 ? -10 : sr;
	}
	for (int ky = 0; ky < h; ky++)
		for (int kx = 0; kx < w; kx++) {
			double pr = 0, pi = 0, qr = 0, qi = 0;
			for (int y = 0; y < h; y++)
				for (int x = 0; x < w; x++) {
					double a = -2 * M_PI * ((double)(kx * x % w) / w + (double)(ky * y % h) / h);
					size_t i = (size_t)y * w + x;
					pr += p[i] * cos(a);
					pi += p[i] * sin(a);
					qr += q[i] * cos(a);
					qi += q[i] * sin(a);
				}
			int sx = kx <= w / 2 ? kx : kx - w, sy = ky <= h / 2 ? ky : ky - h;
			double wx = 2 * M_PI * sx / w, wy = 2 * M_PI * sy / h, d = wx * wx + wy * wy;
			size_t k = (size_t)ky * w + kx;
			double re = wx * pr + wy * qr, im = wx * pi + wy * qi;
			hr[k] = d > 0 ? im / d : 0;
			hi[k] = d > 0 ? -re / d : 0;
		}
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			double s = 0;
			for (int ky = 0; ky < h; ky++)
				for (int kx = 0; kx < w; kx++) {
					double a = 2 * M_PI * ((double)(kx * x % w) / w + (double)(ky * y % h) / h);
					size_t k = (size_t)ky * w + kx;
					s += hr[k] * cos(a) - hi[k] * sin(a);
				}
			out[(size_t)y * w + x] = s / (double)np;
		}
	free(p);
	free(q);
	free(hr);
	free(hi);
}

static void test_against_definition(void **state)
{
	(void)state;
	/* the last two: rows in vectors of eight and the scalar rest, on both sides of w/2 */
	const int sizes[][2] = { { 16, 12 }, { 15, 11 }, { 67, 8 }, { 9, 34 }, { 130, 37 }, { 41, 19 } };
	unsigned seed = 99;
	for (size_t t = 0; t < sizeof sizes / sizeof *sizes; t++) {
		int w = sizes[t][0], h = sizes[t][1];
		struct img n;
		assert_int_equal(img_alloc(&n, w, h, 3, IMG_F32, NULL), 0);
		for (size_t i = 0; i < (size_t)w * h; i++) {
			float *v = (float *)n.data + 3 * i;
			seed = seed * 1103515245u + 12345u;
			v[0] = (float)((seed >> 8) % 1000) / 1000.0f - 0.5f;
			seed = seed * 1103515245u + 12345u;
			v[1] = (float)((seed >> 8) % 1000) / 1000.0f - 0.5f;
			v[2] = sqrtf(1.0f - v[0] * v[0] - v[1] * v[1]);
		}
		double *ref = malloc(sizeof *ref * (size_t)w * h);
		fc_reference(&n, ref);
		/* the same normals with a fourth channel: read past it, the same height */
		struct img n4;
		assert_int_equal(img_alloc(&n4, w, h, 4, IMG_F32, NULL), 0);
		for (size_t i = 0; i < (size_t)w * h; i++) {
			memcpy((float *)n4.data + 4 * i, (const float *)n.data + 3 * i, 3 * sizeof(float));
			((float *)n4.data)[4 * i + 3] = 0.5f;
		}
		for (int threads = 1; threads <= 3; threads++) {
			struct img hgt, hgt4;
			struct sw_err err = { 0 };
			assert_int_equal(height_from_normals_threads(&n, threads, &hgt, &err), 0);
			assert_int_equal(height_from_normals_threads(&n4, threads, &hgt4, &err), 0);
			assert_memory_equal(hgt.data, hgt4.data, (size_t)w * h * sizeof(float));
			img_free(&hgt4);
			double e2 = 0, r2 = 0;
			for (size_t i = 0; i < (size_t)w * h; i++) {
				double d = ((const float *)hgt.data)[i] - ref[i];
				e2 += d * d;
				r2 += ref[i] * ref[i];
			}
			printf("height %dx%d, %d threads: rms difference from the definition %.2e of rms %.3f\n", w, h,
			       threads, sqrt(e2 / r2), sqrt(r2 / ((double)w * h)));
			assert_true(sqrt(e2 / r2) < 1e-5);
			img_free(&hgt);
		}
		free(ref);
		img_free(&n);
		img_free(&n4);
	}
}

/* height_range: the plain loop's minimum and maximum, whatever the size (vectors of eight and
 * the rest, blocks over threads). */
static void test_range(void **state)
{
	(void)state;
	const int sizes[][2] = { { 1, 1 }, { 7, 1 }, { 9, 1 }, { 17, 3 }, { 1031, 1029 } };
	unsigned seed = 5;
	for (size_t t = 0; t < sizeof sizes / sizeof *sizes; t++) {
		struct img hgt;
		assert_int_equal(img_alloc(&hgt, sizes[t][0], sizes[t][1], 1, IMG_F32, NULL), 0);
		float *d = hgt.data;
		size_t n = (size_t)hgt.w * hgt.h;
		for (size_t i = 0; i < n; i++) {
			seed = seed * 1103515245u + 12345u;
			d[i] = (float)((seed >> 8) % 100000) / 1000.0f - 50.0f;
		}
		/* the extremes last, where the scalar rest reads them */
		d[n - 1] = n > 1 ? 60.0f : d[n - 1];
		double lo0 = d[0], hi0 = d[0];
		for (size_t i = 1; i < n; i++) {
			lo0 = d[i] < lo0 ? d[i] : lo0;
			hi0 = d[i] > hi0 ? d[i] : hi0;
		}
		for (int threads = 1; threads <= 3; threads++) {
			double lo, hi;
			height_range_threads(&hgt, threads, &lo, &hi);
			assert_true(lo == lo0 && hi == hi0);
		}
		img_free(&hgt);
	}
}

static void test_rejects_bad_input(void **state)
{
	(void)state;
	struct img one, out;
	struct sw_err err = { 0 };
	img_alloc(&one, 8, 8, 1, IMG_F32, NULL);
	assert_int_equal(height_from_normals(&one, &out, &err), -1);
	assert_non_null(strstr(err.msg, "normal"));
	img_free(&one);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_weave_height),
		cmocka_unit_test(test_against_definition),
		cmocka_unit_test(test_range),
		cmocka_unit_test(test_rejects_bad_input),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
