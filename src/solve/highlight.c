/* highlight.c: the highlight-rejecting pass over the photometric solve (highlight.h). Per
 * pixel, in double: each usable light's leave-one-out fit from the others, and that light's
 * relative excess over the fit's prediction. With up to eight lights every subset's
 * pseudo-inverse is tabled once, and every leave-one-out (and leave-two-out) fit follows
 * from the pixel's one fit over all its lights (struct hl_full); with more, each fit solves
 * its own 3 x 3 system. The lights' directions and powers are never exact (near lights, a
 * bead's parallax, a flat field), so that excess has a smooth part that is model error, not
 * glints: a first pass takes, per light, the median excess over blocks of the image (a
 * histogram each, from a sample of the block's pixels in big frames), and a sample is a glint
 * only when its excess is that far above its block's (bilinear between block centres).
 * Most pixels hold no glint, and the second pass spends little on them, with the same
 * results: a glint's deleted residual must exceed a bound from its sample and baseline
 * (need), which no light's can where its full-fit residual is too small and no pair's can
 * where the full fit's sum of squares is (pair_gate); an eight-pixel prefilter in float
 * (gate8) applies those bounds with wide margins and leaves to pixel() only the pixels it
 * cannot clear. */
#include "solve/highlight.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/mat3.h"
#include "math/par.h"
#include "math/vec8.h"

#define HBINS 256          /* relative excess histogram over [HLO, HHI) */
#define HLO (-1.0)
#define HHI 1.56
#define MIN_BLOCK_SAMPLES 24
#define TAB_LIGHTS 8       /* up to this many lights, every subset's pseudo-inverse is tabled */

/* gate8's data for the fit over the lights in one `use`, in float: the pseudo-inverse, each
 * light's 1 - h_kk and each pair's tab_lam. ok: the prefilter
 * takes that use (five lights or more, the fit determined, every 1 - h_kk at least 1e-3, the
 * largest |a_k| times the largest row sum of |P| at most 10). */
struct hl_vtab {
	float P[3][TAB_LIGHTS], g[TAB_LIGHTS], lam[TAB_LIGHTS][TAB_LIGHTS];
	float lam_min; /* the least lam over the pairs in `use` */
	int ok;
};

struct hl_job {
	const struct ps_frames *f;
	const float *mask;
	const struct hl_opts *o;
	double a[SCAN_MAX_LIGHTS][3];   /* E_k L_k */
	double h[SCAN_MAX_LIGHTS][3];   /* L_k's half vector with the camera overhead, unit */
	/* With n <= TAB_LIGHTS: tab[use], the fit's pseudo-inverse over the lights in `use`
	 * (a pixel's fit is then 3 x n multiply-adds, not a 3 x 3 system), tab_ok[use] 0 where
	 * those lights do not determine a fit. NULL with more lights: each fit solves its own. */
	double (*tab)[3][TAB_LIGHTS];
	uint8_t *tab_ok;
	/* With the tables: tab_lam[use][k][j] (k < j, TAB_LIGHTS x TAB_LIGHTS a use), the least
	 * eigenvalue of I - H_SS for the pair S = {k, j} deleted from the fit over `use`
	 * (pair_gate); INFINITY where worst_pair cannot delete that pair. */
	double *tab_lam;
	/* The eight-pixel prefilter (gate8): the lights in float, and per subset its data. */
	float va[TAB_LIGHTS][3];
	struct hl_vtab *vt;             /* [use], with the tables */
	float *normal, *albedo, *conf;
	uint8_t *drop;
	int pass;                       /* 1: histograms of the excess; 2: reject */
	int rank;                       /* a glint's light is among the rank + 1 whose mirror
					 * directions are nearest the normal */
	int bs, bw, bh;                 /* block size (px) and the grid's blocks across, down */
	int step;                       /* pass 1 tallies every step-th pixel of every step-th row */
	uint32_t *hist;                 /* [bh][bw][n][HBINS] */
	float *base;                    /* [bh][bw][n]: the block's median excess */
	struct hl_stats st[64];         /* one a worker */
};

/* A pixel's fit over all the lights in `use` (with the tables only): x, each light's
 * residual e and their sum of squares. Every leave-one-out and leave-two-out fit follows from
 * it and the hat matrix's entries (h_jk = a_j . P_k, P the table's pseudo-inverse), not from
 * a fit of its own: deleting light k, the deleted residual is e_k / (1 - h_kk), the fit moves
 * by P_k times that and the others' sum of squares drops by e_k^2 / (1 - h_kk); deleting a
 * pair, the same with the pair's 2 x 2 block of I - H. */
struct hl_full {
	double x[3];
	double e[TAB_LIGHTS];
	double sse;
	int cnt;
};

/* Light k's leave-one-out fit from the others in use: its prediction, the relative excess
 * of y[k] over it and the others' RMS residual; 0 when the others do not determine a fit.
 * F: the pixel's full fit over `use` when the tables are there, else NULL. */
static int loo(const struct hl_job *J, int n, uint64_t use, const double *y, int k, const struct hl_full *F,
	       double *pred, double *rel, double *rms, double x[3]);

/* x = M^-1 b; 0 when M is (nearly) singular, as in the solve's subsets (math/mat3.h). */
static int solve3(const double M[3][3], const double b[3], double x[3])
{
	double inv[3][3];
	if (!mat3_inverse(M, inv))
		return 0;
	for (int i = 0; i < 3; i++)
		x[i] = inv[i][0] * b[0] + inv[i][1] * b[1] + inv[i][2] * b[2];
	return 1;
}

/* The fit over the lights in use (bit k), into x; 0 when they do not determine it. */
static int fit(const struct hl_job *J, int n, uint64_t use, const double *y, double x[3])
{
	if (J->tab) {
		if (!J->tab_ok[use])
			return 0;
		const double (*P)[TAB_LIGHTS] = J->tab[use];
		for (int i = 0; i < 3; i++) {
			double v = 0;
			for (int k = 0; k < n; k++)
				v += P[i][k] * y[k]; /* 0 where light k is not in use */
			x[i] = v;
		}
		return 1;
	}
	double M[3][3] = { { 0 } }, b[3] = { 0 };
	int cnt = 0;
	for (int k = 0; k < n; k++) {
		if (!(use >> k & 1))
			continue;
		cnt++;
		for (int i = 0; i < 3; i++) {
			b[i] += J->a[k][i] * y[k];
			for (int j = 0; j < 3; j++)
				M[i][j] += J->a[k][i] * J->a[k][j];
		}
	}
	return cnt >= 3 && solve3(M, b, x);
}

