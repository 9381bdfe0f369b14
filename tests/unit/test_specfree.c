/* test_specfree.c: normals from the colour's part orthogonal to white (solve/specfree.h) on
 * stacks made here (distant lights, a camera straight overhead, a red yarn's Lambert plus a
 * white Ward lobe from maps/lobe.h, a little noise per channel): so these figures only say
 * that it inverts its own model; the rendered scenes (make accuracy, docs/ACCURACY.md)
 * measure it against the world.
 *   - the bumpy red swatch with a strong anisotropic lobe: shiny (white share over the gate),
 *     every pixel solved from its colour, normals within 0.5 deg mean where the luminance's
 *     plain solve is degrees off, and the albedo's red within 3% of the truth;
 *   - the same swatch, Lambertian: not shiny, nothing rewritten;
 *   - a grey swatch with the lobe: too little colour to tell (white share -1), nothing
 *     rewritten;
 *   - the lobe fitted after it (solve/lobe_fit.h) from each sample less the diffuse its
 *     colour predicts (lobe_fit_opts.diffuse): weight, roughness and direction of the
 *     swatch's lobe within 15% (the direction within 5 deg);
 *     and its specular weight map about 1 everywhere;
 *   - two yarns, the ground's lobe a quarter of the face's: the weight map's ground over
 *     its face within 0.15 of 0.25;
 *   - lamps 90 mm from the swatch, the frames as nl_apply leaves them: the lobe at each
 *     pixel's own light and view directions within 15% (direction within 5 deg), closer than
 *     the fit that takes the lights as distant;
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
#include "solve/lobe_fit.h"
#include "solve/nearlight.h"
#include "solve/photometric.h"
#include "solve/specfree.h"

#define W 160
#define H 128

static const double RED[3] = { 0.55, 0.08, 0.12 }, GREY[3] = { 0.4, 0.4, 0.4 };

static uint32_t hash(uint32_t a, uint32_t b)
{
	uint32_t h = a * 0x9E3779B1u ^ (b + 0x7F4A7C15u) * 0x85EBCA77u;
	h ^= h >> 15;
	h *= 0x2C1B3C6Du;
	return h ^ (h >> 13);
}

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

static void true_normal(int x, int y, double n[3])
{
	double gx = 0.55 * sin(0.52 * x) * (0.6 + 0.4 * cos(0.13 * y));
	double gy = 0.45 * sin(0.47 * y + 0.8 * sin(0.11 * x));
	double l = sqrt(gx * gx + gy * gy + 1);
	n[0] = -gx / l;
	n[1] = -gy / l;
	n[2] = 1 / l;
}

/* Whether pixel column x is the ground's (stripes of STRIPE px, the face's first). */
#define STRIPE 8
static int ground_col(int x)
{
	return (x / STRIPE) % 2 == 1;
}

/* albedo rho per channel, lobe lo (NULL: Lambertian) in white, times ground on the ground's
 * columns (1: one lobe everywhere), noise 0.002 of full scale */
static void make_stack_yarns(struct ps_frames *f, const struct ps_lights *L, const double rho[3], const struct lobe *lo,
			     double ground)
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
			true_normal(x, y, n);
			for (int k = 0; k < L->n; k++) {
				double s = n[0] * L->dir[k][0] + n[1] * L->dir[k][1] + n[2] * L->dir[k][2];
				double spec = lobe_eval(lo, n, L->dir[k], v) * (ground_col(x) ? ground : 1.0);
				double q[3];
				int sat = 0;
				for (int c = 0; c < 3; c++) {
					double noise = ((double)(hash((uint32_t)i, (uint32_t)(k * 3 + c)) % 2001) / 1000.0 - 1.0) * 0.002;
					q[c] = (rho[c] * (s > 0 ? s : 0) + spec + noise) * 0.9 * 65535.0;
					q[c] = q[c] < 0 ? 0 : q[c];
					sat |= q[c] >= 0.98 * 65535.0;
				}
				/* saturated as frames_add marks it: all three channels at PS_SAT16 */
				for (int c = 0; c < 3; c++)
					*ps_at(f, f->slot[k], c, i) = sat ? (uint16_t)PS_SAT16 : (uint16_t)lrint(q[c]);
			}
		}
}

