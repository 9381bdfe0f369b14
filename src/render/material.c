/* material.c: loading a material folder for the renderer: which maps (tile/ or full
 * frame, EXR or PNG), their decoding to linear floats, the repeat size in mm and the
 * shading parameters from material.json. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "base/fs.h"
#include "base/json.h"
#include "img/cv.h"
#include "render/render.h"

void render_shading_default(struct render_shading *sh)
{
	memset(sh, 0, sizeof *sh);
	sh->model = RENDER_BLINN;
	sh->specular = 0.04;
	sh->shininess = 2.0 / pow(0.8, 4) - 2.0;
	sh->ward_along = 0.35;
	sh->ward_across = 0.10;
	sh->aniso_deg = 90.0;
	sh->ambient = 0.06;
	sh->sheen = 0;
	sh->sheen_roughness = 0.5;
}

int render_model_parse(const char *name, enum render_model *out)
{
	if (strcmp(name, "lambert") == 0)
		*out = RENDER_LAMBERT;
	else if (strcmp(name, "blinn") == 0 || strcmp(name, "phong") == 0 ||
		 strcmp(name, "blinn-phong") == 0)
		*out = RENDER_BLINN;
	else if (strcmp(name, "ward") == 0 || strcmp(name, "anisotropic") == 0)
		*out = RENDER_WARD;
	else
		return -1;
	return 0;
}

const char *render_model_name(enum render_model m)
{
	return m == RENDER_LAMBERT ? "lambert" : m == RENDER_BLINN ? "blinn" : "ward";
}

/* Loads dir/NAME.exr, else dir/NAME.png, as F32 in the map's linear encoding. Returns 1
 * when neither exists, 0 when loaded, -1 on a broken file. */
static int load_map(const char *dir, const char *name, struct img *out, struct sw_err *err)
{
	char path[4096];
	memset(out, 0, sizeof *out);
	snprintf(path, sizeof path, "%s/%s.exr", dir, name);
	int exr = sw_exists(path);
	if (!exr) {
		snprintf(path, sizeof path, "%s/%s.png", dir, name);
		if (!sw_exists(path))
			return 1;
	}
	struct img raw;
	if (img_load(path, &raw, NULL, err))
		return -1;
	int rc = img_to_float(&raw, out, err);
	img_free(&raw);
	if (rc)
		return -1;
	if (!exr) {
		size_t n = (size_t)out->w * out->h * out->c;
		float *d = out->data;
		if (strcmp(name, "albedo") == 0)
			img_srgb_to_linear(out);
		else if (strcmp(name, "normal") == 0)
			for (size_t i = 0; i < n; i++)
				d[i] = d[i] * 2.0f - 1.0f;
	}
	return 0;
}

/* Keeps channel 0 of a 1-channel map (gray saved as RGB included). */
static int first_channel(struct img *im, struct sw_err *err)
{
	if (im->c == 1)
		return 0;
	struct img one;
	if (img_alloc(&one, im->w, im->h, 1, IMG_F32, err))
		return -1;
	for (int y = 0; y < im->h; y++)
		for (int x = 0; x < im->w; x++)
			img_f32(&one, x, y)[0] = img_f32(im, x, y)[0];
	img_free(im);
	*im = one;
	return 0;
}

static int shrink(struct img *im, int w, int h, struct sw_err *err)
{
	if (!im->data || (im->w == w && im->h == h))
		return 0;
	struct img s;
	if (cvw_resize(im, &s, w, h, err))
		return -1;
	img_free(im);
	*im = s;
	return 0;
}

/* Crops im to the rectangle (x0, y0, w, h). */
static int crop(struct img *im, int x0, int y0, int w, int h, struct sw_err *err)
{
	if (!im->data)
		return 0;
	struct img c;
	if (img_alloc(&c, w, h, im->c, IMG_F32, err))
		return -1;
	for (int y = 0; y < h; y++)
		memcpy(img_f32(&c, 0, y), img_f32(im, x0, y0 + y), (size_t)w * im->c * sizeof(float));
	img_free(im);
	*im = c;
	return 0;
}

/* The full-frame maps hold the whole photograph: the swatch and what lies around it
 * (solved to nothing, confidence 0). Repeating that would show the surroundings, so keep
 * the bounding box of the solved pixels (confidence > 0.05), 2 px inside. Leaves the maps
 * as they are when there is no confidence map or nothing to cut. */