/* F over `use` from the tables; 0 when those lights do not determine a fit. */
static int full_fit(const struct hl_job *J, int n, uint64_t use, const double *y, struct hl_full *F)
{
	if (!fit(J, n, use, y, F->x))
		return 0;
	F->sse = 0;
	F->cnt = 0;
	for (int j = 0; j < n; j++) {
		F->e[j] = 0;
		if (!(use >> j & 1))
			continue;
		F->e[j] = y[j] - (J->a[j][0] * F->x[0] + J->a[j][1] * F->x[1] + J->a[j][2] * F->x[2]);
		F->sse += F->e[j] * F->e[j];
		F->cnt++;
	}
	return 1;
}

/* h_jk of the fit over `use`: a_j . P_k */
static inline double hat(const struct hl_job *J, uint64_t use, int j, int k)
{
	const double (*P)[TAB_LIGHTS] = J->tab[use];
	return J->a[j][0] * P[0][k] + J->a[j][1] * P[1][k] + J->a[j][2] * P[2][k];
}

static int loo(const struct hl_job *J, int n, uint64_t use, const double *y, int k, const struct hl_full *F,
	       double *pred, double *rel, double *rms, double x[3])
{
	if (F) {
		if (!J->tab_ok[use & ~(1ull << k)])
			return 0;
		double d = 1 - hat(J, use, k, k);
		if (!(d > 1e-12))
			return 0;
		const double (*P)[TAB_LIGHTS] = J->tab[use];
		double ek = F->e[k] / d; /* y[k] less the others' prediction */
		for (int i = 0; i < 3; i++)
			x[i] = F->x[i] - P[i][k] * ek;
		*pred = y[k] - ek;
		*rel = ek / fmax(*pred, J->o->noise);
		int m = F->cnt - 1;
		*rms = m > 3 ? sqrt(fmax(F->sse - F->e[k] * ek, 0) / (m - 3)) : 0;
		return 1;
	}
	if (!fit(J, n, use & ~(1ull << k), y, x))
		return 0;
	*pred = J->a[k][0] * x[0] + J->a[k][1] * x[1] + J->a[k][2] * x[2];
	*rel = (y[k] - *pred) / fmax(*pred, J->o->noise);
	double ss = 0;
	int m = 0;
	for (int j = 0; j < n; j++) {
		if (j == k || !(use >> j & 1))
			continue;
		double e = y[j] - (J->a[j][0] * x[0] + J->a[j][1] * x[1] + J->a[j][2] * x[2]);
		ss += e * e;
		m++;
	}
	*rms = m > 3 ? sqrt(ss / (m - 3)) : 0;
	return 1;
}

/* How many lights in use have their half vector (between the light and the camera overhead)
 * nearer the normal of fit x than light k has: 0 for the light whose mirror direction is
 * nearest the surface's, where a specular lobe is brightest. */
static int mirror_rank(const struct hl_job *J, int n, uint64_t use, const double x[3], int k)
{
	if (!(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] > 0))
		return n;
	/* cosines to the normal, all over the same |x|: their order is the dot products' */
	const double (*h)[3] = J->h;
	double hk = h[k][0] * x[0] + h[k][1] * x[1] + h[k][2] * x[2];
	int r = 0;
	for (int j = 0; j < n; j++)
		if (j != k && use >> j & 1 && h[j][0] * x[0] + h[j][1] * x[1] + h[j][2] * x[2] > hk)
			r++;
	return r;
}

/* Every light's baseline excess at pixel (px, py), into b: its blocks' medians, bilinear
 * between the blocks' centres. */
static void baselines(const struct hl_job *J, int n, int px, int py, double *b)
{
	double gx = (px + 0.5) / J->bs - 0.5, gy = (py + 0.5) / J->bs - 0.5;
	gx = fmin(fmax(gx, 0), J->bw - 1);
	gy = fmin(fmax(gy, 0), J->bh - 1);
	int x0 = (int)gx, y0 = (int)gy;
	int x1 = x0 + 1 < J->bw ? x0 + 1 : x0, y1 = y0 + 1 < J->bh ? y0 + 1 : y0;
	double fx = gx - x0, fy = gy - y0;
	const float *b00 = J->base + ((size_t)y0 * (size_t)J->bw + (size_t)x0) * (size_t)n;
	const float *b10 = J->base + ((size_t)y0 * (size_t)J->bw + (size_t)x1) * (size_t)n;
	const float *b01 = J->base + ((size_t)y1 * (size_t)J->bw + (size_t)x0) * (size_t)n;
	const float *b11 = J->base + ((size_t)y1 * (size_t)J->bw + (size_t)x1) * (size_t)n;
	for (int k = 0; k < n; k++)
		b[k] = (1 - fy) * ((1 - fx) * (double)b00[k] + fx * (double)b10[k]) +
		       fy * ((1 - fx) * (double)b01[k] + fx * (double)b11[k]);
}

/* A lower bound t on the deleted residual d = y - pred (the sample less the prediction of a
 * fit without it) of any sample worst or worst_pair may call a glint, from the sample y and
 * its baseline b. Both ask, with pred > 0, c = excess + b and rel = d / max(pred, noise) - b,
 * that rel pred > excess pred + noise. Where pred >= noise that is d (1 + c) > c y + noise;
 * where pred < noise it is d > c noise + noise^2 / pred, more than (1 + c) noise, and
 * d = y - pred > y - noise. So, where 1 + c > 0 (b is a median of relative excesses, never
 * below HLO = -1, and excess > 0), d > min((c y + noise) / (1 + c), max(y - noise,
 * (1 + c) noise)); else no bound (-INFINITY). Negative where the baseline is (a sample
 * below its fit's prediction can still stand above a baseline further below). Taken a
 * millionth of itself and 1e-12 lower, for the rounding in those tests themselves. */
static double need(const struct hl_opts *o, double y, double b)
{
	double c = o->excess + b, c1 = 1 + c;
	if (!(c1 > 0))
		return -INFINITY;
	double t1 = (c * y + o->noise) / c1, a = y - o->noise, b2 = c1 * o->noise;
	double t2 = a > b2 ? a : b2, t = t1 < t2 ? t1 : t2; /* fmin, fmax: no NaNs here */
	return t - 1e-6 * (t < 0 ? -t : t) - 1e-12;
}

