/* lobe_fit.c: the reflectance (lobe) fit over the swatch's residuals (lobe_fit.h). */
#include "solve/lobe_fit.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "img/cv.h"
#include "math/par.h"
#include "solve/highlight.h"

static const double V[3] = { 0, 0, 1 };  /* the camera straight over the swatch */

#define GEO(n) (4 * (n) + 3)

/* Light k's direction at pixel (px, py) into l[k], the lobe's factor into s[k] and the view
 * into v: with o->geom the lamps' own directions from the plane's point there, |P_k - X| /
 * o->dist and the direction to the camera; else L's, 1 and straight up. */
static void pixel_geom(const struct lobe_fit_opts *o, const struct ps_lights *L, int px, int py, double l[][3],
		       double *s, double v[3])
{
	if (!o->geom || !o->pos || !(o->dist > 0)) {
		for (int k = 0; k < L->n; k++) {
			memcpy(l[k], L->dir[k], sizeof l[k]);
			s[k] = 1;
		}
		memcpy(v, V, sizeof V);
		return;
	}
	double X[3];
	nl_plane_point(o->geom, px, py, X);
	double xl = sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]);
	for (int i = 0; i < 3; i++)
		v[i] = xl > 0 ? -X[i] / xl : V[i];
	for (int k = 0; k < L->n; k++) {
		double d[3] = { o->pos[k][0] - X[0], o->pos[k][1] - X[1], o->pos[k][2] - X[2] };
		double dl = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
		for (int i = 0; i < 3; i++)
			l[k][i] = dl > 0 ? d[i] / dl : L->dir[k][i];
		s[k] = dl / o->dist;
	}
}

/* pixel_geom into sample s's row of D->geo. */
static void store_geom(float *g, int n, const struct lobe_fit_opts *o, const struct ps_lights *L, int px, int py)
{
	double l[SCAN_MAX_LIGHTS][3], sc[SCAN_MAX_LIGHTS], v[3];
	pixel_geom(o, L, px, py, l, sc, v);
	for (int k = 0; k < n; k++) {
		for (int i = 0; i < 3; i++)
			g[4 * k + i] = (float)l[k][i];
		g[4 * k + 3] = (float)sc[k];
	}
	for (int i = 0; i < 3; i++)
		g[4 * n + i] = (float)v[i];
}

/* The sampled pixels, their fits and residuals. */
struct data {
	int n;
	long np, ns;                   /* pixels, samples (pixel x light) */
	double a[SCAN_MAX_LIGHTS][3];  /* E_k L_k */
	double E[SCAN_MAX_LIGHTS];
	float *nrm;                    /* [np][3] */
	float *Q;                      /* [np][n][n]: light k's prediction from the others'
					* fit, Q[k] . y (the leave-one-out fit) */
	uint64_t *fit;                 /* the pixel's fit's lights */
	uint64_t *inc;                 /* the samples predicted: the fit's lights and the
					* dropped, where the others determine a fit */
	int *blk;                      /* the pixel's block */
	int nb;
	float *r;                      /* [np][n]: leave-one-out residual, block means out */
	float *r0;                     /* [np][n]: the same with them in (what a held-out
					* light's prediction misses) */
	float *y;                      /* [np][n]: the samples */
	float *geo;                    /* [np][GEO(n)]: per light its direction at the pixel and
					* the lobe's factor (pixel_geom), then the view */
	double mean_y;
	double ysum_last;              /* diffuse_pixel's samples' sum */
	long diffuse;                  /* pixels whose residual is against their diffuse */
};

/* A candidate lobe: Ward (ax, ay, direction) or sheen (r). */
struct cand {
	int sheen;
	double ax, ay, deg, r;
	/* its statistics against the residual and the sheen bases */
	double g, G, Gh[8];
	double cap;  /* the largest weight the samples allow (see basis) */
};

#define NSHEEN 4
static const double sheen_r[NSHEEN] = { 0.3, 0.5, 0.7, 1.0 };

/* The k-th smallest of v[0..n) (reorders v). */
static float kth(float *v, long n, long k)
{
	long lo = 0, hi = n - 1;
	while (lo < hi) {
		float p = v[(lo + hi) / 2];
		long i = lo, j = hi;
		while (i <= j) {
			while (v[i] < p)
				i++;
			while (v[j] > p)
				j--;
			if (i <= j) {
				float t = v[i];
				v[i++] = v[j];
				v[j--] = t;
			}
		}
		if (k <= j)
			hi = j;
		else if (k >= i)
			lo = i;
		else
			break;
	}
	return v[k];
}

/* Candidate c's basis over the samples into out[np][n], projected through each pixel's fit
 * and with its block means per light taken out; c->cap the weight at which the lobe alone
 * would be brighter than LOBE_CAP_SHARE of the samples it lights (a lobe cannot be brighter
 * than the light a pixel gives: a broad lobe looks much like Lambert's cosine once a pixel's
 * fit has taken its share, and without this bound its weight runs away). mean: scratch of
 * nb * n * 2 doubles; ratio: of np * n floats. */
static void basis(const struct data *D, struct cand *c, float *out, double *mean, float *ratio, int raw)
{
	long nr = 0;
	const int n = D->n;
	double dc = cos(c->deg * M_PI / 180), ds = sin(c->deg * M_PI / 180);
	memset(mean, 0, sizeof(double) * 2 * (size_t)D->nb * (size_t)n);
	for (long i = 0; i < D->np; i++) {
		double nn[3] = { D->nrm[3 * i], D->nrm[3 * i + 1], D->nrm[3 * i + 2] };
		double b[SCAN_MAX_LIGHTS];
		const float *g = D->geo + (size_t)i * (size_t)GEO(n);
		const double vw[3] = { g[4 * n], g[4 * n + 1], g[4 * n + 2] };
		const float *Q = D->Q + (size_t)i * (size_t)n * (size_t)n;
		for (int k = 0; k < n; k++) {
			b[k] = 0;
			if (!(D->fit[i] >> k & 1) && !(D->inc[i] >> k & 1))
				continue;
			const double lk[3] = { g[4 * k], g[4 * k + 1], g[4 * k + 2] };
			b[k] = D->E[k] * g[4 * k + 3] * (c->sheen ? lobe_sheen(nn, lk, vw, c->r)
							      : lobe_ward(nn, lk, vw, dc, ds, c->ax, c->ay));
			if (b[k] > 1e-6 && D->inc[i] >> k & 1)
				ratio[nr++] = (float)(D->y[(size_t)i * (size_t)n + (size_t)k] / b[k]);
		}
		float *o = out + (size_t)i * (size_t)n;
		double *m = mean + (size_t)D->blk[i] * 2 * (size_t)n;
		for (int k = 0; k < n; k++) {
			if (!(D->inc[i] >> k & 1)) {
				o[k] = 0;
				continue;
			}
			double q = 0;
			for (int j = 0; j < n; j++)
				q += (double)Q[k * n + j] * b[j];
			o[k] = (float)(b[k] - q);
			m[2 * k] += o[k];
			m[2 * k + 1] += 1;
		}
	}
	c->cap = nr ? kth(ratio, nr, (long)(LOBE_CAP_SHARE * (double)nr)) : 0;
	for (long i = 0; i < D->np && !raw; i++) {
		const double *m = mean + (size_t)D->blk[i] * 2 * (size_t)n;
		float *o = out + (size_t)i * (size_t)n;
		for (int k = 0; k < n; k++)
			if (D->inc[i] >> k & 1)
				o[k] -= (float)(m[2 * k] / m[2 * k + 1]);
	}
}

