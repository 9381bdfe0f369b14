/* finish.h: what follows the normals and albedo of a solve: the alpha matte, height, the
 * seamless tile and the material files (finish.c). */
#ifndef SW_FINISH_H
#define SW_FINISH_H

#include <jansson.h>

#include "base/err.h"
#include "maps/material.h"
#include "pipeline/pipeline.h"
#include "scan/scan.h"

/* After normals and albedo: alpha matte from the backdrop frames (perforated scans), height,
 * the seamless tile, and the material files (material/tile/, material.gltf, material.mtlx).
 * Adds what it did to mj (material.json). Maps that cannot be tiled are not an error: mj's
 * "tile" holds "error", a line joins mj's "warnings" (an array, created when absent) and the
 * material files use the full frame. region (may be NULL): where the swatch is when m has no
 * mask (swatch_region_find), for the tile and its scores alone (the matte finds its own).
 * alpha_info (may be NULL): m->alpha (empty: opaque) is the scan's matte made already
 * (matte_alpha_threads, as the lamps of a perforated swatch were placed), with this info; it
 * is filled under, not made again. Returns 0, or -1 with err. */
int finish_material(const struct scan *s, struct material *m, const json_t *alpha_info, const struct img *region,
		    const struct solve_opts *o, const char *outdir, json_t *mj, struct sw_err *err);

/* The leave-one-light-out relighting check of the scan (render/check.h: check_scan, as
 * `swatch check` runs it, with o's solver settings) into scandir/check (check.json,
 * check.png), where the results page finds it; mj's "check" gets its figures {"dir",
 * "median_psnr", "min_psnr", "worst", "flagged": [lights], "ok", "seconds"}. A check that
 * cannot run is not an error: mj's "check" holds "error" and a line joins warnings. */
void finish_check(const char *scandir, const struct solve_opts *o, json_t *mj, json_t *warnings);

#endif
