/* test_beadfind.c: the chrome bead in one frame (capture/beadfind.h) on each single frame of
 * the committed Blender Cycles renders (each of tests/scenes, every frame file its scan.json
 * lists: each light's PNG and its JPEG, and burlap-holes' backdrop frames; a listed file
 * missing fails, and so does a light of truth.json without its frame): the circle found must
 * be the renderer's (truth.json's bead, in two-beads either of its beads: centre within 1 px,
 * radius within 4%) in every frame, with and without the focal length; and nothing is found
 * in a frame without a bead (a scene's frame with the bead painted over with the table's
 * grey) nor in a flat grey one; in swatch synth's frames where its truth says; and in frames
 * enlarged past the search's 1024 px, through the reduced search and the full-frame
 * refinement. */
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
				     "satin-silk", "jersey-knit", "white-card", "two-beads" };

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

/* One of scan.json's frame files: the bead found must be the renderer's, the nearest of its
 * beads (two-beads has two; the finder takes either). */
static void scene_frame(const char *name, const char *file, const json_t *truth, double focal, double *worst_off,
			double *worst_rel)
{
	char path[4600];
	snprintf(path, sizeof path, "%s/%s/%s", scenes, name, file);
	struct img im;
	struct sw_err err = { { 0 }, 0 };
	int rc = img_load(path, &im, NULL, &err);
	if (rc)
		fprintf(stderr, "%s: %s\n", path, err.msg);
	assert_int_equal(rc, 0);
	const json_t *beads = json_object_get(truth, "beads");
	size_t nb = json_is_array(beads) ? json_array_size(beads) : 1;
	for (int persp = 1; persp >= 0; persp--) {
		struct bead_found b;
		rc = bead_find_frame(&im, persp ? focal : 0, &b, &err);
		if (rc)
			fprintf(stderr, "%s: %s\n", path, err.msg);
		assert_int_equal(rc, 0);
		double off = INFINITY, rel = 0, tc[2] = { 0, 0 }, tr = 0;
		for (size_t i = 0; i < nb; i++) {
			const json_t *bd = json_is_array(beads) ? json_array_get(beads, i) : json_object_get(truth, "bead");
			double c[2], r = json_number_value(json_object_get(bd, "radius"));
			assert_int_equal(sw_json_numbers(json_object_get(bd, "center"), c, 2), 0);
			assert_true(r > 5);
			double d = hypot(b.center[0] - c[0], b.center[1] - c[1]);
			if (d < off) {
				off = d;
				rel = b.radius / r - 1;
				tc[0] = c[0];
				tc[1] = c[1];
				tr = r;
			}
		}
		if (persp) {
			printf("%s/%s: (%.2f, %.2f) r %.2f; truth (%.2f, %.2f) r %.2f: off %.2f px, radius %+.2f%% "
			       "(%d of %d edge points)\n", name, file, b.center[0], b.center[1], b.radius, tc[0], tc[1], tr,
			       off, 100 * rel, b.inliers, b.edge_points);
			*worst_off = off > *worst_off ? off : *worst_off;
			*worst_rel = fabs(rel) > *worst_rel ? fabs(rel) : *worst_rel;
			assert_true(off < 1.0);
			assert_true(fabs(rel) < 0.04);
		} else {
			/* orthographic: the same place, the radius a little off */
			assert_true(off < 3.0);
			assert_true(fabs(rel) < 0.08);
		}
	}
	img_free(&im);
}

static int ends_with(const char *s, const char *tail)
{
	size_t n = strlen(s), m = strlen(tail);
	return n >= m && strcmp(s + n - m, tail) == 0;
}

/* Every frame file of every scene, as its scan.json lists them (each frame's "file" and its
 * "also" files): a file listed and missing fails. And nothing is lost from the list: each of
 * the renderer's lights (truth.json's) has exactly one light frame, and every frame has its
 * PNG and its JPEG. */
static void test_scene_frames(void **state)
{
	(void)state;
	int frames = 0;
	double worst_off = 0, worst_rel = 0;
	for (size_t s = 0; s < sizeof names / sizeof *names; s++) {
		char path[4400];
		struct sw_err err = { { 0 }, 0 };
		json_t *truth = NULL, *scan = NULL;
		snprintf(path, sizeof path, "%s/%s/truth/truth.json", scenes, names[s]);
		if (sw_json_load(path, &truth, &err))
			fprintf(stderr, "%s\n", err.msg);
		assert_non_null(truth);
		double focal = json_number_value(json_object_get(truth, "focal_px"));
		assert_true(focal > 0);
		size_t nl = json_array_size(json_object_get(truth, "lights"));
		assert_true(nl >= 3 && nl <= 64);
		snprintf(path, sizeof path, "%s/%s/scan.json", scenes, names[s]);
		if (sw_json_load(path, &scan, &err))
			fprintf(stderr, "%s\n", err.msg);
		assert_non_null(scan);
		const json_t *list = json_object_get(scan, "frames");
		assert_true(json_is_array(list));
		int lit[64] = { 0 }, scene_files = 0;
		for (size_t i = 0; i < json_array_size(list); i++) {
			const json_t *fr = json_array_get(list, i), *also = json_object_get(fr, "also");
			const char *role = json_string_value(json_object_get(fr, "role"));
			assert_non_null(role);
			if (strcmp(role, "light") == 0) {
				json_int_t k = json_integer_value(json_object_get(fr, "light"));
				assert_true(k >= 0 && (size_t)k < nl);
				lit[k]++;
			}
			int png = 0, jpg = 0;
			for (size_t a = 0; a <= json_array_size(also); a++) {
				const char *rel = json_string_value(a ? json_array_get(also, a - 1) : json_object_get(fr, "file"));
				assert_non_null(rel);
				png += ends_with(rel, ".png");
				jpg += ends_with(rel, ".jpg");
				scene_frame(names[s], rel, truth, focal, &worst_off, &worst_rel);
				scene_files++;
			}
			if (png != 1 || jpg != 1)
				fprintf(stderr, "%s: frame %zu has %d PNG and %d JPEG files, not one each\n", path, i, png, jpg);
			assert_int_equal(png, 1);
			assert_int_equal(jpg, 1);
		}
		for (size_t k = 0; k < nl; k++) {
			if (lit[k] != 1)
				fprintf(stderr, "%s: light %zu has %d frames, not one\n", path, k, lit[k]);
			assert_int_equal(lit[k], 1);
		}
		printf("%s: %d frame files\n", names[s], scene_files);
		frames += scene_files;
		json_decref(scan);
		json_decref(truth);
	}
	printf("%d frame files: worst centre %.2f px, worst radius %.2f%%\n", frames, worst_off, 100 * worst_rel);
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
