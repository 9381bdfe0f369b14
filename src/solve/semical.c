/* semical.c: see semical.h. */
#include "solve/semical.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/mat3.h"

#define SC_MAX_CELLS 6000
#define SC_SHADOW 0.15   /* a light under this share of the pixel's mean: shadowed */
#define SC_MIN_GAP 10.0  /* under it the powers are not determined */
#define SC_T_MIN 10.0
#define SC_T_MAX 20000.0

struct sc_cells {
	int n, nl;
	double (*X)[3];
	double *z;   /* [cell][light] */
	double *w;   /* 1 counts, 0 dropped */
	double *r;   /* [cell]: its residual at the last evaluation */
};

struct sc_ctx {
	const struct calib *c;
	const struct nl_geom *g;
	struct sc_cells cl;
	double t[SCAN_MAX_LIGHTS];
};

/* Cells of cs x cs pixels, at most SC_MAX_CELLS spread over the frame, each wholly usable. */
static void cells_make(struct sc_cells *cl, const struct calib *c, const struct nl_geom *g, const struct ps_frames *f,
		       const float *mask)
{
	int nl = f->n, cs = (f->w < f->h ? f->w : f->h) / 192;
	cs = cs < 2 ? 2 : cs;
	int gw = f->w / cs, gh = f->h / cs;
	/* count the usable cells first, then take every step-th */
	uint8_t *ok = sw_xcalloc((size_t)gw * (size_t)gh, 1);
	double *zc = sw_xmalloc((size_t)gw * (size_t)gh * (size_t)nl * sizeof(double));
	int usable = 0;
	for (int cy = 0; cy < gh; cy++)
		for (int cx = 0; cx < gw; cx++) {
			size_t ci = (size_t)cy * (size_t)gw + (size_t)cx;
			double *z = zc + ci * (size_t)nl;
			memset(z, 0, (size_t)nl * sizeof(double));
			int good = 1;
			for (int y = cy * cs; y < (cy + 1) * cs && good; y++)
				for (int x = cx * cs; x < (cx + 1) * cs && good; x++) {
					size_t i = (size_t)y * (size_t)f->w + (size_t)x;
					if ((mask && mask[i] <= 0.5f) ||
					    calib_near_bead(c, x, y)) {
						good = 0;
						break;
					}
					double v[SCAN_MAX_LIGHTS], m = 0;
					for (int k = 0; k < nl && good; k++) {
						good = !ps_sample_sat(f, k, i);
						v[k] = good ? ps_lum(f, k, i) : 0;
						m += v[k] / nl;
					}
					for (int k = 0; k < nl && good; k++) {
						good = v[k] > SC_SHADOW * m && v[k] > 0;
						z[k] += v[k];
					}
				}
			ok[ci] = (uint8_t)good;
			usable += good;
		}
	int step = usable > SC_MAX_CELLS ? (usable + SC_MAX_CELLS - 1) / SC_MAX_CELLS : 1;
	memset(cl, 0, sizeof *cl);
	cl->nl = nl;
	int cap = usable / step + 1;
	cl->X = sw_xmalloc((size_t)cap * sizeof *cl->X);
	cl->z = sw_xmalloc((size_t)cap * (size_t)nl * sizeof(double));
	cl->w = sw_xmalloc((size_t)cap * sizeof(double));
	cl->r = sw_xmalloc((size_t)cap * sizeof(double));
	int seen = 0;
	for (int cy = 0; cy < gh; cy++)
		for (int cx = 0; cx < gw; cx++) {
			size_t ci = (size_t)cy * (size_t)gw + (size_t)cx;
			if (!ok[ci] || seen++ % step || cl->n >= cap)
				continue;
			int m = cl->n++;
			nl_plane_point(g, (cx + 0.5) * cs - 0.5, (cy + 0.5) * cs - 0.5, cl->X[m]);
			for (int k = 0; k < nl; k++)
				cl->z[(size_t)m * (size_t)nl + (size_t)k] = zc[ci * (size_t)nl + (size_t)k] / (cs * cs);
			cl->w[m] = 1;
		}
	free(ok);
	free(zc);
}

