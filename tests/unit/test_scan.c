/* test_scan.c: the scan folder: a valid manifest loads; each malformed one gives its own
 * clear error; a near miss of a known key is a warning; saving is atomic and keeps unknown
 * keys. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "img/img.h"
#include "scan/scan.h"
#include "testutil.h"
#include "base/fs.h"

static void write_frame(const char *dir, const char *name, int w, int h)
{
	struct img im;
	struct sw_err err;
	char path[4096];
	assert_int_equal(img_alloc(&im, w, h, 3, IMG_U16, &err), 0);
	uint16_t *p = im.data;
	for (size_t i = 0; i < (size_t)w * h * 3; i++)
		p[i] = (uint16_t)(i * 7);
	snprintf(path, sizeof path, "%s/%s", dir, name);
	assert_int_equal(sw_mkdir_p(dir, 0755, &err), 0);
	if (img_write(path, &im, &err))
		fail_msg("%s", err.msg);
	img_free(&im);
}

/* A scan folder with four light frames and a dark frame; manifest given by the caller. */
static const char *make_scan(const char *tag, const char *manifest)
{
	const char *dir = tu_tmpdir(tag);
	char frames[4096];
	snprintf(frames, sizeof frames, "%s/frames", dir);
	for (int k = 0; k < 4; k++) {
		char name[32];
		snprintf(name, sizeof name, "light-%d.png", k);
		write_frame(frames, name, 32, 24);
	}
	write_frame(frames, "dark.png", 32, 24);
	write_frame(frames, "small.png", 16, 24);
	tu_write_str(dir, "scan.json", manifest);
	return dir;
}

#define F(k) "{\"role\": \"light\", \"light\": " #k ", \"file\": \"frames/light-" #k ".png\"}"

static void expect(const char *tag, const char *manifest, const char *want)
{
	const char *dir = make_scan(tag, manifest);
	struct scan s;
	struct sw_err err = { 0 };
	assert_int_equal(scan_load(dir, &s, SCAN_CHECK_FRAMES, &err), -1);
	printf("  %-12s %s\n", tag, err.msg);
	if (!strstr(err.msg, want))
		fail_msg("'%s' lacks '%s'", err.msg, want);
}

