/* tile_parts.h: what the tiler's files share (tile_acorr.c, tile_lattice.c, tile_plan.c,
 * tile_score.c): the feature channels the repeat is searched in, the autocorrelation of the
 * analysis window, and small vector helpers. Internal to src/solve/tile_*.c. */
#ifndef SW_TILE_PARTS_H
#define SW_TILE_PARTS_H

#include <math.h>

#include "base/err.h"
#include "maps/material.h"
#include "solve/tile.h"

/* Feature channels: albedo R, G, B; normal x, y; alpha. */
enum { F_R, F_G, F_B, F_NX, F_NY, F_A, F_COUNT };

/* The TILE_G_* group of each feature channel. */
extern const int tile_feat_group[F_COUNT];

static inline double pix_diff(const float *a, const float *b, int c)
{
	double s = 0;
	for (int k = 0; k < c; k++) {
		double d = (double)a[k] - b[k];
		s += d * d;
	}
	return sqrt(s);
}

static inline double len2(const double v[2])
{
	return sqrt(v[0] * v[0] + v[1] * v[1]);
}
static inline double cross2(const double a[2], const double b[2])
{
	return a[0] * b[1] - a[1] * b[0];
}

/* Autocorrelation of one map group over the analysis window, normalised so that 1 is a
 * perfect match at every shift: R(s) / overlap(s) / (R(0) / area). */
struct acorr {
	int pw, ph;   /* padded (DFT) size */
	int aw, ah;   /* analysis window size */
	float *r;     /* pw x ph, circular index */
};

static inline float tile_ac_at(const struct acorr *ac, int sx, int sy)
{
	int x = sx < 0 ? sx + ac->pw : sx, y = sy < 0 ? sy + ac->ph : sy;
	if ((unsigned)x >= (unsigned)ac->pw || (unsigned)y >= (unsigned)ac->ph) {
		x = ((sx % ac->pw) + ac->pw) % ac->pw;
		y = ((sy % ac->ph) + ac->ph) % ac->ph;
	}
	return ac->r[(size_t)y * ac->pw + x];
}

/* Whether m has the map behind feature f. */
int tile_feat_present(const struct material *m, int f);
/* Copies a rectangle of one feature channel (clamped to the image) into out. */
int tile_feat_rect(const struct material *m, int f, int x0, int y0, int w, int h, struct img *out,
		   struct sw_err *err);
/* The bounding box [x0, y0, x1, y1) of the pixels every map holds a value for. */
void tile_valid_region(const struct material *m, int threads, int r[4]);
/* Autocorrelation of each map group over the analysis window win (tile_acorr.c). */
int tile_window_acorr(const struct material *m, const int win[4], int f, int threads, struct acorr ac[3],
		      int st[3], struct sw_err *err);
/* Sub-pixel offset of the peak of a 3 x 3 neighbourhood (tile_lattice.c). */
void tile_peak2d(const double v[3][3], double off[2]);
/* The plan's warp of src into a w x h material (tile_plan.c). */
int tile_warp_maps(const struct material *src, const struct tile_plan *p, int interp, int w, int h,
		   struct material *dst, struct sw_err *err);

#endif