static int crop_to_solved(const char *mapdir, struct img *albedo, struct img *normal,
			  struct img *alpha, struct sw_err *err)
{
	struct img conf;
	int r = load_map(mapdir, "confidence", &conf, err);
	if (r)
		return r < 0 ? -1 : 0;
	int x0 = conf.w, y0 = conf.h, x1 = -1, y1 = -1;
	if (conf.w == albedo->w && conf.h == albedo->h)
		for (int y = 0; y < conf.h; y++)
			for (int x = 0; x < conf.w; x++)
				if (img_f32(&conf, x, y)[0] > 0.05f) {
					x0 = x < x0 ? x : x0;
					x1 = x > x1 ? x : x1;
					y0 = y < y0 ? y : y0;
					y1 = y > y1 ? y : y1;
				}
	img_free(&conf);
	x0 += 2;
	y0 += 2;
	x1 -= 2;
	y1 -= 2;
	if (x1 - x0 < 8 || y1 - y0 < 8 || (x0 <= 2 && y0 <= 2 && x1 >= albedo->w - 3 && y1 >= albedo->h - 3))
		return 0;
	int w = x1 - x0 + 1, h = y1 - y0 + 1;
	return crop(albedo, x0, y0, w, h, err) || crop(normal, x0, y0, w, h, err) ||
	       crop(alpha, x0, y0, w, h, err) ? -1 : 0;
}

static double num(const json_t *o, const char *key, double def)
{
	const json_t *v = json_object_get(o, key);
	return json_is_number(v) ? json_number_value(v) : def;
}

static void shading_from_json(struct render_shading *sh, const json_t *mj)
{
	const json_t *r = json_object_get(mj, "roughness");
	if (json_is_number(r)) {
		double a = json_number_value(r);
		a = a < 0.05 ? 0.05 : a > 1 ? 1 : a;
		sh->shininess = 2.0 / pow(a, 4) - 2.0;
		if (sh->shininess < 1.0)
			sh->shininess = 1.0;
	}
	const json_t *s = json_object_get(mj, "shading");
	if (!json_is_object(s))
		return;
	const char *model = json_string_value(json_object_get(s, "model"));
	enum render_model m;
	if (model && render_model_parse(model, &m) == 0)
		sh->model = m;
	sh->specular = num(s, "specular", sh->specular);
	sh->shininess = num(s, "shininess", sh->shininess);
	sh->ward_along = num(s, "ward_along", sh->ward_along);
	sh->ward_across = num(s, "ward_across", sh->ward_across);
	sh->aniso_deg = num(s, "aniso_deg", sh->aniso_deg);
	sh->ambient = num(s, "ambient", sh->ambient);
	sh->sheen = fmax(num(s, "sheen", sh->sheen), 0.0);
	sh->sheen_roughness = num(s, "sheen_roughness", sh->sheen_roughness);
	sh->sheen_roughness = sh->sheen_roughness < 0.05 ? 0.05 : sh->sheen_roughness > 1 ? 1 : sh->sheen_roughness;
}

/* The repeat size in mm from material.json, or 0 when it says nothing usable. */
static void size_from_json(const json_t *mj, int from_tile, int w, int h, double mm[2])
{
	mm[0] = mm[1] = 0;
	const json_t *tile = json_object_get(mj, "tile");
	double mpp = num(mj, "mm_per_px", num(json_object_get(mj, "inputs"), "mm_per_px", 0));
	if (from_tile && json_is_object(tile)) {
		const json_t *s = json_object_get(tile, "size_mm");
		double v[2];
		if (json_is_number(s)) {
			mm[0] = json_number_value(s);
			mm[1] = mm[0] * h / w;
		} else if (json_is_array(s) && sw_json_numbers(s, v, 2) == 0) {
			mm[0] = v[0];
			mm[1] = v[1];
		}
		if (!(mm[0] > 0 && mm[1] > 0))
			mpp = num(tile, "mm_per_px", mpp);
	}
	if (!(mm[0] > 0 && mm[1] > 0) && mpp > 0) {
		mm[0] = mpp * w;
		mm[1] = mpp * h;
	}
	if (!(mm[0] > 0 && mm[1] > 0) || !isfinite(mm[0]) || !isfinite(mm[1]))
		mm[0] = mm[1] = 0;
}

