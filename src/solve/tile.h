/* tile.h: the pattern's repeat (the lattice of the weave and of any colour pattern on it) and
 * the seamless tile: a parallelogram spanned by two lattice vectors, matched across its
 * borders by normalised cross-correlation and warped to a rectangle (docs/MAPS.md "Tile").
 * Vectors are in source pixels as [x, y]: x along columns, y along rows (down). */
#ifndef SW_TILE_H
#define SW_TILE_H

#include "base/err.h"
#include "img/img.h"
#include "maps/material.h"

/* Map groups that can show the repeat (bits of tile_lattice.groups). */
#define TILE_G_ALBEDO 1
#define TILE_G_NORMAL 2
#define TILE_G_ALPHA 4
#define TILE_G_HEIGHT 8 /* only where the cut is placed */

/* The repeat of one map group on its own, searched over every shift up to half the analysis
 * window: dim 2, a lattice (a, b a reduced basis); dim 1, stripes (a the period vector, across
 * the stripes; b the unit direction along them, where the group does not change); dim 0, no
 * repeat (structured: the group has a pattern that does not repeat within the window, a print,
 * rather than noise or a plain colour). */
struct tile_repeat {
	int dim;
	double a[2], b[2];
	double peak;       /* the group's autocorrelation at its repeat (1 = exact) */
	double far;        /* its mean at the lattice's points far from the origin (the outer half
	                    * of the window's reach) */
	int far_ok;        /* the window reaches far enough for that (4 cells, 8 points) */
	int structured;
};

struct tile_lattice {
	int found;         /* 1 when the maps repeat on a common lattice within the window */
	double a[2], b[2]; /* reduced primitive basis: |a| <= |b|, |a.b| <= |a|^2 / 2 */
	double peak;       /* autocorrelation at a and b, jointly over the groups (1 = exact) */
	int groups;        /* TILE_G_* bits of the maps that repeat (the joint lattice is theirs) */
	int peaks_fitted;  /* lattice points fitted for sub-pixel accuracy */
	struct tile_repeat colour, relief, holes; /* albedo, normal and alpha each on its own */
	int norepeat;      /* TILE_G_* bits of the groups with a pattern that does not repeat */
};

struct tile_opts {
	int size_px;          /* > 0: the user's tile side in pixels; the border match still
	                       * adjusts it to the nearest good match */
	double max_skew_deg;  /* tile edges within this angle of the image axes when a lattice
	                       * vector that short allows it (default 1) */
	int min_px;           /* shortest tile side chosen from a lattice (default 32) */
	int analysis_px;      /* side of the window the repeat is searched in (default 1024) */
	int interp;           /* enum cvw_interp for the warp (default CVW_CUBIC) */
	int threads;          /* threads for the autocorrelation and the scores (0: every core) */
};

struct tile_plan {
	struct tile_lattice lattice;
	double A[2], B[2];  /* tile edges in source pixels: A the top edge, B the left edge */
	double origin[2];   /* top-left corner of the parallelogram in source pixels */
	int w, h;           /* tile size in pixels */
	double ncc[2];      /* border match (normalised cross-correlation) along A and along B */
	const char *method; /* "lattice", "size" (the user's) or "fallback" (no repeat found) */
	const char *chosen; /* the repeat the tile holds: "common" (every group's), "colour" (the
	                     * albedo's: the common one does not fit), "relief", "none", "size" */
	char why[256];      /* why that one, in words */
	double phase_px[2]; /* along A and B: how far the edge is from the nearest vector of the
	                     * repeats it does not hold (the relief's), px; 0 when it holds them all */
	double phase_rel[2]; /* the same over the length of that repeat's shortest vector */
	double thread_px[2];  /* the relief's thread pitch along A and B (tile_thread_pitch; 0: none) */
	double phase_threads[2]; /* phase_px over thread_px: the phase error in threads */
};

void tile_opts_default(struct tile_opts *o);

/* 1 when v lies on the repeat r within tol pixels (dim 0: never; dim 1: across the stripes
 * only). *dist (may be NULL): the distance from v to the nearest vector of r. */
