/* test_check.c: the leave-one-light-out check on in-memory synthetic scans: a Lambertian
 * scan gives high PSNR for every light and flags none; a frame swapped for another light's
 * is flagged, alone; the contact sheet has a row per light, a title and column heads, and
 * a label per row (the light, its PSNR; the worst amber, a flagged one red); check.json has
 * the contract's keys. The solve is the plain least-squares one (check_solve_lstsq). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <cmocka.h>

#include "render/check.h"
#include "render/render.h"

#define PI 3.14159265358979323846
#define NL 6

static const double L6[NL][3] = {
	{ 0.62, 0.10, 0.78 }, { 0.25, 0.58, 0.77 }, { -0.40, 0.45, 0.80 },
	{ -0.64, -0.12, 0.76 }, { -0.20, -0.60, 0.77 }, { 0.38, -0.46, 0.80 },
};

static double gauss(unsigned long long *s)
{
	*s = *s * 6364136223846793005ull + 1442695040888963407ull;
	double u1 = ((*s >> 11) + 1.0) / 9007199254740993.0;
	*s = *s * 6364136223846793005ull + 1442695040888963407ull;
	double u2 = (*s >> 11) / 9007199254740992.0;
	return sqrt(-2 * log(u1)) * cos(2 * PI * u2);
}

struct scene {
	double lights[NL][3];
	struct img frames[NL];
	const struct img *fp[NL];
};

/* Bumpy Lambertian maps (slopes under 30 degrees, so no light is in attached shadow) and
 * their frames under the six lights with noise sigma. */
static void make_scene(struct scene *s, int w, int h, double sigma)
{
	struct sw_err err;
	unsigned long long seed = 42;
	for (int k = 0; k < NL; k++) {
		double l = sqrt(L6[k][0] * L6[k][0] + L6[k][1] * L6[k][1] + L6[k][2] * L6[k][2]);
		for (int c = 0; c < 3; c++)
			s->lights[k][c] = L6[k][c] / l;
		assert_int_equal(img_alloc(&s->frames[k], w, h, 3, IMG_F32, &err), 0);
		s->fp[k] = &s->frames[k];
	}
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			double fx = 2 * PI * x / 24.0, fy = 2 * PI * y / 17.0;
			double n[3] = { 0.35 * sin(fx) * cos(fy), 0.3 * cos(fx + fy), 1 };
			double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
			double a[3] = { 0.45 + 0.2 * sin(fx / 3), 0.35, 0.25 + 0.15 * cos(fy / 2) };
			for (int k = 0; k < NL; k++) {
				double d = (n[0] * s->lights[k][0] + n[1] * s->lights[k][1] + n[2] * s->lights[k][2]) / nl;
				for (int c = 0; c < 3; c++)
					img_f32(&s->frames[k], x, y)[c] = (float)(a[c] * (d > 0 ? d : 0) + sigma * gauss(&seed));
			}
		}
}

static void free_scene(struct scene *s)
{
	for (int k = 0; k < NL; k++)
		img_free(&s->frames[k]);
}

/* Pixels of text in [x0, x1) x [y0, y1) of the sheet (the background is black): all, and
 * those drawn in red and in amber. */
struct ink {
	int all, red, amber;
};

static struct ink ink_in(const struct img *sheet, int x0, int y0, int x1, int y1)
{
	struct ink k = { 0, 0, 0 };
	for (int y = y0; y < y1; y++)
		for (int x = x0; x < x1; x++) {
			const float *p = img_f32(sheet, x, y);
			if (p[0] < 0.3f && p[1] < 0.3f && p[2] < 0.3f)
				continue;
			k.all++;
			k.red += p[0] > 0.5f && p[1] < 0.15f;
			k.amber += p[0] > 0.5f && p[1] > 0.25f && p[1] < 0.6f && p[2] < 0.15f;
		}
	return k;
}

