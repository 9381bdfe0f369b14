/* test_export.c: finish_material end to end on procedural maps: a plain weave and a
 * perforated one (backdrop frames in a scan folder) give material/tile/ (16-bit PNG and EXR),
 * material.gltf, material.mtlx and their record in material.json; without tiling the glTF
 * shows the full frame; a cancel stops it. With SWATCH_KEEP_DIR set, the materials are kept
 * there (plain/, perforated/, no-tile/, shiny/) for tests/integration/test_gltf.sh to validate. */
#include <ftw.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <cmocka.h>

#include "../lib/fabgen.h"
#include "base/fs.h"
#include "base/json.h"
#include "maps/material.h"
#include "pipeline/finish.h"

static char root[512];
static int keep;

static int rm_one(const char *p, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	return remove(p);
}

static int setup(void **state)
{
	(void)state;
	const char *k = getenv("SWATCH_KEEP_DIR");
	if (k && *k) {
		snprintf(root, sizeof root, "%s", k);
		keep = 1;
		return sw_mkdir_p(root, 0755, NULL);
	}
	snprintf(root, sizeof root, "/tmp/swatch-export-XXXXXX");
	return mkdtemp(root) ? 0 : -1;
}

static int teardown(void **state)
{
	(void)state;
	if (!keep)
		nftw(root, rm_one, 16, FTW_DEPTH | FTW_PHYS);
	return 0;
}

static void must_exist(const char *dir, const char *name)
{
	char p[1024];
	snprintf(p, sizeof p, "%s/%s", dir, name);
	if (!sw_exists(p))
		printf("missing: %s\n", p);
	assert_true(sw_exists(p));
}

static double num(json_t *j, const char *path)
{
	/* "a.b.c" */
	char buf[128];
	snprintf(buf, sizeof buf, "%s", path);
	for (char *tok = strtok(buf, "."); tok; tok = strtok(NULL, "."))
		j = json_object_get(j, tok);
	assert_non_null(j);
	return json_number_value(j);
}

/* What the solver pipeline does around finish_material. */
static void run_finish(const struct scan *s, struct material *m, const struct solve_opts *o, const char *out,
		       json_t *mj)
{
	struct sw_err err = { 0 };
	int rc = finish_material(s, m, NULL, NULL, o, out, mj, &err);
	if (rc)
		printf("finish: %s\n", err.msg);
	assert_int_equal(rc, 0);
	assert_int_equal(export_maps(out, m, json_object_get(mj, "files"), &err), 0);
	char p[1024];
	snprintf(p, sizeof p, "%s/material.json", out);
	assert_int_equal(sw_json_write_atomic(p, mj, &err), 0);
}

static void test_plain(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 256, .h = 256, .period = 8, .weave = FAB_PLAIN, .amp = 2.5, .noise = 0.004, .seed = 21 };
	struct material m;
	fab_make(&s, &m, NULL, NULL);
	m.mm_per_px = 0.05;
	struct solve_opts o;
	solve_opts_default(&o);
	char out[600];
	snprintf(out, sizeof out, "%s/plain", root);
	json_t *mj = json_object();
	run_finish(NULL, &m, &o, out, mj);
	const char *maps[4] = { "albedo", "normal", "height", "confidence" };
	char name[64];
	for (int i = 0; i < 4; i++) {
		snprintf(name, sizeof name, "tile/%s.png", maps[i]);
		must_exist(out, name);
		snprintf(name, sizeof name, "%s/tile/%s.exr", out, maps[i]);
		assert_false(sw_exists(name)); /* the tiles are PNG only */
		snprintf(name, sizeof name, "%s.png", maps[i]);
		must_exist(out, name);
	}
	must_exist(out, "material.gltf");
	must_exist(out, "material.mtlx");
	/* 16-bit maps */
	struct img im;
	struct sw_err err = { 0 };
	snprintf(name, sizeof name, "%s/tile/normal.png", out);
	assert_int_equal(img_load(name, &im, NULL, &err), 0);
	assert_int_equal(im.type, IMG_U16);
	img_free(&im);
	double sa = num(mj, "tile.seam.albedo"), sn = num(mj, "tile.seam.normal");
	double w = num(json_array_get(json_object_get(json_object_get(mj, "tile"), "size_px"), 0), "");
	double wmm = num(json_array_get(json_object_get(json_object_get(mj, "tile"), "size_mm"), 0), "");
	printf("plain: tile %.0f px = %.3f mm, seam albedo %.3f normal %.3f, detail ratio %.3f %.3f\n", w, wmm, sa, sn,
	       num(mj, "tile.detail.albedo.ratio"), num(mj, "tile.detail.normal.ratio"));
	assert_true(sa <= 1.1 && sn <= 1.1);
	assert_true(fabs(wmm - w * 0.05) < 0.05 * 0.6);
	assert_true(num(mj, "height.range_px") > 0.5);
	assert_true(json_object_get(mj, "alpha") == NULL);
	json_t *g;
	snprintf(name, sizeof name, "%s/material.gltf", out);
	assert_int_equal(sw_json_load(name, &g, &err), 0);
	json_t *mat = json_array_get(json_object_get(g, "materials"), 0);
	assert_string_equal(json_string_value(json_object_get(mat, "alphaMode")), "OPAQUE");
	assert_string_equal(json_string_value(json_object_get(json_array_get(json_object_get(g, "images"), 0), "uri")),
			    "tile/albedo.png");
	json_decref(g);
	json_decref(mj);
	material_free(&m);
}