/* 0 when no pair of lights in `use` can pass worst_pair's tests at this pixel, so that its
 * search is skipped; 1 when one may. A pair S = {k, j} deleted from the fit F leaves the rest
 * a sum of squares F->sse - d^T (I - H_SS) d >= 0, d the pair's deleted residuals
 * ((I - H_SS)^-1 e_S): so d^T (I - H_SS) d <= F->sse, and lambda |d|^2 <= F->sse with
 * lambda the least eigenvalue of I - H_SS (tab_lam). Both of a pair must have d > t (need),
 * so the pair can pass only where lambda (t_k+^2 + t_j+^2) <= F->sse (t+ = max(t, 0)). The margin (a millionth,
 * and 1e-12 of the samples' sum of squares) covers the rounding in e and d, which tab_lam
 * keeps small: a pair whose lambda is under 1e-3 is always searched (its tab_lam is 0). */
static int pair_gate(const struct hl_job *J, int n, uint64_t use, const double *y, const struct hl_full *F,
		     const double *t)
{
	double yy = 0;
	for (int k = 0; k < n; k++)
		if (use >> k & 1)
			yy += y[k] * y[k];
	double lim = F->sse + 1e-12 * yy;
	const double *lam = J->tab_lam + use * (size_t)(TAB_LIGHTS * TAB_LIGHTS);
	double tp[TAB_LIGHTS];
	for (int k = 0; k < n; k++)
		tp[k] = t[k] > 0 ? t[k] * t[k] : 0;
	for (int k = 0; k < n; k++)
		for (int j = k + 1; j < n; j++)
			if (use >> k & 1 && use >> j & 1 &&
			    !(lam[k * TAB_LIGHTS + j] * (tp[k] + tp[j]) * (1 - 1e-6) > lim))
				return 1;
	return 0;
}

/* The light to drop from `use`, or -1: the one whose excess over the others' fit stands
 * furthest above its baseline, when that is more than the thresholds allow and the others
 * fit well (their RMS residual a fraction of the excess). F: the pixel's fit over `use`
 * (NULL without the tables), t: each light's need(), used with F only to pass over the lights
 * whose deleted residual e_k / (1 - h_kk) cannot reach it (no division). */
static int worst(const struct hl_job *J, int n, uint64_t use, const double *y, const double *base,
		 const struct hl_full *F, const double *t)
{
	const struct hl_opts *o = J->o;
	int best = -1;
	double best_rel = 0;
	for (int k = 0; k < n; k++) {
		if (!(use >> k & 1))
			continue;
		if (F && !(F->e[k] > t[k] * (1 - hat(J, use, k, k))))
			continue;
		double pred, rel, rms, x[3];
		if (!loo(J, n, use, y, k, F, &pred, &rel, &rms, x) || !(pred > 0))
			continue;
		rel -= base[k];
		double ex = rel * pred;
		if (!(ex > o->excess * pred + o->noise) || !(rms <= o->fit * ex))
			continue;
		if (mirror_rank(J, n, use, x, k) > J->rank)
			continue;
		if (rel > best_rel) {
			best_rel = rel;
			best = k;
		}
	}
	return best;
}

/* The fit of the lights in use but k and j: into x, with k's and j's predictions from it and
 * the rest's RMS residual; 0 when the rest do not determine a fit. F as for loo. */
static int pair_fit(const struct hl_job *J, int n, uint64_t use, const double *y, int k, int j,
		    const struct hl_full *F, double x[3], double pred[2], double *rms)
{
	uint64_t rest = use & ~(1ull << k | 1ull << j);
	if (F) {
		if (!J->tab_ok[rest])
			return 0;
		/* the pair's deleted residuals: (I - H_SS)^-1 e_S */
		double A = 1 - hat(J, use, k, k), B = 1 - hat(J, use, j, j), c = hat(J, use, k, j);
		double det = A * B - c * c;
		if (!(det > 1e-12))
			return 0;
		double d0 = (B * F->e[k] + c * F->e[j]) / det, d1 = (c * F->e[k] + A * F->e[j]) / det;
		const double (*P)[TAB_LIGHTS] = J->tab[use];
		for (int i = 0; i < 3; i++)
			x[i] = F->x[i] - P[i][k] * d0 - P[i][j] * d1;
		pred[0] = y[k] - d0;
		pred[1] = y[j] - d1;
		int m = F->cnt - 2;
		*rms = m > 3 ? sqrt(fmax(F->sse - (F->e[k] * d0 + F->e[j] * d1), 0) / (m - 3)) : 0;
		return 1;
	}
	if (!fit(J, n, rest, y, x))
		return 0;
	double ss = 0;
	int m = 0;
	for (int i = 0; i < n; i++) {
		if (!(rest >> i & 1))
			continue;
		double e = y[i] - (J->a[i][0] * x[0] + J->a[i][1] * x[1] + J->a[i][2] * x[2]);
		ss += e * e;
		m++;
	}
	*rms = m > 3 ? sqrt(ss / (m - 3)) : 0;
	pred[0] = J->a[k][0] * x[0] + J->a[k][1] * x[1] + J->a[k][2] * x[2];
	pred[1] = J->a[j][0] * x[0] + J->a[j][1] * x[1] + J->a[j][2] * x[2];
	return 1;
}

/* Two lights to drop together from `use` (bits into *pair), when no one light alone stands
 * out: with two glints, each one's fit from the others still holds the other's. The pair
 * whose smaller excess over the fit of the rest (above its baseline) is largest, when both
 * pass the thresholds and the rest fit well. Returns 1 when found. F as for worst (the
 * mirror ranks, the dearest test, come last). */
