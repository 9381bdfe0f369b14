/* test_solve.c: the solver on synthetic scans with truth (swatch synth): light calibration
 * from the sphere (beside the swatch, and in a corner under perspective against the
 * orthographic guess), normals against the truth (16-bit linear and 8-bit sRGB JPEG, many
 * lights through the lazy subset cache), and the pipeline's contract (material.json, maps,
 * no NaN, cancel). Prints every figure. */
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
#include "maps/material.h"
#include "pipeline/pipeline.h"
#include "scan/scan.h"
#include "solve/calib.h"
#include "solve/frames.h"
#include "synth/synth.h"
#include "testutil.h"

static char tmp[4096];

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* Tests run at 576 x 384 (the demo's 768 x 512 takes twice as long). */
static void make_scan(const char *name, const struct synth_opts *opts, char *dir, size_t size)
{
	struct synth_opts o = *opts;
	if (o.w == 768 && o.h == 512) {
		o.w = 576;
		o.h = 384;
	}
	snprintf(dir, size, "%s/%s", tmp, name);
	struct sw_err err = { { 0 }, 0 };
	int rc = synth_scan(dir, &o, &err);
	if (rc)
		fprintf(stderr, "synth %s: %s\n", name, err.msg);
	assert_int_equal(rc, 0);
}

/* Mean and worst angle between calibrated and true directions (at the sphere). */
static void light_errors(const char *scandir, const struct calib *c, const char *label, double *mean,
			 double *worst)
{
	char path[4300];
	snprintf(path, sizeof path, "%s/truth/lights.json", scandir);
	json_t *t;
	struct sw_err err;
	assert_int_equal(sw_json_load(path, &t, &err), 0);
	json_t *ls = json_object_get(t, "lights");
	assert_int_equal((int)json_array_size(ls), c->n);
	*mean = 0;
	*worst = 0;
	for (int k = 0; k < c->n; k++) {
		double d[3];
		assert_int_equal(sw_json_numbers(json_object_get(json_array_get(ls, (size_t)k), "direction_at_sphere"), d, 3), 0);
		double e = tu_angle_deg(d, c->lights[k].dir);
		printf("%s light %d: error %.2f deg\n", label, k, e);
		*mean += e / c->n;
		*worst = e > *worst ? e : *worst;
	}
	printf("%s: light direction error mean %.2f deg, worst %.2f deg\n", label, *mean, *worst);
	json_decref(t);
}

/* Normal error stats of a material folder against its scan's truth, inside the swatch
 * (mask), a margin in from its edge, and where the truth alpha is 1. */
static void normal_errors(const char *matdir, const char *scandir, const char *label, double *mean,
			  double *median)
{
	char path[4300];
	struct img n, t, m, a = { 0 };
	struct sw_err err;
	snprintf(path, sizeof path, "%s/normal.exr", matdir);
	assert_int_equal(img_load(path, &n, NULL, &err), 0);
	snprintf(path, sizeof path, "%s/truth/normal.exr", scandir);
	assert_int_equal(img_load(path, &t, NULL, &err), 0);
	snprintf(path, sizeof path, "%s/swatch-mask.png", scandir);
	assert_int_equal(img_load(path, &m, NULL, &err), 0);
	snprintf(path, sizeof path, "%s/truth/alpha.exr", scandir);
	if (sw_exists(path))
		assert_int_equal(img_load(path, &a, NULL, &err), 0);
	double *v = malloc(sizeof(double) * (size_t)n.w * (size_t)n.h);
	size_t cnt = 0;
	double sum = 0;
	int nan = 0;
	const int mar = 12;
	const uint8_t *mk = m.data;
	for (int y = 0; y < n.h; y++)
		for (int x = 0; x < n.w; x++) {
			const float *p = img_f32(&n, x, y);
			nan += !isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]);
			if (x < mar || y < mar || x >= n.w - mar || y >= n.h - mar)
				continue;
			if (mk[(size_t)(y - mar) * (size_t)m.w + (size_t)x] < 128 || mk[(size_t)(y + mar) * (size_t)m.w + (size_t)x] < 128 ||
			    mk[(size_t)y * (size_t)m.w + (size_t)(x - mar)] < 128 || mk[(size_t)y * (size_t)m.w + (size_t)(x + mar)] < 128)
				continue;
			if (a.data && img_f32(&a, x, y)[0] < 0.999f)
				continue;
			const float *q = img_f32(&t, x, y);
			double d1[3] = { p[0], p[1], p[2] }, d2[3] = { q[0], q[1], q[2] };
			v[cnt] = tu_angle_deg(d1, d2);
			sum += v[cnt++];
		}
	assert_int_equal(nan, 0);
	assert_true(cnt > 1000);
	qsort(v, cnt, sizeof *v, cmp_double);
	*mean = sum / (double)cnt;
	*median = v[cnt / 2];
	printf("%s: normals vs truth over %zu pixels: mean %.2f deg, median %.2f deg, 90th percentile %.2f deg\n",
	       label, cnt, *mean, *median, v[cnt * 9 / 10]);
	free(v);
	img_free(&n);
	img_free(&t);
	img_free(&m);
	img_free(&a);
}