static void test_perforated(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 240, .h = 240, .period = 10, .weave = FAB_PLAIN, .amp = 3, .holes = 1, .noise = 0.003, .seed = 22 };
	struct material m;
	fab_make(&s, &m, NULL, NULL);
	struct img truth = m.alpha;
	memset(&m.alpha, 0, sizeof m.alpha);
	char out[600], scandir[600], p[1024];
	snprintf(scandir, sizeof scandir, "%s/perforated-scan", root);
	snprintf(out, sizeof out, "%s/perforated", root);
	assert_int_equal(sw_mkdir_p(scandir, 0755, NULL), 0);
	/* the swatch over a black and a white backdrop; the maps solved as dark in the holes */
	struct img iw, ib;
	img_alloc(&iw, s.w, s.h, 3, IMG_F32, NULL);
	img_alloc(&ib, s.w, s.h, 3, IMG_F32, NULL);
	unsigned st = 7;
	for (int y = 0; y < s.h; y++)
		for (int x = 0; x < s.w; x++) {
			float a = *img_f32(&truth, x, y);
			float *al = img_f32(&m.albedo, x, y);
			for (int k = 0; k < 3; k++) {
				double bw = 0.8 - 0.1 * (double)x / s.w, bb = 0.03 + 0.01 * (double)y / s.h;
				img_f32(&iw, x, y)[k] = (float)(a * al[k] + (1 - a) * bw + 0.003 * fab_gauss(&st));
				img_f32(&ib, x, y)[k] = (float)(a * al[k] + (1 - a) * bb + 0.003 * fab_gauss(&st));
				al[k] *= a;
			}
		}
	struct sw_err err = { 0 };
	struct scan sc;
	scan_init(&sc, scandir, "perforated");
	snprintf(p, sizeof p, "%s/backdrop-white.png", scandir);
	assert_int_equal(img_write_png(p, &iw, 1, &err), 0);
	snprintf(p, sizeof p, "%s/backdrop-black.png", scandir);
	assert_int_equal(img_write_png(p, &ib, 1, &err), 0);
	assert_int_equal(scan_add_frame(&sc, ROLE_BACKDROP, -1, BACKDROP_WHITE, "backdrop-white.png", &err), 0);
	assert_int_equal(scan_add_frame(&sc, ROLE_BACKDROP, -1, BACKDROP_BLACK, "backdrop-black.png", &err), 0);
	sc.mm_per_px = 0.08;
	struct solve_opts o;
	solve_opts_default(&o);
	json_t *mj = json_object();
	run_finish(&sc, &m, &o, out, mj);
	assert_non_null(m.alpha.data);
	double e = 0;
	for (size_t i = 0; i < (size_t)s.w * s.h; i++)
		e += fabs(((float *)m.alpha.data)[i] - ((float *)truth.data)[i]);
	e /= (double)s.w * s.h;
	printf("perforated: alpha MAE %.4f, open %.3f, seam albedo %.3f normal %.3f alpha %.3f\n", e,
	       num(mj, "alpha.open_fraction"), num(mj, "tile.seam.albedo"), num(mj, "tile.seam.normal"),
	       num(mj, "tile.seam.alpha"));
	assert_true(e <= 0.03);
	must_exist(out, "alpha.png");
	must_exist(out, "tile/alpha.png");
	snprintf(p, sizeof p, "%s/tile/alpha.exr", out);
	assert_false(sw_exists(p)); /* the tiles are PNG only */
	must_exist(out, "tile/basecolor.png");
	json_t *g;
	snprintf(p, sizeof p, "%s/material.gltf", out);
	assert_int_equal(sw_json_load(p, &g, &err), 0);
	json_t *mat = json_array_get(json_object_get(g, "materials"), 0);
	assert_string_equal(json_string_value(json_object_get(mat, "alphaMode")), "MASK");
	assert_string_equal(json_string_value(json_object_get(json_array_get(json_object_get(g, "images"), 0), "uri")),
			    "tile/basecolor.png");
	json_decref(g);
	json_decref(mj);
	scan_free(&sc);
	img_free(&iw);
	img_free(&ib);
	img_free(&truth);
	material_free(&m);
}