static int worst_pair(const struct hl_job *J, int n, uint64_t use, const double *y, const double *base,
		      const struct hl_full *F, uint64_t *pair)
{
	const struct hl_opts *o = J->o;
	double best_rel = 0;
	int found = 0;
	for (int k = 0; k < n; k++)
		for (int j = k + 1; j < n; j++) {
			uint64_t two = 1ull << k | 1ull << j;
			if ((use & two) != two)
				continue;
			double x[3], pr[2], rms;
			if (!pair_fit(J, n, use, y, k, j, F, x, pr, &rms))
				continue;
			double lo = INFINITY, exlo = INFINITY;
			int ok = 1;
			for (int q = 0; q < 2 && ok; q++) {
				int i = q ? j : k;
				double pred = pr[q];
				if (!(pred > 0)) {
					ok = 0;
					break;
				}
				double rel = (y[i] - pred) / fmax(pred, o->noise) - base[i];
				double ex = rel * pred;
				if (!(ex > o->excess * pred + o->noise))
					ok = 0;
				lo = fmin(lo, rel);
				exlo = fmin(exlo, ex);
			}
			if (!ok || !(rms <= o->fit * exlo) || !(lo > best_rel))
				continue;
			if (mirror_rank(J, n, use, x, k) > J->rank + 1 || mirror_rank(J, n, use, x, j) > J->rank + 1)
				continue;
			best_rel = lo;
			*pair = two;
			found = 1;
		}
	return found;
}

/* Pass 1 at one pixel: each usable light's excess into its block's histogram. */
static void tally(struct hl_job *J, int n, uint64_t use, const double *y, int px, int py)
{
	size_t b = (size_t)(py / J->bs) * (size_t)J->bw + (size_t)(px / J->bs);
	struct hl_full F;
	const struct hl_full *pf = J->tab && full_fit(J, n, use, y, &F) ? &F : NULL;
	if (J->tab && !pf)
		return;
	for (int k = 0; k < n; k++) {
		double pred, rel;
		if (!(use >> k & 1))
			continue;
		if (pf) {
			/* loo's prediction and excess (the same arithmetic), without the fit and
			 * the RMS the histogram does not use */
			if (!J->tab_ok[use & ~(1ull << k)])
				continue;
			double d = 1 - hat(J, use, k, k);
			if (!(d > 1e-12))
				continue;
			double ek = pf->e[k] / d;
			pred = y[k] - ek;
			rel = ek / fmax(pred, J->o->noise);
		} else {
			double rms, x[3];
			if (!loo(J, n, use, y, k, pf, &pred, &rel, &rms, x))
				continue;
		}
		if (!(pred > 0))
			continue;
		int bin = (int)floor((rel - HLO) / (HHI - HLO) * HBINS);
		bin = bin < 0 ? 0 : bin >= HBINS ? HBINS - 1 : bin;
		J->hist[(b * (size_t)n + (size_t)k) * HBINS + (size_t)bin]++;
	}
}

/* The median of a histogram (linear within its bin); NAN when it holds fewer than min. */
static double hist_median(const uint32_t *h, long min)
{
	long tot = 0;
	for (int i = 0; i < HBINS; i++)
		tot += h[i];
	if (tot < min)
		return NAN;
	double half = tot / 2.0, acc = 0;
	for (int i = 0; i < HBINS; i++) {
		if (acc + h[i] >= half && h[i])
			return HLO + (i + (half - acc) / h[i]) * (HHI - HLO) / HBINS;
		acc += h[i];
	}
	return HHI;
}

int hl_block_size(int w, int h)
{
	int side = w < h ? w : h;
	return side / 12 < 16 ? 16 : side / 12 > 128 ? 128 : side / 12;
}

int hl_pinv(const double (*a)[3], int n, uint64_t use, double P[3][SCAN_MAX_LIGHTS])
{
	double M[3][3] = { { 0 } };
	for (int k = 0; k < n; k++)
		if (use >> k & 1)
			for (int i = 0; i < 3; i++)
				for (int j = 0; j < 3; j++)
					M[i][j] += a[k][i] * a[k][j];
	if (__builtin_popcountll(use) < 3)
		return 0;
	/* column j of M^-1 from M x = e_j */
	double inv[3][3];
	for (int j = 0; j < 3; j++) {
		double e[3] = { j == 0, j == 1, j == 2 }, x[3];
		if (!solve3(M, e, x))
			return 0;
		for (int i = 0; i < 3; i++)
			inv[i][j] = x[i];
	}
	for (int k = 0; k < n; k++)
		for (int i = 0; i < 3; i++)
			P[i][k] = use >> k & 1 ? inv[i][0] * a[k][0] + inv[i][1] * a[k][1] + inv[i][2] * a[k][2] : 0;
	return 1;
}

/* The lights above zero and above shadow x ref, saturated ones left out. */
static uint64_t above(int n, const double *y, uint64_t sat, double shadow, double ref)
{
	uint64_t use = 0;
	for (int k = 0; k < n; k++)
		if (!(sat >> k & 1) && y[k] > shadow * ref && y[k] > 0)
			use |= 1ull << k;
	return use;
}

/* Pixel i's samples into y (saturated ones 0), the saturated lights into *sat, and the
 * brightest and the rank-th brightest (1: the brightest) into top[0], top[1], a saturated
 * sample counting as full scale. */
static void samples(const struct ps_frames *f, size_t i, int rank, double *y, uint64_t *sat, double top[2])
{
	double v[SCAN_MAX_LIGHTS];
	*sat = 0;
	/* ps_sample_sat and ps_lum (frames.h), the block's address taken once */
	const uint16_t *blk = ps_block(f, i / PS_LANES, 0) + i % PS_LANES;
	const uint16_t *dk = f->dark ? blk + (size_t)f->dark_slot * 3 * PS_LANES : NULL;
	for (int k = 0; k < f->n; k++) {
		const uint16_t *p = blk + (size_t)f->slot[k] * 3 * PS_LANES;
		if (p[0] == PS_SAT16) {
			*sat |= 1ull << k;
			y[k] = 0;
			v[k] = 1.0;
			continue;
		}
		float c[3];
		for (int ch = 0; ch < 3; ch++) {
			int q = p[ch * PS_LANES];
			if (dk) {
				int d = dk[ch * PS_LANES];
				q = q > d ? q - d : 0;
			}
			c[ch] = (float)q * f->unit;
		}
		float lum = 0.2126f * c[0] + 0.7152f * c[1] + 0.0722f * c[2];
		y[k] = lum;
		v[k] = y[k];
	}
	top[0] = top[1] = 0;
	int R = rank < f->n ? rank : f->n;
	if (R < 1)
		return;
	/* the R brightest, in order, by insertion */
	double best[SCAN_MAX_LIGHTS];
	for (int r = 0; r < R; r++)
		best[r] = -INFINITY;
	for (int k = 0; k < f->n; k++) {
		double x = v[k];
		if (!(x > best[R - 1]))
			continue;
		int r = R - 1;
		for (; r > 0 && best[r - 1] < x; r--)
			best[r] = best[r - 1];
		best[r] = x;
	}
	top[0] = best[0];
	top[1] = best[R - 1];
}

