/* test_beadfind.c: the chrome bead in one frame (capture/beadfind.h) on each single frame of
 * the committed Blender Cycles renders (each of tests/scenes, every light's PNG and its JPEG): the
 * circle found must be the renderer's (truth.json's bead: centre within 1 px, radius within
 * 4%) in every frame, with and without the focal length; and nothing is found in a frame
 * without a bead (a scene's frame with the bead painted over with the table's grey) nor in a
 * flat grey one; in swatch synth's frames where its truth says; and in frames enlarged past
 * the search's 1024 px, through the reduced search and the full-frame refinement. */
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
#include "capture/beadfind.h"
#include "img/cv.h"
#include "img/img.h"
#include "synth/synth.h"

static char scenes[4096];
static const char *const names[] = { "plain-plaid", "twill-stripe", "burlap-holes", "nonflat-unequal",
				     "satin-silk", "jersey-knit", "white-card" };

static void truth_bead(const char *name, double tc[2], double *tr, double *focal)
{
	char path[4300];
	snprintf(path, sizeof path, "%s/%s/truth/truth.json", scenes, name);
	struct sw_err err = { { 0 }, 0 };
	json_t *truth = NULL;
	if (sw_json_load(path, &truth, &err))
		fprintf(stderr, "%s\n", err.msg);
	assert_non_null(truth);
	json_t *bead = json_object_get(truth, "bead");
	*tr = json_number_value(json_object_get(bead, "radius"));
	assert_int_equal(sw_json_numbers(json_object_get(bead, "center"), tc, 2), 0);
	*focal = json_number_value(json_object_get(truth, "focal_px"));
	assert_true(*tr > 5 && *focal > 0);
	json_decref(truth);
}

static void test_scene_frames(void **state)
{
	(void)state;
	int frames = 0;
	double worst_off = 0, worst_rel = 0;
	for (size_t s = 0; s < sizeof names / sizeof *names; s++) {
		double tc[2], tr, focal;
		truth_bead(names[s], tc, &tr, &focal);
		for (int k = 0; k < 12; k++)
			for (int jpg = 0; jpg < 2; jpg++) {
				char path[4400];
				snprintf(path, sizeof path, "%s/%s/frames/light-%d.%s", scenes, names[s], k, jpg ? "jpg" : "png");
				FILE *fp = fopen(path, "rb");
				if (!fp)
					continue;
				fclose(fp);
				struct img im;
				struct sw_err err = { { 0 }, 0 };
				assert_int_equal(img_load(path, &im, NULL, &err), 0);
				for (int persp = 1; persp >= 0; persp--) {
					struct bead_found b;
					int rc = bead_find_frame(&im, persp ? focal : 0, &b, &err);
					if (rc)
						fprintf(stderr, "%s: %s\n", path, err.msg);
					assert_int_equal(rc, 0);
					double off = hypot(b.center[0] - tc[0], b.center[1] - tc[1]), rel = b.radius / tr - 1;
					if (persp) {
						printf("%s/light-%d.%s: (%.2f, %.2f) r %.2f; truth (%.2f, %.2f) r %.2f: off "
						       "%.2f px, radius %+.2f%% (%d of %d edge points)\n", names[s], k,
						       jpg ? "jpg" : "png", b.center[0], b.center[1], b.radius, tc[0], tc[1], tr,
						       off, 100 * rel, b.inliers, b.edge_points);
						worst_off = off > worst_off ? off : worst_off;
						worst_rel = fabs(rel) > worst_rel ? fabs(rel) : worst_rel;
						assert_true(off < 1.0);
						assert_true(fabs(rel) < 0.04);
					} else {
						/* orthographic: the same place, the radius a little off */
						assert_true(off < 3.0);
						assert_true(fabs(rel) < 0.08);
					}
				}
				frames++;
				img_free(&im);
			}
	}
	printf("%d frames: worst centre %.2f px, worst radius %.2f%%\n", frames, worst_off, 100 * worst_rel);
	assert_true(frames >= 40);
}

/* swatch synth's scan (its own renderer: a wide lens, the bead off the axis, noise), a plain
 * weave in 16-bit PNGs and a twill in JPEGs: each light's frame against truth/lights.json's
 * sphere (centre within 1.5 px, radius within 6%: a pixel of its 17; the finder comes out
 * some 4% small on synth's bead, 0-3% on the Cycles renders) */
