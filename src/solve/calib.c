/* calib.c: the chrome sphere: finding it, locating each light's highlight on it, turning the
 * highlight into a light direction (perspective or orthographic), and calib.json. */
#include "solve/calib.h"
#include "math/circle.h"
#include "math/mat3.h"
#include "math/par.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/json.h"

/* ---- small geometry helpers ---- */

static void normalize3(double v[3])
{
	double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
	if (l > 0)
		for (int i = 0; i < 3; i++)
			v[i] /= l;
}

/* The viewing ray (toward the scene) through pixel (u, v); principal point at the centre. */
static void pixel_ray(const struct calib *c, double u, double v, double d[3])
{
	double cx = (c->w - 1) * 0.5, cy = (c->h - 1) * 0.5;
	d[0] = (u - cx) / c->focal_px;
	d[1] = -(v - cy) / c->focal_px;
	d[2] = -1.0;
	normalize3(d);
}

/* The sphere's centre under perspective, in sphere radii from the camera. The sphere's image
 * is (nearly) an ellipse elongated along the radial direction from the principal point; the
 * rays through the two radial extremes of the image circle are tangent to the sphere, so
 * their bisector is the axis to the sphere's centre and half their angle the sphere's
 * angular radius. */
static void sphere_centre(const struct calib *c, double C[3])
{
	double cx = (c->w - 1) * 0.5, cy = (c->h - 1) * 0.5;
	double ru = c->center[0] - cx, rv = c->center[1] - cy, rl = sqrt(ru * ru + rv * rv);
	if (rl < 1e-9) {
		ru = 1;
		rv = 0;
	} else {
		ru /= rl;
		rv /= rl;
	}
	double a[3], b[3], axis[3];
	pixel_ray(c, c->center[0] - ru * c->radius, c->center[1] - rv * c->radius, a);
	pixel_ray(c, c->center[0] + ru * c->radius, c->center[1] + rv * c->radius, b);
	for (int i = 0; i < 3; i++)
		axis[i] = a[i] + b[i];
	normalize3(axis);
	double half = 0.5 * acos(fmax(-1.0, fmin(1.0, vec3_dot(a, b))));
	double dist = 1.0 / sin(half);
	for (int i = 0; i < 3; i++)
		C[i] = axis[i] * dist;
}

/* Perspective: the point on the unit sphere (centre C) that pixel (u, v) sees, its normal
 * N and the direction V back to the camera. */
static void sphere_hit(const struct calib *c, double u, double v, double P[3], double N[3], double V[3])
{
	double C[3], d[3];
	sphere_centre(c, C);
	pixel_ray(c, u, v, d);
	double dc = vec3_dot(d, C), disc = dc * dc - (vec3_dot(C, C) - 1.0);
	double t = disc > 0 ? dc - sqrt(disc) : dc; /* a ray past the limb: the tangent point */
	for (int i = 0; i < 3; i++) {
		P[i] = t * d[i];
		N[i] = P[i] - C[i];
		V[i] = -d[i];
	}
	normalize3(N);
}

static void reflect(const double N[3], const double V[3], double L[3])
{
	double nv = vec3_dot(N, V);
	for (int i = 0; i < 3; i++)
		L[i] = 2.0 * nv * N[i] - V[i];
	normalize3(L);
}

void calib_reflect(const struct calib *c, double u, double v, double L[3])
{
	double N[3], V[3], P[3];
	if (!c->perspective) {
		double x = (u - c->center[0]) / c->radius, y = -(v - c->center[1]) / c->radius;
		double r2 = x * x + y * y;
		if (r2 > 1.0) {
			double s = 1.0 / sqrt(r2);
			x *= s;
			y *= s;
			r2 = 1.0;
		}
		N[0] = x;
		N[1] = y;
		N[2] = sqrt(1.0 - r2);
		V[0] = 0;
		V[1] = 0;
		V[2] = 1;
	} else {
		sphere_hit(c, u, v, P, N, V);
	}
	reflect(N, V, L);
}

int calib_reflect_ray(const struct calib *c, double u, double v, double point[3], double dir[3])
{
	if (!c->perspective)
		return -1;
	double N[3], V[3];
	sphere_hit(c, u, v, point, N, V);
	reflect(N, V, dir);
	return 0;
}

int calib_bead(struct calib *c, double diameter_mm, double plane_z_mm, struct sw_err *err)
{
	c->bead_radius_mm = 0;
	if (!c->perspective || !(c->focal_px > 0))
		return sw_err_set(err, "the bead's place needs the focal length (camera.focal_px)");
	if (!(c->radius > 0))
		return sw_err_set(err, "the bead's place needs its image circle");
	double C[3];
	sphere_centre(c, C); /* in bead radii */
	double R;
	if (diameter_mm > 0) {
		R = 0.5 * diameter_mm;
		snprintf(c->bead_from, sizeof c->bead_from, "diameter");
	} else if (plane_z_mm < 0 && C[2] < -1.0) {
		/* resting on the plane: its centre one radius over it, R (C_z / 1) = plane + R */
		R = plane_z_mm / (C[2] - 1.0);
		snprintf(c->bead_from, sizeof c->bead_from, "plane");
	} else {
		return sw_err_set(err, "the bead's place needs its diameter (calib.bead_diameter_mm, or "
				       "scan.json's mm_per_px for a bead resting on the swatch's plane)");
	}
	for (int i = 0; i < 3; i++)
		c->bead_center_mm[i] = C[i] * R;
	c->bead_radius_mm = R;
	for (int k = 0; k < c->n; k++) {
		struct calib_light *L = &c->lights[k];
		double p[3];
		calib_reflect_ray(c, L->highlight[0], L->highlight[1], p, L->ray_dir);
		for (int i = 0; i < 3; i++)
			L->ray_origin[i] = p[i] * R;
	}
	return 0;
}

/* ---- sphere finding ---- */

struct median_job {
	const struct ps_frames *f;
	int x0, y0, x1;
	float *m;
};

