/* test_nearlight.c: lights as points (solve/nearlight.h). Against the world: on the committed
 * Blender Cycles renders (tests/scenes/, docs/ACCURACY.md) `swatch calibrate`'s lamps, found
 * from one bead with no distance given, lie within 2 cm of the renderer's, their directions at
 * the swatch centre within a degree or so and their irradiance there within 3%. Against our own
 * model (said so where it is): a near-lit bumpy plane solved with the per-pixel light vectors
 * and falloff recovers its normals where the distant-light solve is degrees off; a white card
 * with the bead's shadow on it still gives the lamps' smooth remainder; calib.json's point
 * lights read back, and malformed ones are errors naming the key. Without the white card,
 * nonflat-unequal's fold (a swatch that is not flat) gives the powers and distances from its
 * normals (semi-calibrated, solve/semical.h): irradiance within 3% where the flat fit is 5.9%
 * off; on our own model a bumpy plane gives them back exactly, a flat one under far lamps
 * cannot. */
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
#include "pipeline/pipeline.h"
#include "solve/calib.h"
#include "solve/frames.h"
#include "solve/nearlight.h"
#include "solve/photometric.h"
#include "solve/semical.h"
#include "testutil.h"

static char scenes[4096];

/* What a scene's lamps must meet: the worst position (mm), the directions' mean and worst
 * (degrees) and the worst irradiance (relative). */
struct lamp_bounds {
	double pos_worst, ang_mean, ang_worst, irr_worst;
};

/* the woven and flat scenes' (nonflat-unequal's fold lifts its centre 3 mm over the plane) */
static const struct lamp_bounds solid_bounds = { 20.0, 1.2, 1.6, 0.03 };

/* Calibrates scene `name` (light_distance_mm: 0 found) into a scratch calib.json and holds
 * its lamps against truth.json's; returns the calibration. */
static void scene_lamps_b(const char *dir, const char *name, double distance_mm, const char *want_from,
			  const char *want_power_from, const struct lamp_bounds *b, struct calib *out_c)
{
	char tpath[4300], out[4300];
	snprintf(tpath, sizeof tpath, "%s/truth/truth.json", dir);
	snprintf(out, sizeof out, "%s/calib-%s.json", tu_tmpdir("nearlight"), name);
	struct sw_err err = { { 0 }, 0 };
	json_t *truth = NULL;
	if (sw_json_load(tpath, &truth, &err))
		fprintf(stderr, "%s\n", err.msg);
	assert_non_null(truth);
	struct solve_opts o;
	solve_opts_default(&o);
	o.light_distance_mm = distance_mm;
	int rc = calibrate_scan_opts(dir, out, &o, NULL, &err);
	if (rc)
		fprintf(stderr, "%s: %s\n", name, err.msg);
	assert_int_equal(rc, 0);
	struct calib c;
	assert_int_equal(calib_load(out, &c, &err), 0);
	assert_int_equal(c.point, 1);
	assert_string_equal(c.position_from, want_from);
	assert_string_equal(c.power_from, want_power_from);
	json_t *tl = json_object_get(truth, "lights");
	assert_int_equal((int)json_array_size(tl), c.n);
	double irr[SCAN_MAX_LIGHTS], im = 0, ang = 0, worst_ang = 0, worst_pos = 0, worst_irr = 0;
	for (int k = 0; k < c.n; k++) {
		json_t *l = json_array_get(tl, (size_t)k);
		irr[k] = json_number_value(json_object_get(l, "relative_irradiance"));
		im += irr[k] / c.n;
	}
	for (int k = 0; k < c.n; k++) {
		json_t *l = json_array_get(tl, (size_t)k);
		double p[3], d[3];
		assert_int_equal(sw_json_numbers(json_object_get(l, "position_mm"), p, 3), 0);
		assert_int_equal(sw_json_numbers(json_object_get(l, "direction"), d, 3), 0);
		const struct calib_light *L = &c.lights[k];
		double off = sqrt((L->position[0] - p[0]) * (L->position[0] - p[0]) +
				  (L->position[1] - p[1]) * (L->position[1] - p[1]) +
				  (L->position[2] - p[2]) * (L->position[2] - p[2]));
		double e = tu_angle_deg(L->dir, d), ie = fabs(L->intensity / (irr[k] / im) - 1);
		printf("%s: light %d at (%.1f, %.1f, %.1f) +- %.1f mm, truth (%.1f, %.1f, %.1f): %.1f mm off; "
		       "direction at the centre %.2f deg off; irradiance %+.2f%%\n", name, k, L->position[0],
		       L->position[1], L->position[2], L->position_sigma_mm, p[0], p[1], p[2], off, e,
		       (L->intensity / (irr[k] / im) - 1) * 100);
		ang += e / c.n;
		worst_ang = e > worst_ang ? e : worst_ang;
		worst_pos = off > worst_pos ? off : worst_pos;
		worst_irr = ie > worst_irr ? ie : worst_irr;
		if (distance_mm > 0) {
			double v[3] = { L->position[0] - c.ref_mm[0], L->position[1] - c.ref_mm[1],
					L->position[2] - c.ref_mm[2] };
			assert_true(fabs(sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) - distance_mm) < 1e-6);
		}
	}
	printf("%s: worst position %.1f mm, directions %.2f mean %.2f worst deg, irradiance %.2f%% worst\n", name,
	       worst_pos, ang, worst_ang, worst_irr * 100);
	assert_true(worst_pos < b->pos_worst);
	assert_true(ang < b->ang_mean);
	assert_true(worst_ang < b->ang_worst);
	assert_true(worst_irr < b->irr_worst);
	json_decref(truth);
	if (out_c)
		*out_c = c;
}