static void test_synth_frames(void **state)
{
	(void)state;
	static const enum synth_weave weaves[] = { WEAVE_PLAIN, WEAVE_TWILL };
	char dir[4300];
	const char *tmp = getenv("SWATCH_TMP");
	double worst_off = 0, worst_rel = 0;
	for (size_t wv = 0; wv < sizeof weaves / sizeof *weaves; wv++) {
		snprintf(dir, sizeof dir, "%s/beadfind-synth-%zu", tmp ? tmp : "/tmp", wv);
		struct synth_opts o;
		synth_opts_default(&o);
		o.weave = weaves[wv];
		o.w = 384;
		o.h = 256;
		o.jpeg = wv == 1;
		struct sw_err err = { { 0 }, 0 };
		assert_int_equal(synth_scan(dir, &o, &err), 0);
		char path[4400];
		snprintf(path, sizeof path, "%s/truth/lights.json", dir);
		json_t *truth = NULL;
		assert_int_equal(sw_json_load(path, &truth, &err), 0);
		json_t *sp = json_object_get(truth, "sphere");
		double tc[2], tr = json_number_value(json_object_get(sp, "radius"));
		assert_int_equal(sw_json_numbers(json_object_get(sp, "center"), tc, 2), 0);
		for (int k = 0; k < o.lights; k++) {
			snprintf(path, sizeof path, "%s/frames/light-%d.%s", dir, k, o.jpeg ? "jpg" : "png");
			struct img im;
			assert_int_equal(img_load(path, &im, NULL, &err), 0);
			struct bead_found b;
			int rc = bead_find_frame(&im, o.w, &b, &err);
			if (rc)
				fprintf(stderr, "%s: %s\n", path, err.msg);
			assert_int_equal(rc, 0);
			double off = hypot(b.center[0] - tc[0], b.center[1] - tc[1]), rel = b.radius / tr - 1;
			printf("synth %s light %d: (%.2f, %.2f) r %.2f; truth (%.2f, %.2f) r %.2f: off %.2f px, radius "
			       "%+.2f%%\n", synth_weave_name(o.weave), k, b.center[0], b.center[1], b.radius, tc[0], tc[1],
			       tr, off, 100 * rel);
			worst_off = off > worst_off ? off : worst_off;
			worst_rel = fabs(rel) > worst_rel ? fabs(rel) : worst_rel;
			img_free(&im);
		}
		json_decref(truth);
	}
	printf("synth: worst centre %.2f px, worst radius %.2f%%\n", worst_off, 100 * worst_rel);
	assert_true(worst_off < 1.5);
	assert_true(worst_rel < 0.06);
}

/* Frames over 1024 px a side are searched reduced, then refined on the full frame: a scene's
 * frame enlarged 3x (1152 px: searched at half) and 6x (2304 px: at a third), the truth
 * scaled alike (the image scaled about the pixel grid's origin corner), with the focal
 * length scaled too */
static void test_large_frames(void **state)
{
	(void)state;
	double tc[2], tr, focal;
	truth_bead("plain-plaid", tc, &tr, &focal);
	char path[4400];
	snprintf(path, sizeof path, "%s/plain-plaid/frames/light-2.png", scenes);
	struct img im, fl;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(img_load(path, &im, NULL, &err), 0);
	assert_int_equal(img_to_float(&im, &fl, &err), 0);
	static const int scales[] = { 3, 6 };
	for (size_t i = 0; i < sizeof scales / sizeof *scales; i++) {
		int s = scales[i];
		struct img big;
		assert_int_equal(cvw_resize(&fl, &big, fl.w * s, fl.h * s, &err), 0);
		struct bead_found b;
		int rc = bead_find_frame(&big, focal * s, &b, &err);
		if (rc)
			fprintf(stderr, "%dx: %s\n", s, err.msg);
		assert_int_equal(rc, 0);
		double ex = (tc[0] + 0.5) * s - 0.5, ey = (tc[1] + 0.5) * s - 0.5, er = tr * s;
		double off = hypot(b.center[0] - ex, b.center[1] - ey), rel = b.radius / er - 1;
		printf("plain-plaid light 2 at %dx (%dx%d): (%.2f, %.2f) r %.2f; truth (%.2f, %.2f) r %.2f: off %.2f px "
		       "(%.2f of the frame's), radius %+.2f%% (%d of %d edge points)\n", s, big.w, big.h, b.center[0],
		       b.center[1], b.radius, ex, ey, er, off, off / s, 100 * rel, b.inliers, b.edge_points);
		assert_true(off < 1.0 * s);
		assert_true(fabs(rel) < 0.04);
		assert_true(b.inliers >= 128);
		img_free(&big);
	}
	img_free(&fl);
	img_free(&im);
}

static void test_no_bead(void **state)
{
	(void)state;
	double tc[2], tr, focal;
	truth_bead("plain-plaid", tc, &tr, &focal);
	char path[4400];
	snprintf(path, sizeof path, "%s/plain-plaid/frames/light-0.png", scenes);
	struct img im;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(img_load(path, &im, NULL, &err), 0);
	/* the bead and its shadow under the table's grey (the frame's pixel left of the bead) */
	size_t c = (size_t)im.c, bytes = img_type_size(im.type);
	unsigned char *p = im.data, grey[16];
	int gx = (int)(tc[0] - 1.6 * tr), gy = (int)tc[1] - (int)(2.5 * tr);
	memcpy(grey, p + ((size_t)gy * im.w + gx) * c * bytes, c * bytes);
	for (int y = 0; y < im.h; y++)
		for (int x = (int)(tc[0] - 1.3 * tr); x < im.w; x++)
			memcpy(p + ((size_t)y * im.w + x) * c * bytes, grey, c * bytes);
	struct bead_found b;
	assert_int_equal(bead_find_frame(&im, focal, &b, &err), -1);
	assert_non_null(strstr(err.msg, "no bead found"));
	memset(im.data, 0x40, img_bytes(&im));
	assert_int_equal(bead_find_frame(&im, focal, &b, &err), -1);
	assert_non_null(strstr(err.msg, "no bead found"));
	img_free(&im);
}

static void test_too_small(void **state)
{
	(void)state;
	struct img im;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(img_alloc(&im, 8, 8, 3, IMG_F32, &err), 0);
	struct bead_found b;
	assert_int_equal(bead_find_frame(&im, 0, &b, &err), -1);
	assert_non_null(strstr(err.msg, "too small"));
	img_free(&im);
}

int main(void)
{
	const char *src = getenv("SWATCH_SRC");
	snprintf(scenes, sizeof scenes, "%s/tests/scenes", src ? src : ".");
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_scene_frames),
		cmocka_unit_test(test_synth_frames),
		cmocka_unit_test(test_large_frames),
		cmocka_unit_test(test_no_bead),
		cmocka_unit_test(test_too_small),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