/* Row y0 + row of median_lum's window. */
static void median_row(void *ctx, int row, int worker)
{
	(void)worker;
	const struct median_job *J = ctx;
	const struct ps_frames *f = J->f;
	const int y = J->y0 + row, ww = J->x1 - J->x0;
	float v[SCAN_MAX_LIGHTS];
	for (int x = J->x0; x < J->x1; x++) {
		size_t i = (size_t)y * (size_t)f->w + (size_t)x;
		for (int k = 0; k < f->n; k++)
			v[k] = ps_lum(f, k, i);
		/* insertion sort: n is small */
		for (int a = 1; a < f->n; a++) {
			float t = v[a];
			int b = a - 1;
			while (b >= 0 && v[b] > t) {
				v[b + 1] = v[b];
				b--;
			}
			v[b + 1] = t;
		}
		J->m[(size_t)row * (size_t)ww + (size_t)(x - J->x0)] =
			(f->n & 1) ? v[f->n / 2] : 0.5f * (v[f->n / 2 - 1] + v[f->n / 2]);
	}
}

/* Median over the lights of the luminance, over the window [x0,x1) x [y0,y1), a row a block
 * on every core (the whole frame when the sphere is searched: 24 MP of six lights). */
static float *median_lum(const struct ps_frames *f, int x0, int y0, int x1, int y1)
{
	float *m = sw_xmalloc((size_t)(x1 - x0) * (size_t)(y1 - y0) * sizeof(float));
	struct median_job J = { f, x0, y0, x1, m };
	par_for(0, y1 - y0, &J, median_row);
	return m;
}

static int sphere_from_mask(const float *mask, int w, int h, struct calib *c)
{
	double sx = 0, sy = 0, n = 0;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++)
			if (mask[(size_t)y * (size_t)w + (size_t)x] > 0.5f) {
				sx += x;
				sy += y;
				n++;
			}
	if (n < 30 || n > 0.6 * (double)w * (double)h)
		return -1;
	double cx = sx / n, cy = sy / n, r = sqrt(n / M_PI), far = 0;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++)
			if (mask[(size_t)y * (size_t)w + (size_t)x] > 0.5f) {
				double d = hypot(x - cx, y - cy);
				far = d > far ? d : far;
			}
	if (far > 1.1 * r + 1.5)
		return -1; /* not a disc: a mask of the region to solve, not of the sphere */
	c->center[0] = cx;
	c->center[1] = cy;
	c->radius = r;
	snprintf(c->sphere_from, sizeof c->sphere_from, "mask");
	return 0;
}

/* The image of the horizon on sphere c (where the reflected view ray is horizontal), as a
 * circle fitted to 32 points found by bisection along rays from the image centre. */
static int horizon_circle(const struct calib *c, double hc[2], double *hr)
{
	double px[32], py[32];
	for (int i = 0; i < 32; i++) {
		double a = 2 * M_PI * i / 32, du = cos(a), dv = sin(a), lo = 0, hi = c->radius * 0.999, L[3];
		calib_reflect(c, c->center[0], c->center[1], L);
		if (L[2] <= 0)
			return -1;
		for (int b = 0; b < 40; b++) {
			double mid = 0.5 * (lo + hi);
			calib_reflect(c, c->center[0] + du * mid, c->center[1] + dv * mid, L);
			if (L[2] > 0)
				lo = mid;
			else
				hi = mid;
		}
		px[i] = c->center[0] + du * lo;
		py[i] = c->center[1] + dv * lo;
	}
	return circle_fit(px, py, 32, &hc[0], &hc[1], hr);
}

/* The bead's search: what sphere_auto's steps hand each other. */
struct bead {
	const struct ps_frames *f;
	int w, h;
	float *med;                              /* the median luminance over the light frames */
	double hx[SCAN_MAX_LIGHTS], hy[SCAN_MAX_LIGHTS]; /* each light's highlight */
	int nh;
	double sx, sy;                           /* the seed: the highlights' median */
	int lim;                                 /* how far from the seed a highlight belongs */
	int half, x0, y0, x1, y1, ww, wh;        /* the window around the seed */
	unsigned char *reg;                      /* 1 the dark region, 2 outside, 0 neither */
	int *stack;
	double *bx, *by;                         /* the region's outline */
};

/* Each light's highlight: its brightest excess over the median frame, relative to the
 * median (a highlight is bright over the other frames AND sits in the bead's dark core; a
 * lit thread of the swatch is bright over a lit median), outside the swatch's mask. */
static void bead_highlights(struct bead *b, const float *mask)
{
	const struct ps_frames *f = b->f;
	size_t np = (size_t)b->w * (size_t)b->h;
	for (int k = 0; k < f->n; k++) {
		float best = 0;
		size_t at = 0;
		for (size_t i = 0; i < np; i++) {
			if (mask && mask[i] > 0.5f)
				continue;
			float d = ps_lum(f, k, i) - b->med[i];
			if (d < 0.1f)
				continue;
			float score = d / (b->med[i] + 0.02f);
			if (score > best) {
				best = score;
				at = i;
			}
		}
		if (best > 0) {
			b->hx[b->nh] = (double)(at % (size_t)b->w);
			b->hy[b->nh] = (double)(at / (size_t)b->w);
			b->nh++;
		}
	}
}

/* The seed (the medians of the highlights' coordinates) and the window around it, sized by
 * how far the clustered highlights spread. Fails when they do not cluster on one bead. */
