/* nearlight.c: see nearlight.h. */
#include "solve/nearlight.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/mat3.h"
#include "math/par.h"
#include "solve/semical.h"
#include "solve/specfree.h"

/* Over this mean tilt of the cells' normals under the flat fit's lamps the swatch is not
 * flat enough for it: the powers (and distances) come from its normals (semical.h). A flat
 * weave's cells tilt 0.2 to 1 degree (3 with a sheen lobe), a 2.5 mm fold's 7. */
#define NL_TILT_DEG 4.5

static double norm3(const double a[3])
{
	return sqrt(vec3_dot(a, a));
}

int nl_geom_init(struct nl_geom *g, int w, int h, double focal_px, double mm_per_px, const float *mask,
		 struct sw_err *err)
{
	memset(g, 0, sizeof *g);
	if (!(focal_px > 0))
		return sw_err_set(err, "point lights need the focal length (camera.focal_px)");
	if (!(mm_per_px > 0))
		return sw_err_set(err, "point lights need the swatch's scale (scan.json's mm_per_px)");
	g->w = w;
	g->h = h;
	g->focal_px = focal_px;
	g->cx = (w - 1) * 0.5;
	g->cy = (h - 1) * 0.5;
	g->plane_z = -focal_px * mm_per_px;
	double su = 0, sv = 0, n = 0;
	if (mask)
		for (int y = 0; y < h; y++)
			for (int x = 0; x < w; x++)
				if (mask[(size_t)y * (size_t)w + (size_t)x] > 0.5f) {
					su += x;
					sv += y;
					n++;
				}
	if (n > 0)
		nl_plane_point(g, su / n, sv / n, g->ref);
	else
		nl_plane_point(g, g->cx, g->cy, g->ref);
	return 0;
}

void nl_plane_point(const struct nl_geom *g, double u, double v, double X[3])
{
	double s = -g->plane_z / g->focal_px;
	X[0] = (u - g->cx) * s;
	X[1] = -(v - g->cy) * s;
	X[2] = g->plane_z;
}

double nl_mean_distance(const struct calib *c)
{
	double d = 0;
	for (int k = 0; k < c->n; k++) {
		double v[3];
		for (int i = 0; i < 3; i++)
			v[i] = c->lights[k].position[i] - c->ref_mm[i];
		d += norm3(v) / c->n;
	}
	return d;
}

/* ---- the fit: distances along the rays and powers from a flat surface's shading ---- */

/* Cells of the frames: each light's mean luminance over the cell's usable pixels (inside the
 * mask, off the bead, no light saturated or black) and the cell's point on the plane. With
 * colour (a shiny swatch, specfree.h) the mean of each sample's colour part orthogonal to
 * white instead, which a white specular lobe does not reach, over the cells whose colour
 * holds at least SF_BLOCK_CHROMA of their luminance. */
struct cells {
	int n, nl;
	double (*X)[3];
	double *lum;    /* [light][cell]: log of the mean */
	double *w;      /* 1 counts, 0 dropped (robust pass) */
};

static int cells_make(struct cells *cl, const struct calib *c, const struct nl_geom *g, const struct ps_frames *f,
		      const float *mask, int colour, double share)
{
	int cs = (f->w < f->h ? f->w : f->h) / 24;
	cs = cs < 4 ? 4 : cs;
	int gw = f->w / cs, gh = f->h / cs, nl = f->n;
	memset(cl, 0, sizeof *cl);
	cl->nl = nl;
	cl->X = sw_xmalloc((size_t)gw * (size_t)gh * sizeof *cl->X);
	cl->lum = sw_xmalloc((size_t)gw * (size_t)gh * (size_t)nl * sizeof(double));
	cl->w = sw_xmalloc((size_t)gw * (size_t)gh * sizeof(double));
	double *acc = sw_xmalloc((size_t)nl * sizeof(double));
	double *accl = sw_xmalloc((size_t)nl * sizeof(double));
	for (int cy = 0; cy < gh; cy++)
		for (int cx = 0; cx < gw; cx++) {
			int cnt = 0, bad = 0;
			double su = 0, sv = 0;
			memset(acc, 0, (size_t)nl * sizeof(double));
			memset(accl, 0, (size_t)nl * sizeof(double));
			for (int y = cy * cs; y < (cy + 1) * cs; y++)
				for (int x = cx * cs; x < (cx + 1) * cs; x++) {
					size_t i = (size_t)y * (size_t)f->w + (size_t)x;
					if (mask && mask[i] <= 0.5f)
						continue;
					if (calib_near_bead(c, x, y))
						continue;
					int ok = 1;
					for (int k = 0; k < nl && ok; k++)
						ok = !ps_sample_sat(f, k, i);
					if (!ok) {
						bad++;
						continue;
					}
					for (int k = 0; k < nl; k++) {
						double l = 0, cc = 0;
						if (colour) {
							sf_sample(f, k, i, &l, &cc);
							acc[k] += cc;
							accl[k] += l;
						} else {
							acc[k] += ps_lum(f, k, i);
						}
					}
					su += x;
					sv += y;
					cnt++;
				}
			if (cnt < share * cs * cs)
				continue;
			int ok = 1;
			double sa = 0, sl = 0;
			for (int k = 0; k < nl; k++) {
				ok &= acc[k] > 0;
				sa += acc[k];
				sl += accl[k];
			}
			if (!ok || (colour && sa < SF_BLOCK_CHROMA * sl))
				continue;
			int m = cl->n++;
			nl_plane_point(g, su / cnt, sv / cnt, cl->X[m]);
			for (int k = 0; k < nl; k++)
				cl->lum[(size_t)k * (size_t)(gw * gh) + (size_t)m] = log(acc[k] / cnt);
			cl->w[m] = 1;
		}
	/* compact the per-light rows to stride n */
	size_t stride = (size_t)gw * (size_t)gh;
	for (int k = 1; k < nl; k++)
		memmove(cl->lum + (size_t)k * (size_t)cl->n, cl->lum + (size_t)k * stride, (size_t)cl->n * sizeof(double));
	free(acc);
	free(accl);
	return cl->n;
}

