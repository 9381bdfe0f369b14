/* pipeline.h: the whole solve of one scan folder, as `swatch solve` and swatchd's worker run
 * it: load and linearise, calibrate lights, normals and albedo, flatten, matte, height,
 * tile, export, preview. Writes the material folder of docs/MAPS.md ("The material folder"). */
#ifndef SW_PIPELINE_H
#define SW_PIPELINE_H

#include <jansson.h>
#include <limits.h>

#include "base/config.h"
#include "base/err.h"
#include "maps/material.h"

typedef void (*solve_progress_fn)(void *user, const char *stage, int step, int steps);

struct solve_opts {
	const char *outdir;        /* NULL: SCANDIR/material */
	const char *calib;         /* a calib.json to use when the scan has no `lights`; NULL:
	                            * the scan's `calibration`, else SCANDIR/calib.json, else
	                            * the sphere in the frames (solve/lightsrc.h) */
	double shadow;             /* solve.shadow */
	double saturation;         /* solve.saturation */
	int highlights;            /* solve.highlights */
	int lobe;                  /* solve.lobe */
	int flatten;               /* solve.flatten */
	double flatten_sigma;      /* solve.flatten_sigma, 0 auto */
	int flatten_albedo;        /* solve.flatten_albedo */
	int tile;                  /* solve.tile */
	double tile_mm;            /* solve.tile_mm, 0 find */
	int tile_px;               /* solve.tile_px, 0 find */
	int raw_half;              /* solve.raw_half: RAW frames developed at half size (LibRaw's
	                            * half_size, one pixel a 2x2 Bayer quad): maps of half the
	                            * frames' width and height, mm_per_px doubled; lengths given in
	                            * pixels (tile_px, flatten_sigma, focal_px, the scan's sphere, a
	                            * calib.json's) are the full frames' and halved */
	double roughness;          /* solve.roughness */
	int threads;               /* solve.threads, 0 all cores */
	int preview;               /* solve.preview */
	int check;                 /* scan.check_relight: the relighting check into SCANDIR/check
	                            * after the preview (pipeline/finish.h: finish_check) */
	unsigned formats;          /* export.formats: EXPORT_PNG, | EXPORT_EXR (maps/material.h); 0: PNG */
	int png_bits;              /* export.png_bits: significant bits of the 16-bit PNG maps; 0:
	                            * EXPORT_PNG_BITS */
	solve_progress_fn progress;  /* optional: called at each stage */
	void *user;
	const volatile int *cancel;  /* optional: nonzero stops at the next stage ("cancelled") */
	double focal_px;           /* camera.focal_px when the scan has none; 0 unknown */
	double sensor_width_mm;    /* camera.sensor_width_mm, for focal_px from EXIF; 0 unknown */
	double bead_diameter_mm;   /* calibration.bead_diameter_mm, 0: the bead rests on the swatch's plane */
	double light_distance_mm;  /* calibration.light_distance_mm, 0: from the shading */
	struct solve_prepared *prepared; /* optional: the frames decoded and the outputs faulted in
	                            * while capturing (pipeline/stream.h); taken over (emptied) when
	                            * they match the scan, else the frames are read from disk */
};

struct solve_prepared;

struct solve_result {
	char material_dir[PATH_MAX];  /* absolute path of the material folder */
	json_t *material;             /* the material.json written (a reference owned here) */
};

/* Defaults equal to the config schema's. */
void solve_opts_default(struct solve_opts *o);
/* The solve.* keys of a config. */
void solve_opts_from_config(struct solve_opts *o, const struct sw_config *cfg);
/* The export options o asks for (formats and png_bits, 0 meaning their defaults); the tile's
 * maps take formats EXPORT_PNG. */
void solve_export_opts(const struct solve_opts *o, unsigned formats, struct export_opts *e);

/* Solves scandir into its material folder. Returns 0 with res filled, or -1 with err naming
 * the stage and what was wrong; what was written before the failure stays. */
int solve_scan(const char *scandir, const struct solve_opts *o, struct solve_result *res,
	       struct sw_err *err);
void solve_result_free(struct solve_result *res);

/* Finds the lights from the chrome sphere in scandir's frames and writes calib.json
 * (swatch-calib/1) to out. Returns 0, or -1 with err (no sphere, a light with no highlight,
 * two highlights...). *calib, when not NULL, receives the document (new reference). */
int calibrate_scan(const char *scandir, const char *out, json_t **calib, struct sw_err *err);
/* The same with options (focal length when the scan has none; progress and cancel). */
int calibrate_scan_opts(const char *scandir, const char *out, const struct solve_opts *o,
			json_t **calib, struct sw_err *err);

#endif