static int bead_seed(struct bead *b, struct sw_err *err)
{
	int nh = b->nh, w = b->w, h = b->h;
	double tx[SCAN_MAX_LIGHTS], ty[SCAN_MAX_LIGHTS];
	memcpy(tx, b->hx, sizeof tx);
	memcpy(ty, b->hy, sizeof ty);
	if (nh < 2)
		return sw_err_set(err, "no sphere found: no compact highlight stands out in the light frames "
				       "(give 'sphere' in scan.json)");
	for (int a = 0; a < nh; a++)
		for (int c = a + 1; c < nh; c++) {
			if (tx[c] < tx[a]) { double t = tx[a]; tx[a] = tx[c]; tx[c] = t; }
			if (ty[c] < ty[a]) { double t = ty[a]; ty[a] = ty[c]; ty[c] = t; }
		}
	b->sx = tx[nh / 2];
	b->sy = ty[nh / 2];
	b->lim = (w < h ? w : h) / 4;
	int close = 0;
	double spread = 0;
	for (int i = 0; i < nh; i++) {
		double d = hypot(b->hx[i] - b->sx, b->hy[i] - b->sy);
		if (d <= b->lim) {
			close++;
			spread = d > spread ? d : spread;
		}
	}
	if (close < 2 || close * 2 < nh) {
		/* two beads in view split the highlights between them, and their median may lie
		 * on neither: the seed is then the median of the largest cluster (the highlight
		 * with the most others within lim of it, and those) */
		int bi = -1, bn = 0;
		for (int i = 0; i < nh; i++) {
			int m = 0;
			for (int j = 0; j < nh; j++)
				m += hypot(b->hx[j] - b->hx[i], b->hy[j] - b->hy[i]) <= b->lim;
			if (m > bn) {
				bn = m;
				bi = i;
			}
		}
		int m = 0;
		for (int i = 0; i < nh && bi >= 0; i++)
			if (hypot(b->hx[i] - b->hx[bi], b->hy[i] - b->hy[bi]) <= b->lim) {
				tx[m] = b->hx[i];
				ty[m] = b->hy[i];
				m++;
			}
		for (int a = 0; a < m; a++)
			for (int c = a + 1; c < m; c++) {
				if (tx[c] < tx[a]) { double t = tx[a]; tx[a] = tx[c]; tx[c] = t; }
				if (ty[c] < ty[a]) { double t = ty[a]; ty[a] = ty[c]; ty[c] = t; }
			}
		if (m >= 2) {
			b->sx = tx[m / 2];
			b->sy = ty[m / 2];
		}
		close = 0;
		spread = 0;
		for (int i = 0; i < nh; i++) {
			double d = hypot(b->hx[i] - b->sx, b->hy[i] - b->sy);
			if (d <= b->lim) {
				close++;
				spread = d > spread ? d : spread;
			}
		}
	}
	if (close < 2 || close * 2 < nh)
		return sw_err_set(err, "no sphere found: the lights' highlights do not cluster on one bead "
				       "(give 'sphere' in scan.json)");
	b->half = (int)fmax(spread * 2.5 + 8, (w < h ? w : h) / 6.0);
	b->x0 = (int)b->sx - b->half;
	b->x1 = (int)b->sx + b->half + 1;
	b->y0 = (int)b->sy - b->half;
	b->y1 = (int)b->sy + b->half + 1;
	b->x0 = b->x0 < 0 ? 0 : b->x0;
	b->y0 = b->y0 < 0 ? 0 : b->y0;
	b->x1 = b->x1 > w ? w : b->x1;
	b->y1 = b->y1 > h ? h : b->y1;
	b->ww = b->x1 - b->x0;
	b->wh = b->y1 - b->y0;
	return 0;
}

/* The threshold just above the dark core (the window's 5th percentile): 5% of the way to
 * what surrounds it (the window's median: table, swatch). The core's edge is the horizon,
 * but past it the bead mirrors the far table, lit less the farther it is, so the image
 * rises from the core as a ramp over a pixel or two, not as a step; and past the ramp may
 * come darker things than the table (a table beyond a white card). Halfway up that rise
 * the disc came out 2-4% too large on synthetic and Cycles-rendered beads, and 17% on a
 * bead whose rim mirrors the table past a white card's edge; the foot of the rise is the
 * horizon to within a few tenths of a pixel (tests/unit/test_calib_scenes.c). */
static float bead_threshold(const struct bead *b)
{
	const float *med = b->med;
	size_t w = (size_t)b->w;
	float mx = 0;
	for (int y = b->y0; y < b->y1; y++)
		for (int x = b->x0; x < b->x1; x++)
			mx = fmaxf(mx, med[(size_t)y * w + (size_t)x]);
	enum { NB = 2048 };
	double *hist = sw_xcalloc(NB, sizeof(double));
	for (int y = b->y0; y < b->y1; y++)
		for (int x = b->x0; x < b->x1; x++) {
			int k = mx > 0 ? (int)(med[(size_t)y * w + (size_t)x] / mx * (NB - 1)) : 0;
			hist[k < 0 ? 0 : k > NB - 1 ? NB - 1 : k]++;
		}
	double total = (double)b->ww * b->wh, acc = 0;
	int p05 = -1, p50 = -1;
	for (int i = 0; i < NB; i++) {
		acc += hist[i];
		if (p05 < 0 && acc >= 0.05 * total)
			p05 = i;
		if (p50 < 0 && acc >= 0.5 * total)
			p50 = i;
	}
	free(hist);
	return mx * (float)(p05 + 0.05 * (p50 - p05) + 0.5) / (float)(NB - 1);
}

/* The dark region: pixels under tau connected to the dark pixel nearest the seed, its holes
 * (the highlights, bright reflections inside) filled: outside is what the window's border
 * reaches through pixels not in the region (reg 2). */
