/* tile_lattice.c: the repeat of a fabric's maps (tile_find_lattice, tile.h): the peaks of
 * the groups' joint autocorrelation, climbed to sub-pixel, a reduced primitive basis, and
 * the lattice refined by fitting many of its points. */
#include "solve/tile.h"

#include <float.h>
#include <math.h>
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

/* Joint autocorrelation of the groups that repeat: the minimum (a shift is a repeat only when
 * every group matches), and their mean (smooth, for sub-pixel peaks). */
struct joint {
	struct acorr g[3];
	int used[3];
	int n;
};

static float joint_min(const struct joint *j, int sx, int sy)
{
	float v = FLT_MAX;
	for (int i = 0; i < 3; i++)
		if (j->used[i]) {
			float a = tile_ac_at(&j->g[i], sx, sy);
			v = a < v ? a : v;
		}
	return v;
}

static float joint_mean(const struct joint *j, int sx, int sy)
{
	float v = 0;
	for (int i = 0; i < 3; i++)
		if (j->used[i])
			v += tile_ac_at(&j->g[i], sx, sy);
	return j->n ? v / (float)j->n : 0.0f;
}

/* Parabola through three samples: the offset of its vertex from the middle one, in [-0.5, 0.5]. */
static double parabola(double l, double c, double r)
{
	double d = l - 2 * c + r;
	if (!(d < 0))
		return 0;
	double o = 0.5 * (l - r) / d;
	return o < -0.5 ? -0.5 : o > 0.5 ? 0.5 : o;
}

/* Sub-pixel peak from the 3x3 samples v[dy+1][dx+1] around a maximum: the vertex of the
 * quadratic through them (cross term included: peaks of a weave at an angle are elongated
 * along a diagonal, where separate parabolas in x and y are biased). */
void tile_peak2d(const double v[3][3], double off[2])
{
	double bx = 0.5 * (v[1][2] - v[1][0]), by = 0.5 * (v[2][1] - v[0][1]);
	double axx = v[1][2] + v[1][0] - 2 * v[1][1], ayy = v[2][1] + v[0][1] - 2 * v[1][1];
	double axy = 0.25 * (v[2][2] - v[2][0] - v[0][2] + v[0][0]);
	double det = axx * ayy - axy * axy;
	if (axx < 0 && ayy < 0 && det > 1e-12) {
		off[0] = -(ayy * bx - axy * by) / det;
		off[1] = -(axx * by - axy * bx) / det;
		if (fabs(off[0]) <= 1 && fabs(off[1]) <= 1)
			return;
	}
	off[0] = parabola(v[1][0], v[1][1], v[1][2]);
	off[1] = parabola(v[0][1], v[1][1], v[2][1]);
}

/* Climbs the smooth joint correlation from (sx, sy) to a local maximum within rad pixels;
 * returns its value and the sub-pixel position. */
static float climb(const struct joint *j, int sx, int sy, int rad, double pos[2])
{
	int x = sx, y = sy;
	float v = joint_mean(j, x, y);
	for (int it = 0; it < 4 * rad + 4; it++) {
		int bx = x, by = y;
		float bv = v;
		for (int dy = -1; dy <= 1; dy++)
			for (int dx = -1; dx <= 1; dx++) {
				if (abs(x + dx - sx) > rad || abs(y + dy - sy) > rad)
					continue;
				float u = joint_mean(j, x + dx, y + dy);
				if (u > bv) {
					bv = u;
					bx = x + dx;
					by = y + dy;
				}
			}
		if (bx == x && by == y)
			break;
		x = bx;
		y = by;
		v = bv;
	}
	double nb[3][3], off[2];
	for (int dy = -1; dy <= 1; dy++)
		for (int dx = -1; dx <= 1; dx++)
			nb[dy + 1][dx + 1] = joint_mean(j, x + dx, y + dy);
	tile_peak2d(nb, off);
	pos[0] = x + off[0];
	pos[1] = y + off[1];
	return v;
}



