/* test_framecheck.c: the camera-moved check on real synthetic rigs: a change of light alone
 * (the weave's shading, the sphere's reflections) is not movement, at several frame sizes and
 * weaves; the same frames shifted by a few pixels are. */
#include <math.h>
#include <setjmp.h>
#include <stdint.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <cmocka.h>

#include "capture/framecheck.h"
#include "synth/synth.h"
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

/* Runs the checks over a perforated synthetic scan as the sequencer shoots it: the dark frame,
 * the light frames, the black then the white backdrop frame (every light on, the swatch over a
 * sheet), each cut to window (x, y, w, h; NULL: whole; a window's light frames are checked
 * but may fail). The frame named `moved` (or none, NULL)
 * is shifted by (dx, dy) px. Returns the index
 * of the frame that failed (0 dark, 1.. lights, then the backdrops) with its message in msg,
 * or -1; *worst gets the largest shift a backdrop frame measured. */
static int run_perforated(enum synth_weave weave, int jpeg, const int *window, const char *moved, int dx, int dy,
			  char *msg, size_t size, double *worst)
{
	static char made[4][2][4096]; /* each weave's scan, synthesized once */
	char *dir = made[weave][jpeg != 0];
	struct synth_opts so;
	synth_opts_default(&so);
	so.weave = weave;
	so.holes = 1;
	so.jpeg = jpeg;
	so.w = 384;
	so.h = 256;
	struct sw_err err = { { 0 }, 0 };
	if (!dir[0]) {
		snprintf(dir, sizeof made[0][0], "%s", tu_tmpdir("framecheck-perforated"));
		if (synth_scan(dir, &so, &err))
			fail_msg("synth: %s", err.msg);
	}
	struct fc_opts o;
	fc_opts_default(&o);
	struct fc_state st;
	fc_init(&st);
	int failed = -1, n = so.lights + 3;
	*worst = -1;
	for (int i = 0; i < n && failed < 0; i++) {
		char name[32], path[4096];
		enum frame_role role = i == 0 ? ROLE_DARK : i <= so.lights ? ROLE_LIGHT : ROLE_BACKDROP;
		enum backdrop bd = i == so.lights + 1 ? BACKDROP_BLACK : i == so.lights + 2 ? BACKDROP_WHITE : BACKDROP_NONE;
		if (role == ROLE_DARK)
			snprintf(name, sizeof name, "dark");
		else if (role == ROLE_LIGHT)
			snprintf(name, sizeof name, "light-%d", i - 1);
		else
			snprintf(name, sizeof name, "backdrop-%s", scan_backdrop_name(bd));
		snprintf(path, sizeof path, "%s/frames/%s.%s", dir, name, jpeg ? "jpg" : "png");
		struct img im, sh;
		if (img_load(path, &im, NULL, &err))
			fail_msg("%s", err.msg);
		if (window) {
			struct img cut;
			size_t px = img_type_size(im.type) * (size_t)im.c;
			assert_int_equal(img_alloc(&cut, window[2], window[3], im.c, im.type, &err), 0);
			for (int y = 0; y < window[3]; y++)
				memcpy((char *)cut.data + (size_t)y * (size_t)window[2] * px,
				       (const char *)im.data + ((size_t)(y + window[1]) * (size_t)im.w + (size_t)window[0]) * px,
				       (size_t)window[2] * px);
			img_free(&im);
			im = cut;
		}
		if (moved && strcmp(moved, name) == 0) {
			shifted(&im, dx, dy, &sh);
			img_free(&im);
			im = sh;
		}
		struct fc_report r;
		/* (in a window of weave alone, light frames have nothing below the weave to match:
		 * their check is not what a window tests) */
		if (fc_check(&st, &o, &im, role, i - 1, bd, &r, &err) && !(window && role == ROLE_LIGHT)) {
			snprintf(msg, size, "%s", err.msg);
			failed = i;
		}
		if (role == ROLE_BACKDROP) {
			assert_true(r.shift_px >= 0); /* it was measured */
			*worst = r.shift_px > *worst ? r.shift_px : *worst;
		}
		img_free(&im);
	}
	fc_fini(&st);
	return failed;
}

/* A backdrop frame is not a relit light frame: the black one is measured against the light
 * frames' sum (lit alike, every light on), the white one against the black one, on where
 * edges are (the holes and the swatch's outline change sign between backdrops), and a weave's
 * repeat is not a shift. Burlap used to fail here ("the camera moved 20.2 px since light 5"). */
static void test_backdrops_are_not_movement(void **state)
{
	(void)state;
	static const struct { enum synth_weave weave; int jpeg; } cases[] = {
		{ WEAVE_BURLAP, 0 }, { WEAVE_BURLAP, 1 }, { WEAVE_PLAIN, 0 }, { WEAVE_TWILL, 0 }, { WEAVE_KNIT, 0 },
	};
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		char msg[256] = "";
		double worst;
		int failed = run_perforated(cases[i].weave, cases[i].jpeg, NULL, NULL, 0, 0, msg, sizeof msg, &worst);
		printf("  %s with holes%s, camera still: backdrops' largest apparent shift %.2f px %s\n",
		       synth_weave_name(cases[i].weave), cases[i].jpeg ? " (JPEG)" : "", worst, msg);
		assert_int_equal(failed, -1);
		assert_true(worst < 1.0);
	}
}