static void cells_free(struct cells *cl)
{
	free(cl->X);
	free(cl->lum);
	free(cl->w);
}

struct fit {
	const struct calib *c;
	struct cells *cl;
	double *r;       /* [light][cell] scratch */
	double *b;       /* [cell] */
};

void nl_lamp_at(const struct calib *c, int k, double t, double P[3])
{
	for (int i = 0; i < 3; i++)
		P[i] = c->lights[k].ray_origin[i] + t * c->lights[k].ray_dir[i];
}

/* The two-way additive fit log I_kp = a_k + b_p + log(n . v / |v|^3) (n the plane's normal)
 * for lamps at t[] along their rays; returns the weighted sum of squared residuals and the
 * a_k in a (may be NULL), e (may be NULL) each cell's RMS residual over the lights. */
static double fit_eval(struct fit *F, const double *t, double *a, double *e)
{
	const struct cells *cl = F->cl;
	int n = cl->n, nl = cl->nl;
	for (int k = 0; k < nl; k++) {
		double P[3];
		nl_lamp_at(F->c, k, t[k], P);
		for (int p = 0; p < n; p++) {
			double v[3] = { P[0] - cl->X[p][0], P[1] - cl->X[p][1], P[2] - cl->X[p][2] };
			double d2 = vec3_dot(v, v), vz = v[2] > 1e-9 ? v[2] : 1e-9;
			F->r[(size_t)k * n + p] = cl->lum[(size_t)k * n + p] - (log(vz) - 1.5 * log(d2));
		}
	}
	double W = 0, J = 0, ak[SCAN_MAX_LIGHTS];
	for (int p = 0; p < n; p++) {
		double s = 0;
		for (int k = 0; k < nl; k++)
			s += F->r[(size_t)k * n + p];
		F->b[p] = s / nl;
		W += cl->w[p];
	}
	for (int k = 0; k < nl; k++) {
		double s = 0;
		for (int p = 0; p < n; p++)
			s += cl->w[p] * (F->r[(size_t)k * n + p] - F->b[p]);
		ak[k] = W > 0 ? s / W : 0;
	}
	/* (b_p takes the mean of the a_k) */
	double am = 0;
	for (int k = 0; k < nl; k++)
		am += ak[k] / nl;
	for (int p = 0; p < n; p++) {
		double ep = 0;
		for (int k = 0; k < nl; k++) {
			double d = F->r[(size_t)k * n + p] - F->b[p] - ak[k] + am;
			ep += d * d;
		}
		J += cl->w[p] * ep;
		if (e)
			e[p] = sqrt(ep / nl);
	}
	if (a)
		memcpy(a, ak, (size_t)nl * sizeof(double));
	return J;
}

/* t for lamp k at distance D from the centre along its ray; -1 when the ray never gets there. */
static double t_at_distance(const struct calib *c, const struct nl_geom *g, int k, double D)
{
	const struct calib_light *L = &c->lights[k];
	double o[3] = { L->ray_origin[0] - g->ref[0], L->ray_origin[1] - g->ref[1], L->ray_origin[2] - g->ref[2] };
	double b = vec3_dot(o, L->ray_dir), q = vec3_dot(o, o) - D * D, disc = b * b - q;
	if (disc < 0)
		return -1;
	double t = -b + sqrt(disc);
	return t > 0 ? t : -1;
}

#define T_MIN 10.0     /* mm along the ray */
#define T_MAX 20000.0