static void cells_free(struct sc_cells *cl)
{
	free(cl->X);
	free(cl->z);
	free(cl->w);
	free(cl->r);
}

/* Eigenvalues (ascending) and vectors (columns of V) of the symmetric n x n A (cyclic Jacobi). */
static void eig_sym(int n, double A[SCAN_MAX_LIGHTS][SCAN_MAX_LIGHTS], double ev[SCAN_MAX_LIGHTS],
		    double V[SCAN_MAX_LIGHTS][SCAN_MAX_LIGHTS])
{
	for (int i = 0; i < n; i++)
		for (int j = 0; j < n; j++)
			V[i][j] = i == j;
	for (int sweep = 0; sweep < 60; sweep++) {
		double off = 0, tot = 0;
		for (int i = 0; i < n; i++)
			for (int j = 0; j < n; j++) {
				tot += A[i][j] * A[i][j];
				off += i != j ? A[i][j] * A[i][j] : 0;
			}
		if (!(off > 1e-30 * tot))
			break;
		for (int p = 0; p < n - 1; p++)
			for (int q = p + 1; q < n; q++) {
				if (A[p][q] == 0)
					continue;
				double th = (A[q][q] - A[p][p]) / (2 * A[p][q]);
				double t = (th >= 0 ? 1 : -1) / (fabs(th) + sqrt(th * th + 1));
				double cs = 1 / sqrt(t * t + 1), sn = t * cs;
				for (int k = 0; k < n; k++) {
					double akp = A[k][p], akq = A[k][q];
					A[k][p] = cs * akp - sn * akq;
					A[k][q] = sn * akp + cs * akq;
				}
				for (int k = 0; k < n; k++) {
					double apk = A[p][k], aqk = A[q][k];
					A[p][k] = cs * apk - sn * aqk;
					A[q][k] = sn * apk + cs * aqk;
				}
				for (int k = 0; k < n; k++) {
					double vkp = V[k][p], vkq = V[k][q];
					V[k][p] = cs * vkp - sn * vkq;
					V[k][q] = sn * vkp + cs * vkq;
				}
			}
	}
	int idx[SCAN_MAX_LIGHTS];
	for (int i = 0; i < n; i++)
		idx[i] = i;
	for (int i = 1; i < n; i++)
		for (int j = i; j > 0 && A[idx[j]][idx[j]] < A[idx[j - 1]][idx[j - 1]]; j--) {
			int tmp = idx[j];
			idx[j] = idx[j - 1];
			idx[j - 1] = tmp;
		}
	double W[SCAN_MAX_LIGHTS][SCAN_MAX_LIGHTS];
	for (int i = 0; i < n; i++) {
		ev[i] = A[idx[i]][idx[i]];
		for (int k = 0; k < n; k++)
			W[k][i] = V[k][idx[i]];
	}
	for (int k = 0; k < n; k++)
		memcpy(V[k], W[k], (size_t)n * sizeof W[k][0]);
}

/* The cell at X's light vectors from lamps P (each scaled by s2 / its distance cubed: the
 * inverse square and the direction, relative to the swatch's centre), the inverse of their
 * Gram matrix and |z|^2; 0 when the lights do not determine a normal or z is all 0. */
static int cell_lights(int nl, const double (*P)[3], const double *s2, const double X[3], const double *z,
		       double (*L)[3], double Gi[3][3], double *zz)
{
	double G[3][3] = { { 0 } };
	*zz = 0;
	for (int k = 0; k < nl; k++) {
		double v[3] = { P[k][0] - X[0], P[k][1] - X[1], P[k][2] - X[2] };
		double d2 = vec3_dot(v, v), s = s2[k] / (d2 * sqrt(d2));
		for (int i = 0; i < 3; i++)
			L[k][i] = v[i] * s;
		for (int i = 0; i < 3; i++)
			for (int j = 0; j < 3; j++)
				G[i][j] += L[k][i] * L[k][j];
		*zz += z[k] * z[k];
	}
	return mat3_inverse(G, Gi) && *zz > 0;
}

