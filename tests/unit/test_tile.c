/* test_tile.c: the repeat and the seamless tile on procedural weaves of known lattice (fabgen:
 * our own model, not a measurement; tests/scenes and tests/tools/accuracy.py hold the rendered
 * truth): a plain weave, a twill at 17 degrees, plaids over plain and twill, stripes over a
 * twill and over a knit (different periods in x and y), a check, a print that does not repeat,
 * and a colour repeat whose common lattice with the weave the map cannot hold. The repeat must be found within 1%,
 * the tile's seam score be at most 1.1 for albedo and normals, and its detail stay within 10%
 * of the source's. The detail score (eight pixels at a time, interleaved or in planes) must
 * match a plain double-precision sum within 1e-5 (relative: its square roots are Newton steps
 * from a bit estimate) for every channel count, odd widths, rectangles, masks and threads. */
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "../lib/fabgen.h"
#include "img/cv.h"
#include "solve/tile.h"

/* check_fabric, and the tile holds the whole pattern: chosen "common", each side at least
 * min_w, min_h pixels (the colour repeat along it). */
static void check_fabric_seam(const struct fab_spec *s, const char *name, double seam_max);
static void check_whole(const struct fab_spec *s, const char *name, double min_w, double min_h, double seam_max)
{
	struct material m;
	struct sw_err err = { 0 };
	fab_make(s, &m, NULL, NULL);
	struct tile_opts o;
	tile_opts_default(&o);
	struct tile_plan p;
	assert_int_equal(tile_make_plan(&m, &o, &p, &err), 0);
	printf("%s: %s, %dx%d px (the colour repeat: %.1f x %.1f): %s\n", name, p.chosen, p.w, p.h, min_w, min_h,
	       p.why);
	assert_string_equal(p.chosen, "common");
	assert_true(p.w >= 0.98 * min_w && p.h >= 0.98 * min_h);
	material_free(&m);
	check_fabric_seam(s, name, seam_max);
}

/* The lattice found, the tile's edges on it, its border match at most 1.1, its seams at most
 * seam_max and its detail within 10% of the source's. */
static void check_fabric_seam(const struct fab_spec *s, const char *name, double seam_max)
{
	struct material m, t;
	double lat[2][2];
	struct sw_err err = { 0 };
	fab_make(s, &m, NULL, lat);
	struct tile_opts o;
	tile_opts_default(&o);
	struct tile_plan p;
	int rc = tile_make_plan(&m, &o, &p, &err);
	if (rc)
		printf("%s: %s\n", name, err.msg);
	assert_int_equal(rc, 0);
	printf("%s: truth a (%.3f, %.3f) b (%.3f, %.3f)\n", name, lat[0][0], lat[0][1], lat[1][0], lat[1][1]);
	printf("%s: found a (%.3f, %.3f) b (%.3f, %.3f), peak %.3f, %d peaks fitted, groups %d\n", name,
	       p.lattice.a[0], p.lattice.a[1], p.lattice.b[0], p.lattice.b[1], p.lattice.peak,
	       p.lattice.peaks_fitted, p.lattice.groups);
	assert_true(p.lattice.found);
	assert_true(fab_same_lattice(p.lattice.a, p.lattice.b, lat[0], lat[1], 0.01));
	printf("%s: tile %dx%d A (%.3f, %.3f) B (%.3f, %.3f) ncc %.3f %.3f\n", name, p.w, p.h, p.A[0], p.A[1],
	       p.B[0], p.B[1], p.ncc[0], p.ncc[1]);
	/* the tile's edges are lattice vectors: the tile repeats */
	assert_true(fab_on_lattice(p.A, lat[0], lat[1], 0.01));
	assert_true(fab_on_lattice(p.B, lat[0], lat[1], 0.01));
	assert_int_equal(tile_apply(&m, &p, o.interp, &t, &err), 0);
	double ma, mn_;
	assert_int_equal(tile_seam_match(&m, &p, o.interp, &ma, &mn_, &err), 0);
	printf("%s: border match against the source: albedo %.3f normal %.3f\n", name, ma, mn_);
	assert_true(ma <= 1.1 && mn_ <= 1.1);
	const struct img *src[2] = { &m.albedo, &m.normal }, *til[2] = { &t.albedo, &t.normal };
	const char *mn[2] = { "albedo", "normal" };
	for (int k = 0; k < 2; k++) {
		double sx, sy, seam = tile_seam(til[k], &sx, &sy);
		double ds = tile_detail(src[k], 0, 0, 0, 0), dt = tile_detail(til[k], 0, 0, 0, 0);
		printf("%s %s: seam %.3f (x %.3f, y %.3f), detail source %.5f tile %.5f ratio %.3f\n", name, mn[k],
		       seam, sx, sy, ds, dt, dt / ds);
		assert_true(seam <= seam_max);
		assert_true(sx <= seam_max && sy <= seam_max);
		assert_true(fabs(dt / ds - 1.0) <= 0.10);
	}
	material_free(&t);
	material_free(&m);
}

