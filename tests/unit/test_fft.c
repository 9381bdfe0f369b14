/* test_fft.c: the lane FFT (src/math/fft.c) against the DFT by its definition in double, for
 * lengths of every kind of pass (radix 4, 2, 3, 5, other primes up to 61) and Bluestein
 * lengths (a prime factor above 61), forward and inverse, each lane its own sequence; and the
 * 2-D transform against the 2-D definition, and fft_2d_part of a zero-padded image against
 * it. Relative RMS error must stay below 2e-6 (single precision; the errors are printed). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "math/fft.h"

#define L FFT_LANES

static uint32_t rng = 12345;

static float frand(void)
{
	rng = rng * 1664525u + 1013904223u;
	return (float)((rng >> 8) & 0xffffff) / (float)0x1000000 - 0.5f;
}

/* Relative RMS error of the lane FFT of length n against the definition. */
static double check_len(int n, int inverse)
{
	struct fft_plan *p;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(fft_plan_new(n, &p, &err), 0);
	size_t nl = (size_t)n * L;
	float *re = malloc(nl * sizeof *re), *im = malloc(nl * sizeof *im);
	float *work = malloc(fft_work_floats(p) * sizeof *work);
	double *xr = malloc(nl * sizeof *xr), *xi = malloc(nl * sizeof *xi);
	for (size_t i = 0; i < nl; i++) {
		xr[i] = re[i] = frand();
		xi[i] = im[i] = frand();
	}
	if (inverse)
		fft_lanes(p, im, re, work);
	else
		fft_lanes(p, re, im, work);
	double sign = inverse ? 1.0 : -1.0, e2 = 0, t2 = 0;
	for (int l = 0; l < L; l++)
		for (int k = 0; k < n; k++) {
			double sr = 0, si = 0;
			for (int j = 0; j < n; j++) {
				double a = sign * 2.0 * M_PI * (double)((long long)j * k % n) / n;
				double c = cos(a), s = sin(a), vr = xr[(size_t)j * L + l], vi = xi[(size_t)j * L + l];
				sr += vr * c - vi * s;
				si += vr * s + vi * c;
			}
			double dr = re[(size_t)k * L + l] - sr, di = im[(size_t)k * L + l] - si;
			e2 += dr * dr + di * di;
			t2 += sr * sr + si * si;
		}
	free(re);
	free(im);
	free(work);
	free(xr);
	free(xi);
	fft_plan_free(p);
	return sqrt(e2 / t2);
}

static void test_lengths(void **state)
{
	(void)state;
	const int lens[] = { 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 16, 25, 30, 49, 59, 61, 64, 96, 120,
			     138, 152, 243, 250, 1000, 2048, 3000, 67, 97, 2 * 101, 4024, 503 };
	for (size_t i = 0; i < sizeof lens / sizeof *lens; i++)
		for (int inv = 0; inv < 2; inv++) {
			double e = check_len(lens[i], inv);
			printf("fft length %d %s: relative rms error %.2e\n", lens[i], inv ? "inverse" : "forward", e);
			assert_true(e < 2e-6);
		}
}

static void test_roundtrip(void **state)
{
	(void)state;
	/* forward then inverse gives n times the input */
	const int n = 6000;
	struct fft_plan *p;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(fft_plan_new(n, &p, &err), 0);
	size_t nl = (size_t)n * L;
	float *re = malloc(nl * sizeof *re), *im = malloc(nl * sizeof *im), *x = malloc(2 * nl * sizeof *x);
	float *work = malloc(fft_work_floats(p) * sizeof *work);
	for (size_t i = 0; i < nl; i++) {
		x[i] = re[i] = frand();
		x[nl + i] = im[i] = frand();
	}
	fft_lanes(p, re, im, work);
	fft_lanes(p, im, re, work);
	double e2 = 0, t2 = 0;
	for (size_t i = 0; i < nl; i++) {
		double dr = re[i] / n - x[i], di = im[i] / n - x[nl + i];
		e2 += dr * dr + di * di;
		t2 += (double)x[i] * x[i] + (double)x[nl + i] * x[nl + i];
	}
	printf("fft 6000 round trip: relative rms error %.2e\n", sqrt(e2 / t2));
	assert_true(sqrt(e2 / t2) < 2e-6);
	free(re);
	free(im);
	free(x);
	free(work);
	fft_plan_free(p);
}

static void check_2d(int w, int h, int threads)
{
	size_t n = (size_t)w * h;
	float *z = malloc(2 * n * sizeof *z);
	double *x = malloc(2 * n * sizeof *x);
	for (size_t i = 0; i < 2 * n; i++)
		x[i] = z[i] = frand();
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(fft_2d(z, w, h, 0, threads, &err), 0);
	double e2 = 0, t2 = 0;
	for (int ky = 0; ky < h; ky++)
		for (int kx = 0; kx < w; kx++) {
			double sr = 0, si = 0;
			for (int y = 0; y < h; y++)
				for (int xx = 0; xx < w; xx++) {
					double a = -2.0 * M_PI * ((double)(kx * xx % w) / w + (double)(ky * y % h) / h);
					double c = cos(a), s = sin(a);
					size_t i = 2 * ((size_t)y * w + xx);
					sr += x[i] * c - x[i + 1] * s;
					si += x[i] * s + x[i + 1] * c;
				}
			size_t k = 2 * ((size_t)ky * w + kx);
			e2 += (z[k] - sr) * (z[k] - sr) + (z[k + 1] - si) * (z[k + 1] - si);
			t2 += sr * sr + si * si;
		}
	printf("fft 2-D %dx%d, %d threads: relative rms error %.2e\n", w, h, threads, sqrt(e2 / t2));
	assert_true(sqrt(e2 / t2) < 2e-6);
	/* and back */
	assert_int_equal(fft_2d(z, w, h, 1, threads, &err), 0);
	e2 = t2 = 0;
	for (size_t i = 0; i < 2 * n; i++) {
		double d = z[i] / (double)n - x[i];
		e2 += d * d;
		t2 += x[i] * x[i];
	}
	printf("fft 2-D %dx%d round trip: relative rms error %.2e\n", w, h, sqrt(e2 / t2));
	assert_true(sqrt(e2 / t2) < 2e-6);
	free(z);
	free(x);
}

static void test_2d(void **state)
{
	(void)state;
	check_2d(24, 20, 1);
	check_2d(30, 17, 2); /* rows and columns that do not fill the lanes */
	check_2d(67, 9, 3);  /* a Bluestein row length */
	/* rows past 11 zero: fft_2d_part leaves them out of the row pass, the same result */
	const int w = 30, h = 17, rows = 11;
	float *a = calloc(2 * (size_t)w * h, sizeof *a), *b = calloc(2 * (size_t)w * h, sizeof *b);
	for (size_t i = 0; i < 2 * (size_t)w * rows; i++)
		a[i] = b[i] = frand();
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(fft_2d_part(a, w, h, rows, 0, 2, &err), 0);
	assert_int_equal(fft_2d(b, w, h, 0, 1, &err), 0);
	assert_memory_equal(a, b, 2 * (size_t)w * h * sizeof *a);
	free(a);
	free(b);
}

static void test_bad_length(void **state)
{
	(void)state;
	struct fft_plan *p;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(fft_plan_new(0, &p, &err), -1);
	assert_null(p);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_lengths),
		cmocka_unit_test(test_roundtrip),
		cmocka_unit_test(test_2d),
		cmocka_unit_test(test_bad_length),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
