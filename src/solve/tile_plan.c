/* tile_plan.c: the seamless tile (tile.h): two lattice vectors near the image axes (or the
 * user's size), each matched across its border by normalised cross-correlation over strips,
 * the cut placed where the maps differ least, and one affine warp of every map. */
#include "solve/tile.h"

#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/log.h"
#include "img/cv.h"
#include "math/fft.h"
#include "math/par.h"
#include "math/resample.h"
#include "math/vec8.h"
#include "solve/tile_parts.h"

void tile_opts_default(struct tile_opts *o)
{
	memset(o, 0, sizeof *o);
	o->max_skew_deg = 1.0;
	o->min_px = 32;
	o->analysis_px = 1024;
	o->interp = CVW_CUBIC;
}

/* Normalised cross-correlation of the template rectangle t (x, y, w, h) against the maps
 * shifted by about v0, within +-r pixels: the best shift to sub-pixel in v, its score. The
 * channels are weighted so each group counts once. */
static int match_shift(const struct material *m, int groups, const int t[4], const double v0[2], int r,
		       double v[2], double *score, struct sw_err *err)
{
	int n = 2 * r + 1;
	double *acc = sw_xcalloc((size_t)n * n, sizeof *acc);
	double wsum = 0;
	int gcount[8] = { 0 };
	for (int fi = 0; fi < F_COUNT; fi++)
		if ((groups & tile_feat_group[fi]) && tile_feat_present(m, fi))
			gcount[tile_feat_group[fi]]++;
	int ix = (int)lround(v0[0]), iy = (int)lround(v0[1]);
	for (int fi = 0; fi < F_COUNT; fi++) {
		if (!(groups & tile_feat_group[fi]) || !tile_feat_present(m, fi))
			continue;
		struct img tp, sr, res;
		if (tile_feat_rect(m, fi, t[0], t[1], t[2], t[3], &tp, err)) {
			free(acc);
			return -1;
		}
		/* a flat channel has no correlation to give */
		double s1 = 0, s2 = 0;
		const float *td = tp.data;
		for (size_t i = 0; i < (size_t)t[2] * t[3]; i++) {
			s1 += td[i];
			s2 += (double)td[i] * td[i];
		}
		double var = s2 / ((double)t[2] * t[3]) - (s1 / ((double)t[2] * t[3])) * (s1 / ((double)t[2] * t[3]));
		if (!(var > 1e-10)) {
			img_free(&tp);
			continue;
		}
		if (tile_feat_rect(m, fi, t[0] + ix - r, t[1] + iy - r, t[2] + 2 * r, t[3] + 2 * r, &sr, err)) {
			img_free(&tp);
			free(acc);
			return -1;
		}
		int rc = cvw_match_template(&sr, &tp, &res, err);
		img_free(&tp);
		img_free(&sr);
		if (rc) {
			free(acc);
			return -1;
		}
		double w = 1.0 / gcount[tile_feat_group[fi]];
		const float *rd = res.data;
		for (int i = 0; i < n * n; i++)
			acc[i] += w * (isfinite(rd[i]) ? rd[i] : 0.0);
		wsum += w;
		img_free(&res);
	}
	if (wsum <= 0) {
		free(acc);
		v[0] = v0[0];
		v[1] = v0[1];
		*score = 0;
		return 0;
	}
	int bi = 0;
	for (int i = 1; i < n * n; i++)
		if (acc[i] > acc[bi])
			bi = i;
	int bx = bi % n, by = bi / n;
	double ox = 0, oy = 0;
	if (bx > 0 && bx < n - 1 && by > 0 && by < n - 1) {
		double nb[3][3], off[2];
		for (int dy = -1; dy <= 1; dy++)
			for (int dx = -1; dx <= 1; dx++)
				nb[dy + 1][dx + 1] = acc[(by + dy) * n + bx + dx];
		tile_peak2d(nb, off);
		ox = off[0];
		oy = off[1];
	}
	v[0] = ix + bx - r + ox;
	v[1] = iy + by - r + oy;
	*score = acc[bi] / wsum;
	free(acc);
	return 0;
}