static void check_fabric(const struct fab_spec *s, const char *name)
{
	check_fabric_seam(s, name, 1.1);
}

static void test_plain(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 256, .h = 256, .period = 8, .weave = FAB_PLAIN, .amp = 2.5, .noise = 0.004, .seed = 1 };
	check_fabric(&s, "plain");
}

static void test_plain_off_grid(void **state)
{
	(void)state;
	/* a pitch that is not a whole number of pixels, slightly turned */
	struct fab_spec s = { .w = 288, .h = 256, .period = 9.37, .angle_deg = 3, .weave = FAB_PLAIN, .amp = 3,
			      .noise = 0.004, .seed = 2 };
	check_fabric(&s, "plain 9.37 px at 3 deg");
}

static void test_twill_angle(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 384, .h = 384, .period = 8, .angle_deg = 17, .weave = FAB_TWILL, .amp = 2.5,
			      .noise = 0.004, .seed = 3 };
	check_fabric(&s, "twill 17 deg");
}

static void test_plaid(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 352, .h = 320, .period = 7, .weave = FAB_PLAIN, .plaid = 8, .amp = 2.2,
			      .noise = 0.004, .seed = 4 };
	check_fabric(&s, "plaid 8 threads");
}

static void test_plaid_plain_14(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 320, .h = 320, .period = 7, .weave = FAB_PLAIN, .plaid = 14, .amp = 2.2,
			      .noise = 0.004, .seed = 11 };
	check_whole(&s, "plaid 14 over plain", 98, 98, 1.1);
}

static void test_plaid_twill(void **state)
{
	(void)state;
	/* a 10-thread plaid over a 2/2 twill: the whole pattern is 20 threads along each axis */
	struct fab_spec s = { .w = 320, .h = 320, .period = 6, .weave = FAB_TWILL, .plaid = 10, .amp = 2.2,
			      .noise = 0.004, .seed = 12 };
	/* every cut along an axis crosses the twill's diagonal ridges, steep along y wherever
	 * it falls (the normals' y seam 1.33); the cut is placed where the worst map's seam is
	 * least, not where the plaid's colour alone is quiet (that put the normals' x seam at
	 * 1.33 too: 1.33 in all); the border match (1.000) says the tile repeats exactly */
	check_whole(&s, "plaid 10 over twill", 120, 120, 1.35);
	struct material m;
	struct sw_err err = { 0 };
	fab_make(&s, &m, NULL, NULL);
	struct tile_opts o;
	tile_opts_default(&o);
	struct tile_plan p;
	struct material t;
	assert_int_equal(tile_make_plan(&m, &o, &p, &err), 0);
	assert_int_equal(tile_apply(&m, &p, o.interp, &t, &err), 0);
	double sa = tile_seam(&t.albedo, NULL, NULL), sn = tile_seam(&t.normal, NULL, NULL);
	printf("plaid 10 over twill: seams albedo %.3f normal %.3f (the worst at most 1.05)\n", sa, sn);
	assert_true(sa <= 1.05 && sn <= 1.05);
	material_free(&t);
	material_free(&m);
}

static void test_stripe_twill(void **state)
{
	(void)state;
	/* a 10-thread warp stripe over a twill (as the rendered twill-stripe): 20 x 4 threads */
	struct fab_spec s = { .w = 320, .h = 320, .period = 6.4, .weave = FAB_TWILL, .stripe_x = 10, .amp = 2.2,
			      .noise = 0.004, .seed = 13 };
	check_whole(&s, "stripe 10 over twill", 128, 25.6, 1.1);
}

static void test_stripes_knit(void **state)
{
	(void)state;
	/* 8-course stripes over a jersey knit (8 px wales, 6 px courses): 8 x 48 px, one period
	 * along each axis, different in x and y */
	struct fab_spec s = { .w = 256, .h = 256, .period = 8, .course = 6, .weave = FAB_KNIT, .stripe_y = 8,
			      .amp = 2.2, .noise = 0.004, .seed = 14 };
	check_whole(&s, "stripes 8 over knit", 8, 48, 1.1);
}

static void test_check(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 320, .h = 320, .period = 7, .weave = FAB_PLAIN, .check = 4, .amp = 2.2,
			      .noise = 0.004, .seed = 15 };
	check_whole(&s, "check 4 over plain", 56, 56, 1.1);
}

