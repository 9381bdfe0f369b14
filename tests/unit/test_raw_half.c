/* test_raw_half.c: solve.raw_half on a scan of DNG frames (tests/lib/dngwrite): a bumpy
 * Lambertian surface under six distant lights, solved at full size and at half size (LibRaw's
 * half_size: one pixel a Bayer quad). The half's maps are half as wide and high, material.json
 * says raw_half with mm_per_px doubled, and its normals agree with the full solve's normals
 * averaged over each 2x2 block: mean angle within 0.6 degree and 99% of pixels within 1 degree
 * (docs/MAPS.md states it; measured 0.32 and 0.52). A tile asked for in mm spans the same millimetres both ways (half
 * the pixels), a tile asked for in pixels is read in the full frame's pixels. A scan of PNG
 * frames is solved at its full size with a warning.
 * Its figures come from our own DNG writer (tests/lib/dngwrite: uncompressed Bayer mosaics of
 * a surface rendered by this test's own Lambertian model), not from a camera's RAW: no RAW
 * file that we did not write is on this machine or in the repository (a search for DNG, NEF,
 * CR2, CR3, ARW, ORF, RAF, RW2, PEF, SRW found only dngwrite's, in tests/fuzz/corpus and in
 * test scratch folders), so how LibRaw's half size reads a camera's own file (its
 * compression, its maker's black and white levels and colour matrix) is not tested here. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>
#include <math.h>

#include <jansson.h>

#include "base/fs.h"
#include "base/json.h"
#include "dngwrite.h"
#include "img/img.h"
#include "pipeline/pipeline.h"
#include "testutil.h"

#define assert_near(a, b, eps) assert_true(fabs((double)(a) - (double)(b)) <= (eps))

#define W 384
#define H 256
#define NL 6
#define PERIOD 48.0 /* the bumps' period in full-frame pixels */

static double lights[NL][3];

static void init_lights(void)
{
	for (int k = 0; k < NL; k++) {
		double a = 2 * M_PI * k / NL + 0.3, el = (k % 2 ? 50 : 35) * M_PI / 180;
		lights[k][0] = cos(a) * cos(el);
		lights[k][1] = sin(a) * cos(el);
		lights[k][2] = sin(el);
	}
}

/* The surface's true normal at full-frame pixel centre (x, y): z = A sin(2 pi x / P) sin(2 pi y / P). */
static void true_normal(double x, double y, double n[3])
{
	const double A = 4.0, w = 2 * M_PI / PERIOD;
	double gx = A * w * cos(w * x) * sin(w * y), gy = A * w * sin(w * x) * cos(w * y);
	double len = sqrt(gx * gx + gy * gy + 1);
	n[0] = -gx / len;
	n[1] = -gy / len;
	n[2] = 1 / len;
}

struct scene {
	int k;
};

static double scene_px(void *ctx, int x, int y, int c)
{
	const struct scene *s = ctx;
	static const double albedo[3] = { 0.7, 0.6, 0.5 };
	double n[3];
	true_normal(x, y, n);
	double d = n[0] * lights[s->k][0] + n[1] * lights[s->k][1] + n[2] * lights[s->k][2];
	double v = 0.9 * albedo[c] * (d > 0 ? d : 0) + 0.005;
	return v > 1 ? 1 : v;
}

static void write_manifest(const char *dir, const char *ext)
{
	json_t *s = json_object();
	json_object_set_new(s, "format", json_string("swatch-scan/1"));
	json_object_set_new(s, "id", json_string("raw-half"));
	json_object_set_new(s, "color", json_string("linear"));
	json_t *fr = json_array(), *li = json_array();
	for (int k = 0; k < NL; k++) {
		char file[64];
		snprintf(file, sizeof file, "frames/light-%d.%s", k, ext);
		json_array_append_new(fr, json_pack("{s:s, s:i, s:s}", "role", "light", "light", k, "file", file));
		json_array_append_new(li, json_pack("[f, f, f]", lights[k][0], lights[k][1], lights[k][2]));
	}
	json_object_set_new(s, "frames", fr);
	json_object_set_new(s, "lights", li);
	json_object_set_new(s, "mm_per_px", json_real(0.1));
	char path[4200];
	snprintf(path, sizeof path, "%s/scan.json", dir);
	assert_int_equal(json_dump_file(s, path, JSON_INDENT(2)), 0);
	json_decref(s);
}

