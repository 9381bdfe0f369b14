/* test_ps_kernels.c: every solve kernel this CPU runs (AVX2, AVX-512) gives the portable
 * kernel's maps and statistics, to float rounding, on stacks that take every path: shadowed
 * lights (blocks of one subset and of several), saturated samples, a dark frame, lights
 * mapped to other slots, a mask with holes, all-dark pixels, a partial last block and an odd
 * block count, and light counts of 3, 6 (the unrolled copy), 7, 14 (the subset cache) and 40
 * (subsets past 32 bits). The kernels a CPU lacks are skipped with a printed reason. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "solve/frames.h"
#include "solve/photometric.h"

static uint32_t hash(uint32_t a, uint32_t b)
{
	uint32_t h = a * 0x9E3779B1u ^ (b + 0x7F4A7C15u) * 0x85EBCA77u;
	h ^= h >> 15;
	h *= 0x2C1B3C6Du;
	return h ^ (h >> 13);
}

/* Lights around the swatch at elevations between 30 and 70 degrees. */
static void lights(int n, struct ps_lights *L)
{
	memset(L, 0, sizeof *L);
	L->n = n;
	for (int k = 0; k < n; k++) {
		double az = 2 * M_PI * k / n + 0.3, el = (30.0 + 40.0 * (k % 3) / 2.0) * M_PI / 180.0;
		L->dir[k][0] = cos(el) * cos(az);
		L->dir[k][1] = cos(el) * sin(az);
		L->dir[k][2] = sin(el);
		L->intensity[k] = 0.8 + 0.1 * (k % 4);
	}
}

/* A bumpy Lambertian swatch under L, with noise, saturated highlights, dark pixels and a
 * dark frame; light k in slot (k + rot) % n. */
static void stack(struct ps_frames *f, const struct ps_lights *L, int w, int h, int with_dark, int rot)
{
	struct sw_err err = { { 0 }, 0 };
	int n = L->n;
	assert_int_equal(frames_begin(f, n, with_dark, 0, 0.98, &err), 0);
	assert_int_equal(frames_alloc(f, w, h, &err), 0);
	f->dark = with_dark;
	f->dark_present = with_dark;
	f->saturation_checked = 1;
	for (int k = 0; k < n; k++)
		f->slot[k] = (k + rot) % n;
	const float alb[3] = { 0.7f, 0.45f, 0.3f };
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			size_t i = (size_t)y * (size_t)w + (size_t)x;
			float nx = 0.8f * sinf(0.37f * (float)x) * cosf(0.21f * (float)y);
			float ny = 0.8f * cosf(0.29f * (float)x + 0.5f) * sinf(0.33f * (float)y);
			float inv = 1.0f / sqrtf(nx * nx + ny * ny + 1.0f);
			int black = hash((uint32_t)i, 999) % 97 == 0; /* no light reaches it */
			int dk[3];
			for (int c = 0; c < 3; c++) {
				dk[c] = with_dark ? 300 + (int)(hash((uint32_t)i, 77 + (uint32_t)c) % 200) : 0;
				if (with_dark)
					*ps_at(f, f->dark_slot, c, i) = (uint16_t)dk[c];
			}
			for (int k = 0; k < n; k++) {
				float s = (nx * (float)L->dir[k][0] + ny * (float)L->dir[k][1] + (float)L->dir[k][2]) * inv;
				s = s > 0 ? s * (float)L->intensity[k] : 0;
				int sat = hash((uint32_t)i, (uint32_t)k) % 53 == 0;
				for (int c = 0; c < 3; c++) {
					float noise = (float)(hash((uint32_t)i, (uint32_t)(k * 3 + c)) % 1000) / 1000.0f - 0.5f;
					float v = black ? 0 : alb[c] * (0.8f + 0.2f * (float)(x % 7) / 7.0f) * s * 60000.0f + 40.0f * noise;
					int code = (int)lrintf(v) + dk[c];
					code = code < 0 ? 0 : code > 65534 ? 65534 : code;
					*ps_at(f, f->slot[k], c, i) = sat ? 65535 : (uint16_t)code;
				}
			}
		}
}

static double maxdiff(const struct img *a, const struct img *b)
{
	size_t n = (size_t)a->w * (size_t)a->h * (size_t)a->c;
	const float *x = a->data, *y = b->data;
	double m = 0;
	for (size_t i = 0; i < n; i++) {
		double d = fabs((double)x[i] - y[i]);
		m = d > m ? d : m;
	}
	return m;
}