static void test_valid(void **state)
{
	(void)state;
	const char *dir = make_scan("valid",
		"{\"format\": \"swatch-scan/1\", \"id\": \"t1\", \"color\": \"srgb\", \"frames\": ["
		F(0) "," F(1) "," F(2) "," F(3) ", {\"role\": \"dark\", \"file\": \"frames/dark.png\"}],"
		"\"camera\": {\"focal_px\": 1477.0, \"maker\": \"x\"}, \"mm_per_px\": 0.406,"
		"\"sphere\": {\"center\": [12, 10.5], \"radius\": 4},"
		"\"lights\": [[0,0,2],[1,0,1],[0,1,1],[-1,0,1]], \"future_key\": {\"a\": 1}}");
	struct scan s;
	struct sw_err err = { 0 };
	if (scan_load(dir, &s, SCAN_CHECK_FRAMES, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(s.nlights, 4);
	assert_int_equal(s.nframes, 5);
	assert_int_equal(s.srgb, 1);
	assert_true(s.focal_px == 1477.0);
	assert_true(s.has_sphere && s.sphere_radius == 4);
	assert_true(s.has_lights && s.lights[0][2] == 1.0); /* normalised */
	assert_non_null(scan_role_frame(&s, ROLE_DARK, BACKDROP_NONE));
	assert_string_equal(scan_light_frame(&s, 2)->file, "frames/light-2.png");
	/* Rewrite keeps unknown keys, top-level and nested. */
	snprintf(s.status, sizeof s.status, "done");
	assert_int_equal(scan_save(&s, &err), 0);
	scan_free(&s);
	assert_int_equal(scan_load(dir, &s, 0, &err), 0);
	assert_string_equal(s.status, "done");
	assert_non_null(json_object_get(s.root, "future_key"));
	assert_non_null(json_object_get(json_object_get(s.root, "camera"), "maker"));
	scan_free(&s);
}

static void test_errors(void **state)
{
	(void)state;
	expect("badjson", "{\"format\": \"swatch-scan/1\", \"frames\": [", "scan.json:1:");
	expect("noformat", "{\"frames\": []}", "no 'format'");
	expect("format2", "{\"format\": \"swatch-scan/2\", \"frames\": []}", "format 'swatch-scan/2' is not supported");
	expect("missing", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) ","
	       "{\"role\": \"light\", \"light\": 2, \"file\": \"frames/nope.png\"}]}", "frames/nope.png");
	expect("twice", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(2) ","
	       "{\"role\": \"light\", \"light\": 1, \"file\": \"frames/light-3.png\"}]}", "frames 1 and 3 are both light 1");
	expect("sizes", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) ","
	       "{\"role\": \"light\", \"light\": 2, \"file\": \"frames/small.png\"}]}",
	       "frames/small.png is 16x24 but frames/light-0.png is 32x24");
	expect("twolights", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "]}",
	       "2 light frames: photometric stereo needs at least 3 lights");
	expect("gap", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(3) "]}",
	       "light 2 has no frame");
	expect("role", "{\"format\": \"swatch-scan/1\", \"frames\": [{\"role\": \"flash\", \"file\": \"x.png\"}]}",
	       "unknown role 'flash'");
	expect("nolight", "{\"format\": \"swatch-scan/1\", \"frames\": [{\"role\": \"light\", \"file\": \"x.png\"}]}",
	       "'light' must be an integer");
	expect("backdrop", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(2) ","
	       "{\"role\": \"backdrop\", \"backdrop\": \"green\", \"file\": \"frames/dark.png\"}]}",
	       "'backdrop' must be \"black\" or \"white\"");
	expect("lightsn", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(2) "],"
	       "\"lights\": [[0,0,1]]}", "'lights' must be an array of 3 directions");
	expect("zerolight", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(2) "],"
	       "\"lights\": [[0,0,1],[0,0,0],[1,0,1]]}", "lights[1] is not a direction");
	expect("color", "{\"format\": \"swatch-scan/1\", \"color\": \"cmyk\", \"frames\": []}", "color 'cmyk'");
	expect("sphere", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(2) "],"
	       "\"sphere\": {\"center\": [1], \"radius\": 3}}", "'sphere' must be");
	expect("notobj", "[1, 2, 3]", "not a JSON object");
	expect("dup", "{\"format\": \"swatch-scan/1\", \"format\": \"x\", \"frames\": []}", "duplicate");
	/* A manifest that names a text file as a frame. */
	const char *dir = make_scan("textframe", "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) ","
				    "{\"role\": \"light\", \"light\": 2, \"file\": \"scan.json\"}]}");
	struct scan s;
	struct sw_err err = { 0 };
	assert_int_equal(scan_load(dir, &s, SCAN_CHECK_FRAMES, &err), -1);
	assert_non_null(strstr(err.msg, "scan.json: not a decodable image"));
}

/* The warnings of a manifest with frames 0..2 plus extra (top-level members), as one string. */
static void warnings_of(const char *extra, char *out, size_t size)
{
	char text[2048];
	snprintf(text, sizeof text, "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(2) "]%s%s}",
		 *extra ? ", " : "", extra);
	struct scan s;
	struct sw_err err = { 0 };
	if (scan_load_text("/nowhere", text, strlen(text), &s, 0, &err))
		fail_msg("%s: %s", text, err.msg);
	out[0] = '\0';
	for (size_t i = 0; i < json_array_size(s.warnings); i++) {
		size_t n = strlen(out);
		snprintf(out + n, size - n, "%s%s", n ? "\n" : "", json_string_value(json_array_get(s.warnings, i)));
	}
	printf("  %-40s -> %s\n", extra, out[0] ? out : "(none)");
	scan_free(&s);
}

/* A near miss of a known key is a warning naming both spellings; the key is kept; known
 * keys and unrelated unknown ones are no warning. */
