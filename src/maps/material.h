/* material.h: the solved maps of one scan on the frames' pixel grid, and the map files they
 * are written as (maps.c; the folder's layout: docs/MAPS.md). */
#ifndef SW_MATERIAL_H
#define SW_MATERIAL_H

#include <jansson.h>

#include "base/err.h"
#include "img/img.h"
#include "maps/lobe.h"

struct material {
	struct img albedo;      /* F32 RGB, linear */
	struct img normal;      /* F32 3 channels, unit vectors in the camera frame (+Y up) */
	struct img confidence;  /* F32 1 channel, [0, 1] */
	struct img alpha;       /* F32 1 channel [0, 1]; data NULL when the fabric is opaque */
	struct img height;      /* F32 1 channel, in pixels; data NULL until integrated */
	struct img mask;        /* F32 1 channel: 1 inside the swatch; data NULL: everywhere */
	double mm_per_px;       /* 0 unknown */
	struct lobe lobe;       /* the measured reflectance lobe (solve/lobe_fit.h); found 0: none */
};

void material_free(struct material *m);

/* Writes the maps present in m into dir as NAME.png (16-bit: albedo sRGB-encoded, normal
 * (n+1)/2, others as they are) and NAME.exr (floats; albedo linear, normal raw). Records
 * each file in files (an object, may be NULL). Returns 0, or -1 with err naming the file. */
int export_maps(const char *dir, const struct material *m, json_t *files, struct sw_err *err);

#endif
