/* test_matte_scenes.c: the alpha matte on the committed Blender Cycles render of a perforated
 * jute weave 10 mm over its backdrop (tests/scenes/burlap-holes, docs/ACCURACY.md), against the
 * renderer's coverage (truth/alpha.png), over the scan's mask:
 *
 * - lit cards (scan "backdrop": "operator"): `backdrop-white` every light on over a white card,
 *   `backdrop-black` the same over a black one. The swatch shadows the card, so the
 *   straightforward triangulation matte (bare backdrops fitted where they are seen bare)
 *   finds the holes half shut; the shadow model must not.
 * - backlight ("backdrop": "backlight"): the emissive panel alone, front lights off
 *   (`backlight.png`), over the dark frame (`dark.png`: zeros, what a path tracer gives with
 *   no light).
 *
 * Each as linear 16-bit PNG and as 8-bit sRGB JPEG: the lit cards' JPEGs are Blender's; the
 * backlight frame has no JPEG from Blender, so its JPEG is made here (sRGB curve, OpenCV's
 * encoder at its default quality 95) and the dark frame's too. Bounds: alpha MAE <= 0.03, the
 * open fraction (alpha < 0.5) within 2 points of the truth's; the straightforward matte's
 * figures are printed beside, and on lit cards it must be the worse (MAE over 0.05). */
#include <limits.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "img/img.h"
#include "maps/gltf.h"
#include "scan/scan.h"
#include "solve/matte.h"
#include "testutil.h"

static char scene[4096];