int tile_on_repeat(const struct tile_repeat *r, const double v[2], double tol, double *dist);

/* A thread's pitch along the direction u (a unit vector) from the relief's repeat r: the
 * least step along u of r's short vectors (up to two cells) within 50 degrees of u, in
 * pixels (a weave at the axes: its pitch; a plain weave's lattice at 45 degrees gives one
 * thread, a twill's one thread of its diagonal step; a weave turned by t degrees comes out
 * within sin t + 1 - cos t of it, its diagonal's step: 5.4% at 3 degrees). 0 when r has none
 * (no repeat, stripes along u). */
double tile_thread_pitch(const struct tile_repeat *r, const double u[2]);

/* Finds the repeat of m's albedo, normals and alpha (those present) from the peaks of their
 * autocorrelation (DFT) in a central window, refined to sub-pixel by fitting many lattice
 * points. lat->found is 0 when nothing repeats. Returns 0, or -1 with err. */
int tile_find_lattice(const struct material *m, const struct tile_opts *o, struct tile_lattice *lat,
		      struct sw_err *err);

/* Chooses the tile: two lattice vectors near the image axes (or the user's size), each
 * adjusted by matching a strip along one border against the map shifted by it. Returns 0,
 * or -1 with err (the maps too small for a tile). */
int tile_make_plan(const struct material *m, const struct tile_opts *o, struct tile_plan *p,
		   struct sw_err *err);

/* Warps every map of src present (albedo, normal, confidence, alpha) into dst by the plan's
 * one affine transform; normal vectors are turned with the warp, not copied as colours.
 * Height and mask are not warped (integrate the tile's normals instead). dst is filled
 * (material_free it); dst->mm_per_px is the tile's pixel size, dst->lobe src's with its
 * anisotropy direction turned as the normals are. Returns 0, or -1 with err. */
int tile_apply(const struct material *src, const struct tile_plan *p, int interp, struct material *dst,
	       struct sw_err *err);

/* How well the tile's borders match: 1 + (the mean difference across the wrap borders - the
 * mean difference the source has across the same lines, the map continued past the border)
 * over the mean neighbour difference inside. 1.0 when the tile repeats exactly. Returns 0,
 * or -1 with err. */
int tile_seam_match(const struct material *src, const struct tile_plan *p, int interp, double *albedo,
		    double *normal, struct sw_err *err);

/* Seam score of a tile: mean difference across the wrap borders over the mean difference
 * between neighbours inside (1.0: invisible). sx, sy (may be NULL): the left/right and
 * top/bottom borders alone. Differences are Euclidean over channels. */
double tile_seam(const struct img *im, double *sx, double *sy);
/* Detail: the mean difference between horizontal and vertical neighbours (Euclidean over
 * channels) inside x0,y0,w,h (w <= 0: the whole image). */
double tile_detail(const struct img *im, int x0, int y0, int w, int h);

/* tile_detail over the pixel pairs inside mask (> 0.5); the whole image when mask is NULL,
 * empty or of another size. Over `threads` threads (0: every core). */
double tile_detail_masked(const struct img *im, const struct img *mask, int threads);
/* The same over the mask eroded by margin pixels: away from the swatch's edge, where the
 * pixel filter mixes the table in (the source's detail without that edge). */
double tile_detail_inside(const struct img *im, const struct img *mask, int margin, int threads);
/* The same with every value clamped to [lo, hi] first (the range a map is written in: an
 * albedo's PNG holds [0, 1]); mask NULL: the whole image, margin 0: the mask as it is. */
double tile_detail_clamped(const struct img *im, const struct img *mask, int margin, float lo, float hi, int threads);
/* The mask (> 0.5 inside) eroded by margin px (> 0), as tile_detail_inside and
 * tile_detail_clamped erode it, into out (F32, 1 channel, 1 or 0; img_free it): for scoring
 * several maps over one mask with margin 0, eroded once. Returns 0, or -1 (out of memory, no
 * mask, margin <= 0: out left empty). */
int tile_mask_eroded(const struct img *mask, int margin, int threads, struct img *out);

#endif