/* Lagrange-Gauss reduction of a 2-D basis. */
static void reduce_basis(double a[2], double b[2])
{
	for (int it = 0; it < 64; it++) {
		if (len2(b) < len2(a)) {
			double t[2] = { a[0], a[1] };
			a[0] = b[0];
			a[1] = b[1];
			b[0] = t[0];
			b[1] = t[1];
		}
		double aa = a[0] * a[0] + a[1] * a[1];
		if (aa <= 0)
			return;
		double mu = round((a[0] * b[0] + a[1] * b[1]) / aa);
		if (mu == 0)
			break;
		b[0] -= mu * a[0];
		b[1] -= mu * a[1];
	}
	/* a canonical orientation: a points right (or down), b makes a right-handed pair in
	 * image coordinates with a positive y part when it can */
	if (a[0] < 0 || (a[0] == 0 && a[1] < 0)) {
		a[0] = -a[0];
		a[1] = -a[1];
	}
	if (b[1] < 0 || (b[1] == 0 && b[0] < 0)) {
		b[0] = -b[0];
		b[1] = -b[1];
	}
}

struct cand {
	int sx, sy;
	float v;
};

/* qsort: the longest shift first. */
static int cand_farther(const void *pa, const void *pb)
{
	const struct cand *a = pa, *b = pb;
	long la = (long)a->sx * a->sx + (long)a->sy * a->sy, lb = (long)b->sx * b->sx + (long)b->sy * b->sy;
	return la < lb ? 1 : la > lb ? -1 : 0;
}

int tile_on_repeat(const struct tile_repeat *r, const double v[2], double tol, double *dist)
{
	double d = DBL_MAX;
	if (r->dim == 2) {
		double det = cross2(r->a, r->b);
		if (fabs(det) > 1e-9) {
			double i = round(cross2(v, r->b) / det), j = round(cross2(r->a, v) / det);
			d = hypot(v[0] - i * r->a[0] - j * r->b[0], v[1] - i * r->a[1] - j * r->b[1]);
		}
	} else if (r->dim == 1) {
		double aa = r->a[0] * r->a[0] + r->a[1] * r->a[1];
		if (aa > 0) {
			double t = (v[0] * r->a[0] + v[1] * r->a[1]) / aa;
			d = fabs(t - round(t)) * sqrt(aa);
		}
	}
	if (dist)
		*dist = d;
	return d <= tol;
}

double tile_thread_pitch(const struct tile_repeat *r, const double u[2])
{
	if (r->dim == 0)
		return 0;
	const double cmin = cos(50.0 * M_PI / 180.0);
	double best = 0;
	int k = r->dim == 2 ? 2 : 0;
	for (int j = -k; j <= k; j++)
		for (int i = 1; i <= 2; i++) {
			double v[2] = { i * r->a[0] + (r->dim == 2 ? j * r->b[0] : 0),
					i * r->a[1] + (r->dim == 2 ? j * r->b[1] : 0) };
			double l = len2(v), along = fabs(v[0] * u[0] + v[1] * u[1]);
			if (l <= 0 || along < cmin * l || along < 0.5)
				continue;
			best = best == 0 || along < best ? along : best;
		}
	/* the repeat's b alone (a on its own line across u) */
	for (int j = 1; j <= 2 && r->dim == 2; j++) {
		double v[2] = { j * r->b[0], j * r->b[1] };
		double l = len2(v), along = fabs(v[0] * u[0] + v[1] * u[1]);
		if (l > 0 && along >= cmin * l && along >= 0.5)
			best = best == 0 || along < best ? along : best;
	}
	return best;
}

/* Whether the group stays at least thr along the line from the origin through c to the
 * window's reach R: a ridge, the autocorrelation of stripes along their direction (a lattice
 * dips between its points; a print fades with the shift). */
static int on_ridge(const struct acorr *ac, const struct cand *c, float thr, double R)
{
	double l = hypot(c->sx, c->sy);
	for (int t = 1; t <= (int)R; t++) {
		int x = (int)lround(t * c->sx / l), y = (int)lround(t * c->sy / l);
		if (abs(x) > ac->aw / 2 - 2 || y > ac->ah / 2 - 2 || y < -(ac->ah / 2 - 2))
			break;
		if (tile_ac_at(ac, x, y) < thr)
			return 0;
	}
	return 1;
}

/* The repeat of one group on its own (struct tile_repeat), in reduced pixels: the local maxima
 * of its autocorrelation over the half window; the repeat is the shortest one of those as
 * strong as the strongest within the noise (a shift that matches the weave but not the colour
 * pattern on it falls short by the colour's share), so the search reaches every scale the
 * window holds. thr: the group's threshold. Not strict (the relief's, the holes'): every peak
 * of at least 0.8 of the strongest counts, the weave's own lattice (the solve's residues
 * make a relief's peaks differ by more than a colour's share: on a synth burlap the weave's
 * diagonal, a true repeat, fell 0.06 short of the strongest); the colour's long repeat comes
 * from the albedo, and the common lattice holds both. */
