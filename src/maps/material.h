/* material.h: the solved maps of one scan on the frames' pixel grid, and the map files they
 * are written as (maps.c; the folder's layout: docs/MAPS.md). */
#ifndef SW_MATERIAL_H
#define SW_MATERIAL_H

#include <jansson.h>

#include "base/err.h"
#include "img/img.h"
#include "maps/lobe.h"

struct mapio_png; /* maps/mapio.h */

struct material {
	struct img albedo;      /* F32 RGB, linear */
	struct img normal;      /* F32 3 channels, unit vectors in the camera frame (+Y up) */
	struct img confidence;  /* F32 1 channel, [0, 1] */
	struct img alpha;       /* F32 1 channel [0, 1]; data NULL when the fabric is opaque */
	struct img height;      /* F32 1 channel, in pixels; data NULL until integrated */
	struct img mask;        /* F32 1 channel: 1 inside the swatch; data NULL: everywhere */
	struct img specular;    /* F32 1 channel in [0, 1]: each pixel's Ward weight over
				 * lobe.specular * lobe.map_scale (solve/lobe_fit.h's weight map); data
				 * NULL: one weight for the swatch */
	double mm_per_px;       /* 0 unknown */
	struct lobe lobe;       /* the measured reflectance lobe (solve/lobe_fit.h); found 0: none */
};

void material_free(struct material *m);

/* The files a map is written as (export.formats): PNG always (glTF and MaterialX read it),
 * EXR beside it when asked. */
#define EXPORT_PNG 1u
#define EXPORT_EXR 2u
/* "png" or "png,exr" (export.formats, swatch solve --formats) into *formats. Returns 0, or -1
 * with err naming s. */
int export_formats_parse(const char *s, unsigned *formats, struct sw_err *err);
const char *export_formats_name(unsigned formats);

/* How the maps are written: export.formats and export.png_bits. */
#define EXPORT_PNG_BITS 12      /* export.png_bits' default */
struct export_opts {
	unsigned formats;       /* EXPORT_PNG, | EXPORT_EXR */
	int png_bits;           /* significant bits of the 16-bit PNG maps, 8 to 16 (sBIT) */
};
/* PNG only, EXPORT_PNG_BITS. */
void export_opts_default(struct export_opts *o);

/* Writes the maps present in m into dir as NAME.png (albedo 16-bit sRGB-encoded, normal 16-bit
 * (n+1)/2, height 16-bit over its range, alpha 16-bit, specular 16-bit grey and alpha both the
 * map (glTF's KHR_materials_specular reads the alpha), each of o->png_bits significant bits;
 * confidence 8-bit; compressed) and, with EXPORT_EXR in o->formats, NAME.exr (ZIP; half
 * floats, height 32-bit; albedo linear, normal raw). Records each map in files (an object,
 * may be NULL): its "png" and "exr" file names and "files", each file's format, bits,
 * significant bits, sample type, compression and bytes. Returns 0, or -1 with err naming the
 * file (or the bad option). */
int export_maps_as(const char *dir, const struct material *m, const struct export_opts *o, json_t *files,
		   struct sw_err *err);
/* How export_maps_as with o writes the full-frame map file (albedo.png, normal.png, height.png,
 * confidence.png, alpha.png) of m: 1 with *im the map and *po its PNG options (depth,
 * encoding, significant bits, filter; the height's range found on threads threads, 0: every
 * core), for mapio_png_row to make the file's codes; 0 when file is none of them or m has no
 * such map. */
int export_map_png(const struct material *m, const char *file, const struct export_opts *o, int threads,
		   const struct img **im, struct mapio_png *po);
/* Bytes of every file under dir (recursively) but the one named skip at its top (may be
 * NULL): material.json's "folder_bytes". */
long long export_folder_bytes(const char *dir, const char *skip);
/* export_maps_as with export_opts_default's options. */
int export_maps(const char *dir, const struct material *m, json_t *files, struct sw_err *err);

#endif