static double dotv(const float *a, const float *b, size_t len)
{
	double s = 0;
	for (size_t i = 0; i < len; i++)
		s += (double)a[i] * b[i];
	return s;
}

struct eval_job {
	const struct data *D;
	struct cand *c;
	float *const *sheen;   /* NSHEEN bases */
	float **scratch;       /* one a worker */
	double **mean;
	float **ratio;
};

static void eval_one(void *ctx, int ci, int worker)
{
	struct eval_job *J = ctx;
	const struct data *D = J->D;
	size_t len = (size_t)D->np * (size_t)D->n;
	struct cand *c = &J->c[ci];
	float *b = J->scratch[worker];
	basis(D, c, b, J->mean[worker], J->ratio[worker], 0);
	c->g = dotv(b, D->r, len);
	c->G = dotv(b, b, len);
	for (int j = 0; j < NSHEEN; j++)
		c->Gh[j] = dotv(b, J->sheen[j], len);
}

/* Least squares of two bases (Gram G, right side g) with weights in [0, hi[i]]: weights w,
 * and the sum of squares taken away (2 g.w - w.G.w). The box's optimum is inside it or on a
 * face; each face is a one-variable problem. */
static double sse_taken(const double G[2][2], const double g[2], const double w[2])
{
	return 2 * (g[0] * w[0] + g[1] * w[1]) - (G[0][0] * w[0] * w[0] + 2 * G[0][1] * w[0] * w[1] + G[1][1] * w[1] * w[1]);
}

static double nnls2(const double G[2][2], const double g[2], const double hi[2], double w[2])
{
	double best = 0;
	w[0] = w[1] = 0;
	double det = G[0][0] * G[1][1] - G[0][1] * G[1][0];
	if (det > 1e-12 * (G[0][0] * G[1][1]) && det > 0) {
		double u[2] = { (G[1][1] * g[0] - G[0][1] * g[1]) / det, (G[0][0] * g[1] - G[1][0] * g[0]) / det };
		if (u[0] >= 0 && u[1] >= 0 && u[0] <= hi[0] && u[1] <= hi[1]) {
			w[0] = u[0];
			w[1] = u[1];
			return sse_taken(G, g, w);
		}
	}
	/* faces: one weight at 0 or its bound, the other free within its box */
	for (int i = 0; i < 2; i++) {
		int o = 1 - i;
		double fixv[2] = { 0, hi[i] };
		for (int f = 0; f < 2; f++) {
			double u[2];
			u[i] = fixv[f];
			u[o] = G[o][o] > 0 ? (g[o] - G[o][i] * u[i]) / G[o][o] : 0;
			u[o] = u[o] < 0 ? 0 : u[o] > hi[o] ? hi[o] : u[o];
			double t = sse_taken(G, g, u);
			if (t > best) {
				best = t;
				w[0] = u[0];
				w[1] = u[1];
			}
		}
	}
	return best;
}

/* The best weights of candidate c with sheen j (-1: none; c NULL: sheen alone); returns the
 * sum of squares taken away. */
static double combo(const struct cand *c, int j, const struct cand *sh, double w[2])
{
	double G[2][2] = { { c ? c->G : 0, c && j >= 0 ? c->Gh[j] : 0 }, { c && j >= 0 ? c->Gh[j] : 0, j >= 0 ? sh[j].G : 0 } };
	double g[2] = { c ? c->g : 0, j >= 0 ? sh[j].g : 0 };
	double hi[2] = { c ? c->cap : 0, j >= 0 ? sh[j].cap : 0 };
	return nnls2(G, g, hi, w);
}

/* The normal the lobe is evaluated at for pixel (px, py): the mean of its eight neighbours'
 * (solved ones) in the normal map, not its own. A pixel's own normal carries its own
 * samples' noise, and a lobe evaluated there correlates with that noise in the residual: a
 * lobe is found in pure noise (a flat card's) and comes out too strong everywhere. Returns 0
 * when no neighbour is solved. */
static int neighbour_normal(const struct img *normal, const struct img *conf, const float *mask, int px,
			    int py, double out[3])
{
	double s[3] = { 0, 0, 0 };
	int m = 0;
	for (int dy = -1; dy <= 1; dy++)
		for (int dx = -1; dx <= 1; dx++) {
			int x = px + dx, y = py + dy;
			if ((!dx && !dy) || x < 0 || y < 0 || x >= normal->w || y >= normal->h)
				continue;
			size_t j = (size_t)y * (size_t)normal->w + (size_t)x;
			if ((mask && !(mask[j] > 0.5f)) || !(((const float *)conf->data)[j] > 0))
				continue;
			const float *nn = img_f32(normal, x, y);
			for (int c = 0; c < 3; c++)
				s[c] += nn[c];
			m++;
		}
	double l = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
	if (!m || !(l > 0))
		return 0;
	for (int c = 0; c < 3; c++)
		out[c] = s[c] / l;
	return 1;
}

/* The albedo's luminance at a pixel, rho: what its diffuse part of light k is E_k rho
 * max(0, l_k . n) with (diffuse_part). */
static double albedo_lum(const float *al)
{
	return 0.2126 * al[0] + 0.7152 * al[1] + 0.0722 * al[2];
}

/* rho max(0, a . n), a = E_k l_k: light k's diffuse part at normal n. */
static double diffuse_part(const double a[3], double rho, const float *nn)
{
	double sh = a[0] * nn[0] + a[1] * nn[1] + a[2] * nn[2];
	return rho * (sh > 0 ? sh : 0);
}

/* Pixel (px, py), whose normal and albedo predict its diffuse part whole (lobe_fit_opts.
 * diffuse), into sample D->np: every usable light's sample less E_k rho (l_k . n), rho the
 * albedo's luminance, the lobe at the pixel's own normal and not projected (Q = 0).
 * Returns 1 when taken (D->ysum_last its samples' sum). */