static int bead_region(struct bead *b, float tau, struct sw_err *err)
{
	int ww = b->ww, wh = b->wh, x0 = b->x0, y0 = b->y0;
	size_t w = (size_t)b->w;
	const float *med = b->med;
	unsigned char *reg = b->reg = sw_xcalloc((size_t)ww * (size_t)wh, 1);
	int *stack = b->stack = sw_xmalloc((size_t)ww * (size_t)wh * sizeof(int) * 4 + 16);
	int start = -1;
	for (int rad = 0; rad < b->half && start < 0; rad++)
		for (int dy = -rad; dy <= rad && start < 0; dy++)
			for (int dx = -rad; dx <= rad && start < 0; dx++) {
				int x = (int)b->sx + dx, y = (int)b->sy + dy;
				if (x < x0 || x >= b->x1 || y < y0 || y >= b->y1)
					continue;
				if (med[(size_t)y * w + (size_t)x] < tau)
					start = (y - y0) * ww + (x - x0);
			}
	if (start < 0)
		return sw_err_set(err, "no sphere found: no dark bead around the highlights");
	const int nb[4][2] = { { 1, 0 }, { -1, 0 }, { 0, 1 }, { 0, -1 } };
	int sp = 0;
	stack[sp++] = start;
	reg[start] = 1;
	while (sp) {
		int p = stack[--sp], x = p % ww, y = p / ww;
		for (int q = 0; q < 4; q++) {
			int xx = x + nb[q][0], yy = y + nb[q][1];
			if (xx < 0 || yy < 0 || xx >= ww || yy >= wh)
				continue;
			int pp = yy * ww + xx;
			if (!reg[pp] && med[(size_t)(yy + y0) * w + (size_t)(xx + x0)] < tau) {
				reg[pp] = 1;
				stack[sp++] = pp;
			}
		}
	}
	for (int i = 0; i < ww * wh; i++) {
		int x = i % ww, y = i / ww;
		if ((x == 0 || y == 0 || x == ww - 1 || y == wh - 1) && !reg[i]) {
			reg[i] = 2;
			stack[sp++] = i;
		}
	}
	while (sp) {
		int p = stack[--sp], x = p % ww, y = p / ww;
		for (int q = 0; q < 4; q++) {
			int xx = x + nb[q][0], yy = y + nb[q][1];
			if (xx < 0 || yy < 0 || xx >= ww || yy >= wh)
				continue;
			int pp = yy * ww + xx;
			if (!reg[pp]) {
				reg[pp] = 2;
				stack[sp++] = pp;
			}
		}
	}
	return 0;
}

/* The disc: the region's outline (region pixels with an outside neighbour), a robust circle
 * fitted to it (400 random triples; the circle must hold the whole region), refined twice on
 * its inliers; every clustered highlight must lie inside. */
static int bead_disc(struct bead *b, double *cx_out, double *cy_out, double *r_out, struct sw_err *err)
{
	int ww = b->ww, wh = b->wh;
	const unsigned char *reg = b->reg;
	double *bx = b->bx = sw_xmalloc((size_t)ww * (size_t)wh * sizeof(double));
	double *by = b->by = sw_xmalloc((size_t)ww * (size_t)wh * sizeof(double));
	int nb_pts = 0;
	for (int y = 1; y < wh - 1; y++)
		for (int x = 1; x < ww - 1; x++) {
			int p = y * ww + x;
			if (reg[p] == 2)
				continue;
			if (reg[p - 1] == 2 || reg[p + 1] == 2 || reg[p - ww] == 2 || reg[p + ww] == 2) {
				bx[nb_pts] = x + b->x0;
				by[nb_pts] = y + b->y0;
				nb_pts++;
			}
		}
	if (nb_pts < 12)
		return sw_err_set(err, "no sphere found: the dark region around the highlights is too small");
	/* the circle must hold the whole dark region (at most a 50th of the outline outside it):
	 * a bright limb (the mirrored table) cuts into the disc, and its inner arc fits a
	 * smaller circle */
	const struct circle_search cs = { .tries = 400, .seed = 12345, .tol = 1.5, .rmin = 3, .rmax = b->half,
					  .max_outside = nb_pts / 50, .refits = 2, .refit_all = 0 };
	struct circle_found cf;
	if (circle_robust(bx, by, nb_pts, &cs, &cf))
		return sw_err_set(err, "no sphere found: out of memory fitting the bead's disc");
	if (cf.votes < nb_pts / 5)
		return sw_err_set(err, "no sphere found: the dark region around the highlights is not a disc");
	double bcx = cf.cx, bcy = cf.cy, br = cf.r;
	br += 0.5; /* outline pixel centres sit half a pixel inside the edge */
	/* the clustered highlights lie inside; one in three may not (a light whose highlight on
	 * this bead is hidden: its brightest spot is elsewhere, and calib_lights says so) */
	int near = 0, nout = 0, outside = -1;
	for (int i = 0; i < b->nh; i++)
		if (hypot(b->hx[i] - b->sx, b->hy[i] - b->sy) <= b->lim) {
			near++;
			if (hypot(b->hx[i] - bcx, b->hy[i] - bcy) > br * 1.1 + 1) {
				nout++;
				outside = outside < 0 ? i : outside;
			}
		}
	if (outside >= 0 && nout * 3 > near)
		return sw_err_set(err, "no sphere found: a highlight at (%.0f, %.0f) lies outside the disc "
				       "found at (%.1f, %.1f) r %.1f", b->hx[outside], b->hy[outside], bcx, bcy, br);
	*cx_out = bcx;
	*cy_out = bcy;
	*r_out = br;
	return 0;
}

/* The dark disc is the part of the bead that mirrors the dark room: its edge is the horizon,
 * where the reflected view ray runs parallel to the table; outside it the bead mirrors the
 * lit table and swatch, which look much like the table itself. The sphere whose horizon is
 * the disc (bcx, bcy, br): orthographic, radius sqrt(2) times it; under perspective, moved
 * and scaled until its horizon's image is the disc. */
void calib_sphere_from_horizon(struct calib *c, double bcx, double bcy, double br)
{
	c->center[0] = bcx;
	c->center[1] = bcy;
	c->radius = br * M_SQRT2;
	if (c->perspective)
		for (int it = 0; it < 12; it++) {
			double hc[2], hr;
			if (horizon_circle(c, hc, &hr))
				break;
			c->center[0] += bcx - hc[0];
			c->center[1] += bcy - hc[1];
			c->radius *= br / hr;
		}
	snprintf(c->sphere_from, sizeof c->sphere_from, "found");
}