static void make_stack(struct ps_frames *f, const struct ps_lights *L, const double rho[3], const struct lobe *lo)
{
	make_stack_yarns(f, L, rho, lo, 1.0);
}

static double normal_err(const struct img *normal)
{
	double s = 0;
	long m = 0;
	for (int y = 2; y < H - 2; y++)
		for (int x = 2; x < W - 2; x++) {
			double t[3];
			true_normal(x, y, t);
			const float *p = img_f32(normal, x, y);
			double d = p[0] * t[0] + p[1] * t[1] + p[2] * t[2];
			s += acos(d > 1 ? 1 : d < -1 ? -1 : d) * 180 / M_PI;
			m++;
		}
	return s / (double)m;
}

struct run {
	struct img normal, albedo, conf, n0, a0;
	struct sf_stats st;
	double err0, err1;
};

static void run(const double rho[3], const struct lobe *lo, struct run *r)
{
	struct sw_err err = { { 0 }, 0 };
	struct ps_lights L;
	struct ps_frames f;
	memset(&f, 0, sizeof f);
	memset(r, 0, sizeof *r);
	rig_lights(&L);
	make_stack(&f, &L, rho, lo);
	struct ps_opts po = { 0.1, 0.98, 2, 0 };
	struct ps_stats pst;
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &r->normal, &r->albedo, &r->conf, &pst, &err), 0);
	assert_int_equal(img_alloc(&r->n0, W, H, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&r->a0, W, H, 3, IMG_F32, &err), 0);
	memcpy(r->n0.data, r->normal.data, img_bytes(&r->normal));
	memcpy(r->a0.data, r->albedo.data, img_bytes(&r->albedo));
	r->err0 = normal_err(&r->normal);
	struct sf_opts so = { .shadow = 0.1, .threads = 2 };
	assert_int_equal(sf_solve(&f, &L, NULL, &so, &r->normal, &r->albedo, &r->st, &err), 0);
	r->err1 = normal_err(&r->normal);
	frames_free(&f);
}

static void run_free(struct run *r)
{
	img_free(&r->normal);
	img_free(&r->albedo);
	img_free(&r->conf);
	img_free(&r->n0);
	img_free(&r->a0);
}

static int unchanged(const struct run *r)
{
	return memcmp(r->normal.data, r->n0.data, img_bytes(&r->n0)) == 0 &&
	       memcmp(r->albedo.data, r->a0.data, img_bytes(&r->a0)) == 0;
}

static void test_shiny_red(void **state)
{
	(void)state;
	struct lobe lo = { .found = 1, .specular = 0.08, .along = 0.25, .across = 0.1, .dir_deg = 90 };
	struct run r;
	run(RED, &lo, &r);
	/* the albedo's channels over the inside, against the truth */
	double sum[3] = { 0, 0, 0 };
	long m = 0;
	for (int y = 2; y < H - 2; y++)
		for (int x = 2; x < W - 2; x++, m++)
			for (int c = 0; c < 3; c++)
				sum[c] += img_f32(&r.albedo, x, y)[c];
	for (int c = 0; c < 3; c++)
		sum[c] /= (double)m * 0.9;
	printf("  shiny red: white share %.4f over %ld blocks, %ld pixels from their colour; normals %.2f -> %.2f deg; "
	       "albedo %.3f %.3f %.3f (true %.2f %.2f %.2f)\n", r.st.white_share, r.st.blocks, r.st.pixels, r.err0, r.err1,
	       sum[0], sum[1], sum[2], RED[0], RED[1], RED[2]);
	assert_true(r.st.shiny);
	assert_true(r.st.white_share > SF_GATE);
	assert_true(r.st.pixels > (long)W * H * 9 / 10);
	assert_true(r.err0 > 2.0);
	assert_true(r.err1 < 0.5);
	assert_true(fabs(sum[0] / RED[0] - 1) < 0.03);
	run_free(&r);
}