uint64_t hl_usable(const struct ps_frames *f, size_t i, double shadow, double *y)
{
	uint64_t sat;
	double top[2];
	samples(f, i, 1, y, &sat, top);
	return above(f->n, y, sat, shadow, top[0]);
}

int hl_shadow_rank(int n, int max_drop)
{
	int d = max_drop < n - 4 ? max_drop : n - 4;
	return 1 + (d > 0 ? d : 0);
}

uint64_t hl_usable_robust(const struct ps_frames *f, size_t i, double shadow, int max_drop, double *y,
			  uint64_t *kernel)
{
	uint64_t sat;
	double top[2];
	samples(f, i, hl_shadow_rank(f->n, max_drop), y, &sat, top);
	if (kernel)
		*kernel = above(f->n, y, sat, shadow, top[0]);
	return above(f->n, y, sat, shadow, top[1]);
}

/* One pixel of either pass (inside the mask): pass 1 tallies its excesses, pass 2 drops its
 * glints and solves it again without them. */
static void pixel(struct hl_job *J, struct hl_stats *st, int n, int px, int py, size_t i)
{
	const struct ps_frames *f = J->f;
	const struct hl_opts *o = J->o;
	double y[SCAN_MAX_LIGHTS];
	uint64_t kuse, use = hl_usable_robust(f, i, o->shadow, o->max_drop, y, &kuse), use0 = use;
	int cnt = __builtin_popcountll(use);
	if (cnt < 5)
		return;
	if (J->pass == 1) {
		tally(J, n, use, y, px, py);
		return;
	}
	st->pixels++;
	double base[SCAN_MAX_LIGHTS], t[SCAN_MAX_LIGHTS];
	baselines(J, n, px, py, base);
	for (int k = 0; k < n; k++)
		t[k] = o->exhaustive ? -INFINITY : need(o, y[k], base[k]);
	uint64_t dropped = 0;
	int nd = 0;
	/* a drop leaves at least four lights: the rest's fit must have a residual to be
	 * judged by (three always fit exactly) */
	while (nd < o->max_drop && cnt > 4) {
		struct hl_full F;
		const struct hl_full *pf = NULL;
		if (J->tab) {
			if (!full_fit(J, n, use, y, &F))
				break; /* no subset of lights that do not determine a fit does */
			pf = &F;
		}
		int k = worst(J, n, use, y, base, pf, t);
		uint64_t two;
		if (k >= 0) {
			use &= ~(1ull << k);
			dropped |= 1ull << k;
			cnt--;
			nd++;
			continue;
		}
		/* no single glint: two at once */
		if (nd == 0 && o->max_drop >= 2 && cnt >= 6 && (!pf || o->exhaustive || pair_gate(J, n, use, y, pf, t)) &&
		    worst_pair(J, n, use, y, base, pf, &two)) {
			use &= ~two;
			dropped |= two;
			cnt -= 2;
			nd += 2;
		}
		break;
	}
	/* nothing dropped: the kernel's output stands, even where the test against the
	 * third-brightest sample would use more lights (with no glint there, those are
	 * shadows: on burlap-holes solving them again too took the normals from 5.9 to
	 * 6.2 degrees mean) */
	if (!nd)
		return;
	double x[3];
	if (!fit(J, n, use, y, x))
		return;
	double al = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
	if (!(al > 1e-12))
		return;
	double nn[3] = { x[0] / al, x[1] / al, x[2] / al };
	double ss = 0, sc[3] = { 0 }, res = 0, yy = 0;
	for (int k = 0; k < n; k++) {
		if (!(use >> k & 1))
			continue;
		double s = J->a[k][0] * nn[0] + J->a[k][1] * nn[1] + J->a[k][2] * nn[2];
		ss += s * s;
		for (int c = 0; c < 3; c++)
			sc[c] += s * ps_sample(f, k, c, i);
		double e = y[k] - al * s;
		res += e * e;
		yy += y[k] * y[k];
	}
	double rel = yy > 0 ? sqrt(res / yy) : 1.0, q = rel * 20.0;
	for (int c = 0; c < 3; c++) {
		J->normal[3 * i + (size_t)c] = (float)nn[c];
		J->albedo[3 * i + (size_t)c] = ss > 1e-20 ? (float)(sc[c] / ss) : 0.0f;
	}
	J->conf[i] = (float)((cnt - 2.0) / (n > 2 ? n - 2.0 : 1.0) / (1.0 + q * q));
	if (J->drop)
		J->drop[i] = (uint8_t)(dropped & 0xff);
	st->rejected += nd > 0;
	st->unshadowed += use0 != kuse;
	st->samples += nd;
	for (int k = 0; k < n; k++)
		if (dropped >> k & 1)
			st->per_light[k]++;
}

/* tab_lam[use][k][j] (pair_gate): the least eigenvalue of I - H_SS, (A + B) / 2 -
 * sqrt(((A - B) / 2)^2 + c^2) with A, B, c as pair_fit has them; INFINITY where pair_fit
 * takes no fit (the rest do not determine one, or det <= 1e-12), 0 (always searched) where it
 * is under 1e-3. */
static void pair_lambdas(const struct hl_job *J, int n, uint64_t use, double *lam)
{
	for (int k = 0; k < n; k++)
		for (int j = k + 1; j < n; j++) {
			uint64_t two = 1ull << k | 1ull << j;
			double *l = &lam[k * TAB_LIGHTS + j];
			*l = INFINITY;
			if ((use & two) != two || !J->tab_ok[use & ~two])
				continue;
			double A = 1 - hat(J, use, k, k), B = 1 - hat(J, use, j, j), c = hat(J, use, k, j);
			if (!(A * B - c * c > 1e-12))
				continue;
			double v = (A + B) / 2 - sqrt((A - B) * (A - B) / 4 + c * c);
			*l = v >= 1e-3 ? v : 0;
		}
}