static int diffuse_pixel(struct data *D, const struct img *normal, const struct img *albedo, int px, int py,
			 uint64_t use, const double *y, int blk, const struct lobe_fit_opts *o, const struct ps_lights *L)
{
	const int n = D->n;
	if (__builtin_popcountll(use) < 3)
		return 0;
	const float *nn = img_f32(normal, px, py), *al = img_f32(albedo, px, py);
	double rho = albedo_lum(al);
	if (!(rho > 0) || !(nn[2] > 0))
		return 0;
	long s = D->np++;
	store_geom(D->geo + (size_t)s * (size_t)GEO(n), n, o, L, px, py);
	memset(D->Q + (size_t)s * (size_t)n * (size_t)n, 0, sizeof(float) * (size_t)n * (size_t)n);
	for (int j = 0; j < 3; j++)
		D->nrm[3 * s + j] = nn[j];
	D->inc[s] = use;
	D->fit[s] = use;
	D->blk[s] = blk;
	D->ysum_last = 0;
	D->diffuse++;
	for (int k = 0; k < n; k++) {
		size_t q = (size_t)s * (size_t)n + (size_t)k;
		D->r[q] = 0;
		D->y[q] = (float)y[k];
		if (!(use >> k & 1))
			continue;
		D->r[q] = (float)(y[k] - diffuse_part(D->a[k], rho, nn));
		D->ysum_last += y[k];
		D->ns++;
	}
	return 1;
}

static int collect(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
		   const struct img *normal, const struct img *conf, const uint8_t *drop, double shadow,
		   int robust, const struct lobe_fit_opts *o, struct data *D)
{
	const int n = f->n;
	size_t npx = (size_t)f->w * (size_t)f->h;
	long elig = 0;
	for (size_t i = 0; i < npx; i++)
		if ((!mask || mask[i] > 0.5f) && ((const float *)conf->data)[i] > 0)
			elig++;
	int stride = 1;
	while (elig / ((long)stride * stride) > LOBE_MAX_PIXELS)
		stride++;
	D->n = n;
	for (int k = 0; k < n; k++) {
		double e = L->intensity[k] > 0 ? L->intensity[k] : 1.0;
		D->E[k] = e;
		for (int i = 0; i < 3; i++) {
			D->a[k][i] = e * L->dir[k][i];
		}
	}
	long cap = elig / ((long)stride * stride) + (long)f->w + (long)f->h + 8;
	D->nrm = sw_xmalloc(sizeof(float) * 3 * (size_t)cap);
	D->Q = sw_xmalloc(sizeof(float) * (size_t)n * (size_t)n * (size_t)cap);
	D->inc = sw_xmalloc(sizeof(uint64_t) * (size_t)cap);
	D->fit = sw_xmalloc(sizeof(uint64_t) * (size_t)cap);
	D->blk = sw_xmalloc(sizeof(int) * (size_t)cap);
	D->r = sw_xmalloc(sizeof(float) * (size_t)n * (size_t)cap);
	D->r0 = sw_xmalloc(sizeof(float) * (size_t)n * (size_t)cap);
	D->y = sw_xmalloc(sizeof(float) * (size_t)n * (size_t)cap);
	D->geo = sw_xmalloc(sizeof(float) * (size_t)GEO(n) * (size_t)cap);
	int bs = hl_block_size(f->w, f->h), bw = (f->w + bs - 1) / bs, bh = (f->h + bs - 1) / bs;
	D->nb = bw * bh;
	double ysum = 0;
	for (int py = 0; py < f->h; py += stride)
		for (int px = 0; px < f->w; px += stride) {
			size_t i = (size_t)py * (size_t)f->w + (size_t)px;
			if ((mask && !(mask[i] > 0.5f)) || !(((const float *)conf->data)[i] > 0) || D->np >= cap)
				continue;
			double y[SCAN_MAX_LIGHTS], P[3][SCAN_MAX_LIGHTS];
			uint64_t use = robust ? hl_usable_robust(f, i, shadow, 2, y, NULL) : hl_usable(f, i, shadow, y);
			if (o->diffuse && o->diffuse[i] && o->albedo) {
				if (D->np < cap && diffuse_pixel(D, normal, o->albedo, px, py, use, y, (py / bs) * bw + px / bs, o, L))
					ysum += D->ysum_last;
				continue;
			}
			uint64_t dr = drop ? drop[i] : 0;
			uint64_t fitset = use & ~dr;
			if (__builtin_popcountll(fitset) < 3 || !hl_pinv(D->a, n, fitset, P))
				continue;
			double x[3] = { 0, 0, 0 };
			for (int k = 0; k < n; k++)
				for (int j = 0; j < 3; j++)
					x[j] += P[j][k] * y[k];
			double al = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]), nb[3];
			if (!(al > 1e-12) || !neighbour_normal(normal, conf, mask, px, py, nb))
				continue;
			/* each sample's prediction from the fit of the pixel's other lights */
			long s = D->np;
			float *Q = D->Q + (size_t)s * (size_t)n * (size_t)n;
			uint64_t inc = 0;
			for (int k = 0; k < n; k++) {
				double Po[3][SCAN_MAX_LIGHTS];
				uint64_t others = fitset & ~(1ull << k);
				int ok = use >> k & 1 && __builtin_popcountll(others) >= 4 && hl_pinv(D->a, n, others, Po);
				for (int j = 0; j < n; j++)
					Q[k * n + j] = ok ? (float)(D->a[k][0] * Po[0][j] + D->a[k][1] * Po[1][j] + D->a[k][2] * Po[2][j]) : 0.0f;
				if (ok)
					inc |= 1ull << k;
			}
			if (!inc)
				continue;
			D->np++;
			store_geom(D->geo + (size_t)s * (size_t)GEO(n), n, o, L, px, py);
			for (int j = 0; j < 3; j++)
				D->nrm[3 * s + j] = (float)nb[j];
			D->inc[s] = inc;
			D->fit[s] = fitset;
			D->blk[s] = (py / bs) * bw + px / bs;
			for (int k = 0; k < n; k++) {
				float *r = D->r + (size_t)s * (size_t)n + (size_t)k;
				*r = 0;
				D->y[(size_t)s * (size_t)n + (size_t)k] = (float)y[k];
				if (!(inc >> k & 1))
					continue;
				double q = 0;
				for (int j = 0; j < n; j++)
					q += (double)Q[k * n + j] * y[j];
				*r = (float)(y[k] - q);
				ysum += y[k];
				D->ns++;
			}
		}
	D->mean_y = D->ns ? ysum / (double)D->ns : 0;
	memcpy(D->r0, D->r, sizeof(float) * (size_t)n * (size_t)D->np);
	/* the residual's block means out */
	double *m = sw_xcalloc(2 * (size_t)D->nb * (size_t)n, sizeof *m);
	for (long s = 0; s < D->np; s++)
		for (int k = 0; k < n; k++)
			if (D->inc[s] >> k & 1) {
				m[((size_t)D->blk[s] * (size_t)n + (size_t)k) * 2] += D->r[(size_t)s * (size_t)n + (size_t)k];
				m[((size_t)D->blk[s] * (size_t)n + (size_t)k) * 2 + 1] += 1;
			}
	for (long s = 0; s < D->np; s++)
		for (int k = 0; k < n; k++)
			if (D->inc[s] >> k & 1) {
				const double *mm = m + ((size_t)D->blk[s] * (size_t)n + (size_t)k) * 2;
				D->r[(size_t)s * (size_t)n + (size_t)k] -= (float)(mm[0] / mm[1]);
			}
	free(m);
	return 0;
}