static void test_matte_red(void **state)
{
	(void)state;
	struct run r;
	run(RED, NULL, &r);
	printf("  matte red: white share %.4f over %ld blocks (gate %.3f), normals %.3f deg\n", r.st.white_share,
	       r.st.blocks, SF_GATE, r.err1);
	assert_true(r.st.white_share >= 0 && r.st.white_share < SF_GATE);
	assert_false(r.st.shiny);
	assert_int_equal(r.st.pixels, 0);
	assert_true(unchanged(&r));
	run_free(&r);
}

static void test_shiny_grey(void **state)
{
	(void)state;
	struct lobe lo = { .found = 1, .specular = 0.08, .along = 0.25, .across = 0.1, .dir_deg = 90 };
	struct run r;
	run(GREY, &lo, &r);
	printf("  shiny grey: white share %.4f (%ld blocks)\n", r.st.white_share, r.st.blocks);
	assert_true(r.st.white_share < 0);
	assert_false(r.st.shiny);
	assert_true(unchanged(&r));
	run_free(&r);
}

/* The shiny red swatch's lobe from the residual against its diffuse, as swatch solve --lobe
 * fits it where the normals came from the colour. */
static void test_lobe_from_diffuse(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	const struct lobe lo = { .found = 1, .specular = 0.08, .along = 0.25, .across = 0.1, .dir_deg = 90 };
	struct ps_lights L;
	struct ps_frames f;
	memset(&f, 0, sizeof f);
	rig_lights(&L);
	make_stack(&f, &L, RED, &lo);
	struct img normal, albedo, conf;
	struct ps_opts po = { 0.1, 0.98, 2, 0 };
	struct ps_stats pst;
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &normal, &albedo, &conf, &pst, &err), 0);
	uint8_t *solved = calloc((size_t)W * H, 1);
	assert_non_null(solved);
	struct sf_opts so = { .shadow = 0.1, .threads = 2, .solved = solved };
	struct sf_stats st;
	assert_int_equal(sf_solve(&f, &L, NULL, &so, &normal, &albedo, &st, &err), 0);
	long marked = 0;
	for (size_t i = 0; i < (size_t)W * H; i++)
		marked += solved[i];
	assert_int_equal(marked, st.pixels);
	struct lobe_fit_opts fo = { .shadow = 0.1, .threads = 2, .highlights = 1, .diffuse = solved, .albedo = &albedo };
	struct lobe fit;
	struct lobe_fit_report rep;
	assert_int_equal(lobe_fit(&f, &L, NULL, &normal, &conf, NULL, &fo, &fit, &rep, &err), 0);
	/* the stack's samples are 0.9 of the model's: the lobe's weight too */
	double ks = fit.specular / 0.9;
	printf("  lobe from the diffuse: %s; specular %.4f (true %.3f), roughness %.3f / %.3f (true %.2f / %.2f), "
	       "direction %.1f deg (true %.0f), residual %.4f -> %.4f\n", rep.why, ks, lo.specular, fit.along, fit.across,
	       lo.along, lo.across, fit.dir_deg, lo.dir_deg, rep.rms_before, rep.rms_after);
	assert_true(fit.found);
	assert_true(fabs(ks / lo.specular - 1) < 0.15);
	assert_true(fabs(fit.along / lo.along - 1) < 0.15);
	assert_true(fabs(fit.across / lo.across - 1) < 0.15);
	assert_true(fabs(fit.dir_deg - lo.dir_deg) < 5);
	assert_true(fit.sheen == 0);
	assert_true(rep.rms_after < 0.5 * rep.rms_before);
	/* one lobe everywhere: its weight map is 1 about everywhere */
	struct img map;
	struct lobe_map_stats ms;
	assert_int_equal(lobe_weight_map(&f, &L, NULL, &normal, &conf, NULL, &fo, &fit, &map, &ms, &err), 0);
	printf("  its weight map: %ld of %ld pixels tell, p05 / p50 / p95 %.3f / %.3f / %.3f\n", ms.told, ms.pixels,
	       ms.p05, ms.p50, ms.p95);
	assert_true(ms.told > ms.pixels / 2);
	assert_true(ms.p05 > 0.8 && ms.p95 < 1.25 && fabs(ms.p50 - 1) < 0.05);
	img_free(&map);
	/* the albedo of the wrong size: a clear error */
	struct img small;
	assert_int_equal(img_alloc(&small, W / 2, H, 3, IMG_F32, &err), 0);
	fo.albedo = &small;
	assert_int_equal(lobe_fit(&f, &L, NULL, &normal, &conf, NULL, &fo, &fit, &rep, &err), -1);
	printf("  the diffuse's albedo of another size: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "albedo"));
	img_free(&small);
	free(solved);
	img_free(&normal);
	img_free(&albedo);
	img_free(&conf);
	frames_free(&f);
}