/* Q at the lamps' places t (along their rays): its two smallest eigenvalues (per cell), the
 * smallest's eigenvector d (sum 1 when it can be signed so), and with residuals each cell's
 * residual under d in cl.r (what robust_cut reads; the searches need only ev0). Returns ev0,
 * or INFINITY when no cell counts. */
static double q_eval(struct sc_ctx *S, const double *t, double *ev1, double *d, int residuals)
{
	const struct calib *c = S->c;
	struct sc_cells *cl = &S->cl;
	int nl = cl->nl;
	double P[SCAN_MAX_LIGHTS][3], s2[SCAN_MAX_LIGHTS];
	for (int k = 0; k < nl; k++) {
		nl_lamp_at(c, k, t[k], P[k]);
		double v[3] = { P[k][0] - S->g->ref[0], P[k][1] - S->g->ref[1], P[k][2] - S->g->ref[2] };
		s2[k] = vec3_dot(v, v);
	}
	double Q[SCAN_MAX_LIGHTS][SCAN_MAX_LIGHTS] = { { 0 } }, W = 0;
	for (int p = 0; p < cl->n; p++) {
		if (!(cl->w[p] > 0))
			continue;
		double L[SCAN_MAX_LIGHTS][3], Gi[3][3], zz;
		const double *z = cl->z + (size_t)p * (size_t)nl;
		if (!cell_lights(nl, P, s2, cl->X[p], z, L, Gi, &zz))
			continue;
		double GL[SCAN_MAX_LIGHTS][3];
		for (int k = 0; k < nl; k++)
			for (int i = 0; i < 3; i++)
				GL[k][i] = Gi[i][0] * L[k][0] + Gi[i][1] * L[k][1] + Gi[i][2] * L[k][2];
		for (int a = 0; a < nl; a++)
			for (int b = a; b < nl; b++) {
				double r = (a == b) - vec3_dot(L[a], GL[b]);
				double q = cl->w[p] * z[a] * z[b] * r / zz;
				Q[a][b] += q;
				if (b != a)
					Q[b][a] += q;
			}
		W += cl->w[p];
	}
	if (!(W > 0))
		return INFINITY;
	double ev[SCAN_MAX_LIGHTS], V[SCAN_MAX_LIGHTS][SCAN_MAX_LIGHTS];
	for (int a = 0; a < nl; a++)
		for (int b = 0; b < nl; b++)
			Q[a][b] /= W;
	eig_sym(nl, Q, ev, V);
	double sum = 0;
	for (int k = 0; k < nl; k++)
		sum += V[k][0];
	for (int k = 0; k < nl; k++)
		d[k] = fabs(sum) > 0 ? V[k][0] / sum : V[k][0];
	if (ev1)
		*ev1 = ev[1];
	/* each cell's residual under d: |(I - P_p) diag(z) d|^2 / |z|^2 */
	for (int p = 0; residuals && p < cl->n; p++) {
		const double *z = cl->z + (size_t)p * (size_t)nl;
		double L[SCAN_MAX_LIGHTS][3], Gi[3][3], y[SCAN_MAX_LIGHTS], zz;
		if (!cell_lights(nl, P, s2, cl->X[p], z, L, Gi, &zz)) {
			cl->r[p] = INFINITY;
			continue;
		}
		for (int k = 0; k < nl; k++)
			y[k] = z[k] * d[k];
		double Ly[3] = { 0, 0, 0 }, b[3];
		for (int k = 0; k < nl; k++)
			for (int i = 0; i < 3; i++)
				Ly[i] += L[k][i] * y[k];
		for (int i = 0; i < 3; i++)
			b[i] = vec3_dot(Gi[i], Ly);
		double r = 0;
		for (int k = 0; k < nl; k++) {
			double e = y[k] - vec3_dot(L[k], b);
			r += e * e;
		}
		cl->r[p] = r / zz;
	}
	return ev[0];
}