static void scene_lamps_in(const char *dir, const char *name, double distance_mm, const char *want_from,
			   const char *want_power_from)
{
	scene_lamps_b(dir, name, distance_mm, want_from, want_power_from, &solid_bounds, NULL);
}

static void scene_lamps(const char *name, double distance_mm, const char *want_from)
{
	char dir[4200];
	snprintf(dir, sizeof dir, "%s/%s", scenes, name);
	scene_lamps_in(dir, name, distance_mm, want_from, strcmp(want_from, "config") ? want_from : "shading");
}

/* Scene name's scan without its flat field, in a scratch folder (frames, mask and truth
 * linked); returns the folder. */
static const char *without_card(const char *name)
{
	static char dir[4300];
	char src[4200], path[4400], from[4400];
	char abs[PATH_MAX];
	assert_non_null(realpath(scenes, abs));
	snprintf(src, sizeof src, "%s/%s", abs, name);
	snprintf(dir, sizeof dir, "%s/%s-nocard", tu_tmpdir("nearlight-nocard"), name);
	assert_int_equal(mkdir(dir, 0755), 0);
	const char *links[] = { "frames", "truth", "swatch-mask.png" };
	for (size_t i = 0; i < sizeof links / sizeof *links; i++) {
		snprintf(from, sizeof from, "%s/%s", src, links[i]);
		snprintf(path, sizeof path, "%s/%s", dir, links[i]);
		assert_int_equal(symlink(from, path), 0);
	}
	struct sw_err err = { { 0 }, 0 };
	json_t *j = NULL;
	snprintf(path, sizeof path, "%s/scan.json", src);
	assert_int_equal(sw_json_load(path, &j, &err), 0);
	assert_non_null(json_object_get(j, "flatfield"));
	json_object_del(j, "flatfield");
	snprintf(path, sizeof path, "%s/scan.json", dir);
	assert_int_equal(json_dump_file(j, path, 0), 0);
	json_decref(j);
	return dir;
}

/* no white card: the fold's normals give the powers and the distances */
static void test_nonflat_unequal_nocard(void **state)
{
	(void)state;
	scene_lamps_in(without_card("nonflat-unequal"), "nonflat-unequal (no card)", 0, "semi-calibrated",
		       "semi-calibrated");
}

static void test_plain_plaid(void **state)
{
	(void)state;
	scene_lamps("plain-plaid", 0, "shading");
}

static void test_twill_stripe(void **state)
{
	(void)state;
	scene_lamps("twill-stripe", 0, "shading");
}