/* The sheet's words: a title and column heads above the thumbnails, a label left of each
 * row, different for every light; the label of light `red` (-1: none) red, of the worst
 * light (when not flagged) amber, the others neither. */
static void assert_labelled(const struct img *sheet, const struct check_result *r,
			    const struct check_sheet_layout *L, int red)
{
	struct ink title = ink_in(sheet, 0, 0, sheet->w, L->y0 - L->line);
	assert_true(title.all > 200);
	for (int c = 0; c < 3; c++) {
		int x = L->x0 + c * (L->tw + 4);
		assert_true(ink_in(sheet, x, L->y0 - L->line - 2, x + L->tw, L->y0).all > 20);
	}
	for (int k = 0; k < r->n; k++) {
		int y = L->y0 + k * (L->th + 4);
		struct ink lab = ink_in(sheet, 4, y, L->x0 - 4, y + L->th);
		print_message("row %d label: %d text pixels, %d red, %d amber\n", k, lab.all, lab.red, lab.amber);
		assert_true(lab.all > 40);
		assert_int_equal(lab.red > 10, k == red);
		assert_int_equal(lab.amber > 10, k == r->worst && k != red);
		if (k > 0) {
			/* another light's label: another index and figure */
			int yp = y - (L->th + 4), diff = 0;
			for (int yy = 0; yy < L->th; yy++)
				for (int x = 4; x < L->x0 - 4; x++)
					diff += fabsf(img_f32(sheet, x, y + yy)[0] - img_f32(sheet, x, yp + yy)[0]) > 0.3f;
			assert_true(diff > 10);
		}
	}
}

static void test_lambertian_scan_passes(void **state)
{
	(void)state;
	struct scene s;
	make_scene(&s, 120, 90, 0.004);
	struct check_input in = { .n = NL, .frames = s.fp, .lights = (const double (*)[3])s.lights };
	struct check_result r;
	struct img sheet;
	struct sw_err err;
	if (check_run(&in, check_solve_lstsq, NULL, &r, &sheet, 60, &err))
		fail_msg("%s", err.msg);
	for (int k = 0; k < NL; k++) {
		print_message("light %d: rmse %.5f psnr %.2f dB%s\n", k, r.lights[k].rmse,
			      r.lights[k].psnr, r.lights[k].flagged ? " FLAGGED" : "");
		assert_true(r.lights[k].psnr > 40.0);
		assert_false(r.lights[k].flagged);
		assert_int_equal(r.lights[k].pixels, 120 * 90);
	}
	assert_int_equal(r.nflagged, 0);
	struct check_sheet_layout L;
	check_sheet_layout(NL, 120, 90, 60, &L);
	assert_int_equal(L.tw, 60);
	assert_int_equal(L.th, 45);
	assert_int_equal(sheet.w, L.x0 + 3 * (60 + 4));
	assert_int_equal(sheet.h, L.y0 + NL * (45 + 4));
	assert_true(L.x0 > 40 && L.y0 > 3 * 9);  /* room for the labels and the heads */
	assert_labelled(&sheet, &r, &L, -1);
	char lines[3][32];
	assert_int_equal(check_sheet_label(&r, r.worst, lines), 1);
	assert_string_equal(lines[2], "worst");
	json_t *j = check_result_json(&r, 0);
	assert_true(json_is_true(json_object_get(j, "ok")));
	assert_int_equal(json_array_size(json_object_get(j, "lights")), NL);
	json_t *l0 = json_array_get(json_object_get(j, "lights"), 0);
	assert_int_equal(json_integer_value(json_object_get(l0, "index")), 0);
	assert_true(json_is_number(json_object_get(l0, "rmse")));
	assert_true(json_is_number(json_object_get(l0, "psnr")));
	json_decref(j);
	img_free(&sheet);
	free_scene(&s);
}

