/* test_highlight.c: the highlight rejection (solve/highlight.h) and the lobe fit
 * (solve/lobe_fit.h) on stacks made here from our own model (distant lights, a camera
 * straight overhead, Lambert plus maps/lobe.h's Ward lobe, a little noise): so these figures
 * only say that the fit inverts its own model; the rendered scenes (make accuracy,
 * docs/ACCURACY.md) measure it against the world.
 *   - a bumpy swatch with an anisotropic lobe (along the warp, 90 deg): rejection brings the
 *     normals' mean error down from the plain solve's; the fit finds the lobe (weight,
 *     roughness along and across, direction) within stated tolerances;
 *   - the same swatch, Lambertian: no lobe found, normals changed by under 0.1 deg mean;
 *   - a flat card: no lobe ("the surface is flat");
 *   - a glint six times the diffuse, which fools the kernels' shadow test: the pixels it
 *     left with too few lights are solved again (under a quarter as many 10 deg off);
 *   - the second pass's bounds and prefilter change nothing: the same maps, drops and counts,
 *     bit for bit, as every pixel through every test;
 *   - maps of another size: a clear error. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "maps/lobe.h"
#include "solve/frames.h"
#include "solve/highlight.h"
#include "solve/lobe_fit.h"
#include "solve/photometric.h"

#define W 192
#define H 160

static uint32_t hash(uint32_t a, uint32_t b)
{
	uint32_t h = a * 0x9E3779B1u ^ (b + 0x7F4A7C15u) * 0x85EBCA77u;
	h ^= h >> 15;
	h *= 0x2C1B3C6Du;
	return h ^ (h >> 13);
}

/* Six lights as on the rig: elevations 40 and 58 degrees, 60 degrees apart. */
static void rig_lights(struct ps_lights *L)
{
	memset(L, 0, sizeof *L);
	L->n = 6;
	for (int k = 0; k < 6; k++) {
		double az = M_PI / 3 * k + 0.2, el = (k % 2 ? 58.0 : 40.0) * M_PI / 180;
		L->dir[k][0] = cos(el) * cos(az);
		L->dir[k][1] = cos(el) * sin(az);
		L->dir[k][2] = sin(el);
		L->intensity[k] = 1;
	}
}

/* The true normal at (x, y): yarn-like bumps of about 12 px, tilts up to 30 degrees (flat:
 * (0, 0, 1)). */
static void true_normal(int x, int y, int flat, double n[3])
{
	double gx = flat ? 0 : 0.55 * sin(0.52 * x) * (0.6 + 0.4 * cos(0.13 * y));
	double gy = flat ? 0 : 0.45 * sin(0.47 * y + 0.8 * sin(0.11 * x));
	double l = sqrt(gx * gx + gy * gy + 1);
	n[0] = -gx / l;
	n[1] = -gy / l;
	n[2] = 1 / l;
}

/* The stack: albedo 0.45, lobe lo (NULL: Lambertian), noise 0.002 of full scale. */
static void make_stack(struct ps_frames *f, const struct ps_lights *L, const struct lobe *lo, int flat)
{
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(frames_begin(f, L->n, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_alloc(f, W, H, &err), 0);
	f->unit = 1.0f / 65535.0f;
	f->saturation_checked = 1;
	static const double v[3] = { 0, 0, 1 };
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			size_t i = (size_t)y * W + (size_t)x;
			double n[3];
			true_normal(x, y, flat, n);
			for (int k = 0; k < L->n; k++) {
				double s = n[0] * L->dir[k][0] + n[1] * L->dir[k][1] + n[2] * L->dir[k][2];
				double val = 0.45 * (s > 0 ? s : 0) + lobe_eval(lo, n, L->dir[k], v);
				for (int c = 0; c < 3; c++) {
					double noise = ((double)(hash((uint32_t)i, (uint32_t)(k * 3 + c)) % 2001) / 1000.0 - 1.0) * 0.002;
					double q = (val + noise) * 0.9 * 65535.0;
					q = q < 0 ? 0 : q > 65534 ? 65534 : q;
					*ps_at(f, f->slot[k], c, i) = (uint16_t)lrint(q);
				}
			}
		}
}