/* The lattice vector closest to the axis (axis 0: x, 1: y) in direction, no longer than lmax:
 * the shortest one within max_skew of it and at least min_len long, else (unless need_good)
 * the least skewed; never one 45 degrees or more off the axis (that edge would run along the
 * other axis). With other (the edge picked already), only vectors that span a cell of the
 * lattice with it: the two edges of a tile must not be parallel. With match (a repeat the
 * lattice does not hold), the vectors nearest to one of match's come first (to a quarter
 * pixel), the rest as above: the seam keeps match's phase as well as the lattice allows.
 * Returns -1 when there is none. */
static int pick_vector(const struct tile_lattice *lat, int axis, double lmax, double min_len, double max_skew,
		       const double *other, int need_good, const struct tile_repeat *match, double out[2])
{
	double la = len2(lat->a), lb = len2(lat->b);
	double lmin = la < lb ? la : lb;
	if (lmin <= 0)
		return -1;
	/* |i| and |j| are bounded by lmax over the lattice's smallest height */
	double area = fabs(cross2(lat->a, lat->b));
	int k = (int)ceil(lmax * (la > lb ? la : lb) / area) + 1;
	if (k > 4096)
		k = 4096;
	double best_good = DBL_MAX, best_skew = DBL_MAX, best_skew_len = DBL_MAX;
	double ph_good = DBL_MAX, ph_any = DBL_MAX;
	int have_good = 0, have_any = 0;
	double good[2] = { 0, 0 }, any[2] = { 0, 0 };
	double tol = tan(max_skew * M_PI / 180.0);
	for (int j = -k; j <= k; j++)
		for (int i = -k; i <= k; i++) {
			double v[2] = { i * lat->a[0] + j * lat->b[0], i * lat->a[1] + j * lat->b[1] };
			double along = v[axis], across = fabs(v[1 - axis]);
			if (along <= 0)
				continue;
			double l = len2(v);
			if (l > lmax)
				continue;
			double skew = across / along;
			if (skew >= 1.0)
				continue;
			if (other && fabs(cross2(other, v)) < 0.5 * area)
				continue;
			double ph = 0;
			if (match) {
				tile_on_repeat(match, v, 0, &ph);
				ph = round(ph * 4) / 4;
			}
			if (skew <= tol && l >= min_len && (ph < ph_good || (ph == ph_good && l < best_good))) {
				best_good = l;
				ph_good = ph;
				good[0] = v[0];
				good[1] = v[1];
				have_good = 1;
			}
			if (ph < ph_any ||
			    (ph == ph_any && (skew < best_skew - 1e-9 || (fabs(skew - best_skew) <= 1e-9 && l < best_skew_len)))) {
				ph_any = ph;
				best_skew = skew;
				best_skew_len = l;
				any[0] = v[0];
				any[1] = v[1];
				have_any = 1;
			}
		}
	if (have_good) {
		out[0] = good[0];
		out[1] = good[1];
		return 0;
	}
	if (have_any && !need_good) {
		out[0] = any[0];
		out[1] = any[1];
		return 0;
	}
	return -1;
}

/* A tile edge along axis from lat: held twice by the region (fit: the room for one), else once;
 * near the axis, or (skewed) the least skewed one. */
static int pick_edge(const struct tile_lattice *lat, int axis, double fit, const struct tile_opts *o,
		     const double *other, const struct tile_repeat *match, int skewed, double out[2])
{
	for (int pass = 0; pass < 2; pass++)
		if (!pick_vector(lat, axis, pass ? fit : 0.5 * fit, o->min_px, o->max_skew_deg, other, !skewed, match,
				 out))
			return 0;
	return -1;
}

/* The shortest vector of a repeat (its length: a "period" of it). */
static double repeat_period(const struct tile_repeat *r)
{
	if (r->dim == 1)
		return len2(r->a);
	if (r->dim == 2)
		return fmin(len2(r->a), len2(r->b));
	return 0;
}

/* Difference between two pixels of one map group (Euclidean over its channels), the pixels
 * clamped to the map. */
