/* beadfind.c: the chrome bead in one frame (beadfind.h). */
#include "capture/beadfind.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "math/circle.h"
#include "solve/calib.h"

#define WORK_PX 1024   /* the search's frame at most this a side */
#define MAX_CANDS 256
#define NRAYS 256
#define TRY_CANDS 8   /* the best-scored bright spots tried */

/* The luminance the search reads: a reduced float copy, or the frame itself (refinement). */
struct lumsrc {
	const float *L;          /* w*h, or NULL: from im */
	const struct img *im;
	int w, h;
};

static double frame_lum(const struct img *im, int x, int y)
{
	return img_unit_lum(im, ((size_t)y * (size_t)im->w + (size_t)x) * (size_t)im->c);
}

static double px(const struct lumsrc *s, int x, int y)
{
	x = x < 0 ? 0 : x >= s->w ? s->w - 1 : x;
	y = y < 0 ? 0 : y >= s->h ? s->h - 1 : y;
	return s->L ? s->L[(size_t)y * (size_t)s->w + (size_t)x] : frame_lum(s->im, x, y);
}

static double bilinear(const struct lumsrc *s, double x, double y)
{
	int x0 = (int)floor(x), y0 = (int)floor(y);
	double fx = x - x0, fy = y - y0;
	return (1 - fy) * ((1 - fx) * px(s, x0, y0) + fx * px(s, x0 + 1, y0)) +
	       fy * ((1 - fx) * px(s, x0, y0 + 1) + fx * px(s, x0 + 1, y0 + 1));
}

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return (x > y) - (x < y);
}

/* A bright compact spot: its centroid, peak and size. */
struct cand {
	double x, y, peak, rad, score;
};

static int cmp_score(const void *a, const void *b)
{
	double x = ((const struct cand *)a)->score, y = ((const struct cand *)b)->score;
	return (x < y) - (x > y);
}

/* The bright spots (4-connected, over level, at most a 500th of the frame). */
static int bright_spots(const float *L, int w, int h, float level, struct cand *out, int max)
{
	size_t n = (size_t)w * h;
	unsigned char *seen = calloc(n, 1);
	int *stack = malloc(n * sizeof *stack);
	int nc = 0;
	if (!seen || !stack)
		goto out;
	float thr = level;
	for (size_t s0 = 0; s0 < n; s0++) {
		if (seen[s0] || L[s0] < thr)
			continue;
		size_t sp = 0, area = 0;
		double sx = 0, sy = 0, sw = 0, peak = 0;
		stack[sp++] = (int)s0;
		seen[s0] = 1;
		while (sp) {
			int i = stack[--sp], x = i % w, y = i / w;
			double wt = L[i] - thr + 1e-6;
			area++;
			sx += wt * x;
			sy += wt * y;
			sw += wt;
			peak = L[i] > peak ? L[i] : peak;
			int nb[4] = { x > 0 ? i - 1 : -1, x < w - 1 ? i + 1 : -1, y > 0 ? i - w : -1, y < h - 1 ? i + w : -1 };
			for (int k = 0; k < 4; k++)
				if (nb[k] >= 0 && !seen[nb[k]] && L[nb[k]] >= thr) {
					seen[nb[k]] = 1;
					stack[sp++] = nb[k];
				}
		}
		if (area > n / 500)
			continue;
		struct cand c = { sx / sw, sy / sw, peak, sqrt((double)area / M_PI), 0 };
		if (nc < max) {
			out[nc++] = c;
		} else { /* keep the brightest */
			int lo = 0;
			for (int k = 1; k < nc; k++)
				lo = out[k].peak < out[lo].peak ? k : lo;
			if (c.peak > out[lo].peak)
				out[lo] = c;
		}
	}
out:
	free(seen);
	free(stack);
	return nc;
}

/* How far out a spot's surroundings stay mostly dark: the largest of radii growing by a
 * quarter from just past the spot whose circle, and every smaller one's, is at least half
 * under dark. */
static double dark_reach(const struct lumsrc *s, const struct cand *c, double dark, double rmax)
{
	double reach = 0;
	for (double r = c->rad + 2; r <= rmax; r *= 1.25) {
		int in = 0;
		for (int a = 0; a < 64; a++) {
			double x = c->x + r * cos(a * M_PI / 32), y = c->y + r * sin(a * M_PI / 32);
			in += bilinear(s, x, y) < dark;
		}
		if (in < 32)
			break;
		reach = r;
	}
	return reach;
}

