/* test_twobead.c: lamps where the rays from two chrome beads meet (solve/twobead.h), on
 * geometry the code did not shape: two skew lines whose closest points are known by
 * construction; rays aimed at a known lamp and pushed apart across their plane by a known
 * amount; near parallel rays and rays that meet behind a bead refused with a reason; and a
 * whole rig made here from the law of reflection alone: a camera, two mirror spheres and six
 * lamps, each highlight found as the point whose normal halves the angle between the camera
 * and the lamp (a fixed-point iteration, not calib.c's ray-sphere step), projected into a
 * pixel, each sphere's image circle from its tangent rays; calib_bead and tb_place then put
 * every lamp back within a hundredth of a millimetre. Against the world: on the Blender
 * Cycles scene with two beads (tests/scenes/two-beads, docs/ACCURACY.md) `swatch calibrate`
 * finds both beads and places every lamp within the 2 cm of the renderer's, its
 * direction at the swatch centre within 1.5 degrees; with one light's highlight painted off
 * the second bead it says so and places the lamps from one bead. */
#include <limits.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <cmocka.h>

#include "base/json.h"
#include "img/img.h"
#include "pipeline/pipeline.h"
#include "solve/calib.h"
#include "solve/twobead.h"
#include "testutil.h"

static char scenes[4096];

static void unit(double v[3])
{
	double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
	for (int i = 0; i < 3; i++)
		v[i] /= l;
}

static void skew_lines(void **state)
{
	(void)state;
	/* the x axis, and a line along y 30 mm above it through (5, 0, 30): closest at (5, 0, 0)
	 * and (5, 0, 30), 30 apart at right angles */
	double o1[3] = { -100, 0, 0 }, d1[3] = { 1, 0, 0 }, o2[3] = { 5, -80, 30 }, d2[3] = { 0, 1, 0 };
	struct tb_meet m;
	char why[160];
	assert_int_equal(tb_meet(o1, d1, o2, d2, &m, why, sizeof why), 0);
	assert_true(fabs(m.point[0] - 5) < 1e-9 && fabs(m.point[1]) < 1e-9 && fabs(m.point[2] - 15) < 1e-9);
	assert_true(fabs(m.t1 - 105) < 1e-9 && fabs(m.t2 - 80) < 1e-9);
	assert_true(fabs(m.gap - 30) < 1e-9);
	assert_true(fabs(m.angle_deg - 90) < 1e-9);
	assert_true(fabs(m.sigma - 30) < 1e-9);
}

static void aimed_rays(void **state)
{
	(void)state;
	/* two rays from 40 mm apart at a lamp 120 mm up, each moved 0.5 mm along the normal of
	 * their plane, opposite ways: they meet at the lamp, 1 mm apart */
	double L[3] = { 10, 20, 120 }, o1[3] = { 0, -20, 0 }, o2[3] = { 0, 20, 0 }, d1[3], d2[3], nrm[3];
	for (int i = 0; i < 3; i++) {
		d1[i] = L[i] - o1[i];
		d2[i] = L[i] - o2[i];
	}
	unit(d1);
	unit(d2);
	nrm[0] = d1[1] * d2[2] - d1[2] * d2[1];
	nrm[1] = d1[2] * d2[0] - d1[0] * d2[2];
	nrm[2] = d1[0] * d2[1] - d1[1] * d2[0];
	unit(nrm);
	for (int i = 0; i < 3; i++) {
		o1[i] += 0.5 * nrm[i];
		o2[i] -= 0.5 * nrm[i];
	}
	struct tb_meet m;
	char why[160];
	assert_int_equal(tb_meet(o1, d1, o2, d2, &m, why, sizeof why), 0);
	for (int i = 0; i < 3; i++)
		assert_true(fabs(m.point[i] - L[i]) < 1e-9);
	assert_true(fabs(m.gap - 1.0) < 1e-9);
	double want = acos(d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]) * 180 / M_PI;
	assert_true(fabs(m.angle_deg - want) < 1e-9 && want > 15 && want < 20);
}