static void test_print(void **state)
{
	(void)state;
	/* a print that does not repeat: a warning's reason and the largest tile, not the weave's
	 * small one (which the same weave without the print gets) */
	for (int print = 1; print >= 0; print--) {
		struct fab_spec s = { .w = 256, .h = 256, .period = 8, .weave = FAB_PLAIN, .print = print, .amp = 2.2,
				      .noise = 0.004, .seed = 16 };
		struct material m;
		struct sw_err err = { 0 };
		fab_make(&s, &m, NULL, NULL);
		/* a print is told only where the swatch is known: here it fills the frame */
		assert_int_equal(img_alloc(&m.mask, s.w, s.h, 1, IMG_F32, NULL), 0);
		for (size_t i = 0; i < (size_t)s.w * s.h; i++)
			((float *)m.mask.data)[i] = 1;
		struct tile_opts o;
		tile_opts_default(&o);
		struct tile_plan p;
		int rc = tile_make_plan(&m, &o, &p, &err);
		if (rc)
			printf("%s\n", err.msg);
		assert_int_equal(rc, 0);
		printf("%s: %s (%s), %dx%d px: %s\n", print ? "print over plain" : "plain", p.chosen, p.method, p.w, p.h,
		       p.why);
		if (print) {
			assert_string_equal(p.chosen, "none");
			assert_true(p.lattice.norepeat & TILE_G_ALBEDO);
			assert_non_null(strstr(p.why, "does not repeat"));
			assert_true(p.w >= 140 && p.h >= 140);
		} else {
			assert_string_equal(p.chosen, "common");
			assert_true(p.w <= 64 && p.h <= 64);
		}
		material_free(&m);
	}
}

/* A shiny fabric's albedo (satin-silk): the weave's colour repeat under what the highlight
 * rejection leaves, a few glints far above white and a smooth error that does not repeat (the
 * satin's albedo kept 0.6 of its variance at the repeat, 0.4 of it far out). Neither makes it a
 * print: the glints are clamped to the albedo's range [0, 1] (they took the variance and hid
 * the repeat), and a pattern whose repeat keeps a quarter of the albedo's variance all across
 * the window repeats, faded or not (the print of test_print keeps 0.03). */
static void test_shiny_residue(void **state)
{
	(void)state;
	for (int glints = 0; glints < 2; glints++) {
		struct fab_spec s = { .w = 256, .h = 256, .period = 7, .weave = FAB_PLAIN, .check = 2, .amp = 2.2,
				      .noise = 0.004, .seed = 21 };
		struct material m;
		struct sw_err err = { 0 };
		fab_make(&s, &m, NULL, NULL);
		assert_int_equal(img_alloc(&m.mask, s.w, s.h, 1, IMG_F32, NULL), 0);
		for (size_t i = 0; i < (size_t)s.w * s.h; i++)
			((float *)m.mask.data)[i] = 1;
		/* the error: smooth blobs (sigma 20 px) of either sign over the albedo, 1.2 times
		 * the check's deviation (the colour keeps 0.77 at its repeat, 0.33 far out; the old
		 * rule, a fading against the relief's, took it for a print); and, the second time, 60
		 * glints at 20 times white (without the clamp they hid the check: a 42 px tile of
		 * the relief alone) */
		unsigned rs = 5;
		float *a = m.albedo.data;
		double mean = 0, var = 0;
		size_t np = (size_t)s.w * s.h;
		for (size_t i = 0; i < np; i++)
			mean += a[i * 3 + 1] / (double)np;
		for (size_t i = 0; i < np; i++)
			var += (a[i * 3 + 1] - mean) * (a[i * 3 + 1] - mean) / (double)np;
		for (int b = 0; b < 40; b++) {
			double cx = rand_r(&rs) % s.w, cy = rand_r(&rs) % s.h, amp = (rand_r(&rs) % 2 ? 1 : -1) * 1.2 * sqrt(var);
			for (int y = 0; y < s.h; y++)
				for (int x = 0; x < s.w; x++) {
					double d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
					if (d2 > 3600)
						continue;
					for (int c = 0; c < 3; c++)
						a[((size_t)y * s.w + x) * 3 + c] += (float)(amp * exp(-d2 / 800.0));
				}
		}
		for (size_t i = 0; i < np * 3; i++)
			a[i] = a[i] < 0.01f ? 0.01f : a[i];
		for (int g = 0; g < 60 * glints; g++) {
			size_t i = (size_t)(rand_r(&rs) % s.h) * s.w + rand_r(&rs) % s.w;
			for (int c = 0; c < 3; c++)
				a[i * 3 + c] = 20.0f;
		}
		struct tile_opts o;
		tile_opts_default(&o);
		struct tile_plan p;
		int rc = tile_make_plan(&m, &o, &p, &err);
		if (rc)
			printf("%s\n", err.msg);
		assert_int_equal(rc, 0);
		printf("check 2 over plain, smooth error%s: %s (%s), colour repeat dim %d a (%.2f, %.2f) b (%.2f, %.2f) "
		       "peak %.3f far %.3f, tile %dx%d: %s\n",
		       glints ? " and glints" : "", p.chosen, p.method, p.lattice.colour.dim, p.lattice.colour.a[0],
		       p.lattice.colour.a[1], p.lattice.colour.b[0], p.lattice.colour.b[1], p.lattice.colour.peak,
		       p.lattice.colour.far, p.w, p.h, p.why);
		assert_string_equal(p.chosen, "common");
		assert_false(p.lattice.norepeat & TILE_G_ALBEDO);
		/* a whole number of the 28 px repeat on each side, within 2% */
		double rx = p.w / 28.0, ry = p.h / 28.0;
		assert_true(rx >= 0.98 && fabs(rx - round(rx)) <= 0.02 * round(rx));
		assert_true(ry >= 0.98 && fabs(ry - round(ry)) <= 0.02 * round(ry));
		material_free(&m);
	}
}