/* Lamps NEAR_MM from the swatch centre along rig_lights' directions, the camera FOCAL px over
 * a plane at MM_PX mm a pixel: the frames as nl_apply leaves them (each light's falloff
 * folded out: rho n . (P_k - X) / D + lobe (n, l_k(X), v(X)) |P_k - X| / D), the solve's
 * lights (P_k - X_c) / D (nl_solve_lights'). */
#define NEAR_MM 90.0
#define FOCAL 1000.0
#define MM_PX 0.15
static void make_stack_near(struct ps_frames *f, struct ps_lights *L, const struct nl_geom *g, double P[][3],
			    const double rho[3], const struct lobe *lo)
{
	struct sw_err err = { { 0 }, 0 };
	struct ps_lights d;
	rig_lights(&d);
	*L = d;
	for (int k = 0; k < d.n; k++)
		for (int i = 0; i < 3; i++) {
			P[k][i] = g->ref[i] + NEAR_MM * d.dir[k][i];
			L->dir[k][i] = d.dir[k][i];
		}
	assert_int_equal(frames_begin(f, L->n, 0, 0, 0.98, &err), 0);
	assert_int_equal(frames_alloc(f, W, H, &err), 0);
	f->unit = 1.0f / 65535.0f;
	f->saturation_checked = 1;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			size_t i = (size_t)y * W + (size_t)x;
			double n[3], X[3];
			true_normal(x, y, n);
			nl_plane_point(g, x, y, X);
			double xl = sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]), v[3] = { -X[0] / xl, -X[1] / xl, -X[2] / xl };
			for (int k = 0; k < L->n; k++) {
				double vk[3] = { P[k][0] - X[0], P[k][1] - X[1], P[k][2] - X[2] };
				double dk = sqrt(vk[0] * vk[0] + vk[1] * vk[1] + vk[2] * vk[2]), l[3] = { vk[0] / dk, vk[1] / dk, vk[2] / dk };
				double s = (n[0] * vk[0] + n[1] * vk[1] + n[2] * vk[2]) / NEAR_MM;
				double spec = lobe_eval(lo, n, l, v) * dk / NEAR_MM;
				int sat = 0;
				double q[3];
				for (int c = 0; c < 3; c++) {
					double noise = ((double)(hash((uint32_t)i, (uint32_t)(k * 3 + c)) % 2001) / 1000.0 - 1.0) * 0.002;
					q[c] = (rho[c] * (s > 0 ? s : 0) + spec + noise) * 0.9 * 65535.0;
					q[c] = q[c] < 0 ? 0 : q[c];
					sat |= q[c] >= 0.98 * 65535.0;
				}
				for (int c = 0; c < 3; c++)
					*ps_at(f, f->slot[k], c, i) = sat ? (uint16_t)PS_SAT16 : (uint16_t)lrint(q[c]);
			}
		}
}