static void group_repeat(const struct acorr *ac, int strict, struct tile_repeat *r, float *thr_out)
{
	memset(r, 0, sizeof *r);
	*thr_out = 1;
	/* a pattern: smooth at the pixel scale (not noise) but changing within an eighth of the
	 * window (not a plain colour under slow shading) */
	const int d8 = (ac->aw < ac->ah ? ac->aw : ac->ah) / 8;
	const float near = 0.5f * (tile_ac_at(ac, 1, 0) + tile_ac_at(ac, 0, 1));
	const float far = 0.5f * (tile_ac_at(ac, d8, 0) + tile_ac_at(ac, 0, d8));
	r->structured = near >= 0.5f && far < 0.5f;
	int hw = ac->aw / 2 - 2, hh = ac->ah / 2 - 2;
	size_t n = 0, cap = 256;
	struct cand *c = sw_xmalloc(cap * sizeof *c);
	float vmax = -1;
	for (int sy = 0; sy <= hh; sy++)
		for (int sx = -hw; sx <= hw; sx++) {
			if ((sy == 0 && sx <= 0) || sx * sx + sy * sy < 4)
				continue;
			float v = tile_ac_at(ac, sx, sy);
			if (v < 0.2f)
				continue;
			int ok = 1;
			for (int dy = -1; dy <= 1 && ok; dy++)
				for (int dx = -1; dx <= 1 && ok; dx++) {
					if (!dx && !dy)
						continue;
					float u = tile_ac_at(ac, sx + dx, sy + dy);
					if (u > v || (u == v && (dy < 0 || (dy == 0 && dx < 0))))
						ok = 0;
				}
			if (!ok)
				continue;
			if (n == cap) {
				cap *= 2;
				c = sw_xrealloc_array(c, cap, sizeof *c);
			}
			c[n++] = (struct cand){ sx, sy, v };
			vmax = v > vmax ? v : vmax;
		}
	/* A group that does not repeat (noise, a plain colour, a print) has no say. */
	if (n == 0 || vmax < 0.25f) {
		free(c);
		return;
	}
	float thr = vmax - (float)fmax(0.05, 0.6 * (1.0 - vmax));
	thr = thr > 0.8f * vmax ? thr : 0.8f * vmax;
	*thr_out = thr;
	/* Each peak against the strongest at its distance or farther (the peaks of a repeat fade
	 * a little with the shift: less overlap, perspective): strong when within the noise of
	 * that. c[].v becomes the peak's margin over its threshold, plus thr. */
	qsort(c, n, sizeof *c, cand_farther);
	float best = -1;
	for (size_t i = 0; i < n; i++) {
		/* the farthest first: best is the strongest at this distance or beyond (ties in
		 * length: the first of them sees the others' later, a negligible difference) */
		best = c[i].v > best ? c[i].v : best;
		float t = strict ? best - (float)fmax(0.05, 0.6 * (1.0 - best)) : 0;
		t = t > 0.8f * vmax ? t : 0.8f * vmax;
		c[i].v = c[i].v - t + thr;
	}
	/* stripes: a strong peak reached from the origin without a dip */
	int iridge = -1, ia = -1, ib = -1;
	for (size_t i = 0; i < n; i++)
		if (c[i].v >= thr && (iridge < 0 || hypot(c[i].sx, c[i].sy) > hypot(c[iridge].sx, c[iridge].sy)) &&
		    on_ridge(ac, &c[i], thr, hw < hh ? hw : hh))
			iridge = (int)i;
	double d[2] = { 0, 0 };
	if (iridge >= 0) {
		double l = hypot(c[iridge].sx, c[iridge].sy);
		d[0] = c[iridge].sx / l;
		d[1] = c[iridge].sy / l;
	}
	for (size_t i = 0; i < n; i++) {
		if (c[i].v < thr)
			continue;
		if (iridge >= 0 && fabs(c[i].sx * d[1] - c[i].sy * d[0]) < 2.0)
			continue;
		double l = hypot(c[i].sx, c[i].sy);
		if (ia < 0 || l < hypot(c[ia].sx, c[ia].sy))
			ia = (int)i;
	}
	for (size_t i = 0; i < n && ia >= 0 && iridge < 0; i++) {
		if (c[i].v < thr || (int)i == ia)
			continue;
		double cr = fabs((double)c[ia].sx * c[i].sy - (double)c[ia].sy * c[i].sx);
		double l = hypot(c[i].sx, c[i].sy);
		if (cr < 0.25 * l * hypot(c[ia].sx, c[ia].sy))
			continue;
		if (ib < 0 || l < hypot(c[ib].sx, c[ib].sy))
			ib = (int)i;
	}
	struct joint one;
	memset(&one, 0, sizeof one);
	one.g[0] = *ac;
	one.used[0] = 1;
	one.n = 1;
	if (ia >= 0 && iridge >= 0) {
		double pos[2];
		r->peak = climb(&one, c[ia].sx, c[ia].sy, 1, pos);
		double t = pos[0] * d[0] + pos[1] * d[1];
		r->a[0] = pos[0] - t * d[0];
		r->a[1] = pos[1] - t * d[1];
		r->b[0] = d[0];
		r->b[1] = d[1];
		r->dim = 1;
	} else if (ia >= 0 && ib >= 0) {
		double a[2] = { c[ia].sx, c[ia].sy }, b[2] = { c[ib].sx, c[ib].sy }, pa[2], pb[2];
		reduce_basis(a, b);
		float va = climb(&one, (int)lround(a[0]), (int)lround(a[1]), 1, pa);
		float vb = climb(&one, (int)lround(b[0]), (int)lround(b[1]), 1, pb);
		memcpy(r->a, pa, sizeof pa);
		memcpy(r->b, pb, sizeof pb);
		r->peak = va < vb ? va : vb;
		r->dim = 2;
		/* far from the origin: a repeat stays as strong; a pattern over the weave that does
		 * not repeat (a print) fades with the shift */
		double R = hw < hh ? hw : hh, sum = 0;
		int nfar = 0, k = (int)ceil(R * fmax(len2(pa), len2(pb)) / fabs(cross2(pa, pb))) + 1;
		for (int bj = -k; bj <= k; bj++)
			for (int ai = -k; ai <= k; ai++) {
				double v[2] = { ai * pa[0] + bj * pb[0], ai * pa[1] + bj * pb[1] }, pos[2];
				if (v[1] < 0 || len2(v) < 0.5 * R || len2(v) > R - 1)
					continue;
				sum += climb(&one, (int)lround(v[0]), (int)lround(v[1]), 1, pos);
				nfar++;
			}
		r->far = nfar ? (float)(sum / nfar) : r->peak;
		/* fading is judged only where the window reaches four cells out, over 8 points */
		r->far_ok = nfar >= 8 && R >= 4 * fmax(len2(pa), len2(pb));
	}
	free(c);
}