/* Mean angle (degrees) between the normal map and the truth, away from the border. */
static double normal_err(const struct img *normal, int flat)
{
	double s = 0;
	long m = 0;
	for (int y = 2; y < H - 2; y++)
		for (int x = 2; x < W - 2; x++) {
			double t[3];
			true_normal(x, y, flat, t);
			const float *p = img_f32(normal, x, y);
			double d = p[0] * t[0] + p[1] * t[1] + p[2] * t[2];
			s += acos(d > 1 ? 1 : d < -1 ? -1 : d) * 180 / M_PI;
			m++;
		}
	return s / (double)m;
}

static double map_diff(const struct img *a, const struct img *b)
{
	double s = 0;
	long m = 0;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			const float *p = img_f32(a, x, y), *q = img_f32(b, x, y);
			double d = p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
			s += acos(d > 1 ? 1 : d < -1 ? -1 : d) * 180 / M_PI;
			m++;
		}
	return s / (double)m;
}

struct run {
	struct img normal, albedo, conf, n0;
	struct hl_stats hs;
	struct lobe fit;
	struct lobe_fit_report rep;
	double err0, err1;
};

/* Plain solve, rejection, lobe fit. */
static void run(const struct lobe *lo, int flat, struct run *r)
{
	struct sw_err err = { { 0 }, 0 };
	struct ps_lights L;
	struct ps_frames f;
	memset(&f, 0, sizeof f);
	memset(r, 0, sizeof *r);
	rig_lights(&L);
	make_stack(&f, &L, lo, flat);
	struct ps_opts po = { 0.1, 0.98, 2, 0 };
	struct ps_stats st;
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &r->normal, &r->albedo, &r->conf, &st, &err), 0);
	assert_int_equal(img_alloc(&r->n0, W, H, 3, IMG_F32, &err), 0);
	memcpy(r->n0.data, r->normal.data, img_bytes(&r->normal));
	r->err0 = normal_err(&r->normal, flat);
	uint8_t *drop = calloc((size_t)W * H, 1);
	struct hl_opts ho = { .shadow = 0.1, .threads = 2 };
	assert_int_equal(hl_reject(&f, &L, NULL, &ho, &r->normal, &r->albedo, &r->conf, drop, &r->hs, &err), 0);
	r->err1 = normal_err(&r->normal, flat);
	struct lobe_fit_opts fo = { .shadow = 0.1, .threads = 2 };
	assert_int_equal(lobe_fit(&f, &L, NULL, &r->normal, &r->conf, drop, &fo, &r->fit, &r->rep, &err), 0);
	free(drop);
	frames_free(&f);
}

static void run_free(struct run *r)
{
	img_free(&r->normal);
	img_free(&r->albedo);
	img_free(&r->conf);
	img_free(&r->n0);
}

static void test_anisotropic_lobe(void **state)
{
	(void)state;
	struct lobe lo = { .found = 1, .specular = 0.06, .along = 0.25, .across = 0.1, .dir_deg = 90 };
	struct run r;
	run(&lo, 0, &r);
	printf("  lobe: plain solve %.2f deg, glints rejected %.2f deg (%ld of %ld pixels); fit: %s\n", r.err0, r.err1,
	       r.hs.rejected, r.hs.pixels, r.rep.why);
	printf("  fitted specular %.4f along %.3f across %.3f dir %.1f deg sheen %.3f (true 0.06 0.25 0.1 90 0); residual %.4f -> %.4f\n",
	       r.fit.specular, r.fit.along, r.fit.across, r.fit.dir_deg, r.fit.sheen, r.rep.rms_before, r.rep.rms_after);
	assert_true(r.hs.rejected > 0);
	assert_true(r.err1 < r.err0 - 0.3);
	assert_true(r.fit.found);
	assert_true(fabs(r.fit.specular / 0.06 - 1) < 0.35);
	assert_true(fabs(r.fit.along / 0.25 - 1) < 0.35);
	assert_true(fabs(r.fit.across / 0.1 - 1) < 0.35);
	double dd = fmod(fabs(r.fit.dir_deg - 90) + 180, 180);
	dd = dd > 90 ? 180 - dd : dd;
	assert_true(dd < 10);
	assert_true(r.rep.rms_after < r.rep.rms_before);
	run_free(&r);
}