/* Weave alone, nothing else in view (a window inside the swatch): the backdrops' correlation
 * has a peak at every repeat of the weave's edges, nearly equal; that one of them is the
 * highest is no shift (a plain weave's read 11.5 px before the nearest such peak was taken). */
static void test_weave_repeat_is_not_movement(void **state)
{
	(void)state;
	static const int window[4] = { 40, 30, 256, 192 };
	static const enum synth_weave weaves[] = { WEAVE_PLAIN, WEAVE_BURLAP, WEAVE_TWILL, WEAVE_KNIT };
	for (size_t i = 0; i < sizeof weaves / sizeof *weaves; i++) {
		char msg[256] = "";
		double worst;
		int failed = run_perforated(weaves[i], 0, window, NULL, 0, 0, msg, sizeof msg, &worst);
		printf("  %s with holes, weave alone in view, camera still: backdrops' largest apparent shift "
		       "%.2f px %s\n", synth_weave_name(weaves[i]), worst, msg);
		assert_int_equal(failed, -1);
		assert_true(worst < 1.0);
	}
}

/* A camera moved before either backdrop frame is caught, the shift and the reference named. */
static void test_backdrop_movement_is_caught(void **state)
{
	(void)state;
	char msg[256] = "";
	double worst;
	int failed = run_perforated(WEAVE_BURLAP, 0, NULL, "backdrop-black", 6, 3, msg, sizeof msg, &worst);
	printf("  burlap, camera moved (6, 3) px before the black backdrop: %s\n", msg);
	assert_int_equal(failed, 7);
	assert_non_null(strstr(msg, "the backdrop black frame: the camera moved 6.7 px (+6.0, +3.0) since the light frames"));
	failed = run_perforated(WEAVE_BURLAP, 0, NULL, "backdrop-white", -4, 3, msg, sizeof msg, &worst);
	printf("  burlap, camera moved (-4, 3) px before the white backdrop: %s\n", msg);
	assert_int_equal(failed, 8);
	assert_non_null(strstr(msg, "the backdrop white frame: the camera moved 5.0 px (-4.0, +3.0) since the backdrop black frame"));
	failed = run_perforated(WEAVE_TWILL, 0, NULL, "backdrop-white", 0, 9, msg, sizeof msg, &worst);
	printf("  twill with holes, camera moved (0, 9) px before the white backdrop: %s\n", msg);
	assert_int_equal(failed, 8);
	assert_non_null(strstr(msg, "the camera moved 9.0 px ("));
	assert_non_null(strstr(msg, ".0, +9.0) since the backdrop black frame"));
}

/* The mean luminance and the saturated fraction the check reports, against their definition
 * (luminance 0.2126 R + 0.7152 G + 0.0722 B of full scale; saturated: any channel at or over
 * the level), for 8-bit, 16-bit and float frames, one channel and three, on sizes that leave
 * partial reduced rows and columns. */
static void test_measurements(void **state)
{
	(void)state;
	const enum img_type types[3] = { IMG_U8, IMG_U16, IMG_F32 };
	const int sizes[2][2] = { { 1031, 517 }, { 700, 1300 } };
	uint32_t r = 99;
	for (int t = 0; t < 3; t++)
		for (int c = 1; c <= 3; c += 2)
			for (int z = 0; z < 2; z++) {
				const int w = sizes[z][0], h = sizes[z][1];
				struct img im;
				struct sw_err err;
				assert_int_equal(img_alloc(&im, w, h, c, types[t], &err), 0);
				const double fs = types[t] == IMG_U8 ? 255 : types[t] == IMG_U16 ? 65535 : 1;
				double sum = 0;
				size_t nsat = 0, n = (size_t)w * (size_t)h;
				for (size_t i = 0; i < n; i++) {
					double v[3];
					int sat = 0;
					for (int ch = 0; ch < c; ch++) {
						r = r * 1664525u + 1013904223u;
						double u = (double)(r >> 8) / 16777216.0; /* [0, 1) */
						u = u < 0.9 ? u * 0.8 : 1.0;              /* a tenth at full scale */
						size_t k = i * (size_t)c + (size_t)ch;
						if (types[t] == IMG_U8)
							v[ch] = ((uint8_t *)im.data)[k] = (uint8_t)(u * 255);
						else if (types[t] == IMG_U16)
							v[ch] = ((uint16_t *)im.data)[k] = (uint16_t)(u * 65535);
						else
							v[ch] = ((float *)im.data)[k] = (float)u;
						sat |= v[ch] >= 0.98 * fs;
					}
					sum += (c == 3 ? 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2] : v[0]) / fs;
					nsat += (size_t)sat;
				}
				struct fc_state st;
				struct fc_opts o;
				struct fc_report rep;
				fc_init(&st);
				fc_opts_default(&o);
				o.max_saturated = 1;
				assert_int_equal(fc_check(&st, &o, &im, ROLE_LIGHT, 0, BACKDROP_NONE, &rep, &err), 0);
				assert_true(fabs(rep.mean - sum / (double)n) < 1e-12);
				assert_true(rep.saturated == (double)nsat / (double)n);
				assert_true(rep.saturated > 0.05);
				fc_fini(&st);
				/* band by band, as the stream decodes: bands of 37 rows, the first two
				 * given twice (a decode started over) */
				struct fc_meas m;
				struct fc_report rb;
				fc_init(&st);
				assert_int_equal(fc_meas_begin(&m, &o, w, h, &err), 0);
				for (int pass = 0; pass < 2; pass++)
					for (int y0 = 0; y0 < (pass ? h : 74); y0 += 37) {
						struct img band = im;
						band.h = y0 + 37 < h ? 37 : h - y0;
						band.data = (char *)im.data + (size_t)y0 * w * c * img_type_size(im.type);
						assert_int_equal(fc_meas_rows(&m, &band, y0), 0);
					}
				assert_int_equal(fc_check_measured(&st, &o, &m, ROLE_LIGHT, 0, BACKDROP_NONE, &rb, &err), 0);
				assert_true(fabs(rb.mean - rep.mean) < 1e-12);
				assert_true(rb.saturated == rep.saturated);
				fc_fini(&st);
				/* a band out of turn is refused; a frame not measured to its end is
				 * reported, naming the light */
				fc_init(&st);
				assert_int_equal(fc_meas_begin(&m, &o, w, h, &err), 0);
				struct img top = im;
				top.h = 10;
				assert_int_equal(fc_meas_rows(&m, &top, 0), 0);
				assert_int_equal(fc_meas_rows(&m, &top, 20), -1);
				assert_int_equal(fc_check_measured(&st, &o, &m, ROLE_LIGHT, 4, BACKDROP_NONE, &rb, &err), -1);
				assert_non_null(strstr(err.msg, "light 4"));
				fc_fini(&st);
				img_free(&im);
			}
}

