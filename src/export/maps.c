/* maps.c: writing a material's maps as 16-bit PNG and float EXR, in the encodings of
 * docs/MAPS.md. */
#include <stdio.h>
#include <string.h>

#include "solve/material.h"
#include "util/fs.h"

void material_free(struct material *m)
{
	img_free(&m->albedo);
	img_free(&m->normal);
	img_free(&m->confidence);
	img_free(&m->alpha);
	img_free(&m->height);
	img_free(&m->mask);
}

/* PNG encodings: albedo to sRGB, normal to (n + 1) / 2, height normalised to [0, 1]. */
static int png_encoded(const char *name, const struct img *src, struct img *dst, struct sw_err *err)
{
	if (img_copy(src, dst, err))
		return -1;
	size_t n = (size_t)dst->w * (size_t)dst->h * (size_t)dst->c;
	float *d = dst->data;
	if (strcmp(name, "albedo") == 0) {
		img_linear_to_srgb(dst);
	} else if (strcmp(name, "normal") == 0) {
		for (size_t i = 0; i < n; i++)
			d[i] = (d[i] + 1.0f) * 0.5f;
	} else if (strcmp(name, "height") == 0) {
		float lo = d[0], hi = d[0];
		for (size_t i = 1; i < n; i++) {
			lo = d[i] < lo ? d[i] : lo;
			hi = d[i] > hi ? d[i] : hi;
		}
		float s = hi > lo ? 1.0f / (hi - lo) : 0.0f;
		for (size_t i = 0; i < n; i++)
			d[i] = (d[i] - lo) * s;
	}
	return 0;
}

static int write_map(const char *dir, const char *name, const struct img *im, json_t *files,
		     struct sw_err *err)
{
	if (!im->data)
		return 0;
	char path[4096];
	struct img enc;
	snprintf(path, sizeof path, "%s/%s.png", dir, name);
	if (png_encoded(name, im, &enc, err))
		return -1;
	/* zlib level 1: 16-bit maps compress little better at higher levels, and cost far more. */
	int rc = img_write_png(path, &enc, 1, err);
	img_free(&enc);
	if (rc)
		return -1;
	snprintf(path, sizeof path, "%s/%s.exr", dir, name);
	if (img_write_exr(path, im, err))
		return -1;
	if (files) {
		json_t *f = json_object();
		char rel[160];
		snprintf(rel, sizeof rel, "%s.png", name);
		json_object_set_new(f, "png", json_string(rel));
		snprintf(rel, sizeof rel, "%s.exr", name);
		json_object_set_new(f, "exr", json_string(rel));
		json_object_set_new(files, name, f);
	}
	return 0;
}

int export_maps(const char *dir, const struct material *m, json_t *files, struct sw_err *err)
{
	if (sw_mkdir_p(dir, 0755, err))
		return -1;
	if (write_map(dir, "albedo", &m->albedo, files, err) ||
	    write_map(dir, "normal", &m->normal, files, err) ||
	    write_map(dir, "height", &m->height, files, err) ||
	    write_map(dir, "confidence", &m->confidence, files, err) ||
	    write_map(dir, "alpha", &m->alpha, files, err))
		return -1;
	return 0;
}