static const char *dng_scan(void)
{
	static char dir[4200];
	if (dir[0])
		return dir;
	init_lights();
	snprintf(dir, sizeof dir, "%s", tu_tmpdir("raw-half"));
	char frames[4300];
	snprintf(frames, sizeof frames, "%s/frames", dir);
	struct sw_err err = { 0 };
	assert_int_equal(sw_mkdir_p(frames, 0755, &err), 0);
	for (int k = 0; k < NL; k++) {
		struct dng_opts o;
		dng_opts_default(&o);
		o.w = W;
		o.h = H;
		o.bits = 16;
		o.white = 16383;
		o.black = 512;
		struct scene sc = { k };
		o.scene = scene_px;
		o.scene_ctx = &sc;
		char path[4400];
		snprintf(path, sizeof path, "%s/light-%d.dng", frames, k);
		if (dng_write(path, &o, &err))
			fail_msg("%s", err.msg);
	}
	write_manifest(dir, "dng");
	return dir;
}

static void solve(const char *scan, const char *out, int half, double tile_mm, int tile_px, json_t **mj)
{
	struct solve_opts o;
	solve_opts_default(&o);
	o.outdir = out;
	o.raw_half = half;
	o.flatten = 0; /* the normals as the lights give them: the comparison is of the develop */
	o.preview = 0;
	o.tile = tile_mm > 0 || tile_px > 0;
	o.tile_mm = tile_mm;
	o.tile_px = tile_px;
	struct solve_result res;
	struct sw_err err = { 0 };
	if (solve_scan(scan, &o, &res, &err))
		fail_msg("solve (raw_half %d): %s", half, err.msg);
	*mj = json_incref(res.material);
	solve_result_free(&res);
}