/* The RMS angle (degrees) between the sampled normals and their block's mean normal: how
 * far the surface's facets tilt, which is what samples a lobe across pixels. */
static double tilt_spread(const struct data *D)
{
	double *m = sw_xcalloc(3 * (size_t)D->nb, sizeof *m);
	for (long i = 0; i < D->np; i++)
		for (int c = 0; c < 3; c++)
			m[3 * (size_t)D->blk[i] + (size_t)c] += D->nrm[3 * i + c];
	double ss = 0;
	for (long i = 0; i < D->np; i++) {
		const double *b = m + 3 * (size_t)D->blk[i];
		double l = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
		double d = l > 0 ? (b[0] * D->nrm[3 * i] + b[1] * D->nrm[3 * i + 1] + b[2] * D->nrm[3 * i + 2]) / l : 1;
		double a = acos(d > 1 ? 1 : d < -1 ? -1 : d);
		ss += a * a;
	}
	free(m);
	return D->np ? sqrt(ss / (double)D->np) * 180 / M_PI : 0;
}

static void data_free(struct data *D)
{
	free(D->nrm);
	free(D->Q);
	free(D->inc);
	free(D->fit);
	free(D->blk);
	free(D->r);
	free(D->r0);
	free(D->y);
	free(D->geo);
}

/* Evaluates cands [0, nc) against the residual and the sheen bases. */
static void eval_all(const struct data *D, struct cand *c, int nc, float *const *sheen, int threads)
{
	int nt = par_threads(threads);
	struct eval_job J = { D, c, sheen, sw_xcalloc((size_t)nt, sizeof(float *)), sw_xcalloc((size_t)nt, sizeof(double *)),
			      sw_xcalloc((size_t)nt, sizeof(float *)) };
	for (int t = 0; t < nt; t++) {
		J.scratch[t] = sw_xmalloc(sizeof(float) * (size_t)D->np * (size_t)D->n);
		J.mean[t] = sw_xmalloc(sizeof(double) * 2 * (size_t)D->nb * (size_t)D->n);
		J.ratio[t] = sw_xmalloc(sizeof(float) * (size_t)D->np * (size_t)D->n);
	}
	par_for(nt, nc, &J, eval_one);
	for (int t = 0; t < nt; t++) {
		free(J.scratch[t]);
		free(J.mean[t]);
		free(J.ratio[t]);
	}
	free(J.scratch);
	free(J.mean);
	free(J.ratio);
}

/* Ward (ax, ay) from a mean roughness and an along / across ratio. */
static void ward_cand(struct cand *c, double alpha, double ratio, double deg)
{
	memset(c, 0, sizeof *c);
	c->ax = alpha * sqrt(ratio);
	c->ay = alpha / sqrt(ratio);
	c->deg = fmod(deg + 180.0, 180.0);
}

/* The best (candidate, sheen) pair over cands; iso 1: only ratio 1, 2: only anisotropic ones.
 * Returns the SSE removed. */
static double best_pair(const struct cand *c, int nc, const struct cand *sh, int want_spec, int want_sheen, int iso,
			int *bc, int *bj, double w[2])
{
	double best = -1;
	*bc = -1;
	*bj = -1;
	w[0] = w[1] = 0;
	for (int i = want_spec ? 0 : -1; i < (want_spec ? nc : 0); i++) {
		if (i >= 0 && ((iso == 1 && fabs(c[i].ax - c[i].ay) > 1e-9) || (iso == 2 && !(fabs(c[i].ax - c[i].ay) > 1e-9))))
			continue;
		for (int j = want_sheen ? 0 : -1; j < (want_sheen ? NSHEEN : 0); j++) {
			double ww[2];
			double g = combo(i >= 0 ? &c[i] : NULL, j, sh, ww);
			if (g > best) {
				best = g;
				*bc = i;
				*bj = j;
				w[0] = ww[0];
				w[1] = ww[1];
			}
		}
	}
	return best < 0 ? 0 : best;
}

/* The lobe (Ward cs with weight ws and / or sheen ch with wh; NULL: none) against the
 * leave-one-out residual with its block means in, per light: returns the largest, over the
 * weights scaled by 1/LOBE_SCALES .. 1, of the smallest of the lights' 1 - SSE / Lambert's
 * SSE (0 when no scale helps every light), the scale into *scale (0 then). */
static double held_out(const struct data *D, const struct cand *cs, double ws, const struct cand *ch, double wh,
		       double *scale)
{
	size_t len = (size_t)D->np * (size_t)D->n;
	float *bs = sw_xcalloc(len, sizeof(float)), *bh = sw_xcalloc(len, sizeof(float));
	float *ratio = sw_xmalloc(sizeof(float) * len);
	double *mean = sw_xmalloc(sizeof(double) * 2 * (size_t)D->nb * (size_t)D->n);
	struct cand t;
	if (cs && ws > 0) {
		t = *cs;
		basis(D, &t, bs, mean, ratio, 1);
	}
	if (ch && wh > 0) {
		t = *ch;
		basis(D, &t, bh, mean, ratio, 1);
	}
	double e0[SCAN_MAX_LIGHTS] = { 0 }, best = 0;
	*scale = 0;
	for (size_t q = 0; q < len; q++)
		e0[q % (size_t)D->n] += (double)D->r0[q] * D->r0[q];
	for (int k = 1; k <= LOBE_SCALES; k++) {
		double sc = (double)k / LOBE_SCALES, e[SCAN_MAX_LIGHTS] = { 0 }, worst = INFINITY;
		for (size_t q = 0; q < len; q++) {
			double d = D->r0[q] - sc * ((cs ? ws : 0) * bs[q] + (ch ? wh : 0) * bh[q]);
			e[q % (size_t)D->n] += d * d;
		}
		for (int j = 0; j < D->n; j++)
			if (e0[j] > 0)
				worst = fmin(worst, 1 - e[j] / e0[j]);
		if (worst > best) {
			best = worst;
			*scale = sc;
		}
	}
	free(bs);
	free(bh);
	free(ratio);
	free(mean);
	return best;
}