static void refused(void **state)
{
	(void)state;
	struct tb_meet m;
	char why[160];
	/* 1 degree apart: near parallel */
	double o1[3] = { 0, 0, 0 }, d1[3] = { 0, 0, 1 }, o2[3] = { 10, 0, 0 };
	double d2[3] = { -sin(M_PI / 180), 0, cos(M_PI / 180) };
	assert_int_equal(tb_meet(o1, d1, o2, d2, &m, why, sizeof why), 1);
	assert_non_null(strstr(why, "near parallel"));
	/* diverging: their closest approach lies behind both */
	double d3[3] = { sin(0.3), 0, cos(0.3) };
	assert_int_equal(tb_meet(o1, d1, o2, d3, &m, why, sizeof why), 1);
	assert_non_null(strstr(why, "behind"));
}

/* ---- a rig from the law of reflection ---- */

#define W 800
#define F 1600.0

static void project(const double P[3], double *u, double *v)
{
	*u = (W - 1) * 0.5 + F * P[0] / -P[2];
	*v = (W - 1) * 0.5 - F * P[1] / -P[2];
}

/* The sphere's image circle from its two tangent rays in the plane of the optical axis. */
static void image_circle(const double C[3], double R, double *cu, double *cv, double *r)
{
	double dist = sqrt(C[0] * C[0] + C[1] * C[1] + C[2] * C[2]), a[3] = { C[0] / dist, C[1] / dist, C[2] / dist };
	double z[3] = { 0, 0, -1 }, az = a[2] * -1.0, p[3];
	for (int i = 0; i < 3; i++)
		p[i] = z[i] - az * a[i];
	unit(p);
	double beta = asin(R / dist), e1[3], e2[3], u1, v1, u2, v2;
	for (int i = 0; i < 3; i++) {
		e1[i] = cos(beta) * a[i] + sin(beta) * p[i];
		e2[i] = cos(beta) * a[i] - sin(beta) * p[i];
	}
	project(e1, &u1, &v1);
	project(e2, &u2, &v2);
	*cu = 0.5 * (u1 + u2);
	*cv = 0.5 * (v1 + v2);
	*r = 0.5 * hypot(u1 - u2, v1 - v2);
}

/* The highlight of lamp L on the mirror sphere (C, R) seen from the origin: the normal n
 * halving the directions to the camera and to the lamp from P = C + R n. */
static void highlight(const double C[3], double R, const double L[3], double *u, double *v)
{
	double n[3] = { 0, 0, 1 }, P[3];
	for (int it = 0; it < 200; it++) {
		double a[3], b[3];
		for (int i = 0; i < 3; i++) {
			P[i] = C[i] + R * n[i];
			a[i] = -P[i];
			b[i] = L[i] - P[i];
		}
		unit(a);
		unit(b);
		for (int i = 0; i < 3; i++)
			n[i] = a[i] + b[i];
		unit(n);
	}
	for (int i = 0; i < 3; i++)
		P[i] = C[i] + R * n[i];
	project(P, u, v);
}

static void bead_of(struct calib *c, const double C[3], double R, const double (*lamps)[3], int n)
{
	memset(c, 0, sizeof *c);
	c->n = n;
	c->w = c->h = W;
	c->focal_px = F;
	c->perspective = 1;
	image_circle(C, R, &c->center[0], &c->center[1], &c->radius);
	for (int k = 0; k < n; k++)
		highlight(C, R, lamps[k], &c->lights[k].highlight[0], &c->lights[k].highlight[1]);
}