static void test_white_card(void **state)
{
	(void)state;
	scene_lamps("white-card", 0, "shading");
}

/* its flat field's card places the lamps */
static void test_nonflat_unequal(void **state)
{
	(void)state;
	scene_lamps("nonflat-unequal", 0, "white card");
}

/* the rig's geometry given: every lamp at that distance on its ray */
static void test_plain_plaid_distance(void **state)
{
	(void)state;
	scene_lamps("plain-plaid", 148.0, "config");
}

/* A perforated swatch 10 mm over its black card: the lamps from its yarns' shading, its
 * holes, their rims and its edge left out (its whole frame's shading, the card through the
 * holes with the swatch's shadow on it, is what left it distant before). The directions at
 * the centre hold the 1 degree mean, 2 worst; the places come 5 to 22 mm too far
 * along the rays and the powers up to 10% off (docs/ACCURACY.md: what the yarns' relief
 * shows the camera is not flat), so those bounds are today's with a margin. */
static void test_burlap_holes(void **state)
{
	(void)state;
	char dir[4200];
	snprintf(dir, sizeof dir, "%s/burlap-holes", scenes);
	const struct lamp_bounds b = { 26.0, 1.0, 2.0, 0.12 };
	struct calib c;
	scene_lamps_b(dir, "burlap-holes", 0, "yarns", "yarns", &b, &c);
	assert_non_null(strstr(c.model_note, "yarns' shading"));
	assert_non_null(strstr(c.model_note, "perforated"));
}

/* the same with its rig's distance given: the places are the rays' at 150 mm, the powers
 * still from the yarns */
static void test_burlap_holes_distance(void **state)
{
	(void)state;
	char dir[4200];
	snprintf(dir, sizeof dir, "%s/burlap-holes", scenes);
	const struct lamp_bounds b = { 5.0, 1.0, 2.0, 0.12 };
	scene_lamps_b(dir, "burlap-holes (150 mm)", 150.0, "config", "yarns", &b, NULL);
}

/* ---- our own model ---- */

#define SW 256
#define SH 256

static void model_lamps(struct calib *c, const struct nl_geom *g)
{
	memset(c, 0, sizeof *c);
	c->n = 6;
	c->w = SW;
	c->h = SH;
	for (int k = 0; k < 6; k++) {
		double az = 2 * M_PI * k / 6 + 0.3, el = (k % 2 ? 58.0 : 40.0) * M_PI / 180, D = 150;
		c->lights[k].position[0] = g->ref[0] + D * cos(el) * cos(az);
		c->lights[k].position[1] = g->ref[1] + D * cos(el) * sin(az);
		c->lights[k].position[2] = g->ref[2] + D * sin(el);
		c->lights[k].power = 0.7 + 0.12 * k;
	}
	c->point = 1;
	nl_at_ref(c, g->ref);
}

static void model_normal(int x, int y, double n[3])
{
	n[0] = 0.5 * sin(0.3 * x) * cos(0.2 * y);
	n[1] = 0.5 * cos(0.25 * x + 0.4) * sin(0.31 * y);
	n[2] = 1;
	double l = sqrt(n[0] * n[0] + n[1] * n[1] + 1);
	for (int i = 0; i < 3; i++)
		n[i] /= l;
}