/* Along NRAYS rays from (x, y), between r0 and r1: where the luminance first rises through
 * tau after having been under it (linearly interpolated between the half-pixel steps). */
static int edge_points(const struct lumsrc *s, double x, double y, double r0, double r1, double tau,
		       double *ex, double *ey)
{
	int n = 0;
	for (int a = 0; a < NRAYS; a++) {
		double dx = cos(2 * M_PI * a / NRAYS), dy = sin(2 * M_PI * a / NRAYS), prev = 0;
		int dark = 0;
		for (double t = r0; t <= r1; t += 0.5) {
			double v = bilinear(s, x + t * dx, y + t * dy);
			if (v < tau) {
				dark = 1;
			} else if (dark) {
				double tt = t - 0.5 * (v - tau) / (v - prev > 1e-12 ? v - prev : 1e-12);
				ex[n] = x + tt * dx;
				ey[n] = y + tt * dy;
				n++;
				break;
			}
			prev = v;
		}
	}
	return n;
}

/* The circle most edge points lie on (within tol) holding (hx, hy), of radius in [rlo, rhi]:
 * 300 random triples, then refitted twice to its inliers (circle_robust). Fewer than 8 edge
 * points: none (cf->inliers 0). Returns 0, or -1 out of memory. */
static int disc_circle(const double *ex, const double *ey, int n, double hx, double hy, double rlo, double rhi,
		       double tol, struct circle_found *cf)
{
	memset(cf, 0, sizeof *cf);
	if (n < 8)
		return 0;
	const struct circle_search cs = { .tries = 300, .seed = 2718281u, .tol = tol, .rmin = rlo, .rmax = rhi,
					  .hold = 1, .hx = hx, .hy = hy, .max_outside = -1, .refits = 2, .refit_all = 1 };
	return circle_robust(ex, ey, n, &cs, cf);
}

/* The threshold just above the dark core: its level (the 5th percentile of the window
 * around the highlight) a fifth of the way to the window's median (table, swatch, rim). */
static double window_tau(const struct lumsrc *s, double x, double y, double half)
{
	int x0 = (int)fmax(0, x - half), x1 = (int)fmin(s->w - 1, x + half);
	int y0 = (int)fmax(0, y - half), y1 = (int)fmin(s->h - 1, y + half);
	size_t n = (size_t)(x1 - x0 + 1) * (size_t)(y1 - y0 + 1), k = 0;
	float *v = malloc(n * sizeof *v);
	if (!v)
		return -1;
	for (int yy = y0; yy <= y1; yy++)
		for (int xx = x0; xx <= x1; xx++)
			v[k++] = (float)px(s, xx, yy);
	qsort(v, n, sizeof *v, cmp_float);
	double p05 = v[(size_t)(0.05 * (double)(n - 1))], p50 = v[(n - 1) / 2];
	free(v);
	return p05 + 0.1 * (p50 - p05);
}