/* J->vt[use] (struct hl_vtab). */
static void vtab(const struct hl_job *J, int n, uint64_t use, struct hl_vtab *V)
{
	V->ok = 0;
	if (__builtin_popcountll(use) < 5 || !J->tab_ok[use])
		return;
	double amax = 0, pmax = 0;
	for (int k = 0; k < n; k++) {
		V->g[k] = 0;
		for (int j = 0; j < n; j++)
			V->lam[k][j] = 1e30f;
		if (!(use >> k & 1))
			continue;
		double g = 1 - hat(J, use, k, k);
		if (!(g >= 1e-3))
			return;
		V->g[k] = (float)g;
		amax = fmax(amax, sqrt(J->a[k][0] * J->a[k][0] + J->a[k][1] * J->a[k][1] + J->a[k][2] * J->a[k][2]));
	}
	for (int i = 0; i < 3; i++) {
		double r = 0;
		for (int k = 0; k < n; k++) {
			r += fabs(J->tab[use][i][k]);
			V->P[i][k] = (float)J->tab[use][i][k];
		}
		pmax = fmax(pmax, r);
	}
	if (!(amax * pmax <= 10))
		return;
	const double *lam = J->tab_lam + use * (size_t)(TAB_LIGHTS * TAB_LIGHTS);
	V->lam_min = 1e30f;
	for (int k = 0; k < n; k++)
		for (int j = k + 1; j < n; j++)
			if (use >> k & 1 && use >> j & 1) {
				double l = lam[k * TAB_LIGHTS + j];
				V->lam[k][j] = (float)(l < 1e30 ? l : 1e30) * (1 - 1e-6f); /* not above */
				V->lam_min = V->lam[k][j] < V->lam_min ? V->lam[k][j] : V->lam_min;
			}
	V->ok = 1;
}

/* gate8's least baselines (bmin) for the block corners key (y0, y1, xa, xb): one a task,
 * key[0] -1 before the first. */
struct gate_cache {
	int key[4];
	float bmin[TAB_LIGHTS];
};

/* Pass 2's prefilter over the eight pixels of block i0 (px0 .. px0 + 7 of row py, one
 * block of the stack): the lanes (bits) where pixel() would drop nothing and leave the
 * kernel's output as it is, known from the same bounds as worst's and pair_gate's, here in
 * float with wide margins; into *idle, the lanes where pixel() would do nothing at all (fewer
 * than five usable lights); the others go through pixel(). Each lane's usable lights are
 * found as samples() and above() find them (the same float sums in the same order, no fused
 * multiply-adds in either clone, the shadow test in double), and the lanes that share a set
 * hl_vtab takes are tested together over that set's fit: for its every light, e_k at most
 * t_k (1 - h_kk), and for every pair lambda (t_k+^2 + t_j+^2) above the sum of squares.
 * t here is need()'s at the least baseline of the block corners around the eight pixels
 * (each pixel's baseline is a blend of them, and need() does not fall as the baseline rises
 * where y >= noise; no bound below that), less 1e-4 of itself and eps = 1e-4 of the samples'
 * sum s1: each float residual is within some 1e-6 s1 of the double one for lights as well
 * conditioned as hl_vtab asks. */
