/* material.h: the solved maps of one scan on the frames' pixel grid, and the stages that
 * turn them into a material folder (docs/MAPS.md "The material folder"). */
#ifndef SW_MATERIAL_H
#define SW_MATERIAL_H

#include <jansson.h>

#include "img/img.h"
#include "scan/scan.h"
#include "solve/pipeline.h"
#include "util/err.h"

struct material {
	struct img albedo;      /* F32 RGB, linear */
	struct img normal;      /* F32 3 channels, unit vectors in the camera frame (+Y up) */
	struct img confidence;  /* F32 1 channel, [0, 1] */
	struct img alpha;       /* F32 1 channel [0, 1]; data NULL when the fabric is opaque */
	struct img height;      /* F32 1 channel, in pixels; data NULL until integrated */
	struct img mask;        /* F32 1 channel: 1 inside the swatch; data NULL: everywhere */
	double mm_per_px;       /* 0 unknown */
};

void material_free(struct material *m);

/* Writes the maps present in m into dir as NAME.png (16-bit: albedo sRGB-encoded, normal
 * (n+1)/2, others as they are) and NAME.exr (floats; albedo linear, normal raw). Records
 * each file in files (an object, may be NULL). Returns 0, or -1 with err naming the file. */
int export_maps(const char *dir, const struct material *m, json_t *files, struct sw_err *err);

/* After normals and albedo: alpha matte from the backdrop frames (perforated scans), height,
 * the seamless tile, and the material files (material/tile/, material.gltf, material.mtlx).
 * Adds what it did to mj (material.json). Maps that cannot be tiled are not an error: mj's
 * "tile" holds "error", a line joins mj's "warnings" (an array, created when absent) and the
 * material files use the full frame. Returns 0, or -1 with err. (src/solve/finish.c) */
int finish_material(const struct scan *s, struct material *m, const struct solve_opts *o,
		    const char *outdir, json_t *mj, struct sw_err *err);

/* Renders the default preview of the material folder dir into out (preview.png).
 * (src/render) */
int render_preview(const char *material_dir, const char *out, struct sw_err *err);

#endif