/* Under near lamps the lobe is fitted at each pixel's own light and view directions
 * (lobe_fit_opts.geom): its roughness and direction as the lamps made it, where the distant
 * lights' fit comes out broader. */
static void test_lobe_near_lights(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	const struct lobe lo = { .found = 1, .specular = 0.06, .along = 0.16, .across = 0.06, .dir_deg = 90 };
	struct nl_geom g;
	assert_int_equal(nl_geom_init(&g, W, H, FOCAL, MM_PX, NULL, &err), 0);
	struct ps_lights L;
	struct ps_frames f;
	double P[SCAN_MAX_LIGHTS][3];
	memset(&f, 0, sizeof f);
	make_stack_near(&f, &L, &g, P, RED, &lo);
	struct img normal, albedo, conf;
	struct ps_opts po = { 0.1, 0.98, 2, 0 };
	struct ps_stats pst;
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &normal, &albedo, &conf, &pst, &err), 0);
	uint8_t *solved = calloc((size_t)W * H, 1);
	assert_non_null(solved);
	struct sf_opts so = { .shadow = 0.1, .threads = 2, .solved = solved };
	struct sf_stats st;
	assert_int_equal(sf_solve(&f, &L, NULL, &so, &normal, &albedo, &st, &err), 0);
	struct lobe_fit_opts fo = { .shadow = 0.1, .threads = 2, .highlights = 1, .diffuse = solved, .albedo = &albedo };
	struct lobe far, near;
	struct lobe_fit_report rf, rn;
	assert_int_equal(lobe_fit(&f, &L, NULL, &normal, &conf, NULL, &fo, &far, &rf, &err), 0);
	fo.geom = &g;
	fo.pos = (const double (*)[3])P;
	fo.dist = NEAR_MM;
	assert_int_equal(lobe_fit(&f, &L, NULL, &normal, &conf, NULL, &fo, &near, &rn, &err), 0);
	printf("  near lamps (%.0f mm over a %.0f x %.0f mm swatch, true %.2f / %.2f at %.0f deg): as distant %.3f / %.3f at "
	       "%.1f deg, residual %.3f -> %.3f; at each pixel's own directions %.3f / %.3f at %.1f deg, specular %.4f "
	       "(true %.3f), residual %.3f -> %.3f\n", NEAR_MM, W * MM_PX, H * MM_PX, lo.along, lo.across, lo.dir_deg,
	       far.along, far.across, far.dir_deg, rf.rms_before, rf.rms_after, near.along, near.across, near.dir_deg,
	       near.specular / 0.9, lo.specular, rn.rms_before, rn.rms_after);
	assert_true(near.found);
	assert_true(fabs(near.along / lo.along - 1) < 0.15 && fabs(near.across / lo.across - 1) < 0.15);
	assert_true(fabs(near.dir_deg - lo.dir_deg) < 5);
	assert_true(fabs(near.specular / 0.9 / lo.specular - 1) < 0.15);
	assert_true(rn.rms_after < rf.rms_after);
	/* the distant fit is off by more */
	double ef = fabs(log(far.along / lo.along)) + fabs(log(far.across / lo.across));
	double en = fabs(log(near.along / lo.along)) + fabs(log(near.across / lo.across));
	assert_true(en < ef);
	free(solved);
	img_free(&normal);
	img_free(&albedo);
	img_free(&conf);
	frames_free(&f);
}