/* Solves f with the portable kernel and with `kernel`; the maps agree. */
static int compare(const struct ps_frames *f, const struct ps_lights *L, const float *mask, int kernel,
		   const char *what)
{
	if (ps_kernel_pick(kernel) != kernel) {
		printf("  %s: skipped: this CPU has no %s\n", what, ps_kernel_name(kernel));
		return 0;
	}
	struct sw_err err = { { 0 }, 0 };
	struct ps_opts o = { 0.1, 0.98, 2, PS_KERNEL_PORTABLE };
	struct img n0, a0, c0, n1, a1, c1;
	struct ps_stats s0, s1;
	assert_int_equal(ps_solve(f, L, mask, &o, &n0, &a0, &c0, &s0, &err), 0);
	assert_int_equal(s0.kernel, PS_KERNEL_PORTABLE);
	o.kernel = kernel;
	assert_int_equal(ps_solve(f, L, mask, &o, &n1, &a1, &c1, &s1, &err), 0);
	assert_int_equal(s1.kernel, kernel);
	double dn = maxdiff(&n0, &n1), da = maxdiff(&a0, &a1), dc = maxdiff(&c0, &c1);
	printf("  %s, %s: %ld pixels, %ld unsolved, %.3f lights; max diff normal %.2g albedo %.2g "
	       "confidence %.2g\n", what, ps_kernel_name(kernel), s1.pixels, s1.fallback, s1.mean_lights, dn, da, dc);
	/* normals are unit vectors and albedo and confidence at most about 1: float rounding of
	 * another order of operations, and reciprocals to 2^-22 */
	assert_true(dn < 2e-5);
	assert_true(da < 2e-5);
	assert_true(dc < 2e-5);
	assert_int_equal(s1.pixels, s0.pixels);
	assert_int_equal(s1.fallback, s0.fallback);
	assert_true(s0.fallback > 0); /* the black pixels */
	assert_true(fabs(s1.mean_lights - s0.mean_lights) < 1e-6 * s0.mean_lights);
	assert_true(fabs(s1.resid_mean - s0.resid_mean) < 1e-4 * s0.resid_mean + 1e-6); /* 3 lights: 0 but rounding */
	assert_true(fabs(s1.resid_median - s0.resid_median) < 1.5 / 2000);
	assert_true(fabs(s1.resid_p90 - s0.resid_p90) < 1.5 / 2000);
	/* and the maps are a solve: normals of unit length where solved */
	const float *nv = n1.data, *cv = c1.data;
	size_t np = (size_t)f->w * (size_t)f->h;
	for (size_t i = 0; i < np; i++)
		if (cv[i] > 0)
			assert_true(fabsf(nv[3 * i] * nv[3 * i] + nv[3 * i + 1] * nv[3 * i + 1] +
					  nv[3 * i + 2] * nv[3 * i + 2] - 1.0f) < 1e-5f);
	img_free(&n0), img_free(&a0), img_free(&c0);
	img_free(&n1), img_free(&a1), img_free(&c1);
	return 1;
}

/* One comparison of the vector kernels with the portable one: n lights over a w x h stack,
 * with a dark frame or not, the frames' slots rotated by rot, with a mask or not. */
struct kcase {
	int lights, w, h;
	int dark, rot, masked;
};

static void run(struct kcase k)
{
	struct ps_lights L;
	lights(k.lights, &L);
	struct ps_frames f;
	stack(&f, &L, k.w, k.h, k.dark, k.rot);
	float *mask = NULL;
	if (k.masked) {
		mask = malloc((size_t)k.w * (size_t)k.h * sizeof *mask);
		for (int i = 0; i < k.w * k.h; i++)
			mask[i] = (i / 5) % 7 == 3 || (i % k.w) < 3 ? 0.0f : 1.0f;
	}
	char what[128];
	snprintf(what, sizeof what, "%d lights %dx%d%s%s%s", k.lights, k.w, k.h, k.dark ? ", dark" : "",
		 k.rot ? ", slots rotated" : "", k.masked ? ", mask" : "");
	int ran = compare(&f, &L, mask, PS_KERNEL_AVX2, what);
	ran += compare(&f, &L, mask, PS_KERNEL_AVX512, what);
	if (!ran)
		printf("  %s: only the portable kernel runs here\n", what);
	free(mask);
	frames_free(&f);
}

static void test_six(void **state)
{
	(void)state;
	/* 2257 pixels: 283 blocks, the last partial */
	run((struct kcase){ .lights = 6, .w = 61, .h = 37, .dark = 0, .rot = 0, .masked = 0 });
	/* 320 blocks, all full; dark frame; slots rotated */
	run((struct kcase){ .lights = 6, .w = 64, .h = 40, .dark = 1, .rot = 2, .masked = 0 });
	/* odd block count, mask */
	run((struct kcase){ .lights = 6, .w = 59, .h = 41, .dark = 1, .rot = 0, .masked = 1 });
}

static void test_other_counts(void **state)
{
	(void)state;
	run((struct kcase){ .lights = 3, .w = 45, .h = 23, .dark = 1, .rot = 1, .masked = 0 });
	run((struct kcase){ .lights = 7, .w = 50, .h = 30, .dark = 0, .rot = 3, .masked = 1 });
	/* beyond the table: the per-thread cache */
	run((struct kcase){ .lights = 14, .w = 33, .h = 21, .dark = 1, .rot = 5, .masked = 0 });
	/* subsets past 32 bits */
	run((struct kcase){ .lights = 40, .w = 17, .h = 13, .dark = 0, .rot = 7, .masked = 0 });
}

/* The kernel the solve picks by itself is the fastest this CPU has, and one it lacks falls
 * back to the next slower. */
static void test_pick(void **state)
{
	(void)state;
	int best = ps_kernel_pick(PS_KERNEL_AUTO);
	printf("  this CPU runs: %s\n", ps_kernel_name(best));
	assert_int_equal(ps_kernel_pick(PS_KERNEL_PORTABLE), PS_KERNEL_PORTABLE);
	assert_true(best >= PS_KERNEL_PORTABLE && best <= PS_KERNEL_AVX512);
	assert_int_equal(ps_kernel_pick(PS_KERNEL_AVX512), best);
	assert_true(ps_kernel_pick(PS_KERNEL_AVX2) <= PS_KERNEL_AVX2);
	if (best == PS_KERNEL_AVX512)
		assert_int_equal(ps_kernel_pick(PS_KERNEL_AVX2), PS_KERNEL_AVX2);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_six),
		cmocka_unit_test(test_other_counts),
		cmocka_unit_test(test_pick),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