/* Golden-section search of lamp k's log t in [lo, hi], the others held. */
static double golden(struct fit *F, double *t, int k, double lo, double hi)
{
	const double gr = 0.6180339887498949;
	double x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo);
	t[k] = exp(x1);
	double f1 = fit_eval(F, t, NULL, NULL);
	t[k] = exp(x2);
	double f2 = fit_eval(F, t, NULL, NULL);
	for (int it = 0; it < 40 && hi - lo > 1e-5; it++) {
		if (f1 < f2) {
			hi = x2;
			x2 = x1;
			f2 = f1;
			x1 = hi - gr * (hi - lo);
			t[k] = exp(x1);
			f1 = fit_eval(F, t, NULL, NULL);
		} else {
			lo = x1;
			x1 = x2;
			f1 = f2;
			x2 = lo + gr * (hi - lo);
			t[k] = exp(x2);
			f2 = fit_eval(F, t, NULL, NULL);
		}
	}
	t[k] = exp(0.5 * (lo + hi));
	return fit_eval(F, t, NULL, NULL);
}

static void descend(struct fit *F, double *t, int nl)
{
	for (int sweep = 0; sweep < 8; sweep++) {
		double moved = 0;
		for (int k = 0; k < nl; k++) {
			double s = log(t[k]), lo = fmax(log(T_MIN), s - 0.7), hi = fmin(log(T_MAX), s + 0.7);
			double before = t[k];
			golden(F, t, k, lo, hi);
			moved = fmax(moved, fabs(log(t[k] / before)));
		}
		if (moved < 1e-4)
			break;
	}
}

/* The mean angle to +z of the counted cells' normals (least squares of their mean
 * luminance under the lamps at t with powers exp(a)): how far from flat the surface is. */
static double flat_tilt(struct fit *F, const double *t, const double *a)
{
	const struct cells *cl = F->cl;
	int n = cl->n, nl = cl->nl;
	double P[SCAN_MAX_LIGHTS][3], sum = 0, cnt = 0;
	for (int k = 0; k < nl; k++)
		nl_lamp_at(F->c, k, t[k], P[k]);
	for (int p = 0; p < n; p++) {
		if (!(cl->w[p] > 0))
			continue;
		double M[3][3] = { { 0 } }, Mi[3][3], r[3] = { 0, 0, 0 };
		for (int k = 0; k < nl; k++) {
			double v[3] = { P[k][0] - cl->X[p][0], P[k][1] - cl->X[p][1], P[k][2] - cl->X[p][2] };
			double d2 = vec3_dot(v, v), s = exp(a[k]) / (d2 * sqrt(d2)), z = exp(cl->lum[(size_t)k * n + p]);
			for (int i = 0; i < 3; i++) {
				r[i] += s * v[i] * z;
				for (int j = 0; j < 3; j++)
					M[i][j] += s * v[i] * s * v[j];
			}
		}
		if (!mat3_inverse(M, Mi))
			continue;
		double b[3] = { vec3_dot(Mi[0], r), vec3_dot(Mi[1], r), vec3_dot(Mi[2], r) }, len = norm3(b);
		if (!(len > 0))
			continue;
		sum += acos(fmax(-1.0, fmin(1.0, b[2] / len))) * 180.0 / M_PI;
		cnt++;
	}
	return cnt > 0 ? sum / cnt : 0;
}

/* Whose shading a fit read, for the notes. */
static const char *surface_name(const char *from)
{
	if (!strcmp(from, "white card"))
		return "the white card's";
	if (!strcmp(from, "yarns"))
		return "the yarns'";
	return "the swatch's";
}