static double group_diff(const struct material *m, int g, int x0, int y0, int x1, int y1)
{
	const struct img *im = g == TILE_G_ALBEDO ? &m->albedo : g == TILE_G_NORMAL ? &m->normal
			     : g == TILE_G_ALPHA ? &m->alpha : &m->height;
	if (!im->data)
		return 0;
	x0 = x0 < 0 ? 0 : x0 >= im->w ? im->w - 1 : x0;
	x1 = x1 < 0 ? 0 : x1 >= im->w ? im->w - 1 : x1;
	y0 = y0 < 0 ? 0 : y0 >= im->h ? im->h - 1 : y0;
	y1 = y1 < 0 ? 0 : y1 >= im->h ? im->h - 1 : y1;
	if (g == TILE_G_ALBEDO && im->c <= 4) {
		/* in [0, 1], as the albedo's map is written and its seam scored */
		float a[4], b[4];
		const float *pa = img_f32(im, x0, y0), *pb = img_f32(im, x1, y1);
		for (int k = 0; k < im->c; k++) {
			a[k] = pa[k] < 0 ? 0 : pa[k] > 1 ? 1 : pa[k];
			b[k] = pb[k] < 0 ? 0 : pb[k] > 1 ? 1 : pb[k];
		}
		return pix_diff(a, b, im->c);
	}
	return pix_diff(img_f32(im, x0, y0), img_f32(im, x1, y1), im->c);
}

/* The mean difference of group g across the line from (ox, oy) along `line` moved by each
 * k - period / 2 pixels along axis (axis 0: the left border, moved along x; 1: the top border,
 * moved along y), into c[period]: the differences between each pixel on it and its neighbour
 * before it along axis. */
static void cut_line_costs(const struct material *m, int g, int ox, int oy, const double line[2], int period,
			   int axis, double *c)
{
	int len = (int)lround(len2(line));
	len = len < 1 ? 1 : len;
	for (int k = 0; k < period; k++) {
		int d = k - period / 2;
		double s = 0;
		for (int t = 0; t < len; t++) {
			int x = ox + (int)lround(t * line[0] / len) + (axis == 0 ? d : 0);
			int y = oy + (int)lround(t * line[1] / len) + (axis == 1 ? d : 0);
			s += group_diff(m, g, x, y, x - (axis == 0), y - (axis == 1));
		}
		c[k] = s / len;
	}
}

/* Where to cut: the borders of a periodic tile may lie anywhere along the repeat (the tile's
 * place in the swatch is free within the lattice); put them where the seam each map will show
 * is least. A border's seam is the difference across it over the mean neighbour difference
 * inside (tile_seam), so each map's seam is predicted from the differences across the two
 * lines at each place, over its mean difference across every place of both; the cut taken
 * is the one whose seams exceed 1 (what an ordinary neighbour pair shows) least in sum, then
 * the one with the least seams in all: one map's quiet place is not bought with another's
 * visible seam (on a knit the colour's quiet column fell on the loops' steep legs: normal
 * seam 1.27), and where every map can be quiet the cut is where they are quietest. Left border moved along x by dx in [xlo, xhi] (period pw: the tile's width),
 * the top one along y by dy in [ylo, yhi] (period ph). The height (when integrated already)
 * has a say too: its seam shows in displacement. */