int lobe_fit(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
	     const struct img *normal, const struct img *conf, const uint8_t *drop, const struct lobe_fit_opts *o, struct lobe *out,
	     struct lobe_fit_report *rep, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	memset(rep, 0, sizeof *rep);
	if (L->n != f->n)
		return sw_err_set(err, "lobe fit: %d light directions for %d light frames", L->n, f->n);
	if (!conf->data || conf->w != f->w || conf->h != f->h || conf->c != 1 || conf->type != IMG_F32 ||
	    !normal->data || normal->w != f->w || normal->h != f->h || normal->c != 3 || normal->type != IMG_F32)
		return sw_err_set(err, "lobe fit: the normal and confidence maps are not %dx%d float maps", f->w, f->h);
	double min_gain = o->min_gain > 0 ? o->min_gain : LOBE_MIN_GAIN;
	struct data D;
	memset(&D, 0, sizeof D);
	if (o->diffuse && (!o->albedo || !o->albedo->data || o->albedo->w != f->w || o->albedo->h != f->h ||
			   o->albedo->c != 3 || o->albedo->type != IMG_F32))
		return sw_err_set(err, "lobe fit: the diffuse pixels' albedo is not a %dx%d RGB float map", f->w, f->h);
	collect(f, L, mask, normal, conf, drop, o->shadow, o->highlights, o, &D);
	rep->pixels = D.np;
	rep->samples = D.ns;
	size_t len = (size_t)D.np * (size_t)D.n;
	double sse0 = dotv(D.r, D.r, len);
	if (D.np < 100 || !(sse0 > 0) || !(D.mean_y > 0)) {
		snprintf(rep->why, sizeof rep->why, "too few solved pixels (%ld) to measure a lobe: specular 0", D.np);
		data_free(&D);
		return 0;
	}
	rep->rms_before = rep->rms_after = sqrt(sse0 / (double)D.ns) / D.mean_y;
	rep->tilt_deg = tilt_spread(&D);
	if (rep->tilt_deg < LOBE_MIN_TILT_DEG) {
		snprintf(rep->why, sizeof rep->why, "the surface is flat (normals %.2f deg RMS about their local mean, under "
			 "%.1f): its pixels see the lobe at the same few angles, so the data cannot tell one; specular 0",
			 rep->tilt_deg, LOBE_MIN_TILT_DEG);
		data_free(&D);
		return 0;
	}
	/* the sheen bases, kept */
	struct cand sh[NSHEEN];
	float *shb[NSHEEN];
	double *mean = sw_xmalloc(sizeof(double) * 2 * (size_t)D.nb * (size_t)D.n);
	float *ratio = sw_xmalloc(sizeof(float) * len);
	for (int j = 0; j < NSHEEN; j++) {
		memset(&sh[j], 0, sizeof sh[j]);
		sh[j].sheen = 1;
		sh[j].r = sheen_r[j];
		shb[j] = sw_xmalloc(sizeof(float) * len);
		basis(&D, &sh[j], shb[j], mean, ratio, 0);
	}
	free(mean);
	free(ratio);
	for (int j = 0; j < NSHEEN; j++) {
		sh[j].g = dotv(shb[j], D.r, len);
		sh[j].G = dotv(shb[j], shb[j], len);
	}
	/* the Ward grid: mean roughness, along / across ratio, direction */
	static const double alpha[] = { 0.04, 0.07, 0.1, 0.15, 0.22, 0.32, 0.45 };
	static const double ratios[] = { 2, 4, 8 };
	const int na = (int)(sizeof alpha / sizeof alpha[0]), nr = (int)(sizeof ratios / sizeof ratios[0]), nd = 12;
	int nc = na * (1 + nr * nd);
	struct cand *c = sw_xcalloc((size_t)nc + 128, sizeof *c);
	int m = 0;
	for (int a = 0; a < na; a++) {
		ward_cand(&c[m++], alpha[a], 1, 0);
		for (int r = 0; r < nr; r++)
			for (int d = 0; d < nd; d++)
				ward_cand(&c[m++], alpha[a], ratios[r], d * 180.0 / nd);
	}
	eval_all(&D, c, m, shb, o->threads);
	int bc, bj;
	double w[2];
	best_pair(c, m, sh, 1, 1, 0, &bc, &bj, w);
	/* refine around the best Ward lobe; where most pixels' residual is against the colour's
	 * diffuse (the specular part whole), around the best isotropic and the best anisotropic
	 * one, so that the anisotropy's gain compares refined with refined (satin-silk's sharp
	 * anisotropic lobe between the grid's points lost to a refined isotropic one). Not on
	 * the least squares' residual, where the fits have taken much of a lobe: refining both
	 * there found anisotropic lobes that predict a held-out light worse (plain-plaid's check
	 * 34.65 -> 32.12 dB, two-beads' 33.70 -> 32.94) */
	int seeds[2] = { bc, -1 };
	if (D.diffuse * 2 > D.np) {
		best_pair(c, m, sh, 1, 1, 1, &seeds[0], &bj, w);
		best_pair(c, m, sh, 1, 1, 2, &seeds[1], &bj, w);
	}
	for (int si = 0; si < 2; si++) {
		if (seeds[si] < 0)
			continue;
		struct cand b0 = c[seeds[si]];
		double a0 = sqrt(b0.ax * b0.ay), q0 = b0.ax / b0.ay;
		int m0 = m;
		for (int ia = -1; ia <= 1; ia++)
			for (int iq = -1; iq <= 1; iq++)
				for (int id = -3; id <= 3; id++) {
					if (m - m0 >= 63)
						break;
					double q = q0 > 1.0001 ? q0 * pow(1.41, iq) : (iq == 0 ? 1 : -1);
					if (q < 1 || (q0 <= 1.0001 && id))
						continue;
					ward_cand(&c[m++], a0 * pow(1.25, ia), q < 1 ? 1 : q, b0.deg + id * 3.75);
				}
		eval_all(&D, c + m0, m - m0, shb, o->threads);
	}
	double full = best_pair(c, m, sh, 1, 1, 0, &bc, &bj, w);
	int ic, ij, sc, sj, hc, hj;
	double wi[2], ws[2], wh[2];
	double iso = best_pair(c, m, sh, 1, 1, 1, &ic, &ij, wi);
	double spec_only = best_pair(c, m, sh, 1, 0, 0, &sc, &sj, ws);
	double sheen_only = best_pair(c, m, sh, 0, 1, 0, &hc, &hj, wh);
	rep->gain = full / sse0;
	rep->gain_aniso = (full - iso) / sse0;
	rep->gain_spec = (full - sheen_only) / sse0;
	rep->gain_sheen = (full - spec_only) / sse0;
	/* what the data can tell: the whole lobe must take min_gain of the residual away; each
	 * part half of that, anisotropy LOBE_ANISO_GAIN over the isotropic lobe */
	int use_spec = rep->gain >= min_gain && rep->gain_spec >= min_gain / 2 && w[0] > 0;
	int use_sheen = rep->gain >= min_gain && rep->gain_sheen >= min_gain / 2 && w[1] > 0;
	int use_aniso = use_spec && rep->gain_aniso >= LOBE_ANISO_GAIN;
	double taken = 0;
	const struct cand *pick = NULL;
	int pj = -1;
	if (use_spec || use_sheen) {
		double ww[2];
		double best = -1;
		for (int i = use_spec ? 0 : -1; i < (use_spec ? m : 0); i++) {
			if (i >= 0 && !use_aniso && fabs(c[i].ax - c[i].ay) > 1e-9)
				continue;
			for (int j = use_sheen ? 0 : -1; j < (use_sheen ? NSHEEN : 0); j++) {
				double g = combo(i >= 0 ? &c[i] : NULL, j, sh, ww);
				if (g > best) {
					best = g;
					pick = i >= 0 ? &c[i] : NULL;
					pj = j;
					w[0] = ww[0];
					w[1] = ww[1];
				}
			}
		}
		taken = best;
	}
	/* what the check measures: the lobe must predict the samples the pixels' fits did not
	 * see (the leave-one-out residual, block means in) better than without it, for every
	 * light; of the lobe chosen and the best specular or sheen alone, the one that does
	 * best for its worst light, its weights scaled down as far as that helps */
	rep->scale = 0;
	rep->loo_gain = 0;
	int fitted = pick || pj >= 0;
	if (fitted) {
		/* both at once only with LOBE_BOTH: with five lights a broad specular lobe and a
		 * sheen trade off (weights 0.18 and 1.7 on plain-plaid) in a way the pixels'
		 * own held-out samples do not catch and a held-out light does */
		int both = pick && pj >= 0 && !LOBE_BOTH;
		const struct cand *os[3] = { both ? NULL : pick, sc >= 0 && use_spec ? &c[sc] : NULL, NULL };
		const struct cand *oh[3] = { both || pj < 0 ? NULL : &sh[pj], NULL, hj >= 0 && use_sheen ? &sh[hj] : NULL };
		double ow[3][2] = { { w[0], w[1] }, { ws[0], 0 }, { 0, wh[1] } };
		int bo = -1;
		double bscale = 0, bgain = 0;
		for (int q = 0; q < 3; q++) {
			if (!os[q] && !oh[q])
				continue;
			double sc_q, g = held_out(&D, os[q], ow[q][0], oh[q], ow[q][1], &sc_q);
			if (g > bgain) {
				bgain = g;
				bscale = sc_q;
				bo = q;
			}
		}
		pick = bo >= 0 ? os[bo] : NULL;
		pj = bo >= 0 && oh[bo] ? (int)(oh[bo] - sh) : -1;
		w[0] = bo >= 0 ? ow[bo][0] * bscale : 0;
		w[1] = bo >= 0 ? ow[bo][1] * bscale : 0;
		rep->scale = bscale;
		rep->loo_gain = bgain;
		if (bo < 0)
			pj = -1;
	}
	if (pick && w[0] > 0) {
		out->found = 1;
		out->specular = w[0];
		out->along = pick->ax;
		out->across = pick->ay;
		out->dir_deg = pick->ax > pick->ay + 1e-9 ? pick->deg : 0;
	}
	if (pj >= 0 && w[1] > 0) {
		out->found = 1;
		out->sheen = w[1];
		out->sheen_roughness = sh[pj].r;
	}
	if (out->found) {
		rep->rms_after = sqrt(fmax(sse0 - taken, 0) / (double)D.ns) / D.mean_y;
		snprintf(rep->why, sizeof rep->why, "%s%s%s: the lobe takes %.1f%% of the residual away (specular %.1f%%, "
			 "sheen %.1f%%, anisotropy %.1f%%)", out->specular > 0 ? "specular" : "",
			 out->specular > 0 && out->sheen > 0 ? " and " : "", out->sheen > 0 ? "sheen" : "",
			 100 * taken / sse0, 100 * rep->gain_spec, 100 * rep->gain_sheen, 100 * rep->gain_aniso);
	} else if (fitted) {
		snprintf(rep->why, sizeof rep->why, "the lobe that fits (%.1f%% of the residual) predicts no sample its "
			 "pixel's fit did not see better than Lambert: specular stays 0", 100 * taken / sse0);
	} else {
		snprintf(rep->why, sizeof rep->why, "no highlight seen: the best lobe takes %.1f%% of the residual away, "
			 "under the %.1f%% it must; specular stays 0", 100 * rep->gain, 100 * min_gain);
	}
	for (int j = 0; j < NSHEEN; j++)
		free(shb[j]);
	free(c);
	data_free(&D);
	return 0;
}