static void test_lambertian(void **state)
{
	(void)state;
	struct run r;
	run(NULL, 0, &r);
	double moved = map_diff(&r.normal, &r.n0);
	printf("  Lambertian: %ld of %ld pixels lost a sample, normals moved %.4f deg mean (error %.3f -> %.3f); fit: %s\n",
	       r.hs.rejected, r.hs.pixels, moved, r.err0, r.err1, r.rep.why);
	assert_true(moved < 0.1);
	assert_false(r.fit.found);
	assert_true(r.fit.specular == 0 && r.fit.sheen == 0);
	assert_non_null(strstr(r.rep.why, "specular stays 0"));
	run_free(&r);
}

static void test_flat(void **state)
{
	(void)state;
	struct lobe lo = { .found = 1, .specular = 0.06, .along = 0.25, .across = 0.1, .dir_deg = 90 };
	struct run r;
	run(&lo, 1, &r);
	printf("  flat card: %s\n", r.rep.why);
	assert_false(r.fit.found);
	assert_non_null(strstr(r.rep.why, "flat"));
	run_free(&r);
}

/* Share of the pixels (away from the border) whose normal is more than deg off the truth. */
static double share_off(const struct img *normal, double deg)
{
	long bad = 0, m = 0;
	for (int y = 2; y < H - 2; y++)
		for (int x = 2; x < W - 2; x++) {
			double t[3];
			true_normal(x, y, 0, t);
			const float *p = img_f32(normal, x, y);
			double d = p[0] * t[0] + p[1] * t[1] + p[2] * t[2];
			bad += acos(d > 1 ? 1 : d < -1 ? -1 : d) * 180 / M_PI > deg;
			m++;
		}
	return (double)bad / (double)m;
}

/* A glint much brighter than the diffuse fools the kernels' shadow test (a sample below
 * shadow x the pixel's brightest is shadowed): lit samples are thrown out with it and the
 * pixel is solved from three or four lights, the glint among them. hl_reject takes the test
 * against the third-brightest sample and solves those pixels again. */
static void test_glint_shadow(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct ps_lights L;
	struct ps_frames f;
	memset(&f, 0, sizeof f);
	rig_lights(&L);
	/* peak 0.05 / (4 * 0.07^2) = 2.6, six times the diffuse */
	struct lobe lo = { .found = 1, .specular = 0.05, .along = 0.07, .across = 0.07 };
	make_stack(&f, &L, &lo, 0);
	struct ps_opts po = { 0.25, 0.98, 2, 0 };
	struct ps_stats st;
	struct img normal, albedo, conf;
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &normal, &albedo, &conf, &st, &err), 0);
	double off0 = share_off(&normal, 10), lights0 = st.mean_lights;
	struct hl_opts ho = { .shadow = 0.25, .threads = 2 };
	struct hl_stats hs;
	assert_int_equal(hl_reject(&f, &L, NULL, &ho, &normal, &albedo, &conf, NULL, &hs, &err), 0);
	double off1 = share_off(&normal, 10);
	printf("glint vs shadow test: kernel %.2f lights a pixel, %.1f%% of pixels over 10 deg off; after "
	       "rejection %.1f%% (%ld pixels solved again over lights the kernel called shadowed)\n",
	       lights0, 100 * off0, 100 * off1, hs.unshadowed);
	assert_true(hs.unshadowed > 0);
	assert_true(off0 > 0.05);
	assert_true(off1 < off0 / 4);
	img_free(&normal);
	img_free(&albedo);
	img_free(&conf);
	frames_free(&f);
}

/* The second pass's bounds and prefilter (highlight.c: need, pair_gate, gate8) pass over
 * pixels only where no glint could be found: the results with them are those of every
 * pixel through every test, to the bit, on a glinting swatch with shadows (pairs, singles,
 * pixels left alone), on the same with two lights' powers wrong by 60% and 30% (baselines
 * far from 0, below -excess for one) and on a Lambertian one. */