/* The sphere by itself: each light's brightest excess over the median frame marks its
 * highlight; the highlights cluster on the bead; the bead is the dark disc (a mirror in a dark
 * room) around them; a robust circle fit to that disc's outline gives centre and radius. */
static int sphere_auto(const struct ps_frames *f, const float *mask, struct calib *c, struct sw_err *err)
{
	struct bead b;
	memset(&b, 0, sizeof b);
	b.f = f;
	b.w = f->w;
	b.h = f->h;
	b.med = median_lum(f, 0, 0, f->w, f->h);
	double cx = 0, cy = 0, r = 0;
	bead_highlights(&b, mask);
	int rc = bead_seed(&b, err) || bead_region(&b, bead_threshold(&b), err) ||
		 bead_disc(&b, &cx, &cy, &r, err) ? -1 : 0;
	if (!rc)
		calib_sphere_from_horizon(c, cx, cy, r);
	free(b.bx);
	free(b.by);
	free(b.reg);
	free(b.stack);
	free(b.med);
	return rc;
}

int calib_near_bead(const struct calib *c, double x, double y)
{
	if (c->radius > 0 && hypot(x - c->center[0], y - c->center[1]) < 1.5 * c->radius + 2)
		return 1;
	return c->radius2 > 0 && hypot(x - c->center2[0], y - c->center2[1]) < 1.5 * c->radius2 + 2;
}

int calib_find_second_bead(const struct ps_frames *f, const float *mask, struct calib *c, struct calib *c2,
			   char *note, size_t notesz, struct sw_err *err)
{
	note[0] = '\0';
	memset(c2, 0, sizeof *c2);
	if (!(c->radius > 0))
		return sw_err_set(err, "a second bead: the first bead's image circle is not known");
	c2->w = f->w;
	c2->h = f->h;
	c2->n = f->n;
	c2->focal_px = c->focal_px;
	c2->perspective = c->perspective;
	/* the first bead and what it mirrors around it, and the swatch, left out */
	size_t np = (size_t)f->w * (size_t)f->h;
	float *ex = sw_try_malloc_array(np, sizeof(float));
	if (!ex)
		return sw_err_set(err, "out of memory for the second bead's search (%dx%d)", f->w, f->h);
	for (size_t i = 0; i < np; i++) {
		double x = (double)(i % (size_t)f->w), y = (double)(i / (size_t)f->w);
		ex[i] = (mask && mask[i] > 0.5f) || hypot(x - c->center[0], y - c->center[1]) < 1.6 * c->radius + 3 ? 1.0f
															  : 0.0f;
	}
	struct sw_err e = { { 0 }, 0 };
	int rc = sphere_auto(f, ex, c2, &e);
	free(ex);
	if (rc)
		return 1; /* none in view: nothing to say */
	if (hypot(c2->center[0] - c->center[0], c2->center[1] - c->center[1]) < c->radius + c2->radius) {
		snprintf(note, notesz, "the second bead found at (%.1f, %.1f) r %.1f overlaps the first", c2->center[0],
			 c2->center[1], c2->radius);
		return 1;
	}
	memcpy(c2->center2, c->center, sizeof c2->center2);
	c2->radius2 = c->radius;
	memcpy(c->center2, c2->center, sizeof c->center2);
	c->radius2 = c2->radius;
	return 0;
}

int calib_find_sphere(const struct ps_frames *f, const struct scan *s, const float *mask,
		      double focal_px, struct calib *c, struct sw_err *err)
{
	c->w = f->w;
	c->h = f->h;
	c->n = f->n;
	c->focal_px = focal_px;
	c->perspective = focal_px > 0;
	if (s && s->has_sphere) {
		c->center[0] = s->sphere_center[0];
		c->center[1] = s->sphere_center[1];
		c->radius = s->sphere_radius;
		snprintf(c->sphere_from, sizeof c->sphere_from, "scan.json");
		if (c->center[0] < -c->radius || c->center[1] < -c->radius || c->center[0] > f->w + c->radius ||
		    c->center[1] > f->h + c->radius)
			return sw_err_set(err, "the sphere given in scan.json at (%.1f, %.1f) is outside the %dx%d frame",
					  c->center[0], c->center[1], f->w, f->h);
		return 0;
	}
	if (mask && sphere_from_mask(mask, f->w, f->h, c) == 0)
		return 0;
	return sphere_auto(f, mask, c, err);
}

/* ---- highlights ---- */

/* The other bead as this one mirrors it: it stands on the table beside this one, so its
 * image lies near the horizon (within 12 degrees of it; a bead 4 radii off spans 7) in the
 * azimuth of the other bead's image (within 20 degrees). A lamp's highlight on the other bead,
 * mirrored in this one, is as bright as a lamp's own. Only with the other bead known
 * (c->radius2 > 0: calib_find_second_bead). */
static int mirrors_other_bead(const struct calib *c, const double L[3])
{
	if (!(c->radius2 > 0))
		return 0;
	double az = atan2(-(c->center2[1] - c->center[1]), c->center2[0] - c->center[0]);
	double d = fabs(atan2(L[1], L[0]) - az);
	d = d > M_PI ? 2 * M_PI - d : d;
	return fabs(L[2]) < 0.20791169081775934 /* sin 12 deg */ && d < 20.0 * M_PI / 180.0;
}

/* The brightest compact bright spot on the sphere and the brightest other one. */
struct pick {
	int n;
	double bpeak, barea, bx, by, other_peak, ox, oy;
};

static void pick_add(struct pick *p, double peak, double area, double x, double y)
{
	if (p->n == 0 || peak > p->bpeak || (peak == p->bpeak && area < p->barea)) {
		if (p->n > 0 && p->bpeak > p->other_peak) {
			p->other_peak = p->bpeak;
			p->ox = p->bx;
			p->oy = p->by;
		}
		p->bpeak = peak;
		p->barea = area;
		p->bx = x;
		p->by = y;
	} else if (peak > p->other_peak) {
		p->other_peak = peak;
		p->ox = x;
		p->oy = y;
	}
	p->n++;
}

