/* test_framecheck.c: the camera-moved check on real synthetic rigs: a change of light alone
 * (the weave's shading, the sphere's reflections) is not movement, at several frame sizes and
 * weaves; the same frames shifted by a few pixels are. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <cmocka.h>

#include "scan/framecheck.h"
#include "solve/synth.h"
#include "testutil.h"

/* Copies im shifted by (dx, dy) whole pixels, edges replicated. */
static void shifted(const struct img *im, int dx, int dy, struct img *out)
{
	struct sw_err err;
	assert_int_equal(img_alloc(out, im->w, im->h, im->c, im->type, &err), 0);
	size_t px = img_type_size(im->type) * (size_t)im->c;
	for (int y = 0; y < im->h; y++)
		for (int x = 0; x < im->w; x++) {
			int sx = x - dx, sy = y - dy;
			sx = sx < 0 ? 0 : sx >= im->w ? im->w - 1 : sx;
			sy = sy < 0 ? 0 : sy >= im->h ? im->h - 1 : sy;
			memcpy((char *)out->data + ((size_t)y * im->w + x) * px,
			       (const char *)im->data + ((size_t)sy * im->w + sx) * px, px);
		}
}

/* Runs the checks over a synthetic scan's light frames; the frame of light `move` (or none,
 * -1) and every later one are shifted by shift px. Returns the light that failed, or -1. */
static int run(enum synth_weave weave, int w, int h, int move, int shift, double *worst)
{
	const char *dir = tu_tmpdir("framecheck");
	struct synth_opts so;
	synth_opts_default(&so);
	so.weave = weave;
	so.w = w;
	so.h = h;
	struct sw_err err = { { 0 }, 0 };
	if (synth_scan(dir, &so, &err))
		fail_msg("synth: %s", err.msg);
	struct fc_opts o;
	fc_opts_default(&o);
	struct fc_state st;
	fc_init(&st);
	int failed = -1;
	*worst = 0;
	for (int k = 0; k < so.lights && failed < 0; k++) {
		char path[4096];
		snprintf(path, sizeof path, "%s/frames/light-%d.png", dir, k);
		struct img im, sh;
		if (img_load(path, &im, NULL, &err))
			fail_msg("%s", err.msg);
		if (move >= 0 && k >= move) {
			shifted(&im, shift, shift / 2, &sh);
			img_free(&im);
			im = sh;
		}
		struct fc_report r;
		if (fc_check(&st, &o, &im, ROLE_LIGHT, k, BACKDROP_NONE, &r, &err)) {
			printf("    light %d: %s\n", k, err.msg);
			failed = k;
		}
		if (r.shift_px > *worst)
			*worst = r.shift_px;
		img_free(&im);
	}
	fc_fini(&st);
	return failed;
}

static void test_light_change_is_not_movement(void **state)
{
	(void)state;
	static const struct { enum synth_weave weave; int w, h; } cases[] = {
		{ WEAVE_PLAIN, 768, 512 }, { WEAVE_PLAIN, 384, 256 }, { WEAVE_TWILL, 768, 512 },
		{ WEAVE_BURLAP, 768, 512 }, { WEAVE_KNIT, 512, 384 },
	};
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		double worst;
		int failed = run(cases[i].weave, cases[i].w, cases[i].h, -1, 0, &worst);
		printf("  %s %dx%d, camera still: largest apparent shift %.2f px\n",
		       synth_weave_name(cases[i].weave), cases[i].w, cases[i].h, worst);
		assert_int_equal(failed, -1);
	}
}

static void test_movement_is_caught(void **state)
{
	(void)state;
	double worst;
	int failed = run(WEAVE_PLAIN, 768, 512, 3, 8, &worst);
	printf("  plain 768x512, camera moved (8, 4) px before light 3: flagged at light %d\n", failed);
	assert_int_equal(failed, 3);
	failed = run(WEAVE_TWILL, 384, 256, 2, 6, &worst);
	printf("  twill 384x256, camera moved (6, 3) px before light 2: flagged at light %d\n", failed);
	assert_int_equal(failed, 2);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_light_change_is_not_movement),
		cmocka_unit_test(test_movement_is_caught),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