static void solve_into(const char *scandir, const char *out, int flatten, json_t **mj)
{
	struct solve_opts o;
	solve_opts_default(&o);
	o.outdir = out;
	o.flatten = flatten;
	o.flatten_albedo = flatten;
	o.preview = 0;
	o.formats = EXPORT_PNG | EXPORT_EXR; /* the normals read back as half floats (normal_errors) */
	struct solve_result res;
	struct sw_err err = { { 0 }, 0 };
	int rc = solve_scan(scandir, &o, &res, &err);
	if (rc)
		fprintf(stderr, "solve %s: %s\n", scandir, err.msg);
	assert_int_equal(rc, 0);
	json_t *t = json_object_get(res.material, "timings");
	printf("%s: lights from %s; timings load %.3f calibrate %.3f solve %.3f flatten %.3f total %.3f s\n", scandir,
	       json_string_value(json_object_get(res.material, "lights_from")),
	       json_number_value(json_object_get(t, "load")), json_number_value(json_object_get(t, "calibrate")),
	       json_number_value(json_object_get(t, "solve")), json_number_value(json_object_get(t, "flatten")),
	       json_number_value(json_object_get(t, "total")));
	if (mj)
		*mj = json_incref(res.material);
	solve_result_free(&res);
}

/* Calibrates a scan's frames with the sphere found (or hinted); focal < 0 keeps the scan's. */
static void calibrate_frames(const char *scandir, double focal, struct calib *c)
{
	struct scan s;
	struct ps_frames f;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(scan_load(scandir, &s, 0, &err), 0);
	assert_int_equal(frames_load(&s, 0.98, &f, &err), 0);
	memset(c, 0, sizeof *c);
	double fp = focal < 0 ? s.focal_px : focal;
	int rc = calib_find_sphere(&f, &s, NULL, fp, c, &err);
	if (!rc)
		rc = calib_lights(&f, fp, c, &err);
	if (rc)
		fprintf(stderr, "calibrate %s: %s\n", scandir, err.msg);
	assert_int_equal(rc, 0);
	frames_free(&f);
	scan_free(&s);
}

static void test_plain_beside(void **state)
{
	(void)state;
	struct synth_opts o;
	synth_opts_default(&o);
	char dir[4200], out[4300];
	make_scan("plain", &o, dir, sizeof dir);
	struct calib c;
	calibrate_frames(dir, -1, &c);
	printf("plain: sphere found at (%.2f, %.2f) r %.2f\n", c.center[0], c.center[1], c.radius);
	double lm, lw;
	light_errors(dir, &c, "plain (sphere beside, found, perspective)", &lm, &lw);
	assert_true(lm < 2.0);
	assert_true(lw < 3.5);
	snprintf(out, sizeof out, "%s/material", dir);
	json_t *mj;
	solve_into(dir, out, 1, &mj);
	assert_string_equal(json_string_value(json_object_get(mj, "lights_from")), "sphere");
	assert_string_equal(json_string_value(json_object_get(mj, "projection")), "perspective");
	const char *stages[] = { "load", "calibrate", "solve", "flatten", "finish", "export", "total" };
	for (size_t i = 0; i < sizeof stages / sizeof *stages; i++)
		assert_true(json_is_number(json_object_get(json_object_get(mj, "timings"), stages[i])));
	json_decref(mj);
	const char *files[] = { "albedo.png", "albedo.exr", "normal.png", "normal.exr", "confidence.png", "material.json" };
	for (size_t i = 0; i < sizeof files / sizeof *files; i++) {
		char p[4400];
		snprintf(p, sizeof p, "%s/%s", out, files[i]);
		assert_true(sw_exists(p));
	}
	double mean, med;
	normal_errors(out, dir, "plain flattened", &mean, &med);
	assert_true(med < 3.0);
	assert_true(mean < 3.5);
	/* the finite-distance lights are modelled as points (light_model "point"): without the
	 * low-frequency removal the normals are as right (they were over 2 deg worse when the
	 * lights were taken as distant) */
	snprintf(out, sizeof out, "%s/material-raw", dir);
	solve_into(dir, out, 0, &mj);
	assert_string_equal(json_string_value(json_object_get(mj, "light_model")), "point");
	json_decref(mj);
	double mean0, med0;
	normal_errors(out, dir, "plain not flattened", &mean0, &med0);
	assert_true(med0 < med + 0.3);
	assert_true(mean0 < 1.5);
}