/* Two highlights: the other spot nearly as bright and apart from the best. */
static int pick_two(const struct pick *p)
{
	return p->n > 1 && p->other_peak >= 0.8 * p->bpeak && hypot(p->ox - p->bx, p->oy - p->by) > 2.5;
}

int calib_lights(const struct ps_frames *f, double focal_px, struct calib *c, struct sw_err *err)
{
	c->n = f->n;
	c->w = f->w;
	c->h = f->h;
	c->focal_px = focal_px;
	c->perspective = focal_px > 0;
	double r = c->radius;
	int x0 = (int)floor(c->center[0] - r - 1), x1 = (int)ceil(c->center[0] + r + 2);
	int y0 = (int)floor(c->center[1] - r - 1), y1 = (int)ceil(c->center[1] + r + 2);
	x0 = x0 < 0 ? 0 : x0;
	y0 = y0 < 0 ? 0 : y0;
	x1 = x1 > f->w ? f->w : x1;
	y1 = y1 > f->h ? f->h : y1;
	if (x1 - x0 < 3 || y1 - y0 < 3)
		return sw_err_set(err, "the sphere at (%.1f, %.1f) r %.1f is not inside the frame",
				  c->center[0], c->center[1], r);
	int ww = x1 - x0, wh = y1 - y0;
	size_t nw = (size_t)ww * (size_t)wh;
	float *med = median_lum(f, x0, y0, x1, y1);
	float *d = sw_xmalloc(nw * sizeof(float));
	int *lab = sw_xmalloc(nw * sizeof(int));
	int *stack = sw_xmalloc(nw * sizeof(int));
	int rc = -1;
	double area_disc = M_PI * r * r;
	for (int k = 0; k < f->n; k++) {
		float dmax = -1;
		for (int y = 0; y < wh; y++)
			for (int x = 0; x < ww; x++) {
				size_t p = (size_t)y * (size_t)ww + (size_t)x;
				double dd = hypot(x + x0 - c->center[0], y + y0 - c->center[1]);
				size_t i = (size_t)(y + y0) * (size_t)f->w + (size_t)(x + x0);
				d[p] = dd <= r ? ps_lum(f, k, i) - med[p] : -1.0f;
				dmax = d[p] > dmax ? d[p] : dmax;
				lab[p] = 0;
			}
		if (dmax < 0.02f) {
			sw_err_set(err, "light %d: no highlight on the sphere at (%.1f, %.1f) r %.1f "
					"(its brightest point is only %.3f above the other frames)",
				   k, c->center[0], c->center[1], r, dmax < 0 ? 0.0 : (double)dmax);
			goto out;
		}
		float thr = 0.5f * dmax;
		/* components above thr: keep the compact ones (the bright rim, mirroring the lit
		 * swatch, is an arc: large or elongated) */
		int nlab = 0, nbelow = 0;
		struct pick all = { 0 }, high = { 0 };
		for (size_t p0 = 0; p0 < nw; p0++) {
			if (lab[p0] || d[p0] < thr)
				continue;
			nlab++;
			int sp = 0;
			stack[sp++] = (int)p0;
			lab[p0] = nlab;
			double sw = 0, sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0, peak = 0, area = 0, sux = 0, suy = 0;
			while (sp) {
				int p = stack[--sp], x = p % ww, y = p / ww;
				double wt = d[p] - thr;
				sw += wt;
				sx += wt * x;
				sy += wt * y;
				sux += x;
				suy += y;
				sxx += (double)x * x;
				syy += (double)y * y;
				sxy += (double)x * y;
				area++;
				peak = d[p] > peak ? d[p] : peak;
				for (int dy = -1; dy <= 1; dy++)
					for (int dx = -1; dx <= 1; dx++) {
						int xx = x + dx, yy = y + dy;
						if (xx < 0 || yy < 0 || xx >= ww || yy >= wh)
							continue;
						int pp = yy * ww + xx;
						if (!lab[pp] && d[pp] >= thr) {
							lab[pp] = nlab;
							stack[sp++] = pp;
						}
					}
			}
			/* elongation from the unweighted second moments */
			double n = area, ux = sux / n, uy = suy / n;
			double vxx = sxx / n - ux * ux, vyy = syy / n - uy * uy, vxy = sxy / n - ux * uy;
			double tr = vxx + vyy, det = vxx * vyy - vxy * vxy;
			double disc = sqrt(fmax(0.0, tr * tr / 4 - det));
			double l1 = tr / 2 + disc, l2 = tr / 2 - disc;
			int compact = area <= fmax(0.08 * area_disc, 9.0) && (area < 6 || l1 <= 6.0 * fmax(l2, 0.25));
			if (!compact)
				continue;
			/* A compact spot whose reflected ray points below the horizon (away from the
			 * overhead camera's side of the swatch plane) mirrors the swatch or the table, not
			 * a lamp: a lamp that lights the swatch's face stands above its plane. On a shiny
			 * swatch that spot is the lamp's glint in the fabric seen at grazing from the bead
			 * (satin-silk: light 2's, 17 degrees under the horizon, as bright as the lamp's). */
			double hl[3];
			calib_reflect(c, sx / sw + x0, sy / sw + y0, hl);
			if (hl[2] <= 0) {
				nbelow++;
				continue;
			}
			pick_add(&all, peak, area, sx / sw, sy / sw);
			if (!mirrors_other_bead(c, hl))
				pick_add(&high, peak, area, sx / sw, sy / sw);
		}
		if (all.n == 0) {
			if (nbelow)
				sw_err_set(err, "light %d: no highlight of a lamp on the sphere at (%.1f, %.1f) r %.1f "
						"(%d compact bright spot%s, each reflecting a ray below the swatch's horizon: "
						"the swatch or the table mirrored, not a lamp)", k, c->center[0], c->center[1], r,
					   nbelow, nbelow > 1 ? "s" : "");
			else
				sw_err_set(err, "light %d: no compact highlight on the sphere at (%.1f, %.1f) r %.1f "
						"(only large or elongated bright areas)", k, c->center[0], c->center[1], r);
			goto out;
		}
		/* a second bright spot where this bead mirrors the other one (the lamp's highlight
		 * on it) beside one elsewhere: the one elsewhere is the lamp */
		const struct pick *use = &all;
		if (pick_two(&all) && high.n > 0 && !pick_two(&high) && high.bpeak >= 0.8 * all.bpeak)
			use = &high;
		if (pick_two(use)) {
			sw_err_set(err, "light %d: two highlights on the sphere, at (%.1f, %.1f) and (%.1f, %.1f): "
					"was a second light on?", k, use->bx + x0, use->by + y0, use->ox + x0, use->oy + y0);
			goto out;
		}
		double bsx = use->bx, bsy = use->by;
		struct calib_light *L = &c->lights[k];
		L->highlight[0] = bsx + x0;
		L->highlight[1] = bsy + y0;
		L->intensity = 1.0;
		calib_reflect(c, L->highlight[0], L->highlight[1], L->dir);
	}
	rc = 0;
out:
	free(med);
	free(d);
	free(lab);
	free(stack);
	return rc;
}