json_t *lobe_report_json(const struct lobe *l, const struct lobe_fit_report *rep)
{
	int aniso = l->found && l->specular > 0 && l->along > l->across + 1e-9;
	json_t *j = json_object();
	json_object_set_new(j, "found", json_boolean(l->found));
	json_object_set_new(j, "note", json_string(rep->why));
	json_object_set_new(j, "model", json_string("ward+charlie"));
	json_object_set_new(j, "specular", json_real(l->specular));
	json_object_set_new(j, "roughness_along", json_real(l->specular > 0 ? l->along : 0));
	json_object_set_new(j, "roughness_across", json_real(l->specular > 0 ? l->across : 0));
	json_object_set_new(j, "anisotropy_ratio", json_real(l->specular > 0 ? l->along / l->across : 1));
	json_object_set_new(j, "anisotropy_deg", aniso ? json_real(l->dir_deg) : json_null());
	json_object_set_new(j, "sheen", json_real(l->sheen));
	json_object_set_new(j, "sheen_roughness", json_real(l->sheen > 0 ? l->sheen_roughness : 0));
	json_object_set_new(j, "residual_rms_before", json_real(rep->rms_before));
	json_object_set_new(j, "residual_rms_after", json_real(rep->rms_after));
	json_object_set_new(j, "gain", json_real(rep->gain));
	json_object_set_new(j, "gain_specular", json_real(rep->gain_spec));
	json_object_set_new(j, "gain_sheen", json_real(rep->gain_sheen));
	json_object_set_new(j, "gain_anisotropy", json_real(rep->gain_aniso));
	json_object_set_new(j, "tilt_deg", json_real(rep->tilt_deg));
	json_object_set_new(j, "scale", json_real(rep->scale));
	json_object_set_new(j, "loo_gain", json_real(rep->loo_gain));
	json_object_set_new(j, "pixels", json_integer(rep->pixels));
	json_object_set_new(j, "samples", json_integer(rep->samples));
	return j;
}

json_t *lobe_shading_json(const struct lobe *l)
{
	json_t *j = json_object();
	json_object_set_new(j, "model", json_string("ward"));
	json_object_set_new(j, "specular", json_real(l->specular));
	json_object_set_new(j, "ward_along", json_real(l->along > 0 ? l->along : 0.1));
	json_object_set_new(j, "ward_across", json_real(l->across > 0 ? l->across : 0.1));
	json_object_set_new(j, "aniso_deg", json_real(l->dir_deg));
	json_object_set_new(j, "sheen", json_real(l->sheen));
	json_object_set_new(j, "sheen_roughness", json_real(l->sheen_roughness > 0 ? l->sheen_roughness : 0.5));
	return j;
}

struct resolve_job {
	const struct ps_frames *f;
	const struct ps_lights *L;
	const float *mask, *conf;
	const struct lobe *lobe;
	const uint8_t *drop, *diffuse;
	double shadow;
	int robust;
	float *normal, *albedo;
	const float *lnormal;
	long changed[64];
};