/* Backlight mode on the rendered burlap (tests/scenes/burlap-holes): the dark frame, the light
 * frames, the backdrop pair with the front lights off: panel off (a dark frame), then the
 * panel alone; the panel frame shifted (dx, dy). Returns the index that failed or -1; *shift
 * and *dark_shift get the two backdrop frames' measured shifts (-1: not measured). Neither is
 * measured today: the dark one has nothing to match and, as the reference of the other, leaves
 * it nothing either (matched against the light frames' sum instead, the panel frame read 4 px
 * with the camera still: a silhouette is not the lit swatch). */
static int run_backlit(int dx, int dy, char *msg, size_t size, double *shift, double *dark_shift)
{
	const char *src = getenv("SWATCH_SRC");
	char dir[4096];
	snprintf(dir, sizeof dir, "%s/tests/scenes/burlap-holes/frames", src && *src ? src : ".");
	const char *names[9] = { "dark", "light-0", "light-1", "light-2", "light-3", "light-4", "light-5", "dark",
				 "backlight" };
	struct fc_opts o;
	fc_opts_default(&o);
	struct fc_state st;
	fc_init(&st);
	struct sw_err err = { { 0 }, 0 };
	int failed = -1;
	for (int i = 0; i < 9 && failed < 0; i++) {
		enum frame_role role = i == 0 ? ROLE_DARK : i <= 6 ? ROLE_LIGHT : ROLE_BACKDROP;
		enum backdrop bd = i == 7 ? BACKDROP_BLACK : i == 8 ? BACKDROP_WHITE : BACKDROP_NONE;
		char path[4300];
		snprintf(path, sizeof path, "%s/%s.png", dir, names[i]);
		struct img im, sh;
		if (img_load(path, &im, NULL, &err))
			fail_msg("%s", err.msg);
		if (i == 8 && (dx || dy)) {
			shifted(&im, dx, dy, &sh);
			img_free(&im);
			im = sh;
		}
		struct fc_report r;
		if (fc_check(&st, &o, &im, role, i - 1, bd, &r, &err)) {
			snprintf(msg, size, "%s", err.msg);
			failed = i;
		}
		if (i == 7)
			*dark_shift = r.shift_px;
		if (i == 8)
			*shift = r.shift_px;
		img_free(&im);
	}
	fc_fini(&st);
	return failed;
}

static void test_backlit_backdrops(void **state)
{
	(void)state;
	char msg[256] = "";
	double shift = -2, dark = -2;
	int failed = run_backlit(0, 0, msg, sizeof msg, &shift, &dark);
	printf("  rendered burlap, backlight, camera still: panel off shift %.2f, panel frame shift %.2f px %s\n",
	       dark, shift, msg);
	/* a camera that did not move is not refused */
	assert_int_equal(failed, -1);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_measurements),
		cmocka_unit_test(test_light_change_is_not_movement),
		cmocka_unit_test(test_movement_is_caught),
		cmocka_unit_test(test_backdrops_are_not_movement),
		cmocka_unit_test(test_backdrop_movement_is_caught),
		cmocka_unit_test(test_weave_repeat_is_not_movement),
		cmocka_unit_test(test_backlit_backdrops),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