static void rig(void **state)
{
	(void)state;
	/* the camera 300 mm over the table, beads of 10 mm at (30, +-25), six lamps 90-160 mm
	 * from the swatch centre at unequal heights */
	const double table = -300, R = 5;
	double C1[3] = { 30, 25, table + R }, C2[3] = { 30, -25, table + R };
	double lamps[6][3];
	for (int k = 0; k < 6; k++) {
		double az = 2 * M_PI * k / 6 + 0.3, el = (k % 2 ? 55.0 : 38.0) * M_PI / 180, d = 90 + 14 * k;
		lamps[k][0] = d * cos(el) * cos(az);
		lamps[k][1] = d * cos(el) * sin(az);
		lamps[k][2] = table + d * sin(el);
	}
	struct calib c1, c2;
	struct sw_err err = { { 0 }, 0 };
	bead_of(&c1, C1, R, (const double(*)[3])lamps, 6);
	bead_of(&c2, C2, R, (const double(*)[3])lamps, 6);
	assert_int_equal(calib_bead(&c1, 2 * R, 0, &err), 0);
	assert_int_equal(calib_bead(&c2, 2 * R, 0, &err), 0);
	for (int i = 0; i < 3; i++)
		assert_true(fabs(c1.bead_center_mm[i] - C1[i]) < 1e-3 && fabs(c2.bead_center_mm[i] - C2[i]) < 1e-3);
	char note[240];
	assert_int_equal(tb_place(&c1, &c2, note, sizeof note), 0);
	assert_int_equal(c1.beads, 2);
	for (int k = 0; k < 6; k++) {
		const struct calib_light *L = &c1.lights[k];
		double e = sqrt(pow(L->position[0] - lamps[k][0], 2) + pow(L->position[1] - lamps[k][1], 2) +
				pow(L->position[2] - lamps[k][2], 2));
		printf("light %d: %.4f mm off, gap %.4f mm, %.1f deg between the rays\n", k, e, L->ray_gap_mm,
		       L->ray_angle_deg);
		assert_true(e < 0.01);
		assert_true(L->ray_gap_mm < 0.01);
		assert_true(L->ray_angle_deg > 5);
		/* bead 1's ray now runs through the lamp */
		double v[3] = { L->position[0] - L->ray_origin[0], L->position[1] - L->ray_origin[1],
				L->position[2] - L->ray_origin[2] };
		unit(v);
		assert_true(fabs(v[0] * L->ray_dir[0] + v[1] * L->ray_dir[1] + v[2] * L->ray_dir[2] - 1) < 1e-12);
	}
	/* the second bead's highlight of light 2 misplaced by 3 px: its rays miss each other and
	 * the lamps are not placed from two beads */
	bead_of(&c1, C1, R, (const double(*)[3])lamps, 6);
	assert_int_equal(calib_bead(&c1, 2 * R, 0, &err), 0);
	c2.lights[2].highlight[0] += 3;
	c2.lights[2].highlight[1] += 3;
	assert_int_equal(calib_bead(&c2, 2 * R, 0, &err), 0);
	assert_int_equal(tb_place(&c1, &c2, note, sizeof note), 1);
	printf("misplaced highlight: %s\n", note);
	assert_non_null(strstr(note, "light 2"));
	assert_int_equal(c1.beads, 0);
}

/* ---- the rendered scene ---- */

/* Calibrates scan dir into a scratch calib.json; returns it (the caller decrefs). */
static json_t *calibrate(const char *dir, const char *tag)
{
	char out[4400];
	snprintf(out, sizeof out, "%s/calib.json", tu_tmpdir(tag));
	struct solve_opts o;
	solve_opts_default(&o);
	struct sw_err err = { { 0 }, 0 };
	json_t *j = NULL;
	int rc = calibrate_scan_opts(dir, out, &o, &j, &err);
	if (rc)
		fprintf(stderr, "%s: %s\n", dir, err.msg);
	assert_int_equal(rc, 0);
	return j;
}

static void scene(void **state)
{
	(void)state;
	char dir[4200], tpath[4300];
	snprintf(dir, sizeof dir, "%s/two-beads", scenes);
	snprintf(tpath, sizeof tpath, "%s/truth/truth.json", dir);
	struct sw_err err = { { 0 }, 0 };
	json_t *truth = NULL;
	assert_int_equal(sw_json_load(tpath, &truth, &err), 0);
	json_t *j = calibrate(dir, "twobead-scene");
	assert_string_equal(json_string_value(json_object_get(j, "position_from")), "two-beads");
	assert_non_null(json_object_get(j, "bead_2"));
	const json_t *tl = json_object_get(truth, "lights"), *ls = json_object_get(j, "lights");
	assert_int_equal(json_array_size(ls), json_array_size(tl));
	double worst = 0, worst_ang = 0;
	for (size_t k = 0; k < json_array_size(ls); k++) {
		double P[3], T[3], d[3], td[3];
		const json_t *l = json_array_get(ls, k), *t = json_array_get(tl, k);
		assert_int_equal(sw_json_numbers(json_object_get(l, "position"), P, 3), 0);
		assert_int_equal(sw_json_numbers(json_object_get(t, "position_mm"), T, 3), 0);
		assert_int_equal(sw_json_numbers(json_object_get(l, "direction"), d, 3), 0);
		assert_int_equal(sw_json_numbers(json_object_get(t, "direction"), td, 3), 0);
		const json_t *tb = json_object_get(l, "two_beads");
		assert_non_null(tb);
		double e = sqrt(pow(P[0] - T[0], 2) + pow(P[1] - T[1], 2) + pow(P[2] - T[2], 2));
		double a = tu_angle_deg(d, td);
		printf("light %zu: %.1f mm off (sigma %.1f; gap %.2f mm, %.1f deg between the rays), %.2f deg at the "
		       "centre\n", k, e, json_number_value(json_object_get(l, "position_sigma_mm")),
		       json_number_value(json_object_get(tb, "gap_mm")), json_number_value(json_object_get(tb, "angle_deg")), a);
		worst = fmax(worst, e);
		worst_ang = fmax(worst_ang, a);
	}
	assert_true(worst < 20.0);
	assert_true(worst_ang < 1.5);
	json_decref(j);
	json_decref(truth);
}