/* ---- calib.json ---- */

json_t *calib_to_json(const struct calib *c)
{
	json_t *j = json_object();
	json_object_set_new(j, "format", json_string(CALIB_FORMAT));
	json_t *ls = json_array();
	for (int k = 0; k < c->n; k++) {
		const struct calib_light *L = &c->lights[k];
		json_t *o = json_object();
		json_object_set_new(o, "index", json_integer(k));
		json_object_set_new(o, "direction", sw_json_vec(L->dir, 3));
		json_object_set_new(o, "intensity", json_real(L->intensity));
		json_object_set_new(o, "highlight", sw_json_vec(L->highlight, 2));
		if (c->bead_radius_mm > 0) {
			json_t *ray = json_object();
			json_object_set_new(ray, "origin_mm", sw_json_vec(L->ray_origin, 3));
			json_object_set_new(ray, "direction", sw_json_vec(L->ray_dir, 3));
			json_object_set_new(o, "ray", ray);
		}
		if (c->beads == 2) {
			json_t *tb = json_object(), *r1 = json_object(), *r2 = json_object();
			json_object_set_new(r1, "origin_mm", sw_json_vec(L->ray_origin, 3));
			json_object_set_new(r1, "direction", sw_json_vec(L->ray1_dir, 3));
			json_object_set_new(r2, "origin_mm", sw_json_vec(L->ray2_origin, 3));
			json_object_set_new(r2, "direction", sw_json_vec(L->ray2_dir, 3));
			json_object_set_new(tb, "highlight", sw_json_vec(L->highlight2, 2));
			json_object_set_new(tb, "ray_1", r1);
			json_object_set_new(tb, "ray_2", r2);
			json_object_set_new(tb, "gap_mm", json_real(L->ray_gap_mm));
			json_object_set_new(tb, "angle_deg", json_real(L->ray_angle_deg));
			json_object_set_new(o, "two_beads", tb);
		}
		if (c->point) {
			json_object_set_new(o, "position", sw_json_vec(L->position, 3));
			json_object_set_new(o, "position_sigma_mm", json_real(L->position_sigma_mm));
			json_object_set_new(o, "power", json_real(L->power));
		}
		json_array_append_new(ls, o);
	}
	json_object_set_new(j, "lights", ls);
	json_t *sp = json_object();
	json_object_set_new(sp, "center", sw_json_vec(c->center, 2));
	json_object_set_new(sp, "radius", json_real(c->radius));
	json_object_set_new(sp, "from", json_string(c->sphere_from));
	json_object_set_new(j, "sphere", sp);
	if (c->bead_radius_mm > 0) {
		json_t *b = json_object();
		json_object_set_new(b, "center_mm", sw_json_vec(c->bead_center_mm, 3));
		json_object_set_new(b, "radius_mm", json_real(c->bead_radius_mm));
		json_object_set_new(b, "from", json_string(c->bead_from));
		json_object_set_new(j, "bead", b);
	}
	if (c->beads == 2) {
		json_t *b = json_object();
		json_object_set_new(b, "center", sw_json_vec(c->center2, 2));
		json_object_set_new(b, "radius", json_real(c->radius2));
		json_object_set_new(b, "center_mm", sw_json_vec(c->bead2_center_mm, 3));
		json_object_set_new(b, "radius_mm", json_real(c->bead2_radius_mm));
		json_object_set_new(b, "from", json_string(c->bead2_from));
		json_object_set_new(j, "bead_2", b);
	}
	if (c->beads_note[0])
		json_object_set_new(j, "beads_note", json_string(c->beads_note));
	json_object_set_new(j, "model", json_string(c->point ? "point" : "distant"));
	if (c->model_note[0])
		json_object_set_new(j, "model_note", json_string(c->model_note));
	if (c->point) {
		json_object_set_new(j, "position_from", json_string(c->position_from));
		if (c->shading_colour)
			json_object_set_new(j, "shading_from", json_string("colour orthogonal to white (a shiny swatch)"));
		json_object_set_new(j, "power_from", json_string(c->power_from[0] ? c->power_from : "file"));
		if (c->power_note[0])
			json_object_set_new(j, "power_note", json_string(c->power_note));
		if (c->tilt_deg > 0)
			json_object_set_new(j, "swatch_tilt_deg", json_real(c->tilt_deg));
		json_object_set_new(j, "reference_mm", sw_json_vec(c->ref_mm, 3));
		json_object_set_new(j, "plane_z_mm", json_real(c->plane_z_mm));
	}
	json_object_set_new(j, "projection", json_string(c->perspective ? "perspective" : "orthographic"));
	if (c->perspective)
		json_object_set_new(j, "focal_px", json_real(c->focal_px));
	else
		json_object_set_new(j, "note", json_string("no focal length known (camera.focal_px, config or "
							   "EXIF): directions assume an orthographic view"));
	double fs[2] = { c->w, c->h };
	json_object_set_new(j, "frame", sw_json_vec(fs, 2));
	return j;
}

