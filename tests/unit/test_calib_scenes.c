/* test_calib_scenes.c: swatch's own bead finder (calib_find_sphere without a 'sphere' in
 * scan.json) on the committed Blender Cycles renders (tests/scenes/, docs/ACCURACY.md): a chrome
 * bead on a grey table or a white card, point lights 150 mm away, a perspective camera, the
 * swatch and the table mirrored in the bead. The circle found must be the renderer's (centre
 * within 1 px, radius within 2%), and the lights found from it within a degree or two of the
 * true directions at the bead. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "base/json.h"
#include "scan/scan.h"
#include "solve/calib.h"
#include "solve/frames.h"
#include "testutil.h"

static char scenes[4096];

/* mean_max, worst_max: the directions' bounds (degrees) */
static void find_bead_within(const char *name, double mean_max, double worst_max)
{
	char dir[4200], tpath[4300];
	snprintf(dir, sizeof dir, "%s/%s", scenes, name);
	snprintf(tpath, sizeof tpath, "%s/truth/truth.json", dir);
	struct sw_err err = { { 0 }, 0 };
	json_t *truth = NULL;
	if (sw_json_load(tpath, &truth, &err))
		fprintf(stderr, "%s\n", err.msg);
	assert_non_null(truth);
	json_t *bead = json_object_get(truth, "bead");
	double tc[2], tr = json_number_value(json_object_get(bead, "radius"));
	assert_int_equal(sw_json_numbers(json_object_get(bead, "center"), tc, 2), 0);
	assert_true(tr > 5);

	struct scan s;
	struct ps_frames f;
	float *mask = NULL;
	assert_int_equal(scan_load(dir, &s, 0, &err), 0);
	s.has_sphere = 0; /* the renderer's circle is what we measure against, never a hint */
	assert_int_equal(frames_load(&s, 0.98, &f, &err), 0);
	if (s.mask[0])
		assert_int_equal(frames_load_mask(&s, s.mask, f.w, f.h, &mask, &err), 0);
	struct calib c;
	memset(&c, 0, sizeof c);
	int rc = calib_find_sphere(&f, &s, mask, s.focal_px, &c, &err);
	if (!rc)
		rc = calib_lights(&f, s.focal_px, &c, &err);
	if (rc)
		fprintf(stderr, "%s: %s\n", name, err.msg);
	assert_int_equal(rc, 0);
	double off = hypot(c.center[0] - tc[0], c.center[1] - tc[1]), rel = c.radius / tr - 1;
	printf("%s: bead found at (%.2f, %.2f) r %.2f (%s); truth (%.2f, %.2f) r %.2f: centre off %.2f px, "
	       "radius %+.2f%%\n", name, c.center[0], c.center[1], c.radius, c.sphere_from, tc[0], tc[1], tr, off,
	       rel * 100);
	assert_string_equal(c.sphere_from, "found");
	assert_true(off < 1.0);
	assert_true(fabs(rel) < 0.02);
	/* the directions from the found circle, against the true directions at the bead */
	json_t *tl = json_object_get(truth, "lights");
	assert_int_equal((int)json_array_size(tl), c.n);
	double sum = 0, worst = 0;
	for (int k = 0; k < c.n; k++) {
		json_t *l = json_array_get(tl, (size_t)k);
		double d[3];
		assert_int_equal(sw_json_numbers(json_object_get(l, "direction_at_bead"), d, 3), 0);
		double e = tu_angle_deg(c.lights[k].dir, d);
		sum += e;
		worst = e > worst ? e : worst;
	}
	printf("%s: light directions vs the truth at the bead: mean %.2f deg, worst %.2f deg\n", name, sum / c.n,
	       worst);
	assert_true(sum / c.n < mean_max);
	assert_true(worst < worst_max);
	free(mask);
	frames_free(&f);
	scan_free(&s);
	json_decref(truth);
}

static void find_bead(const char *name)
{
	find_bead_within(name, 1.0, 2.0);
}

static void test_plain_plaid(void **state)
{
	(void)state;
	find_bead("plain-plaid");
}

static void test_twill_stripe(void **state)
{
	(void)state;
	find_bead("twill-stripe");
}

static void test_burlap_holes(void **state)
{
	(void)state;
	find_bead("burlap-holes");
}

static void test_nonflat_unequal(void **state)
{
	(void)state;
	find_bead("nonflat-unequal");
}

/* the bead on a white card whose edge, 7 mm away, lets the darker table into the bead's rim */
static void test_white_card(void **state)
{
	(void)state;
	find_bead("white-card");
}

/* a satin whose lamp glints, seen at grazing from the bead, are mirrored in it as brightly as
 * the lamp: each below the horizon, so not taken for a lamp. Every lamp's own highlight is
 * found within 0.3 px of where the renderer's lamp centre mirrors (4 to 7 clipped pixels);
 * light 0's, 4 pixels, is 1.8 deg off even on the true circle (the highlight's place on the
 * bead against the direction from the bead's centre), 2.2 on the found one, so the worst
 * bound here is 2.5 deg and the mean's 1.2 (1.07 found) */
static void test_satin_silk(void **state)
{
	(void)state;
	find_bead_within("satin-silk", 1.2, 2.5);
}

int main(void)
{
	const char *src = getenv("SWATCH_SRC");
	snprintf(scenes, sizeof scenes, "%s/tests/scenes", src ? src : ".");
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_plain_plaid),
		cmocka_unit_test(test_twill_stripe),
		cmocka_unit_test(test_burlap_holes),
		cmocka_unit_test(test_nonflat_unequal),
		cmocka_unit_test(test_white_card),
		cmocka_unit_test(test_satin_silk),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