int nl_place_lights(struct calib *c, const struct nl_geom *g, const struct ps_frames *f, const float *mask,
		    const struct nl_fit_opts *o, struct sw_err *err)
{
	int nl = c->n;
	c->point = 0;
	c->model_note[0] = '\0';
	c->power_note[0] = '\0';
	c->tilt_deg = 0;
	if (!(c->bead_radius_mm > 0))
		return sw_err_set(err, "point lights: the bead's place is not known");
	if (f->n != nl || f->w != g->w || f->h != g->h)
		return sw_err_set(err, "point lights: %d frames of %dx%d for %d lights of a %dx%d calibration",
				  f->n, f->w, f->h, nl, g->w, g->h);
	struct cells cl;
	int rc = 0;
	/* a shiny swatch's lobe reads as falloff in its luminance: its cells from the colour */
	long nb = 0;
	double white = sf_white_share(f, mask, SF_BLOCK_CHROMA, &nb);
	c->shading_colour = white > SF_SHADING_GATE;
	double share = o && o->cell_share > 0 ? o->cell_share : 0.8;
	if (cells_make(&cl, c, g, f, mask, c->shading_colour, share) < 4 * nl) {
		snprintf(c->model_note, sizeof c->model_note,
			 "distant lights: too little of the frames is usable flat surface (%d cells) to place the "
			 "lamps; set calibration.light_distance_mm", cl.n);
		cells_free(&cl);
		return 0;
	}
	struct fit F = { c, &cl, sw_xmalloc((size_t)nl * (size_t)cl.n * sizeof(double)),
			 sw_xmalloc((size_t)cl.n * sizeof(double)) };
	double t[SCAN_MAX_LIGHTS] = { 0 }, a[SCAN_MAX_LIGHTS] = { 0 }, sig[SCAN_MAX_LIGHTS] = { 0 };
	double *e = sw_xmalloc((size_t)cl.n * sizeof(double));
	const char *from;
	if (o && o->positions_from) {
		from = o->from ? o->from : "shading";
		for (int k = 0; k < nl; k++) {
			const struct calib_light *L = &c->lights[k];
			double v[3] = { L->position[0] - L->ray_origin[0], L->position[1] - L->ray_origin[1],
					L->position[2] - L->ray_origin[2] };
			t[k] = vec3_dot(v, L->ray_dir);
			sig[k] = L->position_sigma_mm;
		}
		fit_eval(&F, t, a, NULL);
	} else if (o && o->distance_mm > 0) {
		from = "config";
		for (int k = 0; k < nl; k++) {
			t[k] = t_at_distance(c, g, k, o->distance_mm);
			if (t[k] < 0) {
				rc = sw_err_set(err, "calibration.light_distance_mm %.1f: light %d's ray from the bead never gets "
						     "that far from the swatch centre", o->distance_mm, k);
				goto out;
			}
			sig[k] = 0;
		}
		fit_eval(&F, t, a, NULL);
	} else {
		from = o && o->from ? o->from : "shading";
		/* one distance for all first, then each lamp along its ray */
		double bestJ = INFINITY, bestD = 0;
		for (int s = 0; s < 64; s++) {
			double D = 30.0 * pow(T_MAX / 30.0, s / 63.0), tt[SCAN_MAX_LIGHTS];
			int ok = 1;
			for (int k = 0; k < nl && ok; k++) {
				tt[k] = t_at_distance(c, g, k, D);
				ok = tt[k] > T_MIN;
			}
			if (!ok)
				continue;
			double J = fit_eval(&F, tt, NULL, NULL);
			if (J < bestJ) {
				bestJ = J;
				bestD = D;
			}
		}
		if (!(bestD > 0)) {
			snprintf(c->model_note, sizeof c->model_note, "distant lights: the rays from the bead give no lamp place");
			goto out;
		}
		for (int k = 0; k < nl; k++)
			t[k] = t_at_distance(c, g, k, bestD);
		descend(&F, t, nl);
		/* drop the cells the model does not explain (a shadow, a stain), fit again */
		fit_eval(&F, t, NULL, e);
		double *srt = sw_xmalloc((size_t)cl.n * sizeof(double));
		memcpy(srt, e, (size_t)cl.n * sizeof(double));
		for (int i = 1; i < cl.n; i++) {
			double v = srt[i];
			int j = i - 1;
			while (j >= 0 && srt[j] > v) {
				srt[j + 1] = srt[j];
				j--;
			}
			srt[j + 1] = v;
		}
		double med = srt[cl.n / 2];
		for (int i = 0; i < cl.n; i++)
			srt[i] = fabs(srt[i] - med);
		for (int i = 1; i < cl.n; i++) {
			double v = srt[i];
			int j = i - 1;
			while (j >= 0 && srt[j] > v) {
				srt[j + 1] = srt[j];
				j--;
			}
			srt[j + 1] = v;
		}
		double cut = med + 4.0 * 1.4826 * srt[cl.n / 2] + 1e-6;
		free(srt);
		int kept = 0;
		for (int i = 0; i < cl.n; i++) {
			cl.w[i] = e[i] <= cut;
			kept += e[i] <= cut;
		}
		descend(&F, t, nl);
		double J = fit_eval(&F, t, a, NULL);
		double dof = (double)kept * (nl - 1) - (nl - 1) - nl;
		double s2 = dof > 0 ? J / dof : 0;
		int loose = -1, far = -1;
		for (int k = 0; k < nl; k++) {
			double tk = t[k], h = 0.02, tp[SCAN_MAX_LIGHTS];
			memcpy(tp, t, sizeof tp);
			tp[k] = tk * (1 + h);
			double Jp = fit_eval(&F, tp, NULL, NULL);
			tp[k] = tk * (1 - h);
			double Jm = fit_eval(&F, tp, NULL, NULL);
			double H = (Jp - 2 * J + Jm) / (tk * h * tk * h);
			sig[k] = H > 0 ? sqrt(2.0 * s2 / H) : INFINITY;
			if (tk > 0.95 * T_MAX)
				far = k;
			else if (!(sig[k] < 0.25 * tk))
				loose = k;
		}
		if (far >= 0 || loose >= 0) {
			snprintf(c->model_note, sizeof c->model_note,
				 "distant lights: %s shading does not tell light %d's distance (%s); set "
				 "calibration.light_distance_mm", surface_name(from), far >= 0 ? far : loose,
				 far >= 0 ? "no nearer place explains it better" : "too loosely");
			goto out;
		}
	}
	double Em = 0;
	for (int k = 0; k < nl; k++) {
		struct calib_light *L = &c->lights[k];
		nl_lamp_at(c, k, t[k], L->position);
		L->power = exp(a[k]);
		L->position_sigma_mm = sig[k];
		Em += L->power / nl;
	}
	for (int k = 0; k < nl; k++)
		c->lights[k].power /= Em;
	nl_at_ref(c, g->ref);
	c->point = 1;
	c->plane_z_mm = g->plane_z;
	int fixed = !strcmp(from, "config") || (o && o->positions_from);
	snprintf(c->position_from, sizeof c->position_from, "%s", o && o->positions_from ? o->positions_from : from);
	snprintf(c->power_from, sizeof c->power_from, "%s",
		 strcmp(from, "config") ? from : o && o->from ? o->from : "shading");
	if (strcmp(from, "white card") != 0) {
		/* a swatch that is not flat: its normals and the powers together (semical.h) */
		c->tilt_deg = flat_tilt(&F, t, a);
		if (c->tilt_deg > NL_TILT_DEG) {
			struct sc_report rep;
			char why[160];
			int fit_d = !fixed;
			int sc = sc_fit(c, g, f, mask, fit_d, &rep, why, sizeof why, err);
			if (sc < 0) {
				rc = -1;
				goto out;
			}
			if (sc == 0) {
				snprintf(c->power_from, sizeof c->power_from, "semi-calibrated");
				if (fit_d)
					snprintf(c->position_from, sizeof c->position_from, "semi-calibrated");
				snprintf(c->power_note, sizeof c->power_note,
					 "the swatch is not flat (its cells tilt %.1f deg mean under the flat fit): %s from its "
					 "normals, %d cells, eigenvalue gap %.0f", c->tilt_deg,
					 fit_d ? "powers and distances" : "powers", rep.cells, rep.gap);
			} else {
				snprintf(c->power_note, sizeof c->power_note,
					 "the swatch is not flat (its cells tilt %.1f deg mean) but %s: powers from the flat fit",
					 c->tilt_deg, why);
			}
		}
	}
out:
	free(e);
	free(F.r);
	free(F.b);
	cells_free(&cl);
	return rc;
}

