/* render_fixture.h: synthetic material maps and material folders for the renderer's tests
 * and its benchmark (bench/render_bench.c). */
#ifndef SW_RENDER_FIXTURE_H
#define SW_RENDER_FIXTURE_H

#include "base/err.h"
#include "img/img.h"

/* A plain weave tile of size x size px with `threads` threads each way (warp red along
 * the columns, weft beige along the rows), F32 maps: albedo (linear RGB), normal (unit,
 * +Y up, from a height field that wraps), and when alpha is not NULL an alpha map with
 * holes (0) where no thread covers the gap between crossings. Returns 0, or -1 with err. */
int rf_weave(int size, int threads, struct img *albedo, struct img *normal, struct img *alpha,
	     struct sw_err *err);

/* Writes a material folder: the maps through export_maps_as (PNG + half EXR) into dir/tile when
 * as_tile, else into dir, and material.json with "tile" {"size_mm": [w, h]} (as_tile) or
 * "mm_per_px" (size_mm / width) when size_mm > 0. alpha may be NULL. Returns 0, or -1. */
int rf_write_material(const char *dir, const struct img *albedo, const struct img *normal,
		      const struct img *alpha, double size_mm, int as_tile, struct sw_err *err);

#endif