static void test_no_tile(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 96, .h = 80, .period = 8, .weave = FAB_TWILL, .amp = 2, .seed = 23 };
	struct material m;
	fab_make(&s, &m, NULL, NULL);
	struct solve_opts o;
	solve_opts_default(&o);
	o.tile = 0;
	char out[600], p[1024];
	snprintf(out, sizeof out, "%s/no-tile", root);
	json_t *mj = json_object();
	run_finish(NULL, &m, &o, out, mj);
	struct sw_err err = { 0 };
	json_t *g;
	snprintf(p, sizeof p, "%s/material.gltf", out);
	assert_int_equal(sw_json_load(p, &g, &err), 0);
	assert_string_equal(json_string_value(json_object_get(json_array_get(json_object_get(g, "images"), 0), "uri")),
			    "albedo.png");
	snprintf(p, sizeof p, "%s/tile", out);
	assert_false(sw_exists(p));
	json_decref(g);
	json_decref(mj);
	material_free(&m);
}

/* A measured lobe (anisotropic, with sheen) reaches the glTF as KHR_materials_specular,
 * _anisotropy and _sheen, declared in extensionsUsed, and the MaterialX's standard_surface
 * as specular, specular_IOR, specular_roughness, specular_anisotropy, specular_rotation and
 * sheen; the figures are gltf_lobe_params' and mtlx.c's conversions of it (docs/MAPS.md). */
static void test_shiny(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 96, .h = 80, .period = 8, .weave = FAB_TWILL, .amp = 2, .seed = 23 };
	struct material m;
	fab_make(&s, &m, NULL, NULL);
	m.lobe = (struct lobe){ .found = 1, .specular = 0.06, .along = 0.25, .across = 0.09, .dir_deg = 90,
				.sheen = 0.8, .sheen_roughness = 0.5 };
	struct solve_opts o;
	solve_opts_default(&o);
	char out[600], p[1024];
	snprintf(out, sizeof out, "%s/shiny", root);
	json_t *mj = json_object();
	run_finish(NULL, &m, &o, out, mj);
	struct sw_err err = { 0 };
	json_t *g;
	snprintf(p, sizeof p, "%s/material.gltf", out);
	assert_int_equal(sw_json_load(p, &g, &err), 0);
	json_t *used = json_object_get(g, "extensionsUsed");
	assert_int_equal(json_array_size(used), 3);
	json_t *mat = json_array_get(json_object_get(g, "materials"), 0), *ext = json_object_get(mat, "extensions");
	json_t *sp = json_object_get(ext, "KHR_materials_specular"), *an = json_object_get(ext, "KHR_materials_anisotropy"),
	       *sh = json_object_get(ext, "KHR_materials_sheen");
	assert_non_null(sp);
	assert_non_null(an);
	assert_non_null(sh);
	assert_true(fabs(json_number_value(json_array_get(json_object_get(sp, "specularColorFactor"), 0)) - 1.5) < 1e-6);
	double r = json_number_value(json_object_get(json_object_get(mat, "pbrMetallicRoughness"), "roughnessFactor"));
	assert_true(fabs(r - 0.3) < 1e-6); /* sqrt(across) */
	double st = json_number_value(json_object_get(an, "anisotropyStrength"));
	assert_true(fabs(st - sqrt(0.16 / 0.91)) < 1e-6);
	assert_true(fabs(json_number_value(json_object_get(an, "anisotropyRotation")) - M_PI / 2) < 1e-6);
	assert_true(fabs(json_number_value(json_array_get(json_object_get(sh, "sheenColorFactor"), 0)) - 0.8 / M_PI) < 1e-6);
	assert_true(fabs(json_number_value(json_object_get(sh, "sheenRoughnessFactor")) - sqrt(0.5)) < 1e-6);
	json_decref(g);
	snprintf(p, sizeof p, "%s/material.mtlx", out);
	char *x = NULL;
	size_t len = 0;
	assert_int_equal(sw_read_file(p, 1 << 20, &x, &len, &err), 0);
	assert_non_null(strstr(x, "name=\"specular_anisotropy\" type=\"float\" value=\"0.64\""));
	assert_non_null(strstr(x, "name=\"specular_rotation\" type=\"float\" value=\"0.25\""));
	assert_non_null(strstr(x, "name=\"specular_roughness\" type=\"float\" value=\"0.3873\""));
	assert_non_null(strstr(x, "name=\"sheen\" type=\"float\" value=\"1\""));
	assert_non_null(strstr(x, "name=\"specular_IOR\""));
	free(x);
	json_decref(mj);
	material_free(&m);
}