/* Two yarns, the ground's lobe a quarter of the face's: the weight map tells them apart. */
static void test_lobe_weight_map_yarns(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	const struct lobe lo = { .found = 1, .specular = 0.1, .along = 0.25, .across = 0.1, .dir_deg = 90 };
	const double ground = 0.25;
	struct ps_lights L;
	struct ps_frames f;
	memset(&f, 0, sizeof f);
	rig_lights(&L);
	make_stack_yarns(&f, &L, RED, &lo, ground);
	struct img normal, albedo, conf, map;
	struct ps_opts po = { 0.1, 0.98, 2, 0 };
	struct ps_stats pst;
	assert_int_equal(ps_solve(&f, &L, NULL, &po, &normal, &albedo, &conf, &pst, &err), 0);
	uint8_t *solved = calloc((size_t)W * H, 1);
	assert_non_null(solved);
	struct sf_opts so = { .shadow = 0.1, .threads = 2, .solved = solved };
	struct sf_stats st;
	assert_int_equal(sf_solve(&f, &L, NULL, &so, &normal, &albedo, &st, &err), 0);
	struct lobe_fit_opts fo = { .shadow = 0.1, .threads = 2, .highlights = 1, .diffuse = solved, .albedo = &albedo };
	struct lobe fit;
	struct lobe_fit_report rep;
	assert_int_equal(lobe_fit(&f, &L, NULL, &normal, &conf, NULL, &fo, &fit, &rep, &err), 0);
	assert_true(fit.found && fit.specular > 0);
	struct lobe_map_stats ms;
	assert_int_equal(lobe_weight_map(&f, &L, NULL, &normal, &conf, NULL, &fo, &fit, &map, &ms, &err), 0);
	assert_non_null(map.data);
	/* each yarn's mean away from the stripes' edges (the window's reach) */
	double s[2] = { 0, 0 };
	long m[2] = { 0, 0 };
	for (int y = 4; y < H - 4; y++)
		for (int x = 4; x < W - 4; x++) {
			int e = x % STRIPE;
			if (e < 2 || e > STRIPE - 3)
				continue;
			s[ground_col(x)] += img_f32(&map, x, y)[0];
			m[ground_col(x)]++;
		}
	double face = s[0] / (double)m[0], gr = s[1] / (double)m[1];
	printf("  two yarns (ground %.2f of the face): map face %.3f, ground %.3f: ratio %.3f; %ld of %ld pixels tell; "
	       "swatch specular %.4f, roughness %.3f / %.3f at %.1f deg\n", ground, face, gr, gr / face, ms.told, ms.pixels, fit.specular / 0.9, fit.along, fit.across, fit.dir_deg);
	/* within 0.15: the swatch's one lobe, fitted over both yarns (whose normals differ), comes
	 * out broader than either's (0.37 / 0.13 for 0.25 / 0.10), which takes more of the
	 * ground's residual; with one yarn the map is within 0.06 of 1 (above) */
	assert_true(fabs(gr / face - ground) < 0.15);
	assert_true(face > 1.2 && gr < 0.8);
	img_free(&map);
	/* no specular: no map */
	struct lobe none = { .found = 1, .sheen = 0.5, .sheen_roughness = 0.5 };
	assert_int_equal(lobe_weight_map(&f, &L, NULL, &normal, &conf, NULL, &fo, &none, &map, &ms, &err), 0);
	assert_null(map.data);
	free(solved);
	img_free(&normal);
	img_free(&albedo);
	img_free(&conf);
	frames_free(&f);
}

static void test_bad_sizes(void **state)
{
	(void)state;
	struct sw_err err = { { 0 }, 0 };
	struct ps_lights L;
	struct ps_frames f;
	memset(&f, 0, sizeof f);
	rig_lights(&L);
	make_stack(&f, &L, RED, NULL);
	struct img n, a;
	assert_int_equal(img_alloc(&n, W / 2, H, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&a, W / 2, H, 3, IMG_F32, &err), 0);
	struct sf_stats st;
	assert_int_equal(sf_solve(&f, &L, NULL, NULL, &n, &a, &st, &err), -1);
	printf("  bad sizes: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "specular-free"));
	img_free(&n);
	img_free(&a);
	frames_free(&f);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_shiny_red),
		cmocka_unit_test(test_matte_red),
		cmocka_unit_test(test_shiny_grey),
		cmocka_unit_test(test_lobe_from_diffuse),
		cmocka_unit_test(test_lobe_weight_map_yarns),
		cmocka_unit_test(test_lobe_near_lights),
		cmocka_unit_test(test_bad_sizes),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