int calib_load(const char *path, struct calib *c, struct sw_err *err)
{
	memset(c, 0, sizeof *c);
	json_t *j;
	if (sw_json_load(path, &j, err))
		return -1;
	int rc = -1;
	const char *fmt = json_string_value(json_object_get(j, "format"));
	if (!fmt || strcmp(fmt, CALIB_FORMAT) != 0) {
		sw_err_set(err, "%s: 'format' must be \"%s\"", path, CALIB_FORMAT);
		goto out;
	}
	const json_t *ls = json_object_get(j, "lights");
	if (!json_is_array(ls) || json_array_size(ls) < 3 || json_array_size(ls) > SCAN_MAX_LIGHTS) {
		sw_err_set(err, "%s: 'lights' must be an array of 3..%d lights", path, SCAN_MAX_LIGHTS);
		goto out;
	}
	c->n = (int)json_array_size(ls);
	const json_t *mo = json_object_get(j, "model");
	if (mo && (!json_is_string(mo) || (strcmp(json_string_value(mo), "point") != 0 &&
					   strcmp(json_string_value(mo), "distant") != 0))) {
		sw_err_set(err, "%s: 'model' must be \"point\" or \"distant\"", path);
		goto out;
	}
	int point = mo && strcmp(json_string_value(mo), "point") == 0;
	int seen[SCAN_MAX_LIGHTS] = { 0 };
	for (int i = 0; i < c->n; i++) {
		const json_t *o = json_array_get(ls, (size_t)i);
		const json_t *ix = json_object_get(o, "index");
		int k = json_is_integer(ix) ? (int)json_integer_value(ix) : i;
		if (k < 0 || k >= c->n || seen[k]) {
			sw_err_set(err, "%s: lights[%d]: bad or repeated 'index'", path, i);
			goto out;
		}
		seen[k] = 1;
		struct calib_light *L = &c->lights[k];
		if (sw_json_numbers(json_object_get(o, "direction"), L->dir, 3)) {
			sw_err_set(err, "%s: lights[%d]: 'direction' must be [x, y, z]", path, i);
			goto out;
		}
		double len = sqrt(vec3_dot(L->dir, L->dir));
		if (!(len > 1e-6) || !isfinite(len)) {
			sw_err_set(err, "%s: lights[%d]: 'direction' has zero length", path, i);
			goto out;
		}
		normalize3(L->dir);
		const json_t *in = json_object_get(o, "intensity");
		L->intensity = json_is_number(in) ? json_number_value(in) : 1.0;
		if (!(L->intensity > 0) || !isfinite(L->intensity)) {
			sw_err_set(err, "%s: lights[%d]: 'intensity' must be positive", path, i);
			goto out;
		}
		sw_json_numbers(json_object_get(o, "highlight"), L->highlight, 2);
		if (point) {
			const json_t *pw = json_object_get(o, "power");
			if (sw_json_numbers(json_object_get(o, "position"), L->position, 3) ||
			    !isfinite(L->position[0] + L->position[1] + L->position[2])) {
				sw_err_set(err, "%s: lights[%d]: 'position' must be [x, y, z] (mm) with model \"point\"",
					   path, i);
				goto out;
			}
			L->power = json_is_number(pw) ? json_number_value(pw) : 1.0;
			if (!(L->power > 0) || !isfinite(L->power)) {
				sw_err_set(err, "%s: lights[%d]: 'power' must be positive", path, i);
				goto out;
			}
			L->position_sigma_mm = json_number_value(json_object_get(o, "position_sigma_mm"));
		}
	}
	if (point) {
		c->point = 1;
		if (sw_json_numbers(json_object_get(j, "reference_mm"), c->ref_mm, 3) ||
		    !isfinite(c->ref_mm[0] + c->ref_mm[1] + c->ref_mm[2])) {
			sw_err_set(err, "%s: 'reference_mm' must be [x, y, z] (mm) with model \"point\"", path);
			goto out;
		}
		c->plane_z_mm = json_number_value(json_object_get(j, "plane_z_mm"));
		const char *pf = json_string_value(json_object_get(j, "position_from"));
		snprintf(c->position_from, sizeof c->position_from, "%s", pf ? pf : "file");
		const char *wf = json_string_value(json_object_get(j, "power_from"));
		snprintf(c->power_from, sizeof c->power_from, "%s", wf ? wf : "file");
		const char *wn = json_string_value(json_object_get(j, "power_note"));
		snprintf(c->power_note, sizeof c->power_note, "%s", wn ? wn : "");
		c->tilt_deg = json_number_value(json_object_get(j, "swatch_tilt_deg"));
	}
	const json_t *sp = json_object_get(j, "sphere");
	if (sp) {
		sw_json_numbers(json_object_get(sp, "center"), c->center, 2);
		c->radius = json_number_value(json_object_get(sp, "radius"));
	}
	snprintf(c->sphere_from, sizeof c->sphere_from, "file");
	const char *mn = json_string_value(json_object_get(j, "model_note"));
	snprintf(c->model_note, sizeof c->model_note, "%s", mn ? mn : "");
	const char *pr = json_string_value(json_object_get(j, "projection"));
	c->perspective = pr && strcmp(pr, "perspective") == 0;
	c->focal_px = json_number_value(json_object_get(j, "focal_px"));
	double fs[2] = { 0, 0 };
	sw_json_numbers(json_object_get(j, "frame"), fs, 2);
	c->w = (int)fs[0];
	c->h = (int)fs[1];
	rc = 0;
out:
	json_decref(j);
	return rc;
}