int bead_find_frame(const struct img *frame, double focal_px, struct bead_found *b, struct sw_err *err)
{
	memset(b, 0, sizeof *b);
	int W = frame->w, H = frame->h;
	if (W < 16 || H < 16)
		return sw_err_set(err, "no bead found: the frame is %dx%d, too small", W, H);
	int f = (W > H ? W : H) > WORK_PX ? ((W > H ? W : H) + WORK_PX - 1) / WORK_PX : 1;
	int w = W / f, h = H / f;
	size_t n = (size_t)w * h;
	float *L = malloc(n * sizeof *L), *sorted = malloc(n * sizeof *sorted);
	struct cand *cands = malloc(MAX_CANDS * sizeof *cands);
	double *ex = malloc(NRAYS * sizeof *ex), *ey = malloc(NRAYS * sizeof *ey);
	int rc = -1;
	if (!L || !sorted || !cands || !ex || !ey) {
		sw_err_set(err, "out of memory finding the bead");
		goto out;
	}
	float mx = 0;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			double s = 0;
			for (int dy = 0; dy < f; dy++)
				for (int dx = 0; dx < f; dx++)
					s += frame_lum(frame, x * f + dx, y * f + dy);
			float v = (float)(s / (f * f));
			L[(size_t)y * w + x] = v;
			mx = v > mx ? v : mx;
		}
	memcpy(sorted, L, n * sizeof *L);
	qsort(sorted, n, sizeof *sorted, cmp_float);
	double median = sorted[n / 2];
	if (!(mx > 0)) {
		sw_err_set(err, "no bead found: the frame is black");
		goto out;
	}
	struct lumsrc red = { L, NULL, w, h };
	/* over half the peak, and over 0.9 of it (a highlight near the bead's lit rim joins it at
	 * half the peak) */
	int nc = bright_spots(L, w, h, 0.5f * mx, cands, MAX_CANDS / 2);
	nc += bright_spots(L, w, h, 0.9f * mx, cands + nc, MAX_CANDS / 2);
	double rmax = (w < h ? w : h) / 5.0, dark = 0.4 * median;
	for (int k = 0; k < nc; k++)
		cands[k].score = dark_reach(&red, &cands[k], dark, rmax) * cands[k].peak;
	qsort(cands, (size_t)nc, sizeof *cands, cmp_score);
	/* the best-scored spots in turn: the bead's is the one whose dark disc is most circular */
	int in = 0, best = -1, tried = 0, ne = 0;
	double cx = 0, cy = 0, r = 0, tau = 0;
	for (int k = 0; k < nc && tried < TRY_CANDS && cands[k].score > 0; k++, tried++) {
		const struct cand *c = &cands[k];
		double reach = c->score / c->peak, half = 2.5 * reach + 8;
		double t = window_tau(&red, c->x, c->y, half);
		int n_e = edge_points(&red, c->x, c->y, 0, half, t, ex, ey);
		struct circle_found cf;
		if (disc_circle(ex, ey, n_e, c->x, c->y, 3, half, 1.0, &cf)) {
			sw_err_set(err, "out of memory finding the bead");
			goto out;
		}
		if (cf.inliers > in) {
			in = cf.inliers;
			best = k;
			cx = cf.cx;
			cy = cf.cy;
			r = cf.r;
			tau = t;
			ne = n_e;
		}
	}
	if (!tried) {
		sw_err_set(err, "no bead found: no bright highlight inside a dark disc in the frame");
		goto out;
	}
	if (in < NRAYS / 2) {
		sw_err_set(err, "no bead found: no dark disc around a highlight (the best: %d of %d rays' edges "
				"on one circle, at least %d needed)", in, NRAYS, NRAYS / 2);
		goto out;
	}
	const struct cand *c = &cands[best];
	b->highlight[0] = c->x * f + (f - 1) * 0.5;
	b->highlight[1] = c->y * f + (f - 1) * 0.5;
	if (f > 1) {
		/* again on the full frame, in a band around the reduced frame's circle */
		struct lumsrc full = { NULL, frame, W, H };
		double fx = cx * f + (f - 1) * 0.5, fy = cy * f + (f - 1) * 0.5, fr = r * f;
		ne = edge_points(&full, fx, fy, 0.7 * fr, 1.3 * fr, tau, ex, ey);
		struct circle_found cf;
		if (disc_circle(ex, ey, ne, fx, fy, 0.7 * fr, 1.3 * fr, 1.0 * f, &cf)) {
			sw_err_set(err, "out of memory finding the bead");
			goto out;
		}
		int fin = cf.inliers;
		if (fin >= NRAYS / 5) {
			cx = cf.cx;
			cy = cf.cy;
			r = cf.r;
			in = fin;
		} else {
			cx = fx;
			cy = fy;
			r = fr;
		}
	}
	struct calib cal;
	memset(&cal, 0, sizeof cal);
	cal.w = W;
	cal.h = H;
	cal.focal_px = focal_px;
	cal.perspective = focal_px > 0;
	calib_sphere_from_horizon(&cal, cx, cy, r);
	b->center[0] = cal.center[0];
	b->center[1] = cal.center[1];
	b->radius = cal.radius;
	b->horizon = r;
	b->edge_points = ne;
	b->inliers = in;
	rc = 0;
out:
	free(L);
	free(sorted);
	free(cands);
	free(ex);
	free(ey);
	return rc;
}