static void test_swapped_frame_is_flagged(void **state)
{
	(void)state;
	struct scene s;
	make_scene(&s, 120, 90, 0.004);
	/* frame 2 holds a copy of light 4's photograph */
	memcpy(s.frames[2].data, s.frames[4].data, img_bytes(&s.frames[2]));
	int index[NL] = { 10, 11, 12, 13, 14, 15 };
	struct check_input in = { .n = NL, .frames = s.fp, .index = index,
				  .lights = (const double (*)[3])s.lights };
	struct check_result r;
	struct img sheet;
	struct sw_err err;
	if (check_run(&in, check_solve_lstsq, NULL, &r, &sheet, 0, &err))
		fail_msg("%s", err.msg);
	print_message("median %.2f dB; without light %d: median %.2f dB\n", r.median_psnr,
		      r.lights[r.worst].index, r.recheck_psnr);
	assert_int_equal(r.worst, 2);
	assert_true(r.recheck_psnr > 40.0);
	for (int k = 0; k < NL; k++) {
		print_message("light %d: psnr %.2f dB%s\n", r.lights[k].index, r.lights[k].psnr,
			      r.lights[k].flagged ? " FLAGGED" : "");
		assert_int_equal(r.lights[k].index, 10 + k);
		assert_int_equal(r.lights[k].flagged, k == 2);
	}
	assert_int_equal(r.nflagged, 1);
	/* the flagged row is framed in red, and labelled in red with its figure */
	struct check_sheet_layout L;
	check_sheet_layout(NL, 120, 90, 0, &L);
	assert_int_equal(sheet.w, L.w);
	assert_int_equal(sheet.h, L.h);
	const float *p = img_f32(&sheet, 2, L.y0 + 2 * (90 + 4) + 10);
	assert_true(p[0] > 0.8f && p[1] < 0.1f);
	p = img_f32(&sheet, L.x0 + 10, L.y0 + 2 * (90 + 4) - 2);
	assert_true(p[0] > 0.8f && p[1] < 0.1f);
	assert_labelled(&sheet, &r, &L, 2);
	char lines[3][32], want[32];
	assert_int_equal(check_sheet_label(&r, 2, lines), 2);
	assert_string_equal(lines[0], "light 12");
	snprintf(want, sizeof want, "%.2f dB", r.lights[2].psnr);
	assert_string_equal(lines[1], want);
	assert_string_equal(lines[2], "FLAGGED");
	assert_int_equal(check_sheet_label(&r, 3, lines), 0);
	assert_string_equal(lines[0], "light 13");
	/* what its flag compares: its PSNR solved without the worst light too */
	snprintf(want, sizeof want, "w/o 12: %.2f", r.lights[3].recheck_psnr);
	assert_string_equal(lines[2], want);
	assert_true(r.lights[3].recheck_psnr > 40.0);
	json_t *j = check_result_json(&r, 0);
	assert_true(json_is_false(json_object_get(j, "ok")));
	assert_int_equal(json_integer_value(json_array_get(json_object_get(j, "flagged"), 0)), 12);
	json_decref(j);
	img_free(&sheet);
	free_scene(&s);
}

static void test_bad_input(void **state)
{
	(void)state;
	struct scene s;
	make_scene(&s, 20, 10, 0);
	struct check_result r;
	struct sw_err err;
	struct check_input in = { .n = 3, .frames = s.fp, .lights = (const double (*)[3])s.lights };
	assert_int_equal(check_run(&in, check_solve_lstsq, NULL, &r, NULL, 0, &err), -1);
	assert_non_null(strstr(err.msg, "4.."));
	/* an empty mask */
	struct img mask;
	assert_int_equal(img_alloc(&mask, 20, 10, 1, IMG_F32, &err), 0);
	in.n = NL;
	in.mask = &mask;
	assert_int_equal(check_run(&in, check_solve_lstsq, NULL, &r, NULL, 0, &err), -1);
	assert_non_null(strstr(err.msg, "no pixel"));
	img_free(&mask);
	free_scene(&s);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_lambertian_scan_passes),
		cmocka_unit_test(test_swapped_frame_is_flagged),
		cmocka_unit_test(test_bad_input),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