static void test_colour_when_common_too_large(void **state)
{
	(void)state;
	/* a check of 5 + 5 threads printed on a twill: colour 10 threads, common 20 along x, and
	 * the map (150 px across) holds 10 threads (60 px) but not 20 (120 px). The tile holds the
	 * colour's repeat; the twill's nearest vector to (10, 0) threads is (11, 1) or (9, -1): a
	 * phase error of sqrt 2 threads, 8.49 px, at the seam. */
	struct fab_spec s = { .w = 150, .h = 320, .period = 6, .weave = FAB_TWILL, .check = 5, .printed = 1,
			      .amp = 2.2, .noise = 0.004, .seed = 17 };
	struct material m;
	struct sw_err err = { 0 };
	fab_make(&s, &m, NULL, NULL);
	struct tile_opts o;
	tile_opts_default(&o);
	struct tile_plan p;
	assert_int_equal(tile_make_plan(&m, &o, &p, &err), 0);
	printf("check printed on twill in 150 px: %s, A (%.2f, %.2f) B (%.2f, %.2f), relief phase %.2f %.2f px "
	       "(%.2f %.2f periods): %s\n",
	       p.chosen, p.A[0], p.A[1], p.B[0], p.B[1], p.phase_px[0], p.phase_px[1], p.phase_rel[0], p.phase_rel[1],
	       p.why);
	assert_string_equal(p.chosen, "colour");
	const double ca[2] = { 60, 0 }, cb[2] = { 0, 60 };
	assert_true(fab_on_lattice(p.A, ca, cb, 0.01));
	assert_true(fab_on_lattice(p.B, ca, cb, 0.01));
	assert_true(fabs(p.A[0] - 60) < 1 && fabs(p.A[1]) < 1);
	assert_true(fabs(p.phase_px[0] - 6 * sqrt(2)) < 1.0);
	material_free(&m);
}

static void test_tall_repeat(void **state)
{
	(void)state;
	/* a colour repeat (48 px) longer than half the map's height (112 px) along y: the y edge
	 * must still run along y (it once fell back to a vector along x, a zero-height tile) */
	struct fab_spec s = { .w = 256, .h = 112, .period = 8, .weave = FAB_PLAIN, .plaid = 6, .amp = 2.2,
			      .noise = 0.004, .seed = 6 };
	check_fabric(&s, "plaid 48 px in 112 rows");
}

static void test_repeat_too_large(void **state)
{
	(void)state;
	/* a repeat the map holds too few times for a tile along y: a clear error, not a tile of
	 * zero size */
	struct fab_spec s = { .w = 256, .h = 60, .period = 8, .weave = FAB_PLAIN, .plaid = 6, .amp = 2.2,
			      .noise = 0.004, .seed = 7 };
	struct material m;
	struct sw_err err = { 0 };
	fab_make(&s, &m, NULL, NULL);
	struct tile_opts o;
	tile_opts_default(&o);
	struct tile_plan p;
	int rc = tile_make_plan(&m, &o, &p, &err);
	printf("plaid 48 px in 60 rows: rc %d, %s %dx%d: %s\n", rc, p.method ? p.method : "-", p.w, p.h,
	       rc ? err.msg : "");
	if (rc == 0) {
		assert_true(p.w >= 2 && p.h >= 2);
		assert_true(fabs(p.A[0] * p.B[1] - p.A[1] * p.B[0]) >= 4.0);
	}
	material_free(&m);
}

static void test_user_size(void **state)
{
	(void)state;
	/* a size that is not a repeat: the border match moves it to one */
	struct fab_spec s = { .w = 256, .h = 256, .period = 8, .weave = FAB_PLAIN, .amp = 2.5, .noise = 0.004, .seed = 5 };
	struct material m, t;
	double lat[2][2];
	struct sw_err err = { 0 };
	fab_make(&s, &m, NULL, lat);
	struct tile_opts o;
	tile_opts_default(&o);
	o.size_px = 62;
	struct tile_plan p;
	assert_int_equal(tile_make_plan(&m, &o, &p, &err), 0);
	printf("size 62: tile %dx%d A (%.3f, %.3f) B (%.3f, %.3f)\n", p.w, p.h, p.A[0], p.A[1], p.B[0], p.B[1]);
	assert_true(fab_on_lattice(p.A, lat[0], lat[1], 0.01));
	assert_true(fab_on_lattice(p.B, lat[0], lat[1], 0.01));
	assert_int_equal(tile_apply(&m, &p, o.interp, &t, &err), 0);
	assert_true(tile_seam(&t.normal, NULL, NULL) <= 1.1);
	material_free(&t);
	material_free(&m);
}