static void best_cut(const struct material *m, int groups, int ox, int oy, const double A[2], const double B[2],
		     int pw, int ph, const int xr[2], const int yr[2], int *dx, int *dy)
{
	*dx = 0;
	*dy = 0;
	if (pw < 2 || ph < 2 || xr[0] > xr[1] || yr[0] > yr[1])
		return;
	int gs[4] = { TILE_G_ALBEDO, TILE_G_NORMAL, TILE_G_ALPHA, TILE_G_HEIGHT }, ng = 0;
	double *cx = sw_xcalloc((size_t)4 * pw, sizeof *cx), *cy = sw_xcalloc((size_t)4 * ph, sizeof *cy);
	double lx = len2(B), ly = len2(A);
	for (int gi = 0; gi < 4; gi++) {
		if (gs[gi] == TILE_G_HEIGHT ? !m->height.data : !(groups & gs[gi]))
			continue;
		double *gx = cx + (size_t)ng * pw, *gy = cy + (size_t)ng * ph, mx = 0, my = 0;
		cut_line_costs(m, gs[gi], ox, oy, B, pw, 0, gx);
		cut_line_costs(m, gs[gi], ox, oy, A, ph, 1, gy);
		for (int k = 0; k < pw; k++)
			mx += gx[k] / pw;
		for (int k = 0; k < ph; k++)
			my += gy[k] / ph;
		double in = 0.5 * (mx + my);
		if (!(in > 0))
			continue;
		/* the seam's two borders weigh by their lengths, as tile_seam's mean does */
		for (int k = 0; k < pw; k++)
			gx[k] *= lx / (lx + ly) / in;
		for (int k = 0; k < ph; k++)
			gy[k] *= ly / (lx + ly) / in;
		ng++;
	}
	double best = DBL_MAX, best_sum = DBL_MAX;
	for (int ky = 0; ky < ph && ng; ky++) {
		int ddy = ky - ph / 2;
		if (ddy < yr[0] || ddy > yr[1])
			continue;
		for (int kx = 0; kx < pw; kx++) {
			int ddx = kx - pw / 2;
			if (ddx < xr[0] || ddx > xr[1])
				continue;
			double over = 0, sum = 0;
			for (int g = 0; g < ng; g++) {
				double v = cx[(size_t)g * pw + kx] + cy[(size_t)g * ph + ky];
				over += v > 1.0 ? v - 1.0 : 0.0;
				sum += v;
			}
			if (over < best - 1e-9 || (over <= best + 1e-9 && sum < best_sum)) {
				best = over;
				best_sum = sum;
				*dx = ddx;
				*dy = ddy;
			}
		}
	}
	LOG_D("tile: cut moved by (%d, %d), the maps' seams predicted %.3f over 1 and %.3f in all", *dx, *dy, best,
	      best_sum);
	free(cx);
	free(cy);
}