/* With a specular weight map (a face yarn and a ground at a quarter of its weight): the maps'
 * specular.png (grey and alpha both the map) in the folder and the tile, the glTF's
 * KHR_materials_specular specularTexture naming it (its alpha the weight) with the peak's
 * colour factor (specular * map_scale / 0.04), the MaterialX's specular wired to it and F0
 * the peak's. */
static void test_shiny_map(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 96, .h = 80, .period = 8, .weave = FAB_TWILL, .amp = 2, .seed = 23 };
	struct material m;
	struct sw_err err = { 0 };
	fab_make(&s, &m, NULL, NULL);
	m.lobe = (struct lobe){ .found = 1, .specular = 0.06, .along = 0.25, .across = 0.09, .dir_deg = 90, .map_scale = 2 };
	assert_int_equal(img_alloc(&m.specular, s.w, s.h, 1, IMG_F32, &err), 0);
	for (int y = 0; y < s.h; y++)
		for (int x = 0; x < s.w; x++)
			*img_f32(&m.specular, x, y) = (x / 4) % 2 ? 0.25f : 1.0f;
	struct solve_opts o;
	solve_opts_default(&o);
	char out[600], p[1024];
	snprintf(out, sizeof out, "%s/shiny-map", root);
	json_t *mj = json_object();
	run_finish(NULL, &m, &o, out, mj);
	must_exist(out, "specular.png");
	must_exist(out, "tile/specular.png");
	/* the full frame's file: grey and alpha the map, 12 significant bits */
	struct img rd;
	snprintf(p, sizeof p, "%s/specular.png", out);
	assert_int_equal(img_load(p, &rd, NULL, &err), 0);
	/* grey and alpha (the reader may give them as RGBA) */
	assert_true(rd.c == 2 || rd.c == 4);
	assert_int_equal(rd.type, IMG_U16);
	double worst = 0;
	for (int y = 0; y < s.h; y++)
		for (int x = 0; x < s.w; x++)
			for (int c = 0; c < rd.c; c++) {
				double v = ((const uint16_t *)rd.data)[((size_t)y * s.w + x) * (size_t)rd.c + (size_t)c] / 65535.0;
				worst = fmax(worst, fabs(v - *img_f32(&m.specular, x, y)));
			}
	printf("shiny-map: specular.png %dx%d, %d channels, within %.2g of the map\n", rd.w, rd.h, rd.c, worst);
	assert_true(worst < 1.0 / 4095 + 1e-6);
	img_free(&rd);
	json_t *g;
	snprintf(p, sizeof p, "%s/material.gltf", out);
	assert_int_equal(sw_json_load(p, &g, &err), 0);
	json_t *mat = json_array_get(json_object_get(g, "materials"), 0);
	json_t *sp = json_object_get(json_object_get(mat, "extensions"), "KHR_materials_specular");
	assert_non_null(sp);
	json_t *tx = json_object_get(sp, "specularTexture");
	assert_non_null(tx);
	json_t *tex = json_array_get(json_object_get(g, "textures"), (size_t)json_integer_value(json_object_get(tx, "index")));
	json_t *img = json_array_get(json_object_get(g, "images"), (size_t)json_integer_value(json_object_get(tex, "source")));
	assert_string_equal(json_string_value(json_object_get(img, "uri")), "tile/specular.png");
	assert_true(fabs(json_number_value(json_array_get(json_object_get(sp, "specularColorFactor"), 0)) - 3.0) < 1e-6);
	json_decref(g);
	snprintf(p, sizeof p, "%s/material.mtlx", out);
	char *x = NULL;
	size_t len = 0;
	assert_int_equal(sw_read_file(p, 1 << 20, &x, &len, &err), 0);
	assert_non_null(strstr(x, "<image name=\"specular_image\" type=\"float\">"));
	assert_non_null(strstr(x, "value=\"tile/specular.png\""));
	assert_non_null(strstr(x, "name=\"specular\" type=\"float\" nodegraph=\"NG_swatch\" output=\"specular_out\""));
	/* F0 0.12: IOR (1 + sqrt 0.12) / (1 - sqrt 0.12) */
	char ior[96];
	snprintf(ior, sizeof ior, "name=\"specular_IOR\" type=\"float\" value=\"%.4g\"", (1 + sqrt(0.12)) / (1 - sqrt(0.12)));
	assert_non_null(strstr(x, ior));
	free(x);
	json_decref(mj);
	material_free(&m);
}