/* A bumpy Lambertian plane of albedo 0.6 under c's point lights (our own model). */
static void model_stack(struct ps_frames *f, const struct calib *c, const struct nl_geom *g)
{
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(frames_begin(f, c->n, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_alloc(f, SW, SH, &err), 0);
	f->saturation_checked = 1;
	f->unit = 1.0f / 65535.0f;
	for (int k = 0; k < c->n; k++)
		f->slot[k] = k;
	for (int y = 0; y < SH; y++)
		for (int x = 0; x < SW; x++) {
			size_t i = (size_t)y * SW + (size_t)x;
			double n[3], X[3];
			model_normal(x, y, n);
			nl_plane_point(g, x, y, X);
			for (int k = 0; k < c->n; k++) {
				double v[3] = { c->lights[k].position[0] - X[0], c->lights[k].position[1] - X[1],
						c->lights[k].position[2] - X[2] };
				double d2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
				double s = (n[0] * v[0] + n[1] * v[1] + n[2] * v[2]) / (d2 * sqrt(d2));
				s = s > 0 ? s : 0;
				/* 150 mm: 1 / D^2 scaled to about 0.45 of full scale */
				double val = 0.6 * c->lights[k].power * s * 150.0 * 150.0 * 0.75;
				uint16_t code = (uint16_t)lrint(fmin(65534.0, val * 65535.0));
				for (int ch = 0; ch < 3; ch++)
					*ps_at(f, k, ch, i) = code;
			}
		}
}

static double mean_error(const struct img *normal)
{
	double sum = 0;
	int cnt = 0;
	const float *no = normal->data;
	for (int y = 8; y < SH - 8; y++)
		for (int x = 8; x < SW - 8; x++) {
			double n[3], m[3];
			model_normal(x, y, n);
			for (int i = 0; i < 3; i++)
				m[i] = no[3 * ((size_t)y * SW + (size_t)x) + (size_t)i];
			sum += tu_angle_deg(n, m);
			cnt++;
		}
	return sum / cnt;
}

/* The per-pixel light vectors and falloff recover the normals of a near-lit plane; the
 * distant-light solve with the true directions and irradiance at the centre does not. */
static void test_model_solve(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct nl_geom g;
	/* 0.125 mm a pixel: a 32 mm swatch under lamps 150 mm away */
	assert_int_equal(nl_geom_init(&g, SW, SH, 2000, 0.125, NULL, &err), 0);
	assert_true(fabs(g.plane_z + 250) < 1e-9);
	struct calib c;
	model_lamps(&c, &g);
	struct ps_opts po = { 0.0, 0.98, 2, 0 };
	struct ps_stats st;
	struct img n0, a0, c0, n1, a1, c1;
	/* distant lights: the true direction and irradiance at the centre */
	struct ps_frames f;
	model_stack(&f, &c, &g);
	struct ps_lights L = { .n = c.n };
	for (int k = 0; k < c.n; k++) {
		memcpy(L.dir[k], c.lights[k].dir, sizeof L.dir[k]);
		L.intensity[k] = c.lights[k].intensity;
	}
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &n0, &a0, &c0, &st, &err), 0);
	double e_distant = mean_error(&n0);
	/* point lights */
	double power[SCAN_MAX_LIGHTS], scale = 0;
	for (int k = 0; k < c.n; k++)
		power[k] = c.lights[k].power;
	nl_apply(&f, &c, &g, power, NULL, NULL, 2, &scale);
	assert_true(scale > 0 && scale <= 1.0);
	nl_solve_lights(&c, &L);
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &n1, &a1, &c1, &st, &err), 0);
	double e_gain = mean_error(&n1);
	nl_correct(&g, &L, nl_mean_distance(&c), &n1, &a1, NULL, scale, 2);
	double e_point = mean_error(&n1);
	/* the albedo comes back flat (0.6 on the image scale at the centre, where the falloff is
	 * the mean lamp's), not falling off to the corners */
	const float *al = a1.data;
	double amin = 1e9, amax = 0;
	for (int y = 8; y < SH - 8; y++)
		for (int x = 8; x < SW - 8; x++) {
			double a = al[3 * ((size_t)y * SW + (size_t)x)];
			amin = a < amin ? a : amin;
			amax = a > amax ? a : amax;
		}
	printf("model: mean normal error, distant lights %.3f deg, falloff only %.3f deg, point lights %.4f deg; "
	       "albedo %.4f .. %.4f\n", e_distant, e_gain, e_point, amin, amax);
	assert_true(e_distant > 1.0);
	assert_true(e_point < 0.05);
	assert_true(e_point < e_gain);
	assert_true(amax / amin < 1.005);
	img_free(&n0);
	img_free(&a0);
	img_free(&c0);
	img_free(&n1);
	img_free(&a1);
	img_free(&c1);
	frames_free(&f);
}