void nl_at_ref(struct calib *c, const double ref[3])
{
	double irr[SCAN_MAX_LIGHTS], im = 0;
	memcpy(c->ref_mm, ref, sizeof c->ref_mm);
	for (int k = 0; k < c->n; k++) {
		struct calib_light *L = &c->lights[k];
		double v[3] = { L->position[0] - ref[0], L->position[1] - ref[1], L->position[2] - ref[2] };
		double d = norm3(v);
		for (int i = 0; i < 3; i++)
			L->dir[i] = v[i] / d;
		irr[k] = L->power / (d * d);
		im += irr[k] / c->n;
	}
	for (int k = 0; k < c->n; k++)
		c->lights[k].intensity = irr[k] / im;
}

void nl_solve_lights(const struct calib *c, struct ps_lights *L)
{
	double D = nl_mean_distance(c);
	L->n = c->n;
	for (int k = 0; k < c->n; k++) {
		for (int i = 0; i < 3; i++)
			L->dir[k][i] = (c->lights[k].position[i] - c->ref_mm[i]) / D;
		L->intensity[k] = 1.0;
	}
}

/* ---- the white card: what the point-light model leaves ---- */

/* The ten cubic monomials of (x, y) in [-1, 1]. */
#define POLY_N 10
static void poly_terms(double x, double y, double t[POLY_N])
{
	t[0] = 1;
	t[1] = x;
	t[2] = y;
	t[3] = x * x;
	t[4] = x * y;
	t[5] = y * y;
	t[6] = x * x * x;
	t[7] = x * x * y;
	t[8] = x * y * y;
	t[9] = y * y * y;
}

/* Weighted least squares of v on the cubic terms (Gaussian elimination with pivoting). */
static int poly_fit(const double *px, const double *py, const double *v, const double *w, int n, double coef[POLY_N])
{
	double A[POLY_N][POLY_N + 1];
	memset(A, 0, sizeof A);
	for (int i = 0; i < n; i++) {
		if (!(w[i] > 0))
			continue;
		double t[POLY_N];
		poly_terms(px[i], py[i], t);
		for (int r = 0; r < POLY_N; r++) {
			for (int q = 0; q < POLY_N; q++)
				A[r][q] += w[i] * t[r] * t[q];
			A[r][POLY_N] += w[i] * t[r] * v[i];
		}
	}
	for (int c = 0; c < POLY_N; c++) {
		int p = c;
		for (int r = c + 1; r < POLY_N; r++)
			if (fabs(A[r][c]) > fabs(A[p][c]))
				p = r;
		if (!(fabs(A[p][c]) > 1e-12))
			return -1;
		for (int q = 0; q <= POLY_N; q++) {
			double tmp = A[c][q];
			A[c][q] = A[p][q];
			A[p][q] = tmp;
		}
		for (int r = 0; r < POLY_N; r++) {
			if (r == c)
				continue;
			double m = A[r][c] / A[c][c];
			for (int q = c; q <= POLY_N; q++)
				A[r][q] -= m * A[c][q];
		}
	}
	for (int c = 0; c < POLY_N; c++)
		coef[c] = A[c][POLY_N] / A[c][c];
	return 0;
}