int tile_find_lattice(const struct material *m, const struct tile_opts *o, struct tile_lattice *lat,
		      struct sw_err *err)
{
	memset(lat, 0, sizeof *lat);
	int reg[4];
	tile_valid_region(m, o->threads, reg);
	int side = o->analysis_px > 0 ? o->analysis_px : 1024;
	/* A window up to twice the analysis side, halved when that large. */
	int ww = reg[2] < 2 * side ? reg[2] : 2 * side, wh = reg[3] < 2 * side ? reg[3] : 2 * side;
	int f = (ww > side || wh > side) ? 2 : 1;
	int win[4] = { reg[0] + (reg[2] - ww) / 2, reg[1] + (reg[3] - wh) / 2, ww, wh };
	if (ww / f < 16 || wh / f < 16)
		return 0;

	struct joint j;
	memset(&j, 0, sizeof j);
	int groups[3] = { TILE_G_ALBEDO, TILE_G_NORMAL, TILE_G_ALPHA };
	struct tile_repeat *rep[3] = { &lat->colour, &lat->relief, &lat->holes };
	int rc = -1;
	int st[3];
	float gthr[3] = { 1, 1, 1 };
	if (tile_window_acorr(m, win, f, o->threads, j.g, st, err))
		goto out;
	for (int g = 0; g < 3; g++) {
		if (!st[g])
			continue;
		group_repeat(&j.g[g], g == 0, rep[g], &gthr[g]);
		LOG_D("tile: group %d repeat dim %d a (%.2f, %.2f) b (%.2f, %.2f) peak %.3f, far %.3f", groups[g],
		      rep[g]->dim, rep[g]->a[0], rep[g]->a[1], rep[g]->b[0], rep[g]->b[1], rep[g]->peak, rep[g]->far);
	}
	/* A colour pattern that does not repeat over a weave that does (a print): the albedo's
	 * lattice (the weave's, seen through the print) fades far from the origin where the
	 * relief's does not; the relief's own fading (perspective, a fold) is the reference.
	 * And only when what is left far out is less than the 0.25 a group's repeat needs
	 * anywhere: a repeat that keeps that much of the albedo's variance all across the window
	 * is the pattern's, however much a smooth error that does not repeat adds near the
	 * origin (satin-silk.jpeg's albedo, with what the highlight rejection leaves in it: 0.64
	 * at its repeat, 0.40 far out, the relief 1.08 of its peak; its PNG variant 0.61 and
	 * 0.42 with the glints clamped; a print over a weave keeps 0.03). Only where the swatch
	 * is known (a mask: the scan's, or for a scan without one, as swatchd's, the region the
	 * solver found from the relief, solve/swatch_region.h): over the whole frame the window
	 * may hold the table and the bead beside the swatch, whose albedo does not repeat
	 * either, and a plain weave would be taken for a print. */
	if (rep[0]->dim == 2 && rep[0]->far_ok && m->mask.data) {
		double fa = rep[0]->far / fmax(rep[0]->peak, 1e-6);
		double fr = rep[1]->dim == 2 ? rep[1]->far / fmax(rep[1]->peak, 1e-6) : 1.0;
		LOG_D("tile: albedo keeps %.3f of its peak far out, the relief %.3f", fa, fr);
		if (fa < fr - 0.15 && rep[0]->far < 0.25) {
			rep[0]->dim = 0;
			rep[0]->structured = 1;
		}
	}
	for (int g = 0; g < 3; g++) {
		if (!st[g])
			continue;
		if (rep[g]->dim > 0) {
			j.used[g] = 1;
			j.n++;
			lat->groups |= groups[g];
		} else if (rep[g]->structured)
			lat->norepeat |= groups[g];
	}
	if (!j.n) {
		rc = 0;
		goto out;
	}