/* The lobe's anisotropy direction turns with the warp (the tile's axes along A and B, as the
 * normals turn): in a tile whose edges are turned by phi from the image's axes (A along
 * (cos phi, sin phi), rows down), a direction at theta (counter-clockwise toward up) lies at
 * theta + phi; the plan's own tile of a weave turned by 20 degrees, the same by its A's angle;
 * an isotropic lobe is kept as it is. */
static void test_lobe_turns(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 256, .h = 256, .period = 10, .weave = FAB_PLAIN, .amp = 2.5, .noise = 0.004,
			      .angle_deg = 20, .seed = 9 };
	struct material m, t;
	struct sw_err err = { 0 };
	fab_make(&s, &m, NULL, NULL);
	m.lobe = (struct lobe){ .found = 1, .specular = 0.1, .along = 0.2, .across = 0.1, .dir_deg = 160 };
	const double phi = 15 * M_PI / 180;
	struct tile_plan q = { .A = { 64 * cos(phi), 64 * sin(phi) }, .B = { -64 * sin(phi), 64 * cos(phi) },
			       .origin = { 100, 60 }, .w = 64, .h = 64 };
	assert_int_equal(tile_apply(&m, &q, CVW_LINEAR, &t, &err), 0);
	printf("lobe at 160 deg, a tile turned by 15: %.4f deg (175 expected)\n", t.lobe.dir_deg);
	assert_true(fabs(t.lobe.dir_deg - 175) < 1e-6);
	assert_true(t.lobe.found && t.lobe.along == 0.2 && t.lobe.across == 0.1 && t.lobe.specular == 0.1);
	material_free(&t);
	m.lobe.dir_deg = 170; /* 185 wraps to 5 */
	assert_int_equal(tile_apply(&m, &q, CVW_LINEAR, &t, &err), 0);
	assert_true(fabs(t.lobe.dir_deg - 5) < 1e-6);
	material_free(&t);
	m.lobe.dir_deg = 160;
	struct tile_opts o;
	tile_opts_default(&o);
	struct tile_plan p;
	assert_int_equal(tile_make_plan(&m, &o, &p, &err), 0);
	assert_int_equal(tile_apply(&m, &p, o.interp, &t, &err), 0);
	double want = 160 + atan2(p.A[1], p.A[0]) * 180 / M_PI;
	printf("the plan's tile (A (%.2f, %.2f)): %.3f deg (%.3f expected)\n", p.A[0], p.A[1], t.lobe.dir_deg, want);
	assert_true(fabs(t.lobe.dir_deg - want) < 0.05);
	material_free(&t);
	m.lobe.along = m.lobe.across = 0.15;
	m.lobe.dir_deg = 0;
	assert_int_equal(tile_apply(&m, &q, CVW_LINEAR, &t, &err), 0);
	assert_true(t.lobe.dir_deg == 0 && t.lobe.along == 0.15);
	material_free(&t);
	material_free(&m);
}

static void test_seam_detects_mismatch(void **state)
{
	(void)state;
	/* a crop that is not a repeat has a visible seam: the score must say so */
	struct fab_spec s = { .w = 128, .h = 128, .period = 8, .weave = FAB_PLAIN, .amp = 2.5, .seed = 6 };
	struct material m;
	fab_make(&s, &m, NULL, NULL);
	struct img crop;
	img_alloc(&crop, 60, 60, 3, IMG_F32, NULL);
	for (int y = 0; y < 60; y++)
		for (int x = 0; x < 60; x++)
			for (int c = 0; c < 3; c++)
				img_f32(&crop, x, y)[c] = img_f32(&m.normal, x, y)[c];
	double seam = tile_seam(&crop, NULL, NULL);
	printf("seam of a 60 px crop of an 8 px weave: %.3f\n", seam);
	assert_true(seam > 1.5);
	img_free(&crop);
	/* a tile edge one pixel off the repeat, across the border, shows in the border match */
	struct tile_opts o;
	tile_opts_default(&o);
	struct tile_plan p;
	struct sw_err err = { 0 };
	assert_int_equal(tile_make_plan(&m, &o, &p, &err), 0);
	p.A[1] += 1.0;
	double ma, mn;
	assert_int_equal(tile_seam_match(&m, &p, o.interp, &ma, &mn, &err), 0);
	printf("border match with A 1 px off: albedo %.3f normal %.3f\n", ma, mn);
	assert_true(mn > 1.1);
	material_free(&m);
}

/* A window twice the analysis side, halved (eight cells at a time and the rest: 100 of
 * them), over albedo, normals and an alpha, then a gray albedo: the repeat all the same. */
