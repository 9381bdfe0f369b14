/* matte.h: the alpha matte of a perforated swatch from its frames over two backdrops
 * (triangulation matting), the backdrops estimated where they are seen bare when no clean
 * frames were shot, and the fill of albedo and normals under the holes. */
#ifndef SW_MATTE_H
#define SW_MATTE_H

#include <jansson.h>

#include "base/err.h"
#include "img/img.h"
#include "maps/material.h"
#include "scan/scan.h"

/* alpha = 1 - ((Iw - Ib) . (Bw - Bb)) / |Bw - Bb|^2, clamped to [0, 1], from the swatch over
 * the white (iw) and black (ib) backdrops and those backdrops alone (bw, bb); all F32 of
 * one size and channel count, linear. alpha is allocated (1 channel). Where the backdrops
 * do not differ, alpha is 1. Returns 0, or -1 with err. */
int matte_triangulate(const struct img *iw, const struct img *ib, const struct img *bw, const struct img *bb,
		      struct img *alpha, struct sw_err *err);

/* Estimates the bare backdrops from iw and ib alone: where the two frames differ most, the
 * backdrop is seen bare; a smooth (quadratic) field per channel is fitted there to each,
 * twice (the second time over where the first matte says alpha ~ 0). *bare receives the
 * fraction of pixels found bare; 0 when no backdrop shows (an opaque swatch filling the
 * frame): then bw and bb are left empty. Returns 0, or -1 with err. */
int matte_estimate_backdrops(const struct img *iw, const struct img *ib, struct img *bw, struct img *bb,
			     double *bare, struct sw_err *err);

/* The shadow model for lit cards (the swatch lies over its card and shadows it, so through a
 * hole the camera sees the card dimmed by the swatch's own shadow): t is the transmission the
 * triangulation finds, (Iw - Ib) . (Bw - Bb) / |Bw - Bb|^2 unclamped, guide the swatch over
 * the black card (grey, linear), both w * h floats. t is passed twice through a guided filter
 * (3x3 windows, the guide scaled to its 99th percentile, eps 1e-4), which takes out the
 * noise along the guide's edges; the hole cores (open with all 8 neighbours) are found three
 * times (alpha under 0.8, 0.3, 0.15, each with the shadow the last one gave); the shadow S is
 * t averaged over the cores (normalised Gaussians of 1.5, 4, 12, 36 px: the finest with
 * cores near, else 1). alpha = 1 - t / S, clamped. t is overwritten. Returns 0, or -1 with
 * err. */
int matte_shadow(float *t, const float *guide, int w, int h, float *alpha, int threads, struct sw_err *err);

/* Fills m's albedo and normals under the holes from their neighbours (push-pull over a
 * pyramid of the pixels with alpha >= 0.5): replaced where alpha ~ 0, blended toward the
 * fill below 0.5, so that filtering and mipmaps do not bleed the backdrop in. Normals stay
 * unit. Returns 0, or -1 with err. */
int matte_fill(struct material *m, struct sw_err *err);
/* The same over `threads` threads (0: every core). */
int matte_fill_threads(struct material *m, int threads, struct sw_err *err);

/* The alpha of a scan alone, w x h (the frames' grid), without the fill: what
 * matte_from_scan computes, inside mask (w * h, NULL none: what the bare backdrop encloses),
 * into alpha (allocated here; freed on failure). The same returns and info. */
int matte_alpha_threads(const struct scan *s, int w, int h, const float *mask, int threads, struct img *alpha,
			json_t *info, struct sw_err *err);

/* The solid part of a perforated swatch, for what needs a surface on the swatch's plane (the
 * lamps placed from its shading): solid[i] = 1 where every pixel within r (a square of
 * 2 r + 1) has alpha >= 0.95, so that the holes, their rims and the swatch's edge (alpha 0
 * outside it) are left out; else 0. Returns how many pixels are solid. */
size_t matte_solid(const float *alpha, int w, int h, int r, float *solid);

/* The matte of a scan: reads its backdrop frames (and clean frames when present), computes
 * m->alpha on the maps' grid and fills under it. The scan's "backdrop" picks the model:
 * "backlight" the plain triangulation, "operator" (or none) the shadow model (matte_shadow);
 * any other value is an error. Alpha is 0 outside m->mask, or without one outside what the
 * bare backdrop encloses. Returns 1 when a matte was made, 0 when the scan has no backdrop
 * frames or no backdrop shows through them (an opaque fabric), -1 with err. Records what it
 * did in info (an object, may be NULL): backdrops ("clean frames" or "estimated"),
 * backdrop_mode, model, swatch, over, bare_fraction, mean, open_fraction,
 * triangulation_open_fraction (docs/MAPS.md). */
int matte_from_scan(const struct scan *s, struct material *m, json_t *info, struct sw_err *err);
/* The same over `threads` threads (0: every core). The frames are kept as decoded (2 to 6
 * bytes a pixel each) and freed before the fill, which needs about 5 bytes a pixel. */
int matte_from_scan_threads(const struct scan *s, struct material *m, int threads, json_t *info,
			    struct sw_err *err);

#endif