PAR_CLONES static unsigned gate8(const struct hl_job *J, size_t i0, int px0, int py, unsigned *idle,
				 struct gate_cache *gc)
{
	typedef uint16_t v8s __attribute__((vector_size(16)));
	const struct ps_frames *f = J->f;
	const struct hl_opts *o = J->o;
	const int n = f->n;
	const uint16_t *blk = ps_block(f, i0 / PS_LANES, 0);
	const uint16_t *dk = f->dark ? blk + (size_t)f->dark_slot * 3 * PS_LANES : NULL;
	const v8f zero = { 0 }, ninf = zero - INFINITY;
	v8f y[TAB_LIGHTS], best[TAB_LIGHTS];
	int R = hl_shadow_rank(n, o->max_drop);
	R = R < n ? R : n;
	for (int r = 0; r < R; r++)
		best[r] = ninf;
	for (int k = 0; k < n; k++) {
		const uint16_t *p = blk + (size_t)f->slot[k] * 3 * PS_LANES;
		v8f c[3];
		v8i sat = { 0 };
		for (int ch = 0; ch < 3; ch++) {
			v8s raw;
			memcpy(&raw, p + ch * PS_LANES, sizeof raw);
			v8i q = __builtin_convertvector(raw, v8i);
			if (ch == 0)
				sat = q == (int)PS_SAT16;
			if (dk) {
				v8s dr;
				memcpy(&dr, dk + ch * PS_LANES, sizeof dr);
				v8i d = __builtin_convertvector(dr, v8i);
				q = (q - d) & (q > d);
			}
			c[ch] = __builtin_convertvector(q, v8f) * f->unit;
		}
		v8f lum = 0.2126f * c[0] + 0.7152f * c[1] + 0.0722f * c[2];
		y[k] = V8_SEL(sat, zero, lum);
		v8f x = V8_SEL(sat, zero + 1.0f, lum);
		for (int r = 0; r < R; r++) {
			v8i gt = x > best[r];
			v8f hi = V8_SEL(gt, x, best[r]);
			x = V8_SEL(gt, best[r], x);
			best[r] = hi;
		}
	}
	/* each lane's usable lights: unsaturated, above 0 and above shadow x the R-th brightest,
	 * in double as above() tests them (four lanes a vector; a saturated sample's y is 0, so
	 * y > 0 leaves it out); fewer than five: pixel() does nothing there */
	typedef long long v4l __attribute__((vector_size(4 * sizeof(long long))));
	const v4d sh = { o->shadow, o->shadow, o->shadow, o->shadow }, dz = { 0 };
	const v4d ref0 = sh * V8_TO_V4D(best[R - 1], 0), ref1 = sh * V8_TO_V4D(best[R - 1], 1);
	v4l u0 = { 0 }, u1 = { 0 };
	for (int k = 0; k < n; k++) {
		const v4d y0 = V8_TO_V4D(y[k], 0), y1 = V8_TO_V4D(y[k], 1);
		u0 |= (v4l)(y0 > ref0) & (v4l)(y0 > dz) & (long long)(1ull << k);
		u1 |= (v4l)(y1 > ref1) & (v4l)(y1 > dz) & (long long)(1ull << k);
	}
	uint64_t lane_use[PS_LANES];
	unsigned todo = 0;
	for (int l = 0; l < PS_LANES; l++) {
		uint64_t u = (uint64_t)(l < 4 ? u0[l] : u1[l - 4]);
		lane_use[l] = u;
		if (__builtin_popcountll(u) < 5)
			*idle |= 1u << l;
		else if (J->vt[u].ok)
			todo |= 1u << l;
	}
	if (!todo)
		return 0;
	/* the least baseline of each light over the block corners the eight pixels blend (the
	 * same corners for runs of blocks along a row: kept in gc) */
	double gy = (py + 0.5) / J->bs - 0.5;
	gy = fmin(fmax(gy, 0), J->bh - 1);
	int y0 = (int)gy, y1 = y0 + 1 < J->bh ? y0 + 1 : y0;
	double ga = (px0 + 0.5) / J->bs - 0.5, gb = (px0 + PS_LANES - 1 + 0.5) / J->bs - 0.5;
	ga = fmin(fmax(ga, 0), J->bw - 1);
	gb = fmin(fmax(gb, 0), J->bw - 1);
	int xa = (int)ga, xb = (int)gb + 1 < J->bw ? (int)gb + 1 : (int)gb;
	if (gc->key[0] != y0 || gc->key[1] != y1 || gc->key[2] != xa || gc->key[3] != xb) {
		gc->key[0] = y0;
		gc->key[1] = y1;
		gc->key[2] = xa;
		gc->key[3] = xb;
		for (int k = 0; k < n; k++) {
			float m = INFINITY;
			for (int gyi = y0; gyi <= y1; gyi++)
				for (int gxi = xa; gxi <= xb; gxi++) {
					float b = J->base[((size_t)gyi * (size_t)J->bw + (size_t)gxi) * (size_t)n + (size_t)k];
					m = b < m ? b : m;
				}
			gc->bmin[k] = m;
		}
	}
	const float *bmin = gc->bmin;
	unsigned out = 0;
	/* the lanes of one set of usable lights at a time (a block holds one or two, mostly) */
	for (int round = 0; round < 3 && todo; round++) {
		uint64_t U = lane_use[__builtin_ctz(todo)];
		unsigned lanes = 0;
		for (int l = 0; l < PS_LANES; l++)
			lanes |= (unsigned)(todo >> l & 1 && lane_use[l] == U) << l;
		todo &= ~lanes;
		const struct hl_vtab *V = &J->vt[U];
		const int cnt = __builtin_popcountll(U);
		v8f t[TAB_LIGHTS], s1 = zero, noise = zero + (float)o->noise;
		for (int k = 0; k < n; k++)
			if (U >> k & 1)
				s1 += y[k];
		for (int k = 0; k < n; k++) {
			t[k] = ninf;
			float cc = (float)o->excess + bmin[k], c1 = 1 + cc;
			if (!(U >> k & 1) || !(c1 > 1e-3f))
				continue;
			v8f t1 = (cc * y[k] + noise) / c1, a = y[k] - noise, b2 = zero + c1 * (float)o->noise;
			v8f t2 = V8_SEL(a > b2, a, b2), tk = V8_SEL(t1 < t2, t1, t2);
			v8f mag = V8_SEL(tk < 0, -tk, tk);
			tk = tk - 1e-4f * mag - 1e-4f * s1;
			t[k] = V8_SEL(y[k] >= noise, tk, ninf);
		}
		/* the fit over U, its residuals and their sum of squares */
		v8f x[3];
		for (int i = 0; i < 3; i++) {
			x[i] = zero;
			for (int k = 0; k < n; k++)
				x[i] += V->P[i][k] * y[k];
		}
		v8f sse = zero;
		v8i skip = (v8i)(zero == zero);
		for (int k = 0; k < n; k++) {
			if (!(U >> k & 1))
				continue;
			v8f e = y[k] - (J->va[k][0] * x[0] + J->va[k][1] * x[1] + J->va[k][2] * x[2]);
			sse += e * e;
			skip &= e <= t[k] * V->g[k];
		}
		if (cnt >= 6 && o->max_drop >= 2) {
			/* the float sum of squares is off by at most 2 sqrt(n sse) eps + n eps^2
			 * (eps = 1e-4 s1, each e's bound), under 0.1 sse + 11 n eps^2 */
			v8f lim = 1.11f * sse + 1.1e-7f * (float)n * s1 * s1, tp[TAB_LIGHTS];
			/* the two least tp over U: lam_min (m1 + m2) bounds every pair's
			 * lam (tp_k + tp_j) from below (float rounding is monotonic), so where
			 * it clears lim every pair does, and only the other lanes are tested
			 * pair by pair */
			v8f m1 = zero + INFINITY, m2 = m1;
			for (int k = 0; k < n; k++) {
				v8f tq = V8_SEL(t[k] > 0, t[k], zero);
				tp[k] = tq * tq;
				if (!(U >> k & 1))
					continue;
				v8f hi = V8_SEL(tp[k] > m1, tp[k], m1);
				m1 = V8_SEL(tp[k] < m1, tp[k], m1);
				m2 = V8_SEL(hi < m2, hi, m2);
			}
			v8i quick = V->lam_min * (m1 + m2) * (1 - 1e-3f) > lim;
			int all = 1;
			for (int l = 0; l < PS_LANES; l++)
				all &= !(lanes >> l & 1) || !skip[l] || quick[l];
			if (!all)
				for (int k = 0; k < n; k++)
					for (int j = k + 1; j < n; j++)
						if (U >> k & 1 && U >> j & 1)
							skip &= V->lam[k][j] * (tp[k] + tp[j]) * (1 - 1e-3f) > lim;
		}
		for (int l = 0; l < PS_LANES; l++)
			out |= (unsigned)(skip[l] != 0 && lanes >> l & 1) << l;
	}
	return out;
}

static void rows(void *ctx, int task, int worker)
{
	struct hl_job *J = ctx;
	const struct ps_frames *f = J->f;
	const int n = f->n;
	struct hl_stats *st = &J->st[worker];
	int y0 = task * J->bs, y1 = y0 + J->bs > f->h ? f->h : y0 + J->bs;
	struct gate_cache gc = { { -1, -1, -1, -1 }, { 0 } };
	for (int py = y0; py < y1; py++) {
		if (J->pass == 1 && py % J->step)
			continue;
		for (int px = 0; px < f->w; px += J->pass == 1 ? J->step : 1) {
			size_t i = (size_t)py * (size_t)f->w + (size_t)px;
			/* pass 2, a whole block of the stack in this row: the prefilter first */
			unsigned easy = 0, idle = 0;
			int whole = J->pass == 2 && J->vt && !J->o->exhaustive && i % PS_LANES == 0 && px + PS_LANES <= f->w;
			if (whole)
				easy = gate8(J, i, px, py, &idle, &gc);
			for (int l = 0; l < (whole ? PS_LANES : 1); l++) {
				size_t il = i + (size_t)l;
				if (J->drop && J->pass == 2)
					J->drop[il] = 0;
				if (J->mask && !(J->mask[il] > 0.5f))
					continue;
				if (easy >> l & 1)
					st->pixels++;
				else if (!(idle >> l & 1))
					pixel(J, st, n, px + l, py, il);
			}
			if (whole)
				px += PS_LANES - 1;
		}
	}
}