static void test_halved_window(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 256, .h = 256, .period = 8, .weave = FAB_PLAIN, .amp = 2.5, .noise = 0.004,
			      .holes = 1, .seed = 3 };
	struct material m;
	double lat[2][2];
	struct sw_err err = { 0 };
	fab_make(&s, &m, NULL, lat);
	assert_non_null(m.alpha.data);
	struct tile_opts o;
	tile_opts_default(&o);
	o.analysis_px = 100;
	struct tile_lattice l;
	assert_int_equal(tile_find_lattice(&m, &o, &l, &err), 0);
	printf("halved window: found a (%.3f, %.3f) b (%.3f, %.3f), groups %d\n", l.a[0], l.a[1], l.b[0], l.b[1],
	       l.groups);
	assert_true(l.found);
	assert_true(fab_same_lattice(l.a, l.b, lat[0], lat[1], 0.01));
	/* a gray albedo (its three features one channel) and no alpha: the same repeat */
	struct img gray;
	assert_int_equal(img_alloc(&gray, m.albedo.w, m.albedo.h, 1, IMG_F32, NULL), 0);
	for (size_t i = 0; i < (size_t)gray.w * gray.h; i++)
		((float *)gray.data)[i] = ((const float *)m.albedo.data)[3 * i + 1];
	img_free(&m.albedo);
	img_free(&m.alpha);
	m.albedo = gray;
	assert_int_equal(tile_find_lattice(&m, &o, &l, &err), 0);
	printf("halved window, gray albedo: found a (%.3f, %.3f) b (%.3f, %.3f), groups %d\n", l.a[0], l.a[1], l.b[0],
	       l.b[1], l.groups);
	assert_true(l.found);
	assert_true(fab_same_lattice(l.a, l.b, lat[0], lat[1], 0.01));
	material_free(&m);
}

/* Stripes alone (a printed stripe on a smooth cloth: no lattice, no tile) in a halved window:
 * the stripes' period still comes back in full-frame pixels. */
static void test_halved_window_stripes(void **state)
{
	(void)state;
	const int w = 256, h = 256;
	const double period = 12.0;
	struct material m;
	memset(&m, 0, sizeof m);
	assert_int_equal(img_alloc(&m.albedo, w, h, 3, IMG_F32, NULL), 0);
	assert_int_equal(img_alloc(&m.normal, w, h, 3, IMG_F32, NULL), 0);
	float *al = m.albedo.data, *n = m.normal.data;
	uint32_t r = 5;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			size_t i = (size_t)y * w + x;
			double v = 0.5 + 0.3 * tanh(3 * sin(2 * M_PI * x / period));
			for (int c = 0; c < 3; c++) {
				r = r * 1664525u + 1013904223u;
				al[3 * i + c] = (float)(v * (c == 0 ? 1.0 : 0.7) + 0.002 * ((double)(r >> 8) / 16777216.0 - 0.5));
			}
			n[3 * i] = n[3 * i + 1] = 0.0f;
			n[3 * i + 2] = 1.0f;
		}
	struct tile_opts o;
	tile_opts_default(&o);
	o.analysis_px = 100; /* a 256 px window halved */
	struct tile_lattice l;
	struct sw_err err = { 0 };
	assert_int_equal(tile_find_lattice(&m, &o, &l, &err), 0);
	printf("halved window, stripes alone: colour dim %d a (%.3f, %.3f), found %d\n", l.colour.dim, l.colour.a[0],
	       l.colour.a[1], l.found);
	assert_false(l.found);
	assert_int_equal(l.colour.dim, 1);
	assert_true(fabs(hypot(l.colour.a[0], l.colour.a[1]) - period) < 0.3);
	material_free(&m);
}

/* tile_detail the plain way: every pair inside the rectangle (and the mask), in double. */
static double ref_detail(const struct img *im, const struct img *mask, int x0, int y0, int w, int h)
{
	double s = 0;
	size_t n = 0;
	for (int y = y0; y < y0 + h; y++)
		for (int x = x0; x < x0 + w; x++) {
			const float *p = img_f32(im, x, y);
			int in = !mask || ((const float *)mask->data)[(size_t)y * im->w + x] > 0.5f;
			for (int e = 0; e < 2; e++) {
				int qx = x + (e == 0), qy = y + (e == 1);
				if (qx >= x0 + w || qy >= y0 + h || !in)
					continue;
				if (mask && !(((const float *)mask->data)[(size_t)qy * im->w + qx] > 0.5f))
					continue;
				const float *q = img_f32(im, qx, qy);
				double d2 = 0;
				for (int k = 0; k < im->c; k++)
					d2 += ((double)q[k] - p[k]) * ((double)q[k] - p[k]);
				s += sqrt(d2);
				n++;
			}
		}
	return n ? s / (double)n : 0;
}

static void fill_random(struct img *im, unsigned *seed)
{
	float *d = im->data;
	for (size_t i = 0; i < (size_t)im->w * im->h * im->c; i++)
		d[i] = (float)rand_r(seed) / RAND_MAX * 2.0f - 0.5f;
}

/* A thread's pitch along the tile's edges from the relief's repeat (the phase error in
 * threads): a plain weave's lattice at 45 degrees, a 2/2 twill's, a knit's wales and courses,
 * stripes (none along them), a plain weave turned 3 degrees (its diagonal's step: within
 * sin 3 + 1 - cos 3, 5.4%, of its pitch). */