static void test_bounds_exact(void **state)
{
	(void)state;
	static const char *const name[3] = { "lobe", "lobe, powers off", "Lambertian" };
	struct lobe lo = { .found = 1, .specular = 0.06, .along = 0.25, .across = 0.1, .dir_deg = 90 };
	for (int v = 0; v < 3; v++) {
		struct sw_err err = { { 0 }, 0 };
		struct ps_lights L;
		struct ps_frames f;
		memset(&f, 0, sizeof f);
		rig_lights(&L);
		make_stack(&f, &L, v == 2 ? NULL : &lo, 0);
		if (v == 1) {
			L.intensity[0] = 1.6;
			L.intensity[3] = 0.7;
		}
		struct ps_opts po = { 0.1, 0.98, 2, 0 };
		struct ps_stats st;
		struct img m[2][3];
		uint8_t *drop[2];
		struct hl_stats hs[2];
		for (int e = 0; e < 2; e++) {
			assert_int_equal(ps_solve(&f, &L, NULL, &po, &m[e][0], &m[e][1], &m[e][2], &st, &err), 0);
			drop[e] = calloc((size_t)W * H, 1);
			struct hl_opts ho = { .shadow = 0.1, .threads = 2, .exhaustive = e };
			assert_int_equal(hl_reject(&f, &L, NULL, &ho, &m[e][0], &m[e][1], &m[e][2], drop[e], &hs[e], &err), 0);
		}
		long pairs = 0;
		for (size_t i = 0; i < (size_t)W * H; i++)
			pairs += __builtin_popcount(drop[1][i]) == 2;
		printf("  %s: %ld of %ld pixels lost a sample (%ld two), bounds on and off\n", name[v],
		       hs[0].rejected, hs[0].pixels, pairs);
		assert_int_equal(hs[0].pixels, hs[1].pixels);
		assert_int_equal(hs[0].rejected, hs[1].rejected);
		assert_int_equal(hs[0].samples, hs[1].samples);
		assert_int_equal(hs[0].unshadowed, hs[1].unshadowed);
		assert_memory_equal(drop[0], drop[1], (size_t)W * H);
		for (int c = 0; c < 3; c++)
			assert_memory_equal(m[0][c].data, m[1][c].data, img_bytes(&m[0][c]));
		if (v < 2)
			assert_true(hs[0].rejected > 0);
		for (int e = 0; e < 2; e++) {
			free(drop[e]);
			for (int c = 0; c < 3; c++)
				img_free(&m[e][c]);
		}
		frames_free(&f);
	}
}

static void test_bad_sizes(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct ps_lights L;
	struct ps_frames f;
	memset(&f, 0, sizeof f);
	rig_lights(&L);
	make_stack(&f, &L, NULL, 0);
	struct img n, a, c;
	assert_int_equal(img_alloc(&n, W + 1, H, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&a, W, H, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&c, W, H, 1, IMG_F32, &err), 0);
	struct hl_opts ho = { .shadow = 0.1 };
	struct hl_stats hs;
	assert_int_equal(hl_reject(&f, &L, NULL, &ho, &n, &a, &c, NULL, &hs, &err), -1);
	assert_non_null(strstr(err.msg, "highlights: output 0"));
	struct lobe lo;
	struct lobe_fit_report rep;
	struct lobe_fit_opts fo = { .shadow = 0.1 };
	assert_int_equal(lobe_fit(&f, &L, NULL, &n, &c, NULL, &fo, &lo, &rep, &err), -1);
	assert_non_null(strstr(err.msg, "lobe fit"));
	L.n = 5;
	assert_int_equal(hl_reject(&f, &L, NULL, &ho, &a, &a, &c, NULL, &hs, &err), -1);
	assert_non_null(strstr(err.msg, "5 light directions for 6"));
	img_free(&n);
	img_free(&a);
	img_free(&c);
	frames_free(&f);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_anisotropic_lobe),
		cmocka_unit_test(test_lambertian),
		cmocka_unit_test(test_flat),
		cmocka_unit_test(test_glint_shadow),
		cmocka_unit_test(test_bounds_exact),
		cmocka_unit_test(test_bad_sizes),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