int tile_make_plan(const struct material *m, const struct tile_opts *o, struct tile_plan *p,
		   struct sw_err *err)
{
	memset(p, 0, sizeof *p);
	if (!m->normal.data && !m->albedo.data)
		return sw_err_set(err, "tile: no maps");
	int reg[4];
	tile_valid_region(m, o->threads, reg);
	if (tile_find_lattice(m, o, &p->lattice, err))
		return -1;
	int f = (reg[2] > o->analysis_px || reg[3] > o->analysis_px) ? 2 : 1;
	int rr = 2 + f; /* search radius around a lattice vector */
	/* strip half-thickness and search radius, so the parallelogram and its strips fit */
	int s = 12;
	double A0[2], B0[2];
	int groups = p->lattice.found ? p->lattice.groups : (TILE_G_ALBEDO | TILE_G_NORMAL | TILE_G_ALPHA);
	int match_groups = groups; /* the groups the border match follows */
	int user = o->size_px > 0;
	int size = o->size_px;
	double fit_x = reg[2] - 2.0 * (s + rr + 2), fit_y = reg[3] - 2.0 * (s + rr + 2);
	const struct tile_lattice *L = &p->lattice;
	p->chosen = NULL;
	/* Edges near the axes before skewed ones (the warp shears a skewed tile): the common
	 * repeat, else the colour's; then the same skewed. */
	for (int skewed = 0; skewed < 2 && !user && !p->chosen && !(L->norepeat & TILE_G_ALBEDO); skewed++) {
		/* Every group's repeat at once: the tile holds the whole pattern. */
		if (L->found && !pick_edge(L, 0, fit_x, o, NULL, NULL, skewed, A0) &&
		    !pick_edge(L, 1, fit_y, o, A0, NULL, skewed, B0)) {
			p->method = "lattice";
			p->chosen = "common";
			snprintf(p->why, sizeof p->why, "the common repeat of %s fits in the %dx%d maps",
				 (L->groups & TILE_G_NORMAL) && (L->groups & TILE_G_ALBEDO) ? "colour and relief"
				 : L->groups & TILE_G_ALBEDO ? "the colour" : "the relief", reg[2], reg[3]);
			break;
		}
		if (L->colour.dim != 2)
			continue;
		/* The common repeat does not fit (or is longer than the analysis window): the
		 * colour's repeat, its edges the ones nearest to the relief's phase. */
		struct tile_lattice cl = *L;
		memcpy(cl.a, L->colour.a, sizeof cl.a);
		memcpy(cl.b, L->colour.b, sizeof cl.b);
		const struct tile_repeat *match = L->relief.dim ? &L->relief : NULL;
		if (!pick_edge(&cl, 0, fit_x, o, NULL, match, skewed, A0) &&
		    !pick_edge(&cl, 1, fit_y, o, A0, match, skewed, B0)) {
			p->method = "lattice";
			p->chosen = "colour";
			match_groups = TILE_G_ALBEDO;
			snprintf(p->why, sizeof p->why,
				 "the common repeat of colour and relief %s: the tile holds the colour's repeat, "
				 "its seam at the relief's phase as near as the colour's repeat allows",
				 L->found ? "does not fit in the maps with edges near the axes"
					  : "is longer than half the maps");
		}
	}
	if (!user && !p->chosen && (L->found || L->colour.dim == 2) && !(L->norepeat & TILE_G_ALBEDO))
		return sw_err_set(err, "tile: no edge of the repeat (%.1f, %.1f px) fits in the %dx%d maps",
				  len2(L->found ? L->a : L->colour.a), len2(L->found ? L->b : L->colour.b), reg[2], reg[3]);
	if (!user && !p->chosen) {
		p->method = "fallback";
		p->chosen = "none";
		if (L->norepeat & TILE_G_ALBEDO) {
			/* a print: the largest tile the maps allow, its size matched at the borders */
			size = INT_MAX;
			snprintf(p->why, sizeof p->why,
				 "the albedo has a pattern that does not repeat within the %dx%d maps: the tile is "
				 "the largest the maps allow, at the best border match near it, and it does not repeat",
				 reg[2], reg[3]);
		} else {
			size = (reg[2] < reg[3] ? reg[2] : reg[3]) / 3;
			snprintf(p->why, sizeof p->why, "nothing repeats in the %dx%d maps", reg[2], reg[3]);
		}
		LOG_W("tile: %s", p->why);
	}
	if (user || !strcmp(p->chosen, "none")) {
		int lim = (reg[2] < reg[3] ? reg[2] : reg[3]) - 2 * (s + 8);
		if (size > lim * 3 / 4)
			size = lim * 3 / 4;
		if (size < 4)
			return sw_err_set(err, "tile: the maps (%dx%d) are too small for a tile", reg[2], reg[3]);
		rr = size / 16 > 2 ? size / 16 : 2;
		A0[0] = size;
		A0[1] = 0;
		B0[0] = 0;
		B0[1] = size;
		if (user) {
			p->method = "size";
			p->chosen = "size";
			snprintf(p->why, sizeof p->why, "the user's size, %d px", size);
		}
	}
	double lA = len2(A0), lB = len2(B0);
	if (lA < 2 || lB < 2 || fabs(cross2(A0, B0)) < 1.0 || fabs(A0[0]) < 1 || fabs(B0[1]) < 1)
		return sw_err_set(err, "tile: degenerate tile edges (%.2f, %.2f) and (%.2f, %.2f)", A0[0], A0[1],
				  B0[0], B0[1]);
	int sh = (int)lround(0.25 * (lA < lB ? lA : lB));
	s = sh < 4 ? 4 : sh > 12 ? 12 : sh;
	/* origin: the parallelogram centred in the region */
	double ox = reg[0] + reg[2] * 0.5 - (A0[0] + B0[0]) * 0.5;
	double oy = reg[1] + reg[3] * 0.5 - (A0[1] + B0[1]) * 0.5;
	int oxi = (int)lround(ox), oyi = (int)lround(oy);