static void resolve_rows(void *ctx, int row, int worker)
{
	struct resolve_job *J = ctx;
	const struct ps_frames *f = J->f;
	const int n = f->n;
	double a[SCAN_MAX_LIGHTS][3];
	for (int k = 0; k < n; k++) {
		double e = J->L->intensity[k] > 0 ? J->L->intensity[k] : 1.0;
		for (int i = 0; i < 3; i++)
			a[k][i] = e * J->L->dir[k][i];
	}
	for (int px = 0; px < f->w; px++) {
		size_t i = (size_t)row * (size_t)f->w + (size_t)px;
		if ((J->mask && !(J->mask[i] > 0.5f)) || !(J->conf[i] > 0) || (J->diffuse && J->diffuse[i]))
			continue;
		double y[SCAN_MAX_LIGHTS], P[3][SCAN_MAX_LIGHTS];
		uint64_t use = J->robust ? hl_usable_robust(f, i, J->shadow, 2, y, NULL) : hl_usable(f, i, J->shadow, y);
		use &= ~(uint64_t)(J->drop ? J->drop[i] : 0);
		if (__builtin_popcountll(use) < 3 || !hl_pinv(a, n, use, P))
			continue;
		/* the lobe at the normal it was fitted at, its share out of the samples */
		const double n0[3] = { J->lnormal[3 * i], J->lnormal[3 * i + 1], J->lnormal[3 * i + 2] };
		double sp[SCAN_MAX_LIGHTS], x[3] = { 0, 0, 0 }, nn[3];
		for (int k = 0; k < n; k++) {
			sp[k] = 0;
			if (!(use >> k & 1))
				continue;
			double e = J->L->intensity[k] > 0 ? J->L->intensity[k] : 1.0;
			sp[k] = e * lobe_eval(J->lobe, n0, J->L->dir[k], V);
			for (int j = 0; j < 3; j++)
				x[j] += P[j][k] * (y[k] - sp[k]);
		}
		double xl = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
		if (!(xl > 1e-12) || !(x[2] > 0))
			continue;
		for (int j = 0; j < 3; j++)
			nn[j] = x[j] / xl;
		/* each channel's albedo against the new shading, the lobe out */
		double ss = 0, sc[3] = { 0, 0, 0 };
		for (int k = 0; k < n; k++) {
			if (!(use >> k & 1))
				continue;
			double s = a[k][0] * nn[0] + a[k][1] * nn[1] + a[k][2] * nn[2];
			if (!(s > 0))
				continue;
			ss += s * s;
			for (int c = 0; c < 3; c++)
				sc[c] += s * (ps_sample(f, k, c, i) - sp[k]);
		}
		if (!(ss > 1e-20))
			continue;
		for (int c = 0; c < 3; c++) {
			J->normal[3 * i + (size_t)c] = (float)nn[c];
			J->albedo[3 * i + (size_t)c] = (float)fmax(sc[c] / ss, 0.0);
		}
		J->changed[worker]++;
	}
}

int lobe_normals(const struct img *normal, const struct img *conf, const float *mask, const uint8_t *diffuse,
		 struct img *out, struct sw_err *err)
{
	if (!normal->data || normal->c != 3 || normal->type != IMG_F32 || !conf->data || conf->w != normal->w ||
	    conf->h != normal->h || conf->c != 1 || conf->type != IMG_F32)
		return sw_err_set(err, "lobe normals: the normal and confidence maps are not float maps of one size");
	if (img_alloc(out, normal->w, normal->h, 3, IMG_F32, err))
		return -1;
	for (int y = 0; y < normal->h; y++)
		for (int x = 0; x < normal->w; x++) {
			double nb[3];
			float *o = img_f32(out, x, y);
			const float *nn = img_f32(normal, x, y);
			int ok = !(diffuse && diffuse[(size_t)y * (size_t)normal->w + (size_t)x]) &&
				 neighbour_normal(normal, conf, mask, x, y, nb);
			for (int c = 0; c < 3; c++)
				o[c] = ok ? (float)nb[c] : nn[c];
		}
	return 0;
}

long lobe_resolve(const struct ps_frames *f, const struct ps_lights *L, const float *mask, const struct lobe *lobe,
		  const uint8_t *drop, const struct lobe_fit_opts *o, const struct img *lobe_normal, struct img *normal,
		  struct img *albedo, const struct img *conf)
{
	if (!lobe->found || L->n != f->n || !normal->data || !albedo->data || !conf->data || normal->w != f->w ||
	    normal->h != f->h || albedo->w != f->w || albedo->h != f->h || normal->c != 3 || albedo->c != 3 ||
	    !lobe_normal->data || lobe_normal->w != f->w || lobe_normal->h != f->h || lobe_normal->c != 3)
		return 0;
	struct resolve_job J = { f, L, mask, conf->data, lobe, drop, o->diffuse, o->shadow, o->highlights, normal->data,
				 albedo->data, lobe_normal->data, { 0 } };
	par_for(o->threads, f->h, &J, resolve_rows);
	long s = 0;
	for (int t = 0; t < 64; t++)
		s += J.changed[t];
	return s;
}

/* ---- the specular weight map ---- */

struct map_job {
	const struct ps_frames *f;
	const struct ps_lights *L;
	const float *mask, *conf;
	const struct img *normal;
	const struct img *cimg;
	const uint8_t *drop;
	const struct lobe_fit_opts *o;
	double a[SCAN_MAX_LIGHTS][3], E[SCAN_MAX_LIGHTS];
	double dc, ds, ax, ay;
	float *nd;          /* [w h][2]: sum of residual x lobe, sum of lobe squared */
	uint8_t *in;        /* solved pixels inside the mask */
};

/* Pixel (px, py)'s residual against its lobe of unit specular weight, as lobe_fit sees it:
 * nd[0] = sum r_k b_k, nd[1] = sum b_k^2. Returns 0 when the pixel gives nothing. */
