/* maps.c: writing a material's maps as 16-bit PNG and float EXR, in the encodings of
 * docs/MAPS.md (the fast writers are in mapio.c). */
#include <stdio.h>
#include <string.h>

#include "base/fs.h"
#include "maps/mapio.h"
#include "maps/material.h"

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
static int write_png(const char *path, const char *name, const struct img *im, struct sw_err *err)
{
	enum mapio_enc enc = MAPIO_PLAIN;
	float lo = 0.0f, scale = 1.0f;
	if (strcmp(name, "albedo") == 0) {
		enc = MAPIO_SRGB;
	} else if (strcmp(name, "normal") == 0) {
		enc = MAPIO_SIGNED;
	} else if (strcmp(name, "height") == 0) {
		size_t n = (size_t)im->w * (size_t)im->h * (size_t)im->c;
		const float *d = im->data;
		float hi = d[0];
		lo = d[0];
		for (size_t i = 1; i < n; i++) {
			lo = d[i] < lo ? d[i] : lo;
			hi = d[i] > hi ? d[i] : hi;
		}
		enc = MAPIO_RANGE;
		scale = hi > lo ? 1.0f / (hi - lo) : 0.0f;
	}
	/* Stored (zlib level 0), in row bands over every core: a 16-bit map shrinks by only
	 * about 15% at level 1, at 10 s per 24 MP RGB map (bench/solve_bench.c measures). */
	return mapio_write_png16(path, im, enc, lo, scale, 0, err);
}

static int write_map(const char *dir, const char *name, const struct img *im, json_t *files,
		     struct sw_err *err)
{
	if (!im->data)
		return 0;
	char path[4096];
	snprintf(path, sizeof path, "%s/%s.png", dir, name);
	if (write_png(path, name, im, err))
		return -1;
	snprintf(path, sizeof path, "%s/%s.exr", dir, name);
	if (mapio_write_exr(path, im, 0, err))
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