	/* The lower copy: a strip across the top border matched against the map shifted by B. */
	int tl = (int)lround(A0[0]);
	tl = tl > 1024 ? 1024 : tl;
	int tb[4] = { oxi + (int)lround(A0[0] * 0.5) - tl / 2, oyi - s, tl, 2 * s };
	double B[2], A[2];
	if (match_shift(m, match_groups, tb, B0, rr, B, &p->ncc[1], err))
		return -1;
	/* The copy beside: a strip along the left border against the map shifted by A. */
	int th = (int)lround(B[1]);
	th = th > 1024 ? 1024 : th;
	if (tl < 1 || th < 1)
		return sw_err_set(err, "tile: degenerate tile edges (%.2f, %.2f) and (%.2f, %.2f)", A0[0], A0[1],
				  B[0], B[1]);
	int ta[4] = { oxi - s, oyi + (int)lround(B0[1] * 0.5) - th / 2, 2 * s, th };
	if (match_shift(m, match_groups, ta, A0, rr, A, &p->ncc[0], err))
		return -1;
	memcpy(p->A, A, sizeof A);
	memcpy(p->B, B, sizeof B);
	p->w = (int)lround(len2(A));
	p->h = (int)lround(len2(B));
	if (p->w < 2 || p->h < 2 || fabs(cross2(A, B)) < 1.0)
		return sw_err_set(err, "tile: degenerate tile %dx%d, edges (%.2f, %.2f) and (%.2f, %.2f)", p->w, p->h,
				  A[0], A[1], B[0], B[1]);
	/* every corner of the parallelogram must lie on the map, wherever the cut puts it */
	double cx[4] = { 0, A[0], B[0], A[0] + B[0] }, cy[4] = { 0, A[1], B[1], A[1] + B[1] };
	double xlo = 0, xhi = 0, ylo = 0, yhi = 0;
	for (int i = 1; i < 4; i++) {
		xlo = cx[i] < xlo ? cx[i] : xlo;
		xhi = cx[i] > xhi ? cx[i] : xhi;
		ylo = cy[i] < ylo ? cy[i] : ylo;
		yhi = cy[i] > yhi ? cy[i] : yhi;
	}
	int xr[2] = { (int)ceil(reg[0] - oxi - xlo), (int)floor(reg[0] + reg[2] - 1 - oxi - xhi) };
	int yr[2] = { (int)ceil(reg[1] - oyi - ylo), (int)floor(reg[1] + reg[3] - 1 - oyi - yhi) };
	int dx, dy;
	best_cut(m, groups, oxi, oyi, A, B, p->w, p->h, xr, yr, &dx, &dy);
	oxi += dx;
	oyi += dy;
	p->origin[0] = oxi;
	p->origin[1] = oyi;
	for (int i = 0; i < 4; i++) {
		double x = oxi + cx[i], y = oyi + cy[i];
		if (x < reg[0] || y < reg[1] || x > reg[0] + reg[2] - 1 || y > reg[1] + reg[3] - 1)
			return sw_err_set(err, "tile: the %dx%d tile does not fit in the %dx%d maps", p->w, p->h,
					  reg[2], reg[3]);
	}
	/* what the seam leaves of the relief's phase (0 on a tile of the common repeat) */
	double per = repeat_period(&p->lattice.relief);
	for (int e = 0; e < 2 && per > 0; e++) {
		const double *E = e ? B : A;
		tile_on_repeat(&p->lattice.relief, E, 0, &p->phase_px[e]);
		p->phase_rel[e] = p->phase_px[e] / per;
		double le = len2(E), u[2] = { E[0] / le, E[1] / le };
		p->thread_px[e] = tile_thread_pitch(&p->lattice.relief, u);
		p->phase_threads[e] = p->thread_px[e] > 0 ? p->phase_px[e] / p->thread_px[e] : 0;
	}
	LOG_I("tile: %s (%s), A (%.2f, %.2f) B (%.2f, %.2f), %dx%d px, border match %.3f %.3f, relief phase %.2f %.2f px "
	      "(%.2f %.2f threads)",
	      p->method, p->chosen, A[0], A[1], B[0], B[1], p->w, p->h, p->ncc[0], p->ncc[1], p->phase_px[0],
	      p->phase_px[1], p->phase_threads[0], p->phase_threads[1]);
	return 0;
}

static void clamp_img(struct img *im, float lo, float hi)
{
	float *d = im->data;
	for (size_t i = 0; i < (size_t)im->w * im->h * im->c; i++)
		d[i] = d[i] < lo ? lo : d[i] > hi ? hi : d[i];
}