static int map_pixel(const struct map_job *J, int px, int py, float nd[2])
{
	const struct ps_frames *f = J->f;
	const int n = f->n;
	size_t i = (size_t)py * (size_t)f->w + (size_t)px;
	double y[SCAN_MAX_LIGHTS], b[SCAN_MAX_LIGHTS], N = 0, D = 0, gl[SCAN_MAX_LIGHTS][3], gs[SCAN_MAX_LIGHTS], gv[3];
	pixel_geom(J->o, J->L, px, py, gl, gs, gv);
	uint64_t use = J->o->highlights ? hl_usable_robust(f, i, J->o->shadow, 2, y, NULL) : hl_usable(f, i, J->o->shadow, y);
	if (J->o->diffuse && J->o->diffuse[i] && J->o->albedo) {
		const float *nn = img_f32(J->normal, px, py), *al = img_f32(J->o->albedo, px, py);
		double rho = albedo_lum(al), nv[3] = { nn[0], nn[1], nn[2] };
		if (__builtin_popcountll(use) < 3 || !(rho > 0) || !(nn[2] > 0))
			return 0;
		for (int k = 0; k < n; k++) {
			if (!(use >> k & 1))
				continue;
			double bk = J->E[k] * gs[k] * lobe_ward(nv, gl[k], gv, J->dc, J->ds, J->ax, J->ay);
			N += (y[k] - diffuse_part(J->a[k], rho, nn)) * bk;
			D += bk * bk;
		}
	} else {
		double P[3][SCAN_MAX_LIGHTS], nb[3];
		uint64_t fitset = use & ~(uint64_t)(J->drop ? J->drop[i] : 0);
		if (__builtin_popcountll(fitset) < 3 || !hl_pinv((const double (*)[3])J->a, n, fitset, P) ||
		    !neighbour_normal(J->normal, J->cimg, J->mask, px, py, nb))
			return 0;
		for (int k = 0; k < n; k++)
			b[k] = (fitset | use) >> k & 1 ? J->E[k] * gs[k] * lobe_ward(nb, gl[k], gv, J->dc, J->ds, J->ax, J->ay) : 0;
		for (int k = 0; k < n; k++) {
			double Po[3][SCAN_MAX_LIGHTS];
			uint64_t others = fitset & ~(1ull << k);
			if (!(use >> k & 1) || __builtin_popcountll(others) < 4 ||
			    !hl_pinv((const double (*)[3])J->a, n, others, Po))
				continue;
			double qy = 0, qb = 0;
			for (int j = 0; j < n; j++) {
				double q = J->a[k][0] * Po[0][j] + J->a[k][1] * Po[1][j] + J->a[k][2] * Po[2][j];
				qy += q * y[j];
				qb += q * b[j];
			}
			N += (y[k] - qy) * (b[k] - qb);
			D += (b[k] - qb) * (b[k] - qb);
		}
	}
	nd[0] = (float)N;
	nd[1] = (float)D;
	return D > 0;
}

static void map_rows(void *ctx, int row, int worker)
{
	(void)worker;
	struct map_job *J = ctx;
	for (int px = 0; px < J->f->w; px++) {
		size_t i = (size_t)row * (size_t)J->f->w + (size_t)px;
		float *nd = J->nd + 2 * i;
		nd[0] = nd[1] = 0;
		J->in[i] = (!J->mask || J->mask[i] > 0.5f) && J->conf[i] > 0;
		if (J->in[i])
			map_pixel(J, px, row, nd);
	}
}

int lobe_weight_map(const struct ps_frames *f, const struct ps_lights *L, const float *mask, const struct img *normal,
		    const struct img *conf, const uint8_t *drop, const struct lobe_fit_opts *o, const struct lobe *lobe,
		    struct img *out, struct lobe_map_stats *st, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	memset(st, 0, sizeof *st);
	if (!lobe->found || !(lobe->specular > 0))
		return 0;
	if (L->n != f->n)
		return sw_err_set(err, "lobe map: %d light directions for %d light frames", L->n, f->n);
	if (!conf->data || conf->w != f->w || conf->h != f->h || conf->c != 1 || conf->type != IMG_F32 ||
	    !normal->data || normal->w != f->w || normal->h != f->h || normal->c != 3 || normal->type != IMG_F32)
		return sw_err_set(err, "lobe map: the normal and confidence maps are not %dx%d float maps", f->w, f->h);
	if (o->diffuse && (!o->albedo || !o->albedo->data || o->albedo->w != f->w || o->albedo->h != f->h ||
			   o->albedo->c != 3 || o->albedo->type != IMG_F32))
		return sw_err_set(err, "lobe map: the diffuse pixels' albedo is not a %dx%d RGB float map", f->w, f->h);
	struct img nd, blur;
	memset(&blur, 0, sizeof blur);
	if (img_alloc(&nd, f->w, f->h, 2, IMG_F32, err))
		return -1;
	size_t np = (size_t)f->w * (size_t)f->h;
	struct map_job J = { .f = f, .L = L, .mask = mask, .conf = conf->data, .normal = normal, .cimg = conf, .drop = drop,
			     .o = o, .nd = nd.data, .in = sw_xmalloc(np) };
	double a = lobe->dir_deg * M_PI / 180;
	J.dc = cos(a);
	J.ds = sin(a);
	J.ax = fmax(lobe->along, 1e-3);
	J.ay = fmax(lobe->across, 1e-3);
	for (int k = 0; k < f->n; k++) {
		J.E[k] = L->intensity[k] > 0 ? L->intensity[k] : 1.0;
		for (int c = 0; c < 3; c++)
			J.a[k][c] = J.E[k] * L->dir[k][c];
	}
	par_for(o->threads, f->h, &J, map_rows);
	int rc = cvw_gaussian_blur(&nd, &blur, LOBE_MAP_SIGMA, 0, err);
	if (!rc)
		rc = img_alloc(out, f->w, f->h, 1, IMG_F32, err);
	if (rc) {
		img_free(&nd);
		img_free(&blur);
		free(J.in);
		return -1;
	}
	const float *bd = blur.data;
	float *m = out->data, *v = sw_xmalloc(sizeof(float) * np);
	long nv = 0;
	for (size_t i = 0; i < np; i++)
		if (J.in[i])
			v[nv++] = bd[2 * i + 1];
	float dmin = nv ? (float)LOBE_MAP_MIN * kth(v, nv, nv / 2) : 0;
	/* the weight per pixel, then its mean over the pixels that tell, weighted by what they saw */
	double sw = 0, swd = 0;
	for (size_t i = 0; i < np; i++) {
		m[i] = -1;
		if (!J.in[i])
			continue;
		st->pixels++;
		if (!(bd[2 * i + 1] > dmin) || !(dmin > 0))
			continue;
		m[i] = bd[2 * i] / bd[2 * i + 1];
		sw += (double)m[i] * bd[2 * i + 1];
		swd += bd[2 * i + 1];
	}
	double mean = swd > 0 ? sw / swd : 0;
	nv = 0;
	for (size_t i = 0; i < np; i++) {
		if (m[i] < 0 || !(mean > 0)) {
			m[i] = 1;
			continue;
		}
		double r = m[i] / mean;
		m[i] = (float)(r < 0 ? 0 : r > LOBE_MAP_MAX ? LOBE_MAP_MAX : r);
		v[nv++] = m[i];
		st->told++;
	}
	if (nv) {
		st->p05 = kth(v, nv, (long)(0.05 * (double)(nv - 1)));
		st->p50 = kth(v, nv, nv / 2);
		st->p95 = kth(v, nv, (long)(0.95 * (double)(nv - 1)));
	}
	free(v);
	free(J.in);
	img_free(&nd);
	img_free(&blur);
	return 0;
}

double lobe_map_to_unit(struct img *map)
{
	size_t np = (size_t)map->w * (size_t)map->h;
	if (!map->data || !np)
		return 0;
	float *v = sw_xmalloc(sizeof(float) * np), *m = map->data;
	memcpy(v, m, sizeof(float) * np);
	double s = kth(v, (long)np, (long)(0.995 * (double)(np - 1)));
	free(v);
	s = s > 1 ? s : 1;
	for (size_t i = 0; i < np; i++) {
		double q = m[i] / s;
		m[i] = (float)(q > 1 ? 1 : q < 0 ? 0 : q);
	}
	return s;
}
