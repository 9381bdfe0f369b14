/* test_swatch_region.c: the swatch found from the relief when a scan has no mask
 * (solve/swatch_region.h), on a procedural plain weave (fabgen: our own model) laid on a flat,
 * noisy table beside a bead, and beside a band of relief that does not repeat (as the shadows
 * of a swatch's edge and of the bead leave in the normals of a rendered scene): the region must
 * lie on the weave and hold most of it, leave out the bead and, given the weave's lattice, the
 * band; a weave that fills the frame, a table alone and a flat map are the frame but the
 * bead, and a map that is no normal map is an error. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "../lib/fabgen.h"
#include "solve/swatch_region.h"

#define FW 320
#define FH 256
/* the weave's place in the frame */
#define PX 30
#define PY 40
#define PW 200
#define PH 160

static void set_normal(struct img *n, int x, int y, double nx, double ny)
{
	double nz = sqrt(fmax(1e-6, 1 - nx * nx - ny * ny));
	float *p = img_f32(n, x, y);
	p[0] = (float)nx;
	p[1] = (float)ny;
	p[2] = (float)nz;
}

/* A flat table with noise, the weave at (PX, PY), a bead (a sphere's normals) of radius 24 at
 * (285, 128); band: a strip of random relief 16 px wide along the weave's right edge. lat: the
 * weave's lattice. */
static void make_scene(struct img *n, int band, double lat[2][2])
{
	assert_int_equal(img_alloc(n, FW, FH, 3, IMG_F32, NULL), 0);
	unsigned st = 3;
	for (int y = 0; y < FH; y++)
		for (int x = 0; x < FW; x++)
			set_normal(n, x, y, 0.004 * fab_gauss(&st), 0.004 * fab_gauss(&st));
	struct fab_spec s = { .w = PW, .h = PH, .period = 8, .weave = FAB_PLAIN, .amp = 2.2, .noise = 0.004, .seed = 5 };
	struct material m;
	fab_make(&s, &m, NULL, lat);
	for (int y = 0; y < PH; y++)
		for (int x = 0; x < PW; x++) {
			const float *q = img_f32(&m.normal, x, y);
			memcpy(img_f32(n, PX + x, PY + y), q, 3 * sizeof(float));
		}
	material_free(&m);
	for (int y = 0; y < FH; y++)
		for (int x = 0; x < FW; x++) {
			double dx = (x - 285) / 24.0, dy = (y - 128) / 24.0;
			if (dx * dx + dy * dy < 1)
				set_normal(n, x, y, dx, dy);
		}
	if (band)
		for (int y = PY; y < PY + PH; y++)
			for (int x = PX + PW; x < PX + PW + 16; x++)
				set_normal(n, x, y, 0.3 * fab_gauss(&st), 0.3 * fab_gauss(&st));
}

static double mask_at(const struct img *m, int x, int y)
{
	return ((const float *)m->data)[(size_t)y * m->w + x];
}

static void test_weave_beside_bead(void **state)
{
	(void)state;
	struct img n, mask;
	double lat[2][2];
	make_scene(&n, 0, lat);
	/* the bead known (from the calibration), and not: the weave's repeat leaves it out too */
	for (int known = 1; known >= 0; known--) {
		const double bead[3] = { 285, 128, known ? 24 : 0 };
		struct swatch_region r;
		struct sw_err err = { { 0 }, 0 };
		int rc = swatch_region_find(&n, bead, (const double(*)[2])lat, known ? 0 : 2, 0, &mask, &r, &err);
		printf("bead %s: rc %d found %d box %d %d %d %d fraction %.3f, %.2f decades: %s\n",
		       known ? "known" : "not known, the lattice given", rc, r.found, r.box[0], r.box[1], r.box[2],
		       r.box[3], r.fraction, r.decades, r.why);
		assert_int_equal(rc, 0);
		assert_true(r.found);
		assert_true(r.box[0] >= PX && r.box[1] >= PY && r.box[0] + r.box[2] <= PX + PW &&
			    r.box[1] + r.box[3] <= PY + PH);
		assert_true(r.box[2] >= 0.85 * PW && r.box[3] >= 0.85 * PH);
		assert_true(mask_at(&mask, PX + PW / 2, PY + PH / 2) == 1);
		assert_true(mask_at(&mask, 285, 128) == 0);
		assert_true(mask_at(&mask, 5, 5) == 0);
		img_free(&mask);
	}
	img_free(&n);
}