static double poly_eval(const double coef[POLY_N], double x, double y)
{
	double t[POLY_N], v = 0;
	poly_terms(x, y, t);
	for (int i = 0; i < POLY_N; i++)
		v += coef[i] * t[i];
	return v;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

int nl_card_residual(const struct calib *c, const struct nl_geom *g, const struct ps_frames *f, const float *mask,
		     float ***resid_out, double *irr, struct sw_err *err)
{
	int nl = c->n;
	*resid_out = NULL;
	if (f->n != nl || f->w != g->w || f->h != g->h)
		return sw_err_set(err, "white card: %d frames of %dx%d for %d lights of %dx%d", f->n, f->w, f->h, nl,
				  g->w, g->h);
	/* per light and cell the median of the card's frame over the point-light model's shading
	 * (n = +z): what the model leaves, times the card's albedo and the lamp's power */
	int cs = (f->w < f->h ? f->w : f->h) / 24;
	cs = cs < 4 ? 4 : cs;
	int gw = f->w / cs, gh = f->h / cs;
	size_t nc = (size_t)gw * (size_t)gh;
	double *m = sw_xmalloc(nc * (size_t)nl * sizeof(double));
	double *px = sw_xmalloc(nc * sizeof(double)), *py = sw_xmalloc(nc * sizeof(double));
	double *wt = sw_xmalloc(nc * sizeof(double)), *buf = sw_xmalloc((size_t)cs * (size_t)cs * sizeof(double));
	double sx = 2.0 / f->w, sy = 2.0 / f->h;
	int ncell = 0;
	for (int cy = 0; cy < gh; cy++)
		for (int cx = 0; cx < gw; cx++) {
			size_t ci = (size_t)cy * (size_t)gw + (size_t)cx;
			px[ci] = ((cx + 0.5) * cs) * sx - 1;
			py[ci] = ((cy + 0.5) * cs) * sy - 1;
			wt[ci] = 1;
			for (int k = 0; k < nl; k++) {
				int cnt = 0;
				for (int y = cy * cs; y < (cy + 1) * cs; y++)
					for (int x = cx * cs; x < (cx + 1) * cs; x++) {
						size_t i = (size_t)y * (size_t)f->w + (size_t)x;
						if ((mask && mask[i] <= 0.5f) || ps_sample_sat(f, k, i))
							continue;
						if (calib_near_bead(c, x, y))
							continue;
						double X[3], P[3];
						nl_plane_point(g, x, y, X);
						for (int q = 0; q < 3; q++)
							P[q] = c->lights[k].position[q] - X[q];
						double d2 = vec3_dot(P, P), vz = P[2] > 1e-9 ? P[2] : 1e-9;
						double lum = ps_lum(f, k, i);
						if (lum > 0)
							buf[cnt++] = lum * d2 * sqrt(d2) / vz;
					}
				if (cnt < cs * cs / 2) {
					wt[ci] = 0;
					m[(size_t)k * nc + ci] = 0;
					continue;
				}
				qsort(buf, (size_t)cnt, sizeof(double), cmp_double);
				m[(size_t)k * nc + ci] = log(buf[cnt / 2]);
			}
			ncell += wt[ci] > 0;
		}
	free(buf);
	int rc = 0;
	double coef[SCAN_MAX_LIGHTS][POLY_N], E[SCAN_MAX_LIGHTS];
	double *w = sw_xmalloc(nc * sizeof(double)), *e = sw_xmalloc(nc * sizeof(double));
	if (ncell < 3 * POLY_N) {
		rc = sw_err_set(err, "white card: too little of the card is seen (%d cells of %d px)", ncell, cs);
		goto out;
	}
	/* per light a smooth (cubic) remainder, robustly: cells off it by more than three
	 * deviations (and 2%) are dropped and it is fitted again: the bead's shadow, a stain */
	for (int k = 0; k < nl; k++) {
		const double *mk = m + (size_t)k * nc;
		memcpy(w, wt, nc * sizeof(double));
		for (int pass = 0; pass < 4; pass++) {
			if (poly_fit(px, py, mk, w, (int)nc, coef[k])) {
				rc = sw_err_set(err, "white card: light %d: the card's cells do not determine its remainder", k);
				goto out;
			}
			int cnt = 0;
			for (size_t ci = 0; ci < nc; ci++)
				if (wt[ci] > 0)
					e[cnt++] = fabs(mk[ci] - poly_eval(coef[k], px[ci], py[ci]));
			qsort(e, (size_t)cnt, sizeof(double), cmp_double);
			double cut = fmax(0.02, 3 * 1.4826 * e[cnt / 2]);
			for (size_t ci = 0; ci < nc; ci++)
				w[ci] = wt[ci] > 0 && fabs(mk[ci] - poly_eval(coef[k], px[ci], py[ci])) <= cut;
		}
		/* its median over the card's cells is 1 */
		int cnt = 0;
		for (size_t ci = 0; ci < nc; ci++)
			if (wt[ci] > 0)
				e[cnt++] = poly_eval(coef[k], px[ci], py[ci]);
		qsort(e, (size_t)cnt, sizeof(double), cmp_double);
		E[k] = exp(e[cnt / 2]);
		coef[k][0] -= e[cnt / 2];
	}
	float **resid = sw_xcalloc((size_t)nl, sizeof *resid);
	size_t np = (size_t)f->w * (size_t)f->h;
	for (int k = 0; k < nl; k++) {
		resid[k] = sw_xmalloc(np * sizeof(float));
		for (int y = 0; y < f->h; y++)
			for (int x = 0; x < f->w; x++) {
				/* beyond the cells' span the cubic is held at its edge */
				double u = fmax(px[0], fmin(px[nc - 1], (x + 0.5) * sx - 1));
				double v = fmax(py[0], fmin(py[nc - 1], (y + 0.5) * sy - 1));
				resid[k][(size_t)y * (size_t)f->w + (size_t)x] = (float)exp(poly_eval(coef[k], u, v));
			}
	}
	double im = 0;
	for (int k = 0; k < nl; k++) {
		double v[3];
		for (int i = 0; i < 3; i++)
			v[i] = c->lights[k].position[i] - g->ref[i];
		irr[k] = E[k] / vec3_dot(v, v);
		im += irr[k] / nl;
	}
	for (int k = 0; k < nl; k++)
		irr[k] /= im;
	*resid_out = resid;
out:
	free(w);
	free(e);
	free(m);
	free(px);
	free(py);
	free(wt);
	return rc;
}

/* ---- the solve ---- */

struct apply_job {
	struct ps_frames *f;
	const struct nl_geom *g;
	double P[SCAN_MAX_LIGHTS][3];
	double k_gain[SCAN_MAX_LIGHTS]; /* scale / (D E_k) */
	float *const *resid;
};

#define APPLY_ROWS 16

static void apply_rows(void *ctx, int band, int worker)
{
	(void)worker;
	struct apply_job *j = ctx;
	struct ps_frames *f = j->f;
	int y0 = band * APPLY_ROWS, y1 = y0 + APPLY_ROWS > f->h ? f->h : y0 + APPLY_ROWS;
	for (int y = y0; y < y1; y++)
		for (int x = 0; x < f->w; x++) {
			size_t i = (size_t)y * (size_t)f->w + (size_t)x;
			double X[3];
			nl_plane_point(j->g, x, y, X);
			for (int k = 0; k < f->n; k++) {
				if (ps_sample_sat(f, k, i))
					continue;
				double v[3] = { j->P[k][0] - X[0], j->P[k][1] - X[1], j->P[k][2] - X[2] };
				double d2 = vec3_dot(v, v);
				float gk = (float)(j->k_gain[k] * d2 * sqrt(d2));
				if (j->resid)
					gk /= j->resid[k][i] > 1e-3f ? j->resid[k][i] : 1e-3f;
				float s[3];
				int over = 0;
				for (int ch = 0; ch < 3; ch++) {
					s[ch] = ps_sample(f, k, ch, i) / f->unit * gk + 0.5f;
					over |= s[ch] > 65534.0f;
				}
				for (int ch = 0; ch < 3; ch++)
					*ps_at(f, f->slot[k], ch, i) = over ? PS_SAT16 : (uint16_t)s[ch];
			}
		}
}

void nl_apply(struct ps_frames *f, const struct calib *c, const struct nl_geom *g, const double *power,
	      float *const *resid, const float *mask, int threads, double *scale)
{
	struct apply_job j = { .f = f, .g = g, .resid = resid };
	double D = nl_mean_distance(c), ebar = 0;
	for (int k = 0; k < f->n; k++) {
		memcpy(j.P[k], c->lights[k].position, sizeof j.P[k]);
		double v[3] = { j.P[k][0] - g->ref[0], j.P[k][1] - g->ref[1], j.P[k][2] - g->ref[2] };
		ebar += power[k] / vec3_dot(v, v) / f->n;
	}
	for (int k = 0; k < f->n; k++)
		j.k_gain[k] = ebar / (D * power[k]);
	/* the brightest gain over the mask (every second pixel), to be 1 */
	double gmax = 0;
	for (int y = 0; y < f->h; y += 2)
		for (int x = 0; x < f->w; x += 2) {
			size_t i = (size_t)y * (size_t)f->w + (size_t)x;
			if (mask && mask[i] <= 0.5f)
				continue;
			double X[3];
			nl_plane_point(g, x, y, X);
			for (int k = 0; k < f->n; k++) {
				double v[3] = { j.P[k][0] - X[0], j.P[k][1] - X[1], j.P[k][2] - X[2] };
				double d2 = vec3_dot(v, v), gk = j.k_gain[k] * d2 * sqrt(d2);
				if (resid)
					gk /= resid[k][i] > 1e-3f ? resid[k][i] : 1e-3f;
				gmax = gk > gmax ? gk : gmax;
			}
		}
	double s = gmax > 0 ? 1.0 / (gmax * 1.01) : 1.0;
	for (int k = 0; k < f->n; k++)
		j.k_gain[k] *= s;
	*scale = s;
	par_for(threads, (f->h + APPLY_ROWS - 1) / APPLY_ROWS, &j, apply_rows);
	f->dark = 0;
	f->flatfield = 1;
}

struct correct_job {
	const struct nl_geom *g;
	double u[3], D, inv_scale;
	float *no, *al;
	const float *mask;
};

static void correct_rows(void *ctx, int band, int worker)
{
	(void)worker;
	struct correct_job *j = ctx;
	const struct nl_geom *g = j->g;
	int y0 = band * APPLY_ROWS, y1 = y0 + APPLY_ROWS > g->h ? g->h : y0 + APPLY_ROWS;
	for (int y = y0; y < y1; y++)
		for (int x = 0; x < g->w; x++) {
			size_t i = (size_t)y * (size_t)g->w + (size_t)x;
			float *n = j->no + 3 * i, *a = j->al + 3 * i;
			for (int q = 0; q < 3; q++)
				a[q] = (float)(a[q] * j->inv_scale);
			if (j->mask && j->mask[i] <= 0.5f)
				continue;
			if (a[0] == 0 && a[1] == 0 && a[2] == 0)
				continue; /* unsolved: stays (0, 0, 1) */
			double X[3], d[3];
			nl_plane_point(g, x, y, X);
			for (int q = 0; q < 3; q++)
				d[q] = (X[q] - g->ref[q]) / j->D;
			double n0[3] = { n[0], n[1], n[2] };
			double den = 1.0 - vec3_dot(d, j->u);
			if (!(fabs(den) > 1e-3))
				continue;
			double t = vec3_dot(d, n0) / den, xv[3];
			for (int q = 0; q < 3; q++)
				xv[q] = n0[q] + j->u[q] * t;
			double len = norm3(xv);
			if (!(len > 1e-9) || !isfinite(len))
				continue;
			for (int q = 0; q < 3; q++) {
				n[q] = (float)(xv[q] / len);
				a[q] = (float)(a[q] * len);
			}
		}
}

/* u = (A^T A)^-1 A^T e, A's rows e_k L_k (e_k the intensities): the per-pixel term's
 * direction in the solve's x (nearlight.h); 0 for a singular set. */
static void correction_u(const struct ps_lights *L, double u[3])
{
	double M[3][3] = { { 0 } }, b[3] = { 0 };
	for (int k = 0; k < L->n; k++) {
		double a[3];
		for (int i = 0; i < 3; i++)
			a[i] = L->intensity[k] * L->dir[k][i];
		for (int i = 0; i < 3; i++) {
			b[i] += L->intensity[k] * a[i];
			for (int q = 0; q < 3; q++)
				M[i][q] += a[i] * a[q];
		}
	}
	double det = M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
		     M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
	u[0] = u[1] = u[2] = 0;
	/* Cramer */
	for (int c = 0; c < 3 && fabs(det) > 1e-12; c++) {
		double T[3][3];
		memcpy(T, M, sizeof T);
		for (int r = 0; r < 3; r++)
			T[r][c] = b[r];
		u[c] = (T[0][0] * (T[1][1] * T[2][2] - T[1][2] * T[2][1]) - T[0][1] * (T[1][0] * T[2][2] - T[1][2] * T[2][0]) +
			T[0][2] * (T[1][0] * T[2][1] - T[1][1] * T[2][0])) / det;
	}
}

void nl_correct(const struct nl_geom *g, const struct ps_lights *L, double D, struct img *normal,
		struct img *albedo, const float *mask, double scale, int threads)
{
	struct correct_job j = { .g = g, .D = D, .inv_scale = scale > 0 ? 1.0 / scale : 1.0, .no = normal->data,
				 .al = albedo->data, .mask = mask };
	correction_u(L, j.u);
	par_for(threads, (g->h + APPLY_ROWS - 1) / APPLY_ROWS, &j, correct_rows);
}