static double q_at(struct sc_ctx *S, const double *t)
{
	double d[SCAN_MAX_LIGHTS];
	return q_eval(S, t, NULL, d, 0);
}

/* t for the search: base scaled by exp(x), every lamp (k < 0) or lamp k, kept in range. */
static void scaled(int nl, const double *base, int k, double x, double *t)
{
	for (int q = 0; q < nl; q++) {
		t[q] = (k < 0 || q == k) ? base[q] * exp(x) : base[q];
		t[q] = fmin(SC_T_MAX, fmax(SC_T_MIN, t[q]));
	}
}

/* Golden-section search of ev0 over x in [lo, hi] with t scaled by exp(x) (k < 0: every
 * lamp, else lamp k); t set to the best. */
static void golden(struct sc_ctx *S, double *t, int k, double lo, double hi)
{
	const double gr = 0.6180339887498949;
	int nl = S->cl.nl;
	double base[SCAN_MAX_LIGHTS] = { 0 }, tt[SCAN_MAX_LIGHTS] = { 0 };
	memcpy(base, t, (size_t)nl * sizeof(double));
	double x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo);
	scaled(nl, base, k, x1, tt);
	double f1 = q_at(S, tt);
	scaled(nl, base, k, x2, tt);
	double f2 = q_at(S, tt);
	for (int it = 0; it < 30 && hi - lo > 1e-4; it++) {
		if (f1 < f2) {
			hi = x2;
			x2 = x1;
			f2 = f1;
			x1 = hi - gr * (hi - lo);
			scaled(nl, base, k, x1, tt);
			f1 = q_at(S, tt);
		} else {
			lo = x1;
			x1 = x2;
			f1 = f2;
			x2 = lo + gr * (hi - lo);
			scaled(nl, base, k, x2, tt);
			f2 = q_at(S, tt);
		}
	}
	scaled(nl, base, k, 0.5 * (lo + hi), t);
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* Drops the cells whose residual is over the median plus three deviations; returns how many
 * count. */
static int robust_cut(struct sc_cells *cl)
{
	double *s = sw_xmalloc((size_t)cl->n * sizeof(double));
	int m = 0;
	for (int p = 0; p < cl->n; p++)
		if (cl->w[p] > 0 && isfinite(cl->r[p]))
			s[m++] = cl->r[p];
	int kept = 0;
	if (m > 0) {
		qsort(s, (size_t)m, sizeof(double), cmp_double);
		double med = s[m / 2];
		for (int i = 0; i < m; i++)
			s[i] = fabs(s[i] - med);
		qsort(s, (size_t)m, sizeof(double), cmp_double);
		double cut = med + 3 * 1.4826 * s[m / 2];
		for (int p = 0; p < cl->n; p++) {
			cl->w[p] = cl->w[p] > 0 && cl->r[p] <= cut;
			kept += cl->w[p] > 0;
		}
	}
	free(s);
	return kept;
}