/* The plan's warp into a w x h material (w, h: the tile's size, or one more to look past
 * its far borders). */
int tile_warp_maps(const struct material *src, const struct tile_plan *p, int interp, int w, int h,
		     struct material *dst, struct sw_err *err)
{
	memset(dst, 0, sizeof *dst);
	double M[6] = { p->A[0] / p->w, p->B[0] / p->h, p->origin[0], p->A[1] / p->w, p->B[1] / p->h, p->origin[1] };
	const struct img *in[5] = { &src->albedo, &src->normal, &src->confidence, &src->alpha, &src->specular };
	struct img *out[5] = { &dst->albedo, &dst->normal, &dst->confidence, &dst->alpha, &dst->specular };
	for (int i = 0; i < 5; i++) {
		if (!in[i]->data)
			continue;
		if (cvw_warp_affine_interp(in[i], out[i], M, w, h, 0, (enum cvw_interp)interp, err)) {
			material_free(dst);
			return sw_err_prefix(err, "tile");
		}
	}
	if (dst->albedo.data)
		clamp_img(&dst->albedo, 0.0f, FLT_MAX);
	if (dst->confidence.data)
		clamp_img(&dst->confidence, 0.0f, 1.0f);
	if (dst->alpha.data)
		clamp_img(&dst->alpha, 0.0f, 1.0f);
	if (dst->specular.data)
		clamp_img(&dst->specular, 0.0f, 1.0f);
	if (dst->normal.data) {
		/* The height field moves with the warp: its gradient in the tile's (physical)
		 * axes is J^T g, J's columns being the unit vectors along A and B. */
		double la = len2(p->A), lb = len2(p->B);
		double j00 = p->A[0] / la, j10 = p->A[1] / la, j01 = p->B[0] / lb, j11 = p->B[1] / lb;
		float *d = dst->normal.data;
		int c = dst->normal.c;
		for (size_t i = 0; i < (size_t)w * h; i++) {
			float *n = d + i * c;
			double nx = n[0], ny = n[1], nz = n[2];
			double l = sqrt(nx * nx + ny * ny + nz * nz);
			if (!(l > 1e-6)) {
				n[0] = 0;
				n[1] = 0;
				n[2] = 1;
				continue;
			}
			nx /= l;
			ny /= l;
			nz /= l;
			if (nz < 0.05)
				nz = 0.05;
			/* slopes in image axes (x right, rows down); the normal's y is up */
			double gx = -nx / nz, gr = ny / nz;
			double gu = j00 * gx + j10 * gr, gv = j01 * gx + j11 * gr;
			double mx = -gu, my = gv, mz = 1.0;
			double ml = sqrt(mx * mx + my * my + mz * mz);
			n[0] = (float)(mx / ml);
			n[1] = (float)(my / ml);
			n[2] = (float)(mz / ml);
		}
	}
	/* the lobe's anisotropy direction turns with the warp as the normals' slopes do: its
	 * components along the unit vectors of A (the tile's x) and B (its rows, down) */
	dst->lobe = src->lobe;
	if (src->lobe.found && src->lobe.along != src->lobe.across) {
		double la = len2(p->A), lb = len2(p->B), t = src->lobe.dir_deg * M_PI / 180.0;
		double dx = cos(t), dr = -sin(t); /* in image axes: x right, rows down */
		double u = (p->A[0] * dx + p->A[1] * dr) / la, v = (p->B[0] * dx + p->B[1] * dr) / lb;
		double deg = atan2(-v, u) * 180.0 / M_PI;
		deg = fmod(deg + 360.0, 180.0);
		dst->lobe.dir_deg = deg >= 180.0 ? 0.0 : deg;
	}
	dst->mm_per_px = src->mm_per_px > 0 ? src->mm_per_px * len2(p->A) / p->w : 0;
	return 0;
}

int tile_apply(const struct material *src, const struct tile_plan *p, int interp, struct material *dst,
	       struct sw_err *err)
{
	return tile_warp_maps(src, p, interp, p->w, p->h, dst, err);
}