static void set_size(struct render_material *m, double su, double sv, int w, int h)
{
	if (su > 0 && sv > 0) {
		m->size_mm[0] = su;
		m->size_mm[1] = sv;
		m->scale_known = 1;
	} else {
		m->size_mm[0] = RENDER_DEFAULT_TILE_MM;
		m->size_mm[1] = RENDER_DEFAULT_TILE_MM * h / w;
		m->scale_known = 0;
	}
}

int render_material_from_maps(struct render_material *m, const struct img *albedo,
			      const struct img *normal, const struct img *alpha, double su,
			      double sv, struct sw_err *err)
{
	memset(m, 0, sizeof *m);
	render_shading_default(&m->shading);
	if (rtex_build(&m->tex, albedo, normal, alpha, err))
		return -1;
	set_size(m, su, sv, albedo->w, albedo->h);
	return 0;
}

int render_material_load(const char *dir, struct render_material *m, struct sw_err *err)
{
	memset(m, 0, sizeof *m);
	char mapdir[4096], path[4096];
	json_t *mj = NULL;
	snprintf(path, sizeof path, "%s/material.json", dir);
	if (sw_exists(path) && sw_json_load(path, &mj, err))
		return -1;
	snprintf(mapdir, sizeof mapdir, "%s/tile", dir);
	snprintf(path, sizeof path, "%s/tile/albedo.exr", dir);
	int from_tile = sw_exists(path);
	snprintf(path, sizeof path, "%s/tile/albedo.png", dir);
	from_tile |= sw_exists(path);
	if (!from_tile)
		snprintf(mapdir, sizeof mapdir, "%s", dir);

	struct img albedo = { 0 }, normal = { 0 }, alpha = { 0 };
	int rc = -1, r;
	if ((r = load_map(mapdir, "albedo", &albedo, err)) != 0) {
		if (r > 0)
			sw_err_set(err, "%s: no albedo.exr or albedo.png", mapdir);
		goto out;
	}
	if ((r = load_map(mapdir, "normal", &normal, err)) != 0) {
		if (r > 0)
			sw_err_set(err, "%s: no normal.exr or normal.png", mapdir);
		goto out;
	}
	if ((r = load_map(mapdir, "alpha", &alpha, err)) < 0)
		goto out;
	if (normal.c < 3 || (albedo.c != 1 && albedo.c < 3)) {
		sw_err_set(err, "%s: albedo has %d channels and normal %d", mapdir, albedo.c, normal.c);
		goto out;
	}
	if (normal.w != albedo.w || normal.h != albedo.h ||
	    (alpha.data && (alpha.w != albedo.w || alpha.h != albedo.h))) {
		sw_err_set(err, "%s: the maps differ in size (albedo %dx%d, normal %dx%d)", mapdir,
			   albedo.w, albedo.h, normal.w, normal.h);
		goto out;
	}
	if (alpha.data && first_channel(&alpha, err))
		goto out;
	if (!from_tile && crop_to_solved(mapdir, &albedo, &normal, &alpha, err))
		goto out;
	double mm[2];
	size_from_json(mj, from_tile, albedo.w, albedo.h, mm);
	int w = albedo.w, h = albedo.h;
	if (w > RTEX_MAX_SIDE || h > RTEX_MAX_SIDE) {
		double k = (double)RTEX_MAX_SIDE / (w > h ? w : h);
		int nw = (int)(w * k), nh = (int)(h * k);
		nw = nw < 1 ? 1 : nw;
		nh = nh < 1 ? 1 : nh;
		if (shrink(&albedo, nw, nh, err) || shrink(&normal, nw, nh, err) ||
		    shrink(&alpha, nw, nh, err))
			goto out;
	}
	if (rtex_build(&m->tex, &albedo, &normal, alpha.data ? &alpha : NULL, err)) {
		sw_err_prefix(err, "%s", mapdir);
		goto out;
	}
	render_shading_default(&m->shading);
	if (mj)
		shading_from_json(&m->shading, mj);
	set_size(m, mm[0], mm[1], w, h);
	m->from_tile = from_tile;
	rc = 0;
out:
	img_free(&albedo);
	img_free(&normal);
	img_free(&alpha);
	json_decref(mj);
	return rc;
}

void render_material_free(struct render_material *m)
{
	rtex_free(&m->tex);
}