static void test_band_that_does_not_repeat(void **state)
{
	(void)state;
	struct img n, mask;
	double lat[2][2];
	make_scene(&n, 1, lat);
	const double bead[3] = { 285, 128, 24 };
	int right[2];
	for (int given = 0; given < 2; given++) {
		struct swatch_region r;
		struct sw_err err = { { 0 }, 0 };
		assert_int_equal(swatch_region_find(&n, bead, (const double(*)[2])lat, given ? 2 : 0, 0, &mask, &r, &err), 0);
		printf("band, lattice %s: found %d box %d %d %d %d, %d lattice vectors: %s\n", given ? "given" : "not given",
		       r.found, r.box[0], r.box[1], r.box[2], r.box[3], r.lattice_vectors, r.why);
		assert_true(r.found);
		assert_int_equal(r.lattice_vectors, given ? 2 : 0);
		right[given] = r.box[0] + r.box[2];
		img_free(&mask);
	}
	/* the band has relief: without the lattice it joins the swatch; with it, it is no weave */
	assert_true(right[0] > PX + PW + 4);
	assert_true(right[1] <= PX + PW);
	img_free(&n);
}

static void test_nothing_stands_out(void **state)
{
	(void)state;
	/* a weave over the whole frame, a table alone, and a map that is flat to the last bit */
	static const char *const what[3] = { "weave over the frame", "table alone", "flat map" };
	for (int k = 0; k < 3; k++) {
		struct img n, mask;
		struct fab_spec s = { .w = FW, .h = FH, .period = 8, .weave = FAB_PLAIN, .amp = 2.2, .noise = 0.004, .seed = 9 };
		struct material m;
		if (k == 0) {
			fab_make(&s, &m, NULL, NULL);
			n = m.normal;
			m.normal.data = NULL;
			material_free(&m);
		} else {
			assert_int_equal(img_alloc(&n, FW, FH, 3, IMG_F32, NULL), 0);
			unsigned st = 11;
			for (int y = 0; y < FH; y++)
				for (int x = 0; x < FW; x++)
					set_normal(&n, x, y, k == 1 ? 0.004 * fab_gauss(&st) : 0, k == 1 ? 0.004 * fab_gauss(&st) : 0);
		}
		struct swatch_region r;
		struct sw_err err = { { 0 }, 0 };
		/* the bead is left out all the same */
		const double bead[3] = { 285, 128, 24 };
		assert_int_equal(swatch_region_find(&n, bead, NULL, 0, 0, &mask, &r, &err), 0);
		printf("%s: found %d fills %d, %.2f decades, box %d %d %d %d: %s\n", what[k],
		       r.found, r.fills, r.decades, r.box[0], r.box[1], r.box[2], r.box[3], r.why);
		assert_false(r.found);
		assert_true(r.fills);
		assert_non_null(strstr(r.why, k == 2 ? "the same everywhere" : "does not split"));
		assert_non_null(mask.data);
		assert_true(mask_at(&mask, 5, 5) == 1 && mask_at(&mask, 100, 200) == 1);
		assert_true(mask_at(&mask, 285, 128) == 0);
		assert_true(r.box[0] == 0 && r.box[1] == 0 && r.box[2] == FW && r.box[3] == FH);
		img_free(&mask);
		img_free(&n);
	}
}

static void test_not_a_normal_map(void **state)
{
	(void)state;
	struct img g, mask;
	assert_int_equal(img_alloc(&g, 16, 16, 1, IMG_F32, NULL), 0);
	struct swatch_region r;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(swatch_region_find(&g, NULL, NULL, 0, 0, &mask, &r, &err), -1);
	printf("a 1-channel map: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "normal map"));
	assert_null(mask.data);
	img_free(&g);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_weave_beside_bead),
		cmocka_unit_test(test_band_that_does_not_repeat),
		cmocka_unit_test(test_nothing_stands_out),
		cmocka_unit_test(test_not_a_normal_map),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