int hl_reject(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
	      const struct hl_opts *o, struct img *normal, struct img *albedo, struct img *conf,
	      uint8_t *drop, struct hl_stats *st, struct sw_err *err)
{
	memset(st, 0, sizeof *st);
	if (L->n != f->n)
		return sw_err_set(err, "highlights: %d light directions for %d light frames", L->n, f->n);
	const struct img *outs[3] = { normal, albedo, conf };
	for (int i = 0; i < 3; i++)
		if (!outs[i]->data || outs[i]->w != f->w || outs[i]->h != f->h || outs[i]->type != IMG_F32 ||
		    outs[i]->c != (i == 2 ? 1 : 3))
			return sw_err_set(err, "highlights: output %d is not a %dx%d float map", i, f->w, f->h);
	struct hl_opts oo = *o;
	if (!(oo.excess > 0))
		oo.excess = HL_EXCESS;
	if (!(oo.noise > 0))
		oo.noise = HL_NOISE;
	if (!(oo.fit > 0))
		oo.fit = HL_FIT;
	if (oo.max_drop < 1 || oo.max_drop > 2)
		oo.max_drop = 2;
	if (oo.rank <= 0)
		oo.rank = HL_RANK;
	struct hl_job *J = sw_xcalloc(1, sizeof *J);
	J->f = f;
	J->mask = mask;
	J->o = &oo;
	J->normal = normal->data;
	J->albedo = albedo->data;
	J->conf = conf->data;
	J->drop = drop;
	for (int k = 0; k < L->n; k++) {
		double e = L->intensity[k] > 0 ? L->intensity[k] : 1.0;
		for (int i = 0; i < 3; i++) {
			J->a[k][i] = e * L->dir[k][i];
		}
		double h[3] = { L->dir[k][0], L->dir[k][1], L->dir[k][2] + 1 };
		double hl = sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
		for (int i = 0; i < 3; i++)
			J->h[k][i] = hl > 0 ? h[i] / hl : 0;
	}
	if (f->n <= TAB_LIGHTS) {
		size_t nm = (size_t)1 << f->n;
		J->tab = sw_xcalloc(nm, sizeof *J->tab);
		J->tab_ok = sw_xcalloc(nm, 1);
		J->tab_lam = sw_xcalloc(nm * TAB_LIGHTS * TAB_LIGHTS, sizeof *J->tab_lam);
		for (size_t m = 0; m < nm; m++) {
			double P[3][SCAN_MAX_LIGHTS];
			if (!hl_pinv((const double (*)[3])J->a, f->n, m, P))
				continue;
			J->tab_ok[m] = 1;
			for (int i = 0; i < 3; i++)
				for (int k = 0; k < f->n; k++)
					J->tab[m][i][k] = P[i][k];
		}
		for (size_t m = 0; m < nm; m++)
			if (J->tab_ok[m])
				pair_lambdas(J, f->n, m, J->tab_lam + m * TAB_LIGHTS * TAB_LIGHTS);
		J->vt = sw_xcalloc(nm, sizeof *J->vt);
		for (int k = 0; k < f->n; k++)
			for (int i = 0; i < 3; i++)
				J->va[k][i] = (float)J->a[k][i];
		for (size_t m = 0; m < nm; m++)
			vtab(J, f->n, m, &J->vt[m]);
	}
	J->bs = hl_block_size(f->w, f->h);
	/* a block's median from some 1000 of its pixels or more (a 128 px block: every 4th of
	 * every 4th row), all of them in blocks under 64 px */
	J->step = J->bs >= 128 ? 4 : J->bs >= 64 ? 2 : 1;
	J->bw = (f->w + J->bs - 1) / J->bs;
	J->bh = (f->h + J->bs - 1) / J->bs;
	size_t nb = (size_t)J->bw * (size_t)J->bh;
	J->hist = sw_xcalloc(nb * (size_t)f->n * HBINS, sizeof *J->hist);
	J->base = sw_xcalloc(nb * (size_t)f->n, sizeof *J->base);
	int tasks = J->bh;
	J->rank = oo.rank;
	J->pass = 1;
	par_for(o->threads, tasks, J, rows);
	/* the baselines: each block's median, the light's over every block where a block has
	 * too few samples (the swatch's edge, shadows), 0 for a light with none at all */
	for (int k = 0; k < f->n; k++) {
		uint32_t *all = sw_xcalloc(HBINS, sizeof *all);
		for (size_t b = 0; b < nb; b++)
			for (int i = 0; i < HBINS; i++)
				all[i] += J->hist[(b * (size_t)f->n + (size_t)k) * HBINS + (size_t)i];
		double g = hist_median(all, 1);
		free(all);
		g = isnan(g) ? 0 : g;
		for (size_t b = 0; b < nb; b++) {
			double m = hist_median(J->hist + (b * (size_t)f->n + (size_t)k) * HBINS, MIN_BLOCK_SAMPLES);
			J->base[b * (size_t)f->n + (size_t)k] = (float)(isnan(m) ? g : m);
		}
	}
	J->pass = 2;
	par_for(o->threads, tasks, J, rows);
	for (int t = 0; t < 64; t++) {
		st->pixels += J->st[t].pixels;
		st->rejected += J->st[t].rejected;
		st->unshadowed += J->st[t].unshadowed;
		st->samples += J->st[t].samples;
		for (int k = 0; k < f->n; k++)
			st->per_light[k] += J->st[t].per_light[k];
	}
	free(J->hist);
	free(J->base);
	free(J->tab);
	free(J->tab_ok);
	free(J->tab_lam);
	free(J->vt);
	free(J);
	return 0;
}