int sc_fit(struct calib *c, const struct nl_geom *g, const struct ps_frames *f, const float *mask,
	   int fit_distances, struct sc_report *rep, char *note, size_t notesz, struct sw_err *err)
{
	int nl = c->n;
	memset(rep, 0, sizeof *rep);
	note[0] = '\0';
	if (!c->point)
		return sw_err_set(err, "semi-calibrated powers: the lamps are not placed as points");
	if (nl < 4) {
		/* three lamps: any powers fit some normals exactly, nothing to tell them apart */
		snprintf(note, notesz, "only %d lamps (it needs 4)", nl);
		return 1;
	}
	if (f->n != nl || f->w != g->w || f->h != g->h)
		return sw_err_set(err, "semi-calibrated powers: %d frames of %dx%d for %d lights of %dx%d", f->n, f->w, f->h,
				  nl, g->w, g->h);
	struct sc_ctx S = { .c = c, .g = g };
	cells_make(&S.cl, c, g, f, mask);
	int rc = 1;
	if (S.cl.n < 50 * nl) {
		snprintf(note, notesz, "too few cells lit by every lamp (%d)", S.cl.n);
		goto out;
	}
	for (int k = 0; k < nl; k++) {
		const struct calib_light *L = &c->lights[k];
		double v[3] = { L->position[0] - L->ray_origin[0], L->position[1] - L->ray_origin[1],
				L->position[2] - L->ray_origin[2] };
		S.t[k] = fmax(SC_T_MIN, vec3_dot(v, L->ray_dir));
	}
	double t0[SCAN_MAX_LIGHTS], d[SCAN_MAX_LIGHTS], ev1 = 0;
	memcpy(t0, S.t, sizeof t0);
	/* the robust pass at the start's places: glints, cast shadows, interreflection out */
	for (int pass = 0; pass < 2; pass++) {
		q_eval(&S, S.t, NULL, d, 1);
		robust_cut(&S.cl);
	}
	if (fit_distances) {
		for (int sweep = 0; sweep < 6; sweep++) {
			double before[SCAN_MAX_LIGHTS], moved = 0;
			memcpy(before, S.t, sizeof before);
			golden(&S, S.t, -1, -0.7, 0.7);
			for (int k = 0; k < nl; k++)
				golden(&S, S.t, k, -0.5, 0.5);
			for (int k = 0; k < nl; k++)
				moved = fmax(moved, fabs(log(S.t[k] / before[k])));
			if (moved < 1e-3)
				break;
		}
	}
	double ev0 = q_eval(&S, S.t, &ev1, d, 0);
	int used = 0;
	for (int p = 0; p < S.cl.n; p++)
		used += S.cl.w[p] > 0;
	rep->cells = used;
	rep->ev0 = ev0;
	rep->gap = ev0 > 0 ? ev1 / ev0 : INFINITY;
	if (!(rep->gap >= SC_MIN_GAP)) {
		snprintf(note, notesz, "the swatch's normals do not tell the powers (eigenvalue gap %.1f)", rep->gap);
		goto out;
	}
	for (int k = 0; k < nl; k++)
		if (!(d[k] > 0)) {
			snprintf(note, notesz, "no set of positive powers explains the swatch (light %d)", k);
			goto out;
		}
	/* sigma along each ray from the curvature of ev0 (a mean over the cells' residuals) */
	double sig[SCAN_MAX_LIGHTS];
	double dof = (double)used * (nl - 3) - (nl - 1) - (fit_distances ? nl : 0);
	double s2 = dof > 0 ? ev0 * used / dof : 0;
	for (int k = 0; k < nl; k++) {
		double tp[SCAN_MAX_LIGHTS], h = 0.02, tk = S.t[k];
		memcpy(tp, S.t, sizeof tp);
		tp[k] = tk * (1 + h);
		double Jp = q_at(&S, tp) * used;
		tp[k] = tk * (1 - h);
		double Jm = q_at(&S, tp) * used;
		double H = (Jp - 2 * ev0 * used + Jm) / (tk * h * tk * h);
		sig[k] = fit_distances ? (H > 0 ? sqrt(2.0 * s2 / H) : INFINITY) : c->lights[k].position_sigma_mm;
	}
	/* d_k = 1 / E_k relative to the centre's falloff: the irradiance at the centre is 1 / d_k */
	double pm = 0, pw[SCAN_MAX_LIGHTS];
	for (int k = 0; k < nl; k++) {
		struct calib_light *L = &c->lights[k];
		double moved = fabs(S.t[k] - t0[k]);
		rep->moved_mm = fmax(rep->moved_mm, moved);
		nl_lamp_at(c, k, S.t[k], L->position);
		double v[3] = { L->position[0] - g->ref[0], L->position[1] - g->ref[1], L->position[2] - g->ref[2] };
		pw[k] = vec3_dot(v, v) / d[k];
		pm += pw[k] / nl;
	}
	for (int k = 0; k < nl; k++) {
		c->lights[k].power = pw[k] / pm;
		c->lights[k].position_sigma_mm = sig[k];
	}
	nl_at_ref(c, g->ref);
	rc = 0;
out:
	cells_free(&S.cl);
	return rc;
}