static void test_untileable(void **state)
{
	(void)state;
	/* maps too small for a tile: the solve still succeeds, the tile's error is in
	 * material.json and its warnings, and the material files show the full frame */
	struct fab_spec s = { .w = 24, .h = 20, .period = 8, .weave = FAB_PLAIN, .amp = 2, .seed = 25 };
	struct material m;
	fab_make(&s, &m, NULL, NULL);
	struct solve_opts o;
	solve_opts_default(&o);
	char out[600], p[1024];
	snprintf(out, sizeof out, "%s/untileable", root);
	json_t *mj = json_object();
	run_finish(NULL, &m, &o, out, mj);
	json_t *tj = json_object_get(mj, "tile");
	const char *why = json_string_value(json_object_get(tj, "error"));
	printf("untileable: tile error \"%s\", warning \"%s\"\n", why ? why : "(none)",
	       json_string_value(json_array_get(json_object_get(mj, "warnings"), 0)));
	assert_non_null(why);
	assert_true(json_array_size(json_object_get(mj, "warnings")) == 1);
	assert_string_equal(json_string_value(json_object_get(json_object_get(mj, "gltf"), "maps")), "full frame");
	struct sw_err err = { 0 };
	json_t *g;
	snprintf(p, sizeof p, "%s/material.gltf", out);
	assert_int_equal(sw_json_load(p, &g, &err), 0);
	assert_string_equal(json_string_value(json_object_get(json_array_get(json_object_get(g, "images"), 0), "uri")),
			    "albedo.png");
	snprintf(p, sizeof p, "%s/tile", out);
	assert_false(sw_exists(p));
	must_exist(out, "albedo.png");
	json_decref(g);
	json_decref(mj);
	material_free(&m);
}

static void test_cancel(void **state)
{
	(void)state;
	struct fab_spec s = { .w = 64, .h = 64, .period = 8, .weave = FAB_PLAIN, .amp = 2, .seed = 24 };
	struct material m;
	fab_make(&s, &m, NULL, NULL);
	struct solve_opts o;
	solve_opts_default(&o);
	volatile int stop = 1;
	o.cancel = &stop;
	char out[600];
	snprintf(out, sizeof out, "%s/cancelled", root);
	json_t *mj = json_object();
	struct sw_err err = { 0 };
	assert_int_equal(finish_material(NULL, &m, NULL, NULL, &o, out, mj, &err), -1);
	assert_string_equal(err.msg, "cancelled");
	json_decref(mj);
	material_free(&m);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_plain),
		cmocka_unit_test(test_perforated),
		cmocka_unit_test(test_no_tile),
		cmocka_unit_test(test_shiny),
		cmocka_unit_test(test_shiny_map),
		cmocka_unit_test(test_untileable),
		cmocka_unit_test(test_cancel),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
