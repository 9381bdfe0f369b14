/* circle.c: the algebraic circle fit and the robust search over random triples (circle.h). */
#include "math/circle.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

int circle_fit(const double *px, const double *py, int n, double *cx, double *cy, double *r)
{
	double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0, sxz = 0, syz = 0, sz = 0;
	for (int i = 0; i < n; i++) {
		double x = px[i], y = py[i], z = x * x + y * y;
		sx += x; sy += y; sxx += x * x; syy += y * y; sxy += x * y;
		sxz += x * z; syz += y * z; sz += z;
	}
	/* x^2 + y^2 + D x + E y + F = 0: [sxx sxy sx; sxy syy sy; sx sy n] [D E F] = -[sxz syz sz] */
	double a[3][4] = { { sxx, sxy, sx, -sxz }, { sxy, syy, sy, -syz }, { sx, sy, (double)n, -sz } };
	for (int c = 0; c < 3; c++) {
		int p = c;
		for (int rr = c + 1; rr < 3; rr++)
			if (fabs(a[rr][c]) > fabs(a[p][c]))
				p = rr;
		if (fabs(a[p][c]) < 1e-12)
			return -1;
		for (int k = 0; k < 4; k++) {
			double t = a[c][k];
			a[c][k] = a[p][k];
			a[p][k] = t;
		}
		for (int rr = 0; rr < 3; rr++) {
			if (rr == c)
				continue;
			double m = a[rr][c] / a[c][c];
			for (int k = 0; k < 4; k++)
				a[rr][k] -= m * a[c][k];
		}
	}
	double D = a[0][3] / a[0][0], E = a[1][3] / a[1][1], F = a[2][3] / a[2][2];
	*cx = -D / 2;
	*cy = -E / 2;
	double r2 = *cx * *cx + *cy * *cy - F;
	if (!(r2 > 0))
		return -1;
	*r = sqrt(r2);
	return 0;
}

/* Numerical Recipes' LCG; the top 24 bits. */
static unsigned lcg(unsigned *s)
{
	*s = *s * 1664525u + 1013904223u;
	return *s >> 8;
}

int circle_robust(const double *px, const double *py, int n, const struct circle_search *s, struct circle_found *c)
{
	memset(c, 0, sizeof *c);
	if (n < 3)
		return 0;
	unsigned seed = s->seed;
	for (int it = 0; it < s->tries; it++) {
		int i0 = (int)(lcg(&seed) % (unsigned)n), i1 = (int)(lcg(&seed) % (unsigned)n),
		    i2 = (int)(lcg(&seed) % (unsigned)n);
		double tx[3] = { px[i0], px[i1], px[i2] }, ty[3] = { py[i0], py[i1], py[i2] };
		double x, y, r;
		if (circle_fit(tx, ty, 3, &x, &y, &r) || r < s->rmin || r > s->rmax ||
		    (s->hold && hypot(s->hx - x, s->hy - y) >= r))
			continue;
		int in = 0, out = 0;
		for (int k = 0; k < n; k++) {
			double e = hypot(px[k] - x, py[k] - y) - r;
			in += fabs(e) < s->tol;
			out += e >= s->tol;
		}
		if (s->max_outside >= 0 && out > s->max_outside)
			continue;
		if (in > c->votes) {
			c->votes = in;
			c->cx = x;
			c->cy = y;
			c->r = r;
		}
	}
	c->inliers = c->votes;
	if (!c->votes || s->refits < 1)
		return 0;
	double *ix = malloc(sizeof *ix * (size_t)n), *iy = malloc(sizeof *iy * (size_t)n);
	if (!ix || !iy) {
		free(ix);
		free(iy);
		return -1;
	}
	memcpy(ix, px, sizeof *ix * (size_t)n);
	memcpy(iy, py, sizeof *iy * (size_t)n);
	int from = n;
	for (int pass = 0; pass < s->refits; pass++) {
		/* the inliers, gathered at the front (in place over the last fit's when !refit_all) */
		const double *ax = s->refit_all ? px : ix, *ay = s->refit_all ? py : iy;
		int m = 0;
		for (int k = 0; k < from; k++)
			if (fabs(hypot(ax[k] - c->cx, ay[k] - c->cy) - c->r) < s->tol) {
				ix[m] = ax[k];
				iy[m] = ay[k];
				m++;
			}
		if (!s->refit_all)
			from = m;
		double x, y, r;
		if (m < 3 || circle_fit(ix, iy, m, &x, &y, &r))
			break;
		c->cx = x;
		c->cy = y;
		c->r = r;
		c->inliers = m;
	}
	free(ix);
	free(iy);
	return 0;
}