/* The normal map as unit vectors (n = 2 v - 1, renormalised). */
static double *load_normals(const char *out, int *w, int *h)
{
	char path[4200];
	snprintf(path, sizeof path, "%s/normal.png", out);
	struct img im, fl;
	struct sw_err err = { 0 };
	if (img_load(path, &im, NULL, &err) || img_to_float(&im, &fl, &err))
		fail_msg("%s", err.msg);
	img_free(&im);
	*w = fl.w;
	*h = fl.h;
	double *n = malloc((size_t)fl.w * fl.h * 3 * sizeof *n);
	assert_non_null(n);
	for (size_t i = 0; i < (size_t)fl.w * fl.h; i++) {
		const float *p = (const float *)fl.data + i * (size_t)fl.c;
		double v[3] = { 2.0 * p[0] - 1, 2.0 * p[1] - 1, 2.0 * p[2] - 1 };
		double len = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
		for (int c = 0; c < 3; c++)
			n[i * 3 + c] = len > 0 ? v[c] / len : 0;
	}
	img_free(&fl);
	return n;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static void test_half_against_full(void **state)
{
	(void)state;
	const char *scan = dng_scan();
	char full_out[4300], half_out[4300];
	snprintf(full_out, sizeof full_out, "%s/full", scan);
	snprintf(half_out, sizeof half_out, "%s/half", scan);
	json_t *mf, *mh;
	solve(scan, full_out, 0, 0, 0, &mf);
	solve(scan, half_out, 1, 0, 0, &mh);
	json_t *inf = json_object_get(mf, "inputs"), *inh = json_object_get(mh, "inputs");
	assert_true(json_is_false(json_object_get(inf, "raw_half")));
	assert_true(json_is_true(json_object_get(inh, "raw_half")));
	assert_near(json_number_value(json_object_get(inf, "mm_per_px")), 0.1, 1e-12);
	assert_near(json_number_value(json_object_get(inh, "mm_per_px")), 0.2, 1e-12);
	assert_near(json_number_value(json_array_get(json_object_get(inh, "size"), 0)), W / 2, 0);
	assert_near(json_number_value(json_array_get(json_object_get(inh, "size"), 1)), H / 2, 0);
	int fw, fh, hw, hh;
	double *nf = load_normals(full_out, &fw, &fh), *nh = load_normals(half_out, &hw, &hh);
	assert_int_equal(fw, W);
	assert_int_equal(fh, H);
	assert_int_equal(hw, W / 2);
	assert_int_equal(hh, H / 2);
	/* the full solve's normals averaged over each 2x2 block against the half's, away from a
	 * two-pixel border (the demosaic's edge) */
	size_t n = 0;
	double *ang = malloc((size_t)hw * hh * sizeof *ang), sum = 0, truth_full = 0, truth_half = 0;
	assert_non_null(ang);
	for (int y = 2; y < hh - 2; y++)
		for (int x = 2; x < hw - 2; x++) {
			double a[3] = { 0, 0, 0 };
			for (int dy = 0; dy < 2; dy++)
				for (int dx = 0; dx < 2; dx++)
					for (int c = 0; c < 3; c++)
						a[c] += nf[((size_t)(2 * y + dy) * fw + (size_t)(2 * x + dx)) * 3 + (size_t)c];
			const double *b = &nh[((size_t)y * hw + (size_t)x) * 3];
			double d = tu_angle_deg(a, b);
			ang[n++] = d;
			sum += d;
			/* both against the truth at the half pixel's centre (full (2x + 0.5, 2y + 0.5)) */
			double t[3];
			true_normal(2 * x + 0.5, 2 * y + 0.5, t);
			truth_full += tu_angle_deg(a, t);
			truth_half += tu_angle_deg(b, t);
		}
	qsort(ang, n, sizeof *ang, cmp_double);
	double mean = sum / (double)n, p99 = ang[(size_t)(0.99 * (double)(n - 1))];
	printf("  half vs full averaged 2x2: mean %.3f deg, 99%% %.3f deg, worst %.3f deg (%zu px); against the "
	       "truth: full %.3f, half %.3f deg mean\n",
	       mean, p99, ang[n - 1], n, truth_full / (double)n, truth_half / (double)n);
	assert_true(mean < 0.6);
	assert_true(p99 < 1.0);
	/* the half's normals are the surface's, not merely the full solve's (which tilts by tens of
	 * degrees) */
	assert_true(truth_half / (double)n < 1.0);
	free(ang);
	free(nf);
	free(nh);
	json_decref(mf);
	json_decref(mh);
}

/* tile_mm: the same millimetres both ways; tile_px: the full frame's pixels, halved. */
static void test_tile_sizes(void **state)
{
	(void)state;
	const char *scan = dng_scan();
	char out[4300];
	json_t *m[4];
	const struct { int half; double mm; int px; } runs[4] = { { 0, 9.6, 0 }, { 1, 9.6, 0 }, { 0, 0, 96 }, { 1, 0, 96 } };
	double side[4];
	for (int i = 0; i < 4; i++) {
		snprintf(out, sizeof out, "%s/tile-%d", scan, i);
		solve(scan, out, runs[i].half, runs[i].mm, runs[i].px, &m[i]);
		json_t *sz = json_object_get(json_object_get(m[i], "tile"), "size_px");
		if (!json_is_array(sz))
			fail_msg("run %d: material.json has no tile.size_px", i);
		side[i] = json_number_value(json_array_get(sz, 0));
		json_t *smm = json_object_get(json_object_get(m[i], "tile"), "size_mm");
		double mm = json_number_value(json_array_get(smm, 0));
		printf("  tile %s, raw_half %d: %.0f px, %.2f mm\n", runs[i].mm > 0 ? "9.6 mm" : "96 px", runs[i].half,
		       side[i], mm);
		/* the tile's millimetres: its pixels at the maps' mm_per_px */
		assert_near(mm, side[i] * (runs[i].half ? 0.2 : 0.1), 0.2 + 1e-9);
		json_decref(m[i]);
	}
	/* the border match moves a tile by up to 1/16 of its side */
	for (int i = 0; i < 4; i += 2) {
		assert_true(fabs(side[i] - 96) <= 96 / 16.0 + 1);
		assert_true(fabs(side[i + 1] - 48) <= 48 / 16.0 + 1);
	}
}

/* Frames that are not RAW: full size, a warning in material.json. */
static void test_not_raw(void **state)
{
	(void)state;
	init_lights();
	const char *dir = tu_tmpdir("raw-half-png");
	char frames[4300];
	snprintf(frames, sizeof frames, "%s/frames", dir);
	struct sw_err err = { 0 };
	assert_int_equal(sw_mkdir_p(frames, 0755, &err), 0);
	for (int k = 0; k < NL; k++) {
		struct img im;
		assert_int_equal(img_alloc(&im, W / 2, H / 2, 3, IMG_U16, &err), 0);
		struct scene sc = { k };
		uint16_t *d = im.data;
		for (int y = 0; y < im.h; y++)
			for (int x = 0; x < im.w; x++)
				for (int c = 0; c < 3; c++)
					d[((size_t)y * im.w + x) * 3 + c] = (uint16_t)lround(scene_px(&sc, x, y, c) * 65535);
		char path[4400];
		snprintf(path, sizeof path, "%s/light-%d.png", frames, k);
		assert_int_equal(img_write_png(path, &im, 1, &err), 0);
		img_free(&im);
	}
	write_manifest(dir, "png");
	char out[4300];
	snprintf(out, sizeof out, "%s/material", dir);
	json_t *mj;
	solve(dir, out, 1, 0, 0, &mj);
	json_t *in = json_object_get(mj, "inputs");
	assert_true(json_is_false(json_object_get(in, "raw_half")));
	assert_near(json_number_value(json_array_get(json_object_get(in, "size"), 0)), W / 2, 0);
	assert_near(json_number_value(json_object_get(in, "mm_per_px")), 0.1, 1e-12);
	int warned = 0;
	json_t *w = json_object_get(mj, "warnings");
	for (size_t i = 0; i < json_array_size(w); i++)
		warned |= strstr(json_string_value(json_array_get(w, i)), "solve.raw_half") != NULL;
	assert_true(warned);
	json_decref(mj);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_half_against_full),
		cmocka_unit_test(test_tile_sizes),
		cmocka_unit_test(test_not_raw),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