	/* The common lattice: the vectors of the coarsest group's lattice that lie on every other
	 * group's repeat, within the half window. */
	int hw = j.g[0].aw / 2 - 2, hh = j.g[0].ah / 2 - 2, base = -1;
	for (int g = 0; g < 3; g++)
		if (j.used[g]) {
			hw = j.g[g].aw / 2 - 2;
			hh = j.g[g].ah / 2 - 2;
			if (rep[g]->dim == 2 && (base < 0 || fabs(cross2(rep[g]->a, rep[g]->b)) >
							   fabs(cross2(rep[base]->a, rep[base]->b))))
				base = g;
		}
	float thr = 1;
	for (int g = 0; g < 3; g++)
		if (j.used[g] && gthr[g] < thr)
			thr = gthr[g];
	if (base < 0) {
		/* Stripes alone repeat along one direction only: no lattice for a tile. */
		rc = 0;
		goto out;
	}
	const double *ba = rep[base]->a, *bb = rep[base]->b;
	double area0 = fabs(cross2(ba, bb));
	int kmax = (int)ceil(hypot(hw, hh) * fmax(len2(ba), len2(bb)) / area0) + 1;
	double a[2] = { 0, 0 }, b[2] = { 0, 0 };
	int have_a = 0, have_b = 0;
	size_t ncand = 0, capc = 256;
	double (*vs)[2] = sw_xmalloc(capc * sizeof *vs);
	for (int bj = -kmax; bj <= kmax; bj++)
		for (int ai = -kmax; ai <= kmax; ai++) {
			double v[2] = { ai * ba[0] + bj * bb[0], ai * ba[1] + bj * bb[1] };
			if ((ai == 0 && bj == 0) || v[1] < -0.5 || (fabs(v[1]) <= 0.5 && v[0] <= 0))
				continue;
			if (fabs(v[0]) > hw || v[1] > hh)
				continue;
			int ok = 1;
			for (int g = 0; g < 3 && ok; g++)
				if (j.used[g] && g != base)
					ok = tile_on_repeat(rep[g], v, 1.0 + 0.01 * len2(v), NULL);
			if (!ok)
				continue;
			if (ncand == capc) {
				capc *= 2;
				vs = sw_xrealloc_array(vs, capc, sizeof *vs);
			}
			vs[ncand][0] = v[0];
			vs[ncand][1] = v[1];
			ncand++;
			if (!have_a || len2(v) < len2(a)) {
				memcpy(a, v, sizeof a);
				have_a = 1;
			}
		}
	/* b: the least cell area with a, then the shortest */
	double best_area = DBL_MAX;
	for (size_t i = 0; i < ncand && have_a; i++) {
		double ar = fabs(cross2(a, vs[i]));
		if (ar < 0.1 * len2(a) * len2(vs[i]))
			continue;
		if (ar < best_area - 0.05 * area0 || (ar <= best_area + 0.05 * area0 && len2(vs[i]) < len2(b))) {
			best_area = ar < best_area ? ar : best_area;
			memcpy(b, vs[i], sizeof b);
			have_b = 1;
		}
	}
	free(vs);
	if (!have_b) {
		/* the common repeat is longer than half the window: no lattice here (the plan
		 * chooses from the groups' own repeats) */
		LOG_D("tile: no common lattice of the groups' repeats within the window");
		rc = 0;
		goto out;
	}
	reduce_basis(a, b);

