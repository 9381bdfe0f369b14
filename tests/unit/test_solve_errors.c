/* test_solve_errors.c: the solver's small parts and its refusals: the per-pixel solve on
 * exact data (any n, rejection, fallback without NaN), flattening (an injected low-frequency
 * tilt goes, the weave stays), and clear errors for degenerate input: two lights, coplanar
 * lights, all-black frames, frames of different sizes, no sphere, two highlights, a light
 * with no highlight. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "base/fs.h"
#include "base/json.h"
#include "img/img.h"
#include "pipeline/pipeline.h"
#include "scan/scan.h"
#include "solve/flatten.h"
#include "solve/frames.h"
#include "solve/photometric.h"
#include "synth/synth.h"

static char tmp[4096];

static void small_scan(const char *name, int lights, int hint, int no_sphere, char *dir, size_t size)
{
	struct synth_opts o;
	synth_opts_default(&o);
	o.w = 256;
	o.h = 160;
	o.lights = lights;
	o.sphere_hint = hint;
	o.no_sphere = no_sphere;
	snprintf(dir, size, "%s/%s", tmp, name);
	struct sw_err err = { { 0 }, 0 };
	int rc = synth_scan(dir, &o, &err);
	if (rc)
		fprintf(stderr, "synth: %s\n", err.msg);
	assert_int_equal(rc, 0);
}

/* Runs solve_scan expecting failure; returns the message (static buffer). */
static const char *solve_fails(const char *dir)
{
	static struct sw_err err;
	struct solve_opts o;
	solve_opts_default(&o);
	o.preview = 0;
	struct solve_result res;
	memset(&err, 0, sizeof err);
	assert_int_equal(solve_scan(dir, &o, &res, &err), -1);
	printf("%s: error as expected: %s\n", dir, err.msg);
	return err.msg;
}