static void test_thread_pitch(void **state)
{
	(void)state;
	const double x[2] = { 1, 0 }, y[2] = { 0, 1 };
	struct tile_repeat plain = { .dim = 2, .a = { 8, -8 }, .b = { 8, 8 } };
	struct tile_repeat twill = { .dim = 2, .a = { 6, -6 }, .b = { 12, 12 } };
	struct tile_repeat knit = { .dim = 2, .a = { -0.0024, 5.6397 }, .b = { 8.011, 0.0006 } };
	struct tile_repeat stripes = { .dim = 1, .a = { 0, 25 }, .b = { 1, 0 } };
	double c = 9.37 * cos(3 * M_PI / 180), sn = 9.37 * sin(3 * M_PI / 180);
	struct tile_repeat turned = { .dim = 2, .a = { c + sn, sn - c }, .b = { c - sn, c + sn } };
	struct tile_repeat none = { .dim = 0 };
	printf("thread pitch: plain %.3f %.3f, twill %.3f %.3f, knit %.3f %.3f, stripes %.3f %.3f, turned %.3f %.3f\n",
	       tile_thread_pitch(&plain, x), tile_thread_pitch(&plain, y), tile_thread_pitch(&twill, x),
	       tile_thread_pitch(&twill, y), tile_thread_pitch(&knit, x), tile_thread_pitch(&knit, y),
	       tile_thread_pitch(&stripes, x), tile_thread_pitch(&stripes, y), tile_thread_pitch(&turned, x),
	       tile_thread_pitch(&turned, y));
	assert_true(fabs(tile_thread_pitch(&plain, x) - 8) < 1e-9 && fabs(tile_thread_pitch(&plain, y) - 8) < 1e-9);
	assert_true(fabs(tile_thread_pitch(&twill, x) - 6) < 1e-9 && fabs(tile_thread_pitch(&twill, y) - 6) < 1e-9);
	assert_true(fabs(tile_thread_pitch(&knit, x) - 8.011) < 0.01 && fabs(tile_thread_pitch(&knit, y) - 5.64) < 0.01);
	assert_true(tile_thread_pitch(&stripes, x) == 0 && fabs(tile_thread_pitch(&stripes, y) - 25) < 1e-9);
	assert_true(fabs(tile_thread_pitch(&turned, x) - 9.37) <= 9.37 * (sin(3 * M_PI / 180) + 1 - cos(3 * M_PI / 180)) + 1e-6);
	assert_true(tile_thread_pitch(&none, x) == 0);
}

static void clamp01(struct img *im)
{
	float *d = im->data;
	for (size_t i = 0; i < (size_t)im->w * im->h * im->c; i++)
		d[i] = d[i] < 0 ? 0 : d[i] > 1 ? 1 : d[i];
}

/* The mask eroded the plain way: a pixel stays when every pixel within margin along x, then
 * along y, is inside (> 0.5) and inside the frame. */
static void erode_plain(const struct img *mask, int margin, struct img *out)
{
	const int w = mask->w, h = mask->h;
	const float *m = mask->data;
	float *row = calloc((size_t)w * h, sizeof *row), *o = out->data;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			int ok = 1;
			for (int d = -margin; d <= margin; d++)
				ok &= x + d >= 0 && x + d < w && m[(size_t)y * w + x + d] > 0.5f;
			row[(size_t)y * w + x] = (float)ok;
		}
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			int ok = 1;
			for (int d = -margin; d <= margin; d++)
				ok &= y + d >= 0 && y + d < h && row[(size_t)(y + d) * w + x] > 0.5f;
			o[(size_t)y * w + x] = (float)ok;
		}
	free(row);
}

/* tile_detail_clamped with a margin (the source's detail inside the swatch, off its edge):
 * the same as over the mask eroded the plain way, at every margin and thread count, across
 * the erosion's bands of 64 rows. */
static void test_detail_eroded(void **state)
{
	(void)state;
	unsigned seed = 11;
	struct img im, mask, er;
	const int w = 203, h = 150;
	assert_int_equal(img_alloc(&im, w, h, 3, IMG_F32, NULL), 0);
	assert_int_equal(img_alloc(&mask, w, h, 1, IMG_F32, NULL), 0);
	assert_int_equal(img_alloc(&er, w, h, 1, IMG_F32, NULL), 0);
	fill_random(&im, &seed);
	float *m = mask.data;
	for (int y = 0; y < h; y++) /* a disc and a bar: inside, with holes at random */
		for (int x = 0; x < w; x++) {
			seed = seed * 1664525u + 1013904223u;
			int in = hypot(x - 80, y - 70) < 60 || (y > 20 && y < 60 && x > 120 && x < 200);
			m[(size_t)y * w + x] = in && (seed >> 24) > 2 ? 1.0f : 0.0f;
		}
	const int margins[] = { 1, 3, 8, 40, 120 };
	for (size_t k = 0; k < sizeof margins / sizeof margins[0]; k++) {
		erode_plain(&mask, margins[k], &er);
		double r = ref_detail(&im, &er, 0, 0, w, h);
		for (int t = 1; t <= 3; t += 2) {
			double a = tile_detail_clamped(&im, &mask, margins[k], -FLT_MAX, FLT_MAX, t);
			if (!(fabs(a - r) <= 1e-5 * fabs(r) + 1e-12))
				fail_msg("margin %d, %d threads: %g, eroded the plain way %g", margins[k], t, a, r);
		}
	}
	img_free(&im);
	img_free(&mask);
	img_free(&er);
}

