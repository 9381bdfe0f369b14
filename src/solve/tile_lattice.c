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

typedef float (*ac_fn)(const struct joint *, int, int);

static int is_local_max(const struct joint *j, ac_fn fn, int sx, int sy, float v)
{
	for (int dy = -1; dy <= 1; dy++)
		for (int dx = -1; dx <= 1; dx++) {
			if (!dx && !dy)
				continue;
			float u = fn(j, sx + dx, sy + dy);
			/* strict on one side so that a flat pair yields one maximum */
			if (u > v || (u == v && (dy < 0 || (dy == 0 && dx < 0))))
				return 0;
		}
	return 1;
}

/* Largest local maximum of one group away from the origin, within the half window. */
static float group_peak(const struct acorr *ac)
{
	float best = -1;
	int hw = ac->aw / 2, hh = ac->ah / 2;
	for (int sy = 0; sy <= hh; sy++)
		for (int sx = -hw; sx <= hw; sx++) {
			if (sy == 0 && sx <= 0)
				continue;
			if (sx * sx + sy * sy < 4)
				continue;
			float v = tile_ac_at(ac, sx, sy);
			if (v <= best)
				continue;
			int ok = 1;
			for (int dy = -1; dy <= 1 && ok; dy++)
				for (int dx = -1; dx <= 1 && ok; dx++)
					if ((dx || dy) && tile_ac_at(ac, sx + dx, sy + dy) > v)
						ok = 0;
			if (ok)
				best = v;
		}
	return best;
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
	int rc = -1;
	struct cand *cands = NULL;
	int st[3];
	if (tile_window_acorr(m, win, f, o->threads, j.g, st, err))
		goto out;
	for (int g = 0; g < 3; g++) {
		if (!st[g])
			continue;
		float pk = group_peak(&j.g[g]);
		LOG_D("tile: group %d autocorrelation peak %.3f", groups[g], pk);
		/* A group that does not repeat (noise, a plain colour) has no say. */
		if (pk >= 0.25f) {
			j.used[g] = 1;
			j.n++;
			lat->groups |= groups[g];
		}
	}
	if (!j.n) {
		rc = 0;
		goto out;
	}

	/* Candidate lattice points: local maxima of the joint correlation in the half plane. */
	int hw = j.g[0].aw / 2 - 2, hh = j.g[0].ah / 2 - 2;
	for (int g = 0; g < 3; g++)
		if (j.used[g]) {
			hw = j.g[g].aw / 2 - 2;
			hh = j.g[g].ah / 2 - 2;
		}
	size_t ncand = 0, capc = 256;
	cands = sw_xmalloc(capc * sizeof *cands);
	float vmax = -1;
	for (int sy = 0; sy <= hh; sy++)
		for (int sx = -hw; sx <= hw; sx++) {
			if ((sy == 0 && sx <= 0) || sx * sx + sy * sy < 4)
				continue;
			float v = joint_min(&j, sx, sy);
			if (v < 0.2f || !is_local_max(&j, joint_min, sx, sy, v))
				continue;
			if (ncand == capc) {
				capc *= 2;
				cands = sw_xrealloc_array(cands, capc, sizeof *cands);
			}
			cands[ncand++] = (struct cand){ sx, sy, v };
			vmax = v > vmax ? v : vmax;
		}
	if (ncand == 0) {
		rc = 0;
		goto out;
	}
	/* The repeat: the shortest strong peak, then the shortest strong one not along it. */
	float thr = 0.8f * vmax;
	int ia = -1, ib = -1;
	for (size_t i = 0; i < ncand; i++) {
		if (cands[i].v < thr)
			continue;
		double l = hypot(cands[i].sx, cands[i].sy);
		if (ia < 0 || l < hypot(cands[ia].sx, cands[ia].sy))
			ia = (int)i;
	}
	for (size_t i = 0; i < ncand; i++) {
		if (cands[i].v < thr || (int)i == ia)
			continue;
		double c = fabs((double)cands[ia].sx * cands[i].sy - (double)cands[ia].sy * cands[i].sx);
		double l = hypot(cands[i].sx, cands[i].sy);
		if (c < 0.25 * l * hypot(cands[ia].sx, cands[ia].sy))
			continue;
		if (ib < 0 || l < hypot(cands[ib].sx, cands[ib].sy))
			ib = (int)i;
	}
	if (ib < 0) {
		/* Stripes repeat along one direction only: no lattice for a tile. */
		rc = 0;
		goto out;
	}
	double a[2] = { cands[ia].sx, cands[ia].sy }, b[2] = { cands[ib].sx, cands[ib].sy };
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
	free(cands);
	for (int g = 0; g < 3; g++)
		free(j.g[g].r);
	if (rc == 0 && !lat->found)
		lat->groups = 0;
	return rc;
}