/* The lamps' rays from a bead 20 mm right of the centre, and their places moved along them
 * by `off` of the distance. */
static void model_rays(struct calib *c, const struct nl_geom *g, double off)
{
	c->bead_radius_mm = 4;
	for (int k = 0; k < c->n; k++) {
		struct calib_light *L = &c->lights[k];
		double o[3] = { g->ref[0] + 20, g->ref[1], g->ref[2] + 4 }, v[3], t = 0;
		for (int i = 0; i < 3; i++) {
			v[i] = L->position[i] - o[i];
			t += v[i] * v[i];
		}
		t = sqrt(t);
		for (int i = 0; i < 3; i++) {
			L->ray_origin[i] = o[i];
			L->ray_dir[i] = v[i] / t;
			L->position[i] = o[i] + (1 + off) * t * L->ray_dir[i];
		}
	}
}

/* Semi-calibrated (our own model): a bumpy plane's normals give the lamps' powers back and,
 * from places 15% off along the rays, their distances; a flat plane under far lamps cannot
 * (every cell the same), and says so. */
static void test_model_semical(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct nl_geom g;
	assert_int_equal(nl_geom_init(&g, SW, SH, 2000, 0.125, NULL, &err), 0);
	struct calib c, truth;
	model_lamps(&truth, &g);
	struct ps_frames f;
	model_stack(&f, &truth, &g);
	struct sc_report rep;
	char note[200];
	for (int fit_d = 0; fit_d < 2; fit_d++) {
		c = truth;
		model_rays(&c, &g, fit_d ? 0.15 : 0);
		for (int k = 0; k < c.n; k++)
			c.lights[k].power = 1;
		assert_int_equal(sc_fit(&c, &g, &f, NULL, fit_d, &rep, note, sizeof note, &err), 0);
		double worst_p = 0, worst_i = 0;
		for (int k = 0; k < c.n; k++) {
			double dp = 0;
			for (int i = 0; i < 3; i++)
				dp += (c.lights[k].position[i] - truth.lights[k].position[i]) *
				      (c.lights[k].position[i] - truth.lights[k].position[i]);
			worst_p = fmax(worst_p, sqrt(dp));
			worst_i = fmax(worst_i, fabs(c.lights[k].intensity / truth.lights[k].intensity - 1));
		}
		printf("model semical (%s): %d cells, gap %.0f, worst position %.2f mm, irradiance %.3f%%\n",
		       fit_d ? "distances 15% off" : "places given", rep.cells, rep.gap, worst_p, worst_i * 100);
		assert_true(worst_i < 0.005);
		assert_true(worst_p < (fit_d ? 1.5 : 1e-9));
	}
	frames_free(&f);
	/* flat (every normal (0, 0, 1)) under lamps 100 times as far, with 1% noise: every cell
	 * sees nearly the same light vectors, so nothing tells the powers */
	uint32_t seed = 12345;
	struct calib far = truth;
	for (int k = 0; k < far.n; k++)
		for (int i = 0; i < 3; i++)
			far.lights[k].position[i] = g.ref[i] + 100 * (truth.lights[k].position[i] - g.ref[i]);
	assert_int_equal(frames_begin(&f, far.n, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_alloc(&f, SW, SH, &err), 0);
	f.saturation_checked = 1;
	f.unit = 1.0f / 65535.0f;
	for (int k = 0; k < far.n; k++)
		f.slot[k] = k;
	for (int y = 0; y < SH; y++)
		for (int x = 0; x < SW; x++) {
			double X[3];
			nl_plane_point(&g, x, y, X);
			for (int k = 0; k < far.n; k++) {
				double v[3] = { far.lights[k].position[0] - X[0], far.lights[k].position[1] - X[1],
						far.lights[k].position[2] - X[2] };
				double d2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
				seed = seed * 1664525u + 1013904223u;
				double noise = 1 + 0.02 * ((seed >> 8) / 16777216.0 - 0.5) * 1.7320508;
				double val = 0.6 * far.lights[k].power * v[2] / (d2 * sqrt(d2)) * 15000.0 * 15000.0 * 0.75 * noise;
				uint16_t code = (uint16_t)lrint(fmin(65534.0, val * 65535.0));
				for (int ch = 0; ch < 3; ch++)
					*ps_at(&f, k, ch, (size_t)y * SW + (size_t)x) = code;
			}
		}
	c = far;
	model_rays(&c, &g, 0);
	struct calib before = c;
	int frc = sc_fit(&c, &g, &f, NULL, 0, &rep, note, sizeof note, &err);
	printf("model semical, flat under far lamps: rc %d, gap %.2f: %s\n", frc, rep.gap, note);
	assert_int_equal(frc, 1);
	assert_non_null(strstr(note, "do not tell"));
	assert_memory_equal(c.lights, before.lights, sizeof c.lights); /* untouched */
	frames_free(&f);
	/* distant lights are bad input */
	c.point = 0;
	assert_int_equal(sc_fit(&c, &g, &f, NULL, 1, &rep, note, sizeof note, &err), -1);
	printf("%s\n", err.msg);
	assert_non_null(strstr(err.msg, "placed as points"));
}

/* A white card under c's lamps, with a remainder per lamp (anisotropy, vignetting: smooth) and
 * the bead's shadow in light 2's frame; the card's remainder comes back smooth, the shadow
 * not in it, and the lamps' irradiance at the centre (our own model). */
static void test_model_card(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct nl_geom g;
	assert_int_equal(nl_geom_init(&g, SW, SH, 2000, 0.125, NULL, &err), 0);
	struct calib c;
	model_lamps(&c, &g);
	struct ps_frames f;
	assert_int_equal(frames_begin(&f, c.n, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_alloc(&f, SW, SH, &err), 0);
	f.saturation_checked = 1;
	f.unit = 1.0f / 65535.0f;
	for (int k = 0; k < c.n; k++)
		f.slot[k] = k;
	for (int y = 0; y < SH; y++)
		for (int x = 0; x < SW; x++) {
			size_t i = (size_t)y * SW + (size_t)x;
			double X[3];
			nl_plane_point(&g, x, y, X);
			for (int k = 0; k < c.n; k++) {
				double v[3] = { c.lights[k].position[0] - X[0], c.lights[k].position[1] - X[1],
						c.lights[k].position[2] - X[2] };
				double d2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
				double rem = 1 + 0.08 * (k + 1) / 6.0 * (x - SW / 2.0) / SW;
				double val = 0.8 * c.lights[k].power * v[2] / (d2 * sqrt(d2)) * 150 * 150 * 0.75 * rem;
				if (k == 2 && hypot(x - 60, y - 70) < 14)
					val *= 0.2;
				uint16_t code = (uint16_t)lrint(fmin(65534.0, val * 65535.0));
				for (int ch = 0; ch < 3; ch++)
					*ps_at(&f, k, ch, i) = code;
			}
		}
	float **resid = NULL;
	double irr[SCAN_MAX_LIGHTS];
	assert_int_equal(nl_card_residual(&c, &g, &f, NULL, &resid, irr, &err), 0);
	double worst = 0, worst_shadow = 0, worst_irr = 0, rm[SCAN_MAX_LIGHTS];
	for (int k = 0; k < c.n; k++) {
		/* the remainder's own median over the card (resid is relative to it): at the
		 * middle cell column, x = 125 */
		rm[k] = 1 + 0.08 * (k + 1) / 6.0 * (125 - SW / 2.0) / SW;
		worst_irr = fmax(worst_irr, fabs(irr[k] / c.lights[k].intensity - 1));
	}
	for (int k = 0; k < c.n; k++)
		for (int y = 16; y < SH - 16; y++)
			for (int x = 16; x < SW - 16; x++) {
				double rem = (1 + 0.08 * (k + 1) / 6.0 * (x - SW / 2.0) / SW) / rm[k];
				double e = fabs(resid[k][(size_t)y * SW + (size_t)x] / rem - 1);
				worst = e > worst ? e : worst;
				if (k == 2 && hypot(x - 60, y - 70) < 14)
					worst_shadow = e > worst_shadow ? e : worst_shadow;
			}
	printf("card: remainder within %.3f%% (in the shadow %.3f%%), irradiance within %.3f%%\n", worst * 100,
	       worst_shadow * 100, worst_irr * 100);
	assert_true(worst < 0.01);
	assert_true(worst_shadow < 0.01);
	assert_true(worst_irr < 0.01);
	for (int k = 0; k < c.n; k++)
		free(resid[k]);
	free(resid);
	frames_free(&f);
}

/* calib.json's point lights read back; a point light with no position, a bad model, a power
 * that is not positive are errors naming the key. */
static void test_calib_json(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct nl_geom g;
	assert_int_equal(nl_geom_init(&g, SW, SH, 2000, 0.125, NULL, &err), 0);
	struct calib c;
	model_lamps(&c, &g);
	c.perspective = 1;
	c.focal_px = 2000;
	c.plane_z_mm = g.plane_z;
	snprintf(c.position_from, sizeof c.position_from, "shading");
	json_t *j = calib_to_json(&c);
	const char *dir = tu_tmpdir("nearlight-json");
	char path[4200];
	snprintf(path, sizeof path, "%s/calib.json", dir);
	assert_int_equal(json_dump_file(j, path, 0), 0);
	struct calib b;
	assert_int_equal(calib_load(path, &b, &err), 0);
	assert_int_equal(b.point, 1);
	assert_string_equal(b.position_from, "shading");
	for (int k = 0; k < c.n; k++)
		for (int i = 0; i < 3; i++) {
			assert_true(fabs(b.lights[k].position[i] - c.lights[k].position[i]) < 1e-9);
			assert_true(fabs(b.ref_mm[i] - c.ref_mm[i]) < 1e-9);
		}
	assert_true(fabs(b.lights[3].power - c.lights[3].power) < 1e-12);
	json_t *l1 = json_array_get(json_object_get(j, "lights"), 1);
	json_object_set_new(l1, "power", json_real(-1));
	assert_int_equal(json_dump_file(j, path, 0), 0);
	assert_int_equal(calib_load(path, &b, &err), -1);
	printf("%s\n", err.msg);
	assert_non_null(strstr(err.msg, "lights[1]: 'power'"));
	json_object_del(l1, "position");
	assert_int_equal(json_dump_file(j, path, 0), 0);
	assert_int_equal(calib_load(path, &b, &err), -1);
	printf("%s\n", err.msg);
	assert_non_null(strstr(err.msg, "lights[1]: 'position'"));
	json_object_set_new(j, "model", json_string("nearby"));
	assert_int_equal(json_dump_file(j, path, 0), 0);
	assert_int_equal(calib_load(path, &b, &err), -1);
	printf("%s\n", err.msg);
	assert_non_null(strstr(err.msg, "'model'"));
	json_decref(j);
}

/* Without a focal length or a scale there is no plane: an error naming what is missing. */
static void test_geom_errors(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct nl_geom g;
	assert_int_equal(nl_geom_init(&g, SW, SH, 0, 0.125, NULL, &err), -1);
	assert_non_null(strstr(err.msg, "focal"));
	assert_int_equal(nl_geom_init(&g, SW, SH, 2000, 0, NULL, &err), -1);
	assert_non_null(strstr(err.msg, "mm_per_px"));
}

int main(void)
{
	const char *src = getenv("SWATCH_SRC");
	snprintf(scenes, sizeof scenes, "%s/tests/scenes", src ? src : ".");
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_model_solve),
		cmocka_unit_test(test_model_card),
		cmocka_unit_test(test_calib_json),
		cmocka_unit_test(test_geom_errors),
		cmocka_unit_test(test_plain_plaid),
		cmocka_unit_test(test_twill_stripe),
		cmocka_unit_test(test_white_card),
		cmocka_unit_test(test_nonflat_unequal),
		cmocka_unit_test(test_nonflat_unequal_nocard),
		cmocka_unit_test(test_model_semical),
		cmocka_unit_test(test_plain_plaid_distance),
		cmocka_unit_test(test_burlap_holes),
		cmocka_unit_test(test_burlap_holes_distance),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