/* An image file as linear float (sRGB decoded when srgb). */
static void load_linear(const char *path, int srgb, struct img *out)
{
	struct sw_err err = { { 0 }, 0 };
	struct img raw;
	if (img_load(path, &raw, NULL, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(img_to_float(&raw, out, &err), 0);
	img_free(&raw);
	if (srgb)
		img_srgb_to_linear(out);
}

static void link_or_copy(const char *from, const char *to)
{
	unlink(to);
	if (symlink(from, to))
		fail_msg("symlink %s -> %s failed", to, from);
}

/* Writes a linear frame as an sRGB JPEG. */
static void write_jpeg(const char *from, const char *to)
{
	struct img f;
	struct sw_err err = { { 0 }, 0 };
	load_linear(from, 0, &f);
	img_linear_to_srgb(&f);
	if (img_write(to, &f, &err))
		fail_msg("%s", err.msg);
	img_free(&f);
}

struct figures {
	double mae, open, truth_open, tri_mae, tri_open;
	double frame_mae; /* over the whole frame */
	float far_max;    /* the largest alpha 4 px or more from the swatch's coverage */
	char gltf_mode[16]; /* glTF alphaMode of a window inside the swatch */
};

static int use_mask = 1; /* 0: the matte is given no mask */

/* The matte of a scan folder made of the scene's truth grid: white and black frames (files
 * under dir), mode "operator" or "backlight". */
static void measure(const char *dir, const char *white, const char *black, int srgb, const char *mode,
		    struct figures *fg, json_t *info)
{
	struct sw_err err = { { 0 }, 0 };
	char path[4400];
	struct img truth, maskim;
	snprintf(path, sizeof path, "%s/truth/alpha.png", scene);
	load_linear(path, 0, &truth);
	snprintf(path, sizeof path, "%s/swatch-mask.png", scene);
	load_linear(path, 0, &maskim);
	const int w = truth.w, h = truth.h;
	const size_t n = (size_t)w * h;

	struct scan s;
	scan_init(&s, dir, "matte-scene");
	s.srgb = srgb;
	scan_set(&s, "backdrop", json_string(mode));
	assert_int_equal(scan_add_frame(&s, ROLE_BACKDROP, -1, BACKDROP_WHITE, white, &err), 0);
	assert_int_equal(scan_add_frame(&s, ROLE_BACKDROP, -1, BACKDROP_BLACK, black, &err), 0);
	struct material m;
	memset(&m, 0, sizeof m);
	assert_int_equal(img_alloc(&m.normal, w, h, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&m.albedo, w, h, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&m.mask, w, h, 1, IMG_F32, &err), 0);
	for (size_t i = 0; i < n; i++) {
		float *nn = (float *)m.normal.data + 3 * i, *al = (float *)m.albedo.data + 3 * i;
		nn[0] = nn[1] = 0;
		nn[2] = 1;
		al[0] = al[1] = al[2] = 0.5f;
		((float *)m.mask.data)[i] = ((const float *)maskim.data)[i * (size_t)maskim.c];
	}
	struct img keep = m.mask;
	if (!use_mask)
		memset(&m.mask, 0, sizeof m.mask);
	int r = matte_from_scan(&s, &m, info, &err);
	if (r < 0)
		fail_msg("%s", err.msg);
	assert_int_equal(r, 1);

	/* the straightforward triangulation: bare backdrops fitted where seen bare */
	struct img iw, ib, bw, bb, tri;
	double bare;
	snprintf(path, sizeof path, "%s/%s", dir, white);
	load_linear(path, srgb, &iw);
	snprintf(path, sizeof path, "%s/%s", dir, black);
	load_linear(path, srgb, &ib);
	assert_int_equal(matte_estimate_backdrops(&iw, &ib, &bw, &bb, &bare, &err), 0);
	assert_int_equal(matte_triangulate(&iw, &ib, &bw, &bb, &tri, &err), 0);

	double e = 0, et = 0;
	size_t cnt = 0, open = 0, topen = 0, triopen = 0;
	for (size_t i = 0; i < n; i++) {
		if (((const float *)keep.data)[i] < 0.5f)
			continue;
		float t = ((const float *)truth.data)[i * (size_t)truth.c], a = ((const float *)m.alpha.data)[i];
		float ta = ((const float *)tri.data)[i];
		e += fabs(a - t);
		et += fabs(ta - t);
		open += a < 0.5f;
		topen += t < 0.5f;
		triopen += ta < 0.5f;
		cnt++;
	}
	assert_true(cnt > 1000);
	double ef = 0;
	fg->far_max = 0;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			size_t i = (size_t)y * w + x;
			float a = ((const float *)m.alpha.data)[i];
			ef += fabs(a - ((const float *)truth.data)[i * (size_t)truth.c]);
			int near = 0;
			for (int dy = -4; dy <= 4 && !near; dy++)
				for (int dx = -4; dx <= 4 && !near; dx++) {
					int xx = x + dx, yy = y + dy;
					near = xx >= 0 && yy >= 0 && xx < w && yy < h &&
					       ((const float *)truth.data)[((size_t)yy * w + xx) * (size_t)truth.c] > 0;
				}
			if (!near && a > fg->far_max)
				fg->far_max = a;
		}
	fg->frame_mae = ef / (double)n;
	fg->mae = e / (double)cnt;
	fg->tri_mae = et / (double)cnt;
	fg->open = (double)open / (double)cnt;
	fg->truth_open = (double)topen / (double)cnt;
	fg->tri_open = (double)triopen / (double)cnt;
	img_free(&iw);
	img_free(&ib);
	img_free(&bw);
	img_free(&bb);
	img_free(&tri);
	img_free(&truth);
	img_free(&maskim);
	/* a window inside the swatch, as a tile is: the glTF cuts its holes out (MASK) */
	struct img win;
	const int x0 = 40, y0 = 40, ww = 200, wh = 280;
	assert_true(w >= x0 + ww && h >= y0 + wh);
	assert_int_equal(img_alloc(&win, ww, wh, 1, IMG_F32, &err), 0);
	for (int y = 0; y < wh; y++)
		memcpy(img_f32(&win, 0, y), img_f32(&m.alpha, x0, y + y0), (size_t)ww * sizeof(float));
	snprintf(fg->gltf_mode, sizeof fg->gltf_mode, "%s", gltf_alpha_mode(&win));
	img_free(&win);
	if (!use_mask)
		m.mask = keep;
	material_free(&m);
	scan_free(&s);
}

static void run_case(const char *name, const char *white, const char *black, int srgb, const char *mode)
{
	const char *dir = tu_tmpdir("matte-scenes");
	char from[4400], to[4400];
	const char *files[2] = { white, black };
	for (int i = 0; i < 2; i++) {
		snprintf(to, sizeof to, "%s/%s", dir, files[i]);
		if (strstr(files[i], "-made.jpg")) {
			/* a JPEG of a linear frame that Blender gave as PNG only */
			char base[256];
			snprintf(base, sizeof base, "%s", files[i]);
			*strstr(base, "-made.jpg") = '\0';
			snprintf(from, sizeof from, "%s/frames/%s.png", scene, base);
			write_jpeg(from, to);
		} else {
			snprintf(from, sizeof from, "%s/frames/%s", scene, files[i]);
			link_or_copy(from, to);
		}
	}
	struct figures fg;
	json_t *info = json_object();
	measure(dir, white, black, srgb, mode, &fg, info);
	printf("  %-28s alpha MAE %.4f (triangulation %.4f), open %.1f%% (triangulation %.1f%%, truth %.1f%%); "
	       "model %s; swatch from %s: whole frame MAE %.4f, largest alpha away from the swatch %.3f\n",
	       name, fg.mae, fg.tri_mae, 100 * fg.open, 100 * fg.tri_open, 100 * fg.truth_open,
	       json_string_value(json_object_get(info, "model")), json_string_value(json_object_get(info, "swatch")),
	       fg.frame_mae, fg.far_max);
	printf("    glTF alphaMode of a window inside the swatch: %s\n", fg.gltf_mode);
	assert_string_equal(fg.gltf_mode, "MASK");
	/* the table and the bead never leak in */
	assert_true(fg.far_max == 0);
	assert_string_equal(json_string_value(json_object_get(info, "swatch")), use_mask ? "mask" : "enclosed");
	assert_string_equal(json_string_value(json_object_get(info, "backdrop_mode")), mode);
	if (use_mask) {
		assert_string_equal(json_string_value(json_object_get(info, "over")), "mask");
		assert_true(fabs(json_number_value(json_object_get(info, "open_fraction")) - fg.open) < 1e-9);
	} else {
		assert_true(fg.frame_mae <= 0.03);
	}
	assert_true(fg.mae <= 0.03);
	assert_true(fabs(fg.open - fg.truth_open) <= 0.02);
	if (!strcmp(mode, "operator")) {
		/* the swatch's shadow on the card is what the straightforward matte misses */
		assert_string_equal(json_string_value(json_object_get(info, "model")), "shadow");
		assert_true(fg.tri_mae > 0.05);
		assert_true(fg.tri_open < fg.truth_open - 0.04);
	} else {
		assert_string_equal(json_string_value(json_object_get(info, "model")), "triangulation");
	}
	json_decref(info);
}

static void test_lit_cards(void **state)
{
	(void)state;
	run_case("lit cards, linear PNG", "backdrop-white.png", "backdrop-black.png", 0, "operator");
	run_case("lit cards, JPEG (Blender's)", "backdrop-white.jpg", "backdrop-black.jpg", 1, "operator");
}

static void test_backlight(void **state)
{
	(void)state;
	run_case("backlight, linear PNG", "backlight.png", "dark.png", 0, "backlight");
	run_case("backlight, JPEG (made here)", "backlight-made.jpg", "dark-made.jpg", 1, "backlight");
}

/* No mask: the swatch is what the bare backdrop encloses; outside it (the table past the
 * card, the bead mirroring the card) alpha is 0. */
static void test_no_mask(void **state)
{
	(void)state;
	use_mask = 0;
	run_case("lit cards, no mask", "backdrop-white.png", "backdrop-black.png", 0, "operator");
	run_case("backlight, no mask", "backlight.png", "dark.png", 0, "backlight");
	use_mask = 1;
}

/* A sheer fabric (alpha 0.6 everywhere) blends; holes in it would not make it a mask. */
static void test_gltf_modes(void **state)
{
	(void)state;
	struct img a;
	assert_int_equal(img_alloc(&a, 64, 64, 1, IMG_F32, NULL), 0);
	for (int y = 0; y < 64; y++)
		for (int x = 0; x < 64; x++)
			*img_f32(&a, x, y) = (x % 16 < 4 && y % 16 < 4) ? 0.0f : 0.6f;
	assert_string_equal(gltf_alpha_mode(&a), "BLEND");
	for (int y = 0; y < 64; y++)
		for (int x = 0; x < 64; x++)
			*img_f32(&a, x, y) = 1.0f;
	assert_string_equal(gltf_alpha_mode(&a), "OPAQUE");
	img_free(&a);
}

/* A scan whose "backdrop" is neither mode is refused, naming the value; nothing is lost. */
static void test_bad_mode(void **state)
{
	(void)state;
	struct scan s;
	struct material m;
	struct sw_err err = { { 0 }, 0 };
	memset(&m, 0, sizeof m);
	assert_int_equal(img_alloc(&m.normal, 8, 8, 3, IMG_F32, &err), 0);
	scan_init(&s, tu_tmpdir("matte-bad-mode"), "bad");
	assert_int_equal(scan_add_frame(&s, ROLE_BACKDROP, -1, BACKDROP_WHITE, "w.png", &err), 0);
	assert_int_equal(scan_add_frame(&s, ROLE_BACKDROP, -1, BACKDROP_BLACK, "b.png", &err), 0);
	scan_set(&s, "backdrop", json_string("backlit"));
	assert_int_equal(matte_from_scan(&s, &m, NULL, &err), -1);
	assert_non_null(strstr(err.msg, "'backlit'"));
	scan_set(&s, "backdrop", json_integer(2));
	assert_int_equal(matte_from_scan(&s, &m, NULL, &err), -1);
	assert_non_null(strstr(err.msg, "not a string"));
	assert_non_null(m.normal.data);
	material_free(&m);
	scan_free(&s);
}

int main(void)
{
	const char *src = getenv("SWATCH_SRC");
	char rel[4200], probe[4200];
	snprintf(rel, sizeof rel, "%s/tests/scenes/burlap-holes", src && *src ? src : ".");
	/* absolute: the scan folders link to its frames */
	if (!realpath(rel, scene))
		snprintf(scene, sizeof scene, "%s", rel);
	snprintf(probe, sizeof probe, "%s/truth/alpha.png", scene);
	if (access(probe, R_OK)) {
		printf("SKIP: %s is missing\n", probe);
		return 77;
	}
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_lit_cards),
		cmocka_unit_test(test_backlight),
		cmocka_unit_test(test_no_mask),
		cmocka_unit_test(test_gltf_modes),
		cmocka_unit_test(test_bad_mode),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