static void test_near_misses(void **state)
{
	(void)state;
	char w[2048];
	warnings_of("\"mm_per_pix\": 0.05", w, sizeof w);
	assert_string_equal(w, "scan.json: unknown key 'mm_per_pix': did you mean 'mm_per_px'?");
	warnings_of("\"msk\": \"m.png\"", w, sizeof w);
	assert_string_equal(w, "scan.json: unknown key 'msk': did you mean 'mask'?");
	warnings_of("\"camera\": {\"focal\": 1200}", w, sizeof w);
	assert_string_equal(w, "scan.json: unknown key 'camera.focal': did you mean 'camera.focal_px'?");
	warnings_of("\"Mask\": \"m.png\", \"colour\": \"srgb\"", w, sizeof w);
	assert_string_equal(w, "scan.json: unknown key 'Mask': did you mean 'mask'?\n"
			       "scan.json: unknown key 'colour': did you mean 'color'?");
	warnings_of("\"sphere\": {\"center\": [1, 2], \"radius\": 3, \"raduis\": 3}", w, sizeof w);
	assert_string_equal(w, "scan.json: unknown key 'sphere.raduis': did you mean 'sphere.radius'?");
	/* known keys, and keys that are no typo of one */
	warnings_of("\"mm_per_px\": 0.05, \"mask\": \"m.png\", \"camera\": {\"focal_px\": 900, \"maker\": \"x\"}, "
		    "\"notes\": \"linen\", \"future_key\": 1, \"rgb\": 1, \"operator\": \"ann\", \"kind\": \"scan\"",
		    w, sizeof w);
	assert_string_equal(w, "");
	/* the key stays in the manifest */
	char text[] = "{\"format\": \"swatch-scan/1\", \"frames\": [" F(0) "," F(1) "," F(2) "], \"msk\": \"m.png\"}";
	struct scan s;
	struct sw_err err = { 0 };
	assert_int_equal(scan_load_text("/nowhere", text, strlen(text), &s, 0, &err), 0);
	assert_non_null(json_object_get(s.root, "msk"));
	assert_int_equal(s.mask[0], '\0');
	scan_free(&s);
}

static void test_build_and_save(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("build");
	struct scan s;
	struct sw_err err = { 0 };
	scan_init(&s, dir, "2026-12-13T19-40-00-linen");
	assert_int_equal(scan_add_frame(&s, ROLE_DARK, -1, BACKDROP_NONE, "frames/dark.png", &err), 0);
	assert_int_equal(scan_add_frame(&s, ROLE_LIGHT, 0, BACKDROP_NONE, "frames/light-0.png", &err), 0);
	assert_int_equal(scan_add_frame(&s, ROLE_LIGHT, 0, BACKDROP_NONE, "frames/light-0b.png", &err), -1);
	assert_int_equal(scan_add_frame(&s, ROLE_BACKDROP, -1, BACKDROP_WHITE, "frames/bw.png", &err), 0);
	scan_set(&s, "error", json_string("camera failed at shot 3"));
	assert_int_equal(scan_save(&s, &err), 0);
	scan_free(&s);
	/* Only one light so far: a partial load accepts it. */
	assert_int_equal(scan_load(dir, &s, 0, &err), -1);
	assert_int_equal(scan_load(dir, &s, SCAN_PARTIAL, &err), 0);
	assert_string_equal(s.status, "capturing");
	assert_string_equal(json_string_value(json_object_get(s.root, "error")), "camera failed at shot 3");
	assert_int_equal(s.nframes, 3);
	scan_free(&s);
}

static void test_labels(void **state)
{
	(void)state;
	assert_true(scan_label_ok("linen"));
	assert_true(scan_label_ok("burlap_2.v3-final"));
	assert_false(scan_label_ok(""));
	assert_false(scan_label_ok(".hidden"));
	assert_false(scan_label_ok(".."));
	assert_false(scan_label_ok("a/b"));
	assert_false(scan_label_ok("a b"));
	assert_false(scan_label_ok("caf\xc3\xa9"));
	char longl[80];
	memset(longl, 'a', sizeof longl);
	longl[64] = '\0';
	assert_true(scan_label_ok(longl));
	longl[64] = 'a';
	longl[65] = '\0';
	assert_false(scan_label_ok(longl));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_valid),
		cmocka_unit_test(test_errors),
		cmocka_unit_test(test_near_misses),
		cmocka_unit_test(test_build_and_save),
		cmocka_unit_test(test_labels),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