static void test_detail_reference(void **state)
{
	(void)state;
	unsigned seed = 7;
	const int widths[] = { 1, 2, 7, 8, 9, 15, 16, 17, 63, 64, 65, 130 };
	for (int c = 1; c <= 4; c++)
		for (size_t wi = 0; wi < sizeof widths / sizeof widths[0]; wi++) {
			int w = widths[wi], h = 5 + (int)wi % 4;
			struct img im, mask;
			assert_int_equal(img_alloc(&im, w, h, c, IMG_F32, NULL), 0);
			assert_int_equal(img_alloc(&mask, w, h, 1, IMG_F32, NULL), 0);
			fill_random(&im, &seed);
			fill_random(&mask, &seed); /* about 40% of the pixels out */
			double a = tile_detail(&im, 0, 0, 0, 0), r = ref_detail(&im, NULL, 0, 0, w, h);
			assert_true(fabs(a - r) <= 1e-5 * r);
			a = tile_detail_masked(&im, &mask, 1);
			r = ref_detail(&im, &mask, 0, 0, w, h);
			assert_true(fabs(a - r) <= 1e-5 * r);
			/* clamped to [0, 1] first (the values are in [-0.5, 1.5]): as a clamped copy */
			struct img cl;
			assert_int_equal(img_copy(&im, &cl, NULL), 0);
			clamp01(&cl);
			a = tile_detail_clamped(&im, &mask, 0, 0.0f, 1.0f, 1);
			r = ref_detail(&cl, &mask, 0, 0, w, h);
			assert_true(fabs(a - r) <= 1e-5 * r + 1e-9);
			a = tile_detail_clamped(&im, NULL, 0, 0.0f, 1.0f, 1);
			r = ref_detail(&cl, NULL, 0, 0, w, h);
			assert_true(fabs(a - r) <= 1e-5 * r + 1e-9);
			img_free(&cl);
			if (w > 3) {
				/* a rectangle inside: the pixels past its right and lower borders are not read
				 * as neighbours */
				a = tile_detail(&im, 1, 1, w - 3, h - 2);
				r = ref_detail(&im, NULL, 1, 1, w - 3, h - 2);
				assert_true(fabs(a - r) <= 1e-5 * r);
			}
			img_free(&im);
			img_free(&mask);
		}
	/* large enough for threads (a megapixel or more): 1, 2 and 3 of them agree */
	for (int c = 1; c <= 3; c += 2) {
		struct img im, mask;
		assert_int_equal(img_alloc(&im, 1029, 1031, c, IMG_F32, NULL), 0);
		assert_int_equal(img_alloc(&mask, 1029, 1031, 1, IMG_F32, NULL), 0);
		fill_random(&im, &seed);
		fill_random(&mask, &seed);
		double r = ref_detail(&im, &mask, 0, 0, im.w, im.h);
		struct img cl;
		assert_int_equal(img_copy(&im, &cl, NULL), 0);
		clamp01(&cl);
		double rc = ref_detail(&cl, &mask, 0, 0, im.w, im.h);
		for (int t = 1; t <= 3; t++) {
			double a = tile_detail_masked(&im, &mask, t), ac = tile_detail_clamped(&im, &mask, 0, 0.0f, 1.0f, t);
			printf("detail of %d channels over %d threads: %.9f, plain %.9f; clamped %.9f, plain %.9f\n", c, t,
			       a, r, ac, rc);
			assert_true(fabs(a - r) <= 1e-5 * r);
			assert_true(fabs(ac - rc) <= 1e-5 * rc);
		}
		img_free(&cl);
		img_free(&im);
		img_free(&mask);
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_plain),
		cmocka_unit_test(test_plain_off_grid),
		cmocka_unit_test(test_twill_angle),
		cmocka_unit_test(test_plaid),
		cmocka_unit_test(test_plaid_plain_14),
		cmocka_unit_test(test_plaid_twill),
		cmocka_unit_test(test_halved_window_stripes),
		cmocka_unit_test(test_detail_eroded),
		cmocka_unit_test(test_stripe_twill),
		cmocka_unit_test(test_stripes_knit),
		cmocka_unit_test(test_check),
		cmocka_unit_test(test_print),
		cmocka_unit_test(test_shiny_residue),
		cmocka_unit_test(test_thread_pitch),
		cmocka_unit_test(test_colour_when_common_too_large),
		cmocka_unit_test(test_tall_repeat),
		cmocka_unit_test(test_repeat_too_large),
		cmocka_unit_test(test_user_size),
		cmocka_unit_test(test_lobe_turns),
		cmocka_unit_test(test_seam_detects_mismatch),
		cmocka_unit_test(test_halved_window),
		cmocka_unit_test(test_detail_reference),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