static void test_exact_pixels(void **state)
{
	(void)state;
	/* 5 lights, 4 pixels: a plain one, one with a shadowed light, one with a saturated
	 * sample, one with only two lit lights (falls back) */
	struct ps_lights L = { .n = 5 };
	const double dirs[5][3] = { { 0.5, 0, 0.866 }, { -0.5, 0, 0.866 }, { 0, 0.5, 0.866 }, { 0, -0.5, 0.866 }, { 0, 0, 1 } };
	for (int k = 0; k < 5; k++) {
		memcpy(L.dir[k], dirs[k], sizeof dirs[k]);
		L.intensity[k] = 1;
	}
	struct ps_frames f;
	struct sw_err err;
	assert_int_equal(frames_begin(&f, 5, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_alloc(&f, 4, 1, &err), 0);
	double n[3] = { 0.2, -0.1, 0 };
	n[2] = sqrt(1 - n[0] * n[0] - n[1] * n[1]);
	const double alb[3] = { 0.5, 0.4, 0.3 };
	for (int x = 0; x < 4; x++)
		for (int k = 0; k < 5; k++) {
			double s = n[0] * dirs[k][0] + n[1] * dirs[k][1] + n[2] * dirs[k][2];
			for (int c = 0; c < 3; c++)
				*ps_at(&f, k, c, (size_t)x) = (uint16_t)lround(alb[c] * s * 65535.0);
		}
	for (int c = 0; c < 3; c++) {
		*ps_at(&f, 0, c, 1) = 0;          /* pixel 1: light 0 in shadow */
		*ps_at(&f, 2, c, 2) = PS_SAT16;   /* pixel 2: light 2 saturated */
		*ps_at(&f, 0, c, 3) = *ps_at(&f, 1, c, 3) = *ps_at(&f, 2, c, 3) = 0; /* pixel 3: two lights left */
	}
	struct ps_opts o = { 0.1, 0.98, 2, 0 };
	struct img nm, al, cf;
	struct ps_stats st;
	assert_int_equal(ps_solve(&f, &L, NULL, &o, &nm, &al, &cf, &st, &err), 0);
	for (int x = 0; x < 3; x++) {
		const float *p = img_f32(&nm, x, 0), *a = img_f32(&al, x, 0);
		printf("pixel %d: normal [%.5f %.5f %.5f] albedo [%.4f %.4f %.4f] confidence %.3f\n", x, p[0], p[1], p[2],
		       a[0], a[1], a[2], *img_f32(&cf, x, 0));
		for (int i = 0; i < 3; i++) {
			assert_true(fabs(p[i] - n[i]) < 1e-4);
			assert_true(fabs(a[i] - alb[i]) < 1e-4);
		}
		assert_true(*img_f32(&cf, x, 0) > 0.5f);
	}
	const float *p = img_f32(&nm, 3, 0);
	assert_true(p[0] == 0 && p[1] == 0 && p[2] == 1);
	assert_true(*img_f32(&cf, 3, 0) == 0.0f);
	assert_int_equal(st.fallback, 1);
	img_free(&nm);
	img_free(&al);
	img_free(&cf);
	frames_free(&f);
}

static double ang(const float *a, const float *b)
{
	double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
	return acos(d > 1 ? 1 : d) * 180 / M_PI;
}

static void test_flatten_tilt(void **state)
{
	(void)state;
	const int w = 384, h = 256;
	struct img weave, tilted, alb0, alb;
	struct sw_err err;
	assert_int_equal(img_alloc(&weave, w, h, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&alb0, w, h, 3, IMG_F32, &err), 0);
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			float *p = img_f32(&weave, x, y), *a = img_f32(&alb0, x, y);
			double gx = 0.35 * sin(2 * M_PI * x / 8.0), gy = 0.35 * sin(2 * M_PI * y / 8.0 + 1);
			double l = sqrt(gx * gx + gy * gy + 1);
			p[0] = (float)(gx / l);
			p[1] = (float)(gy / l);
			p[2] = (float)(1 / l);
			for (int c = 0; c < 3; c++)
				a[c] = (float)(0.4 + 0.2 * ((x / 8 + y / 8) % 2) + 0.05 * c);
		}
	assert_int_equal(img_copy(&weave, &tilted, &err), 0);
	assert_int_equal(img_copy(&alb0, &alb, &err), 0);
	/* a swatch that is not flat: rotation about y by up to 12 degrees across the frame,
	 * and light falling off by 40 % */
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			float *p = img_f32(&tilted, x, y), *a = img_f32(&alb, x, y);
			double t = 12 * M_PI / 180 * sin(M_PI * x / w - M_PI / 2) + 4 * M_PI / 180 * y / h;
			double nx = p[0] * cos(t) + p[2] * sin(t), nz = -p[0] * sin(t) + p[2] * cos(t);
			p[0] = (float)nx;
			p[2] = (float)nz;
			for (int c = 0; c < 3; c++)
				a[c] *= (float)(1.0 - 0.4 * x / w);
		}
	double before = 0, after = 0, sx0 = 0, sx1 = 0;
	size_t cnt = 0;
	double sigma = flatten_auto_sigma(w, h, flatten_weave_period(&tilted, NULL));
	printf("flatten: weave period %.2f px, sigma %.1f px\n", flatten_weave_period(&tilted, NULL), sigma);
	for (int y = 20; y < h - 20; y++)
		for (int x = 20; x < w - 20; x++)
			before += ang(img_f32(&tilted, x, y), img_f32(&weave, x, y));
	assert_int_equal(flatten_normals(&tilted, NULL, sigma, &err), 0);
	assert_int_equal(flatten_albedo(&alb, NULL, sigma, &err), 0);
	double rmin = 1e9, rmax = 0;
	for (int y = 20; y < h - 20; y++)
		for (int x = 20; x < w - 20; x++) {
			after += ang(img_f32(&tilted, x, y), img_f32(&weave, x, y));
			sx0 += fabs(img_f32(&weave, x, y)[0]);
			sx1 += fabs(img_f32(&tilted, x, y)[0]);
			double r = img_f32(&alb, x, y)[1] / img_f32(&alb0, x, y)[1];
			rmin = r < rmin ? r : rmin;
			rmax = r > rmax ? r : rmax;
			cnt++;
		}
	before /= (double)cnt;
	after /= (double)cnt;
	printf("flatten: mean error to the untilted weave %.2f deg before, %.2f deg after; weave |nx| kept %.3f of "
	       "its size; albedo falloff ratio %.3f..%.3f (was 0.6..1.0)\n", before, after, sx1 / sx0, rmin, rmax);
	assert_true(before > 5.0);
	assert_true(after < 1.0);
	assert_true(sx1 / sx0 > 0.9 && sx1 / sx0 < 1.1);
	assert_true(rmax / rmin < 1.08);
	img_free(&weave);
	img_free(&tilted);
	img_free(&alb0);
	img_free(&alb);
}

static void test_two_lights(void **state)
{
	(void)state;
	char dir[4200];
	small_scan("two", 2, 1, 0, dir, sizeof dir);
	assert_non_null(strstr(solve_fails(dir), "at least 3 lights"));
}

static void test_coplanar(void **state)
{
	(void)state;
	char dir[4200];
	small_scan("coplanar", 4, 1, 0, dir, sizeof dir);
	struct scan s;
	struct sw_err err;
	assert_int_equal(scan_load(dir, &s, 0, &err), 0);
	/* four lights in the x-z plane: no information about y */
	for (int k = 0; k < 4; k++) {
		double a = (30 + 40 * k) * M_PI / 180;
		s.lights[k][0] = cos(a);
		s.lights[k][1] = 0;
		s.lights[k][2] = sin(a);
	}
	s.has_lights = 1;
	assert_int_equal(scan_save(&s, &err), 0);
	scan_free(&s);
	assert_non_null(strstr(solve_fails(dir), "coplanar"));
}