/* The scene with light 3's highlight on the second bead painted out (its frame black over
 * that bead): the second bead cannot place the lamps, the first does, and calib.json says
 * why. */
static void scene_missing_highlight(void **state)
{
	(void)state;
	char abs[PATH_MAX], src[4200], dir[4300], from[4500], path[4500];
	assert_non_null(realpath(scenes, abs));
	snprintf(src, sizeof src, "%s/two-beads", abs);
	snprintf(dir, sizeof dir, "%s/scan", tu_tmpdir("twobead-missing"));
	assert_int_equal(mkdir(dir, 0755), 0);
	snprintf(path, sizeof path, "%s/frames", dir);
	assert_int_equal(mkdir(path, 0755), 0);
	const char *links[] = { "truth", "swatch-mask.png", "scan.json", "frames/light-0.png", "frames/light-1.png",
				"frames/light-2.png", "frames/light-4.png", "frames/light-5.png" };
	for (size_t i = 0; i < sizeof links / sizeof *links; i++) {
		snprintf(from, sizeof from, "%s/%s", src, links[i]);
		snprintf(path, sizeof path, "%s/%s", dir, links[i]);
		assert_int_equal(symlink(from, path), 0);
	}
	char tpath[4400];
	snprintf(tpath, sizeof tpath, "%s/truth/truth.json", src);
	struct sw_err err = { { 0 }, 0 };
	json_t *truth = NULL;
	assert_int_equal(sw_json_load(tpath, &truth, &err), 0);
	double bc[2];
	const json_t *b2 = json_array_get(json_object_get(truth, "beads"), 1);
	assert_int_equal(sw_json_numbers(json_object_get(b2, "center"), bc, 2), 0);
	double br = json_number_value(json_object_get(b2, "radius"));
	struct img im;
	snprintf(from, sizeof from, "%s/frames/light-3.png", src);
	assert_int_equal(img_load(from, &im, NULL, &err), 0);
	assert_int_equal(im.type, IMG_U16);
	uint16_t *px = im.data;
	for (int y = 0; y < im.h; y++)
		for (int x = 0; x < im.w; x++)
			if (hypot(x - bc[0], y - bc[1]) < br + 2)
				for (int c = 0; c < im.c; c++)
					px[((size_t)y * (size_t)im.w + (size_t)x) * (size_t)im.c + (size_t)c] = 0;
	snprintf(path, sizeof path, "%s/frames/light-3.png", dir);
	assert_int_equal(img_write_png(path, &im, 1, &err), 0);
	img_free(&im);
	json_t *j = calibrate(dir, "twobead-missing-out");
	const char *pf = json_string_value(json_object_get(j, "position_from"));
	const char *note = json_string_value(json_object_get(j, "beads_note"));
	printf("position_from %s; beads_note: %s\n", pf ? pf : "(none)", note ? note : "(none)");
	assert_non_null(note);
	assert_non_null(strstr(note, "light 3"));
	assert_null(json_object_get(j, "bead_2"));
	assert_true(pf && strcmp(pf, "two-beads") != 0);
	json_decref(j);
	json_decref(truth);
}

int main(void)
{
	const char *src = getenv("SWATCH_SRC");
	snprintf(scenes, sizeof scenes, "%s/tests/scenes", src ? src : ".");
	const struct CMUnitTest t[] = {
		cmocka_unit_test(skew_lines),
		cmocka_unit_test(aimed_rays),
		cmocka_unit_test(refused),
		cmocka_unit_test(rig),
		cmocka_unit_test(scene),
		cmocka_unit_test(scene_missing_highlight),
	};
	return cmocka_run_group_tests(t, NULL, NULL);
}