static void test_corner_perspective(void **state)
{
	(void)state;
	struct synth_opts o;
	synth_opts_default(&o);
	o.sphere_corner = 1;
	o.seed = 7;
	char dir[4200], out[4300];
	make_scan("corner", &o, dir, sizeof dir);
	struct calib c, co;
	calibrate_frames(dir, -1, &c);
	double pm, pw, om, ow;
	light_errors(dir, &c, "corner, perspective", &pm, &pw);
	/* the same sphere circle, under the orthographic guess */
	co = c;
	co.perspective = 0;
	co.focal_px = 0;
	for (int k = 0; k < co.n; k++)
		calib_reflect(&co, co.lights[k].highlight[0], co.lights[k].highlight[1], co.lights[k].dir);
	light_errors(dir, &co, "corner, orthographic guess", &om, &ow);
	assert_true(pm < 2.0);
	assert_true(pw < 3.5);
	assert_true(om > 8.0); /* what the perspective model is for */
	snprintf(out, sizeof out, "%s/material", dir);
	solve_into(dir, out, 1, NULL);
	double mean, med;
	normal_errors(out, dir, "corner flattened", &mean, &med);
	assert_true(med < 3.0);
	assert_true(mean < 3.5);
}

static void test_jpeg_twill(void **state)
{
	(void)state;
	struct synth_opts o;
	synth_opts_default(&o);
	o.weave = WEAVE_TWILL;
	o.jpeg = 1;
	o.plaid = 1;
	o.twill_angle = 60;
	o.seed = 3;
	char dir[4200], out[4300];
	make_scan("twill-jpeg", &o, dir, sizeof dir);
	struct scan s;
	struct sw_err err;
	assert_int_equal(scan_load(dir, &s, 0, &err), 0);
	assert_int_equal(s.srgb, 1);
	scan_free(&s);
	snprintf(out, sizeof out, "%s/material", dir);
	solve_into(dir, out, 1, NULL);
	double mean, med;
	normal_errors(out, dir, "twill plaid, 8-bit sRGB JPEG", &mean, &med);
	assert_true(med < 3.5);
	assert_true(mean < 4.0);
}

static void test_many_lights_hint(void **state)
{
	(void)state;
	struct synth_opts o;
	synth_opts_default(&o);
	o.w = 384;
	o.h = 256;
	o.lights = 14; /* beyond the tabulated subsets: the lazy per-thread cache */
	o.sphere_hint = 1;
	o.weave = WEAVE_BURLAP;
	char dir[4200], out[4300];
	make_scan("burlap14", &o, dir, sizeof dir);
	snprintf(out, sizeof out, "%s/material", dir);
	json_t *mj;
	solve_into(dir, out, 1, &mj);
	json_t *sp = json_object_get(mj, "sphere");
	assert_string_equal(json_string_value(json_object_get(sp, "from")), "scan.json");
	json_t *r = json_object_get(mj, "residual");
	printf("burlap, 14 lights: mean lights used %.2f, residual median %.4f\n",
	       json_number_value(json_object_get(r, "mean_lights_used")),
	       json_number_value(json_object_get(r, "relative_rms_median")));
	json_decref(mj);
	double mean, med;
	normal_errors(out, dir, "burlap, 14 lights, sphere hint", &mean, &med);
	assert_true(med < 3.0);
}

static void test_flatfield(void **state)
{
	(void)state;
	struct synth_opts o;
	synth_opts_default(&o);
	o.seed = 11;
	char dir[4200], white[4200], out[4300];
	make_scan("ff-scan", &o, dir, sizeof dir);
	o.white_card = 1;
	make_scan("ff-white", &o, white, sizeof white);
	struct scan s;
	struct sw_err err;
	assert_int_equal(scan_load(dir, &s, 0, &err), 0);
	snprintf(s.flatfield, sizeof s.flatfield, "../ff-white");
	assert_int_equal(scan_save(&s, &err), 0);
	scan_free(&s);
	/* no flattening: the per-light gain maps alone take out the falloff of the near lights */
	snprintf(out, sizeof out, "%s/material-raw", dir);
	json_t *mj;
	solve_into(dir, out, 0, &mj);
	json_t *ii = json_object_get(json_object_get(mj, "inputs"), "flatfield_intensities");
	assert_int_equal((int)json_array_size(ii), o.lights);
	json_decref(mj);
	double mean, med;
	normal_errors(out, dir, "flat field from a white card, not flattened", &mean, &med);
	assert_true(med < 3.0);
}

static int cancel_now = 1;

static void test_cancel(void **state)
{
	(void)state;
	struct solve_opts o;
	solve_opts_default(&o);
	o.cancel = &cancel_now;
	char dir[4200];
	snprintf(dir, sizeof dir, "%s/plain", tmp);
	struct solve_result res;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(solve_scan(dir, &o, &res, &err), -1);
	assert_string_equal(err.msg, "cancelled");
}

int main(void)
{
	const char *t = getenv("SWATCH_TMP");
	snprintf(tmp, sizeof tmp, "%s/test_solve", t ? t : "/tmp");
	struct sw_err err;
	if (sw_mkdir_p(tmp, 0755, &err)) {
		fprintf(stderr, "%s\n", err.msg);
		return 1;
	}
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_plain_beside),
		cmocka_unit_test(test_corner_perspective),
		cmocka_unit_test(test_jpeg_twill),
		cmocka_unit_test(test_many_lights_hint),
		cmocka_unit_test(test_flatfield),
		cmocka_unit_test(test_cancel),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