static void rewrite_frame(const char *dir, const char *file, int w, int h, int fill)
{
	struct img im;
	struct sw_err err;
	assert_int_equal(img_alloc(&im, w, h, 3, IMG_U16, &err), 0);
	if (fill)
		for (size_t i = 0; i < (size_t)w * (size_t)h * 3; i++)
			((uint16_t *)im.data)[i] = (uint16_t)fill;
	char path[4400];
	snprintf(path, sizeof path, "%s/%s", dir, file);
	assert_int_equal(img_write_png(path, &im, 1, &err), 0);
	img_free(&im);
}

static void test_black_frames(void **state)
{
	(void)state;
	char dir[4200];
	small_scan("black", 4, 1, 0, dir, sizeof dir);
	for (int k = 0; k < 4; k++) {
		char f[64];
		snprintf(f, sizeof f, "frames/light-%d.png", k);
		rewrite_frame(dir, f, 256, 160, 0);
	}
	rewrite_frame(dir, "frames/dark.png", 256, 160, 0);
	const char *m = solve_fails(dir);
	assert_non_null(strstr(m, "black"));
	assert_non_null(strstr(m, "light-0.png"));
}

static void test_sizes(void **state)
{
	(void)state;
	char dir[4200];
	small_scan("sizes", 4, 1, 0, dir, sizeof dir);
	rewrite_frame(dir, "frames/light-2.png", 200, 160, 1000);
	const char *m = solve_fails(dir);
	assert_non_null(strstr(m, "light-2.png"));
	assert_non_null(strstr(m, "one size"));
}

static void test_no_sphere(void **state)
{
	(void)state;
	char dir[4200], out[4300];
	small_scan("nosphere", 4, 0, 1, dir, sizeof dir);
	snprintf(out, sizeof out, "%s/calib.json", dir);
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(calibrate_scan(dir, out, NULL, &err), -1);
	printf("no sphere: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "no sphere found"));
	assert_non_null(strstr(solve_fails(dir), "no sphere found"));
}

/* frame dst := max(dst, src) or, with copy_region, dst's sphere box := src's */
static void combine(const char *dir, const char *dst, const char *src, const double *box)
{
	char p1[4400], p2[4400];
	snprintf(p1, sizeof p1, "%s/%s", dir, dst);
	snprintf(p2, sizeof p2, "%s/%s", dir, src);
	struct img a, b;
	struct sw_err err;
	assert_int_equal(img_load(p1, &a, NULL, &err), 0);
	assert_int_equal(img_load(p2, &b, NULL, &err), 0);
	uint16_t *da = a.data, *db = b.data;
	for (int y = 0; y < a.h; y++)
		for (int x = 0; x < a.w; x++)
			for (int c = 0; c < 3; c++) {
				size_t i = ((size_t)y * (size_t)a.w + (size_t)x) * 3 + (size_t)c;
				if (box) {
					if (hypot(x - box[0], y - box[1]) <= box[2] + 2)
						da[i] = db[i];
				} else if (db[i] > da[i]) {
					da[i] = db[i];
				}
			}
	assert_int_equal(img_write_png(p1, &a, 1, &err), 0);
	img_free(&a);
	img_free(&b);
}

static void test_highlights(void **state)
{
	(void)state;
	char dir[4200], out[4300];
	struct sw_err err = { { 0 }, 0 };
	small_scan("twohl", 5, 1, 0, dir, sizeof dir);
	snprintf(out, sizeof out, "%s/calib.json", dir);
	combine(dir, "frames/light-1.png", "frames/light-3.png", NULL);
	assert_int_equal(calibrate_scan(dir, out, NULL, &err), -1);
	printf("two highlights: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "light 1: two highlights"));

	small_scan("nohl", 5, 1, 0, dir, sizeof dir);
	struct scan s;
	assert_int_equal(scan_load(dir, &s, 0, &err), 0);
	double box[3] = { s.sphere_center[0], s.sphere_center[1], s.sphere_radius };
	scan_free(&s);
	combine(dir, "frames/light-2.png", "frames/dark.png", box);
	assert_int_equal(calibrate_scan(dir, out, NULL, &err), -1);
	printf("no highlight: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "light 2: no highlight"));
}

int main(void)
{
	const char *t = getenv("SWATCH_TMP");
	snprintf(tmp, sizeof tmp, "%s/test_solve_errors", t ? t : "/tmp");
	struct sw_err err;
	if (sw_mkdir_p(tmp, 0755, &err)) {
		fprintf(stderr, "%s\n", err.msg);
		return 1;
	}
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_exact_pixels),
		cmocka_unit_test(test_flatten_tilt),
		cmocka_unit_test(test_two_lights),
		cmocka_unit_test(test_coplanar),
		cmocka_unit_test(test_black_frames),
		cmocka_unit_test(test_sizes),
		cmocka_unit_test(test_no_sphere),
		cmocka_unit_test(test_highlights),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