	/* Sub-pixel: fit the basis to the lattice points whose peaks are clear in the window,
	 * near ones first, each ring predicted from the fit of the rings inside it. */
	double pa[2], pb[2];
	float va = climb(&j, (int)lround(a[0]), (int)lround(a[1]), 1, pa);
	float vb = climb(&j, (int)lround(b[0]), (int)lround(b[1]), 1, pb);
	float vref = va < vb ? va : vb;
	double det0 = fabs(cross2(a, b));
	memcpy(a, pa, sizeof a);
	memcpy(b, pb, sizeof b);
	int fitted = 0;
	double reach = hypot(hw, hh);
	for (double lim = 2.5 * len2(b);; lim *= 1.6) {
		double sii = 0, sij = 0, sjj = 0, sip[2] = { 0, 0 }, sjp[2] = { 0, 0 };
		int kmax = (int)ceil(lim * len2(b) / det0) + 1, n = 0;
		for (int bj = -kmax; bj <= kmax; bj++)
			for (int ai = -kmax; ai <= kmax; ai++) {
				double v[2] = { ai * a[0] + bj * b[0], ai * a[1] + bj * b[1] };
				if (v[1] < 0 || (v[1] == 0 && v[0] <= 0) || len2(v) > lim)
					continue;
				if (fabs(v[0]) > hw - 1 || v[1] > hh - 1)
					continue;
				double pos[2];
				float pv = climb(&j, (int)lround(v[0]), (int)lround(v[1]), 1, pos);
				if (hypot(pos[0] - v[0], pos[1] - v[1]) > 1.0 || pv < 0.5f * vref ||
				    joint_min(&j, (int)lround(pos[0]), (int)lround(pos[1])) < 0.5f * thr)
					continue;
				double w = pv;
				sii += w * ai * ai;
				sij += w * ai * bj;
				sjj += w * bj * bj;
				for (int k = 0; k < 2; k++) {
					sip[k] += w * ai * pos[k];
					sjp[k] += w * bj * pos[k];
				}
				n++;
			}
		double det = sii * sjj - sij * sij;
		if (n >= 2 && det > 1e-9) {
			double na[2], nb[2];
			for (int k = 0; k < 2; k++) {
				na[k] = (sjj * sip[k] - sij * sjp[k]) / det;
				nb[k] = (sii * sjp[k] - sij * sip[k]) / det;
			}
			/* keep the fit only when it is the same lattice, moved less than a pixel */
			if (fabs(fabs(cross2(na, nb)) - det0) < 0.1 * det0 && hypot(na[0] - a[0], na[1] - a[1]) < 1.0 &&
			    hypot(nb[0] - b[0], nb[1] - b[1]) < 1.0) {
				memcpy(a, na, sizeof a);
				memcpy(b, nb, sizeof b);
				fitted = n;
			}
		}
		if (lim >= reach)
			break;
	}
	for (int c = 0; c < 2; c++) {
		lat->a[c] = a[c] * f;
		lat->b[c] = b[c] * f;
	}
	lat->found = 1;
	lat->peak = vref;
	lat->peaks_fitted = fitted;
	rc = 0;
out:
	/* each group's repeat in full-frame pixels, also when there is no common lattice (stripes
	 * alone: their period is still reported) */
	for (int g = 0; g < 3 && rc == 0; g++)
		if (rep[g]->dim)
			for (int c = 0; c < 2; c++) {
				rep[g]->a[c] *= f;
				if (rep[g]->dim == 2)
					rep[g]->b[c] *= f;
			}
	for (int g = 0; g < 3; g++)
		free(j.g[g].r);
	if (rc == 0 && !lat->found)
		lat->groups = 0;
	return rc;
}
