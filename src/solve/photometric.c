/* photometric.c: the per-pixel least-squares solve over planar float rows, threaded over row
 * blocks; pseudo-inverses per light subset (bit mask) tabulated once or cached lazily. */
#include "solve/photometric.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "util/alloc.h"
#include "util/fs.h"

#define HIST_BINS 2000  /* relative residual histogram over [0, 1) */
#define CACHE_SLOTS 4096
#define CACHE_PROBE 8
#define ROW_BLOCK 16

struct ps_pinv {
	int n;
	float a[SCAN_MAX_LIGHTS][3];  /* E_k L_k */
	int table;                    /* 1: tab holds every subset */
	float *tab;                   /* [1 << n][3][n] */
	unsigned char *ok;            /* [1 << n]: subset determines a normal */
};

/* P = (A_S^T A_S)^-1 A_S^T into out[3][n] (zeros for lights outside S). Returns 1 when the
 * subset determines the normal (three or more lights, not coplanar), else 0. */
static int pinv_subset(const struct ps_pinv *p, uint64_t m, float *out)
{
	int n = p->n;
	memset(out, 0, sizeof(float) * 3 * (size_t)n);
	if (__builtin_popcountll(m) < 3)
		return 0;
	double M[3][3] = { { 0 } };
	for (int k = 0; k < n; k++)
		if (m >> k & 1)
			for (int i = 0; i < 3; i++)
				for (int j = 0; j < 3; j++)
					M[i][j] += (double)p->a[k][i] * p->a[k][j];
	double c00 = M[1][1] * M[2][2] - M[1][2] * M[2][1];
	double c01 = M[1][2] * M[2][0] - M[1][0] * M[2][2];
	double c02 = M[1][0] * M[2][1] - M[1][1] * M[2][0];
	double det = M[0][0] * c00 + M[0][1] * c01 + M[0][2] * c02;
	double tr = (M[0][0] + M[1][1] + M[2][2]) / 3.0;
	/* det / (trace/3)^3 is 1 for an isotropic set and goes to 0 as the lights flatten
	 * into a plane */
	if (!(tr > 0) || !(det / (tr * tr * tr) > 1e-5))
		return 0;
	double inv[3][3] = {
		{ c00 / det, (M[0][2] * M[2][1] - M[0][1] * M[2][2]) / det, (M[0][1] * M[1][2] - M[0][2] * M[1][1]) / det },
		{ c01 / det, (M[0][0] * M[2][2] - M[0][2] * M[2][0]) / det, (M[0][2] * M[1][0] - M[0][0] * M[1][2]) / det },
		{ c02 / det, (M[0][1] * M[2][0] - M[0][0] * M[2][1]) / det, (M[0][0] * M[1][1] - M[0][1] * M[1][0]) / det },
	};
	for (int k = 0; k < n; k++)
		if (m >> k & 1)
			for (int i = 0; i < 3; i++)
				out[i * n + k] = (float)(inv[i][0] * p->a[k][0] + inv[i][1] * p->a[k][1] +
							 inv[i][2] * p->a[k][2]);
	return 1;
}

int ps_pinv_new(const struct ps_lights *L, struct ps_pinv **out, struct sw_err *err)
{
	*out = NULL;
	if (L->n < 3)
		return sw_err_set(err, "%d light%s: photometric stereo needs at least 3 lights", L->n,
				  L->n == 1 ? "" : "s");
	if (L->n > SCAN_MAX_LIGHTS)
		return sw_err_set(err, "%d lights: at most %d are supported", L->n, SCAN_MAX_LIGHTS);
	struct ps_pinv *p = SW_NEW(struct ps_pinv);
	p->n = L->n;
	for (int k = 0; k < L->n; k++) {
		double e = L->intensity[k] > 0 ? L->intensity[k] : 1.0;
		for (int i = 0; i < 3; i++)
			p->a[k][i] = (float)(e * L->dir[k][i]);
	}
	float *full = sw_xmalloc(sizeof(float) * 3 * (size_t)p->n);
	int ok = pinv_subset(p, L->n == 64 ? ~0ull : ((1ull << L->n) - 1), full);
	free(full);
	if (!ok) {
		ps_pinv_free(p);
		return sw_err_set(err, "the %d light directions are coplanar (or nearly): they do not "
				       "determine a normal; lights must not lie in one plane through the swatch",
				  L->n);
	}
	if (L->n <= PS_TABLE_MAX_LIGHTS) {
		size_t ns = (size_t)1 << L->n;
		p->table = 1;
		p->tab = sw_xmalloc(ns * 3 * (size_t)L->n * sizeof(float));
		p->ok = sw_xmalloc(ns);
		for (size_t m = 0; m < ns; m++)
			p->ok[m] = (unsigned char)pinv_subset(p, m, p->tab + m * 3 * (size_t)L->n);
	}
	*out = p;
	return 0;
}

void ps_pinv_free(struct ps_pinv *p)
{
	if (!p)
		return;
	free(p->tab);
	free(p->ok);
	free(p);
}

/* Per-thread cache of subset pseudo-inverses for more than PS_TABLE_MAX_LIGHTS lights. */
struct pcache {
	uint64_t key[CACHE_SLOTS];
	unsigned char ok[CACHE_SLOTS];
	float *mat;      /* [CACHE_SLOTS][3][n] */
	float *scratch;  /* [3][n], for a subset that finds no free slot */
};

static const float *lookup(const struct ps_pinv *p, struct pcache *c, uint64_t m)
{
	if (p->table)
		return p->ok[m] ? p->tab + m * 3 * (size_t)p->n : NULL;
	size_t h = (size_t)((m * 0x9E3779B97F4A7C15ull) >> 52) & (CACHE_SLOTS - 1);
	for (int i = 0; i < CACHE_PROBE; i++) {
		size_t s = (h + (size_t)i) & (CACHE_SLOTS - 1);
		float *mat = c->mat + s * 3 * (size_t)p->n;
		if (c->key[s] == m)
			return c->ok[s] ? mat : NULL;
		if (c->key[s] == 0) {
			c->key[s] = m;
			c->ok[s] = (unsigned char)pinv_subset(p, m, mat);
			return c->ok[s] ? mat : NULL;
		}
	}
	return pinv_subset(p, m, c->scratch) ? c->scratch : NULL;
}

struct job {
	const struct ps_frames *f;
	const struct ps_pinv *p;
	const float *mask;
	float shadow;
	struct img *normal, *albedo, *conf;
	int next_row;      /* atomic */
	pthread_mutex_t lock;
	long pixels, fallback;
	double lights_used, resid_sum;
	double hist[HIST_BINS + 1];
	int failed;
};

/* Per-thread scratch for one chunk of a row: planar, so every pass but the subset gather
 * runs as straight vector loops over pixels. */
#define CHUNK 512
struct scratch {
	float *y;        /* [n][CHUNK] luminance, zeroed where the sample is rejected */
	uint64_t m[CHUNK];
	float ymax[CHUNK], nx[CHUNK], ny[CHUNK], nz[CHUNK], a[CHUNK];
	float ss[CHUNK], sr[CHUNK], sg[CHUNK], sb[CHUNK], res[CHUNK], yy[CHUNK], cnt[CHUNK];
};

static void solve_chunk(struct job *j, struct pcache *cache, struct scratch *sc, size_t i0, int len,
			long *pix, long *fb, double *used, double *rsum, double *hist)
{
	const struct ps_frames *f = j->f;
	const struct ps_pinv *p = j->p;
	const int n = f->n;
	const float lr = 0.2126f, lg = 0.7152f, lb = 0.0722f, shadow = j->shadow;
	const float inv_n2 = n > 2 ? 1.0f / (float)(n - 2) : 1.0f;
	float *restrict ymax = sc->ymax;
	uint64_t *restrict m = sc->m;
	/* pass 1: luminance and each pixel's brightest (saturated counts as full scale) */
	for (int x = 0; x < len; x++)
		ymax[x] = 0.0f;
	for (int k = 0; k < n; k++) {
		const float *restrict R = f->rgb[k][0] + i0, *restrict G = f->rgb[k][1] + i0, *restrict B = f->rgb[k][2] + i0;
		float *restrict y = sc->y + (size_t)k * CHUNK;
		for (int x = 0; x < len; x++) {
			float v = lr * R[x] + lg * G[x] + lb * B[x];
			float vc = v >= PS_SAT_TEST ? 1.0f : v;
			y[x] = v;
			ymax[x] = vc > ymax[x] ? vc : ymax[x];
		}
	}
	/* pass 2: the usable lights as a bit mask; rejected samples read as 0 */
	for (int x = 0; x < len; x++) {
		m[x] = 0;
		ymax[x] *= shadow;
	}
	for (int k = 0; k < n; k++) {
		float *restrict y = sc->y + (size_t)k * CHUNK;
		for (int x = 0; x < len; x++) {
			float v = y[x];
			int u = (v < PS_SAT_TEST) & (v > ymax[x]) & (v > 0.0f);
			m[x] |= (uint64_t)u << k;
			y[x] = u ? v : 0.0f;
		}
	}
	if (j->mask)
		for (int x = 0; x < len; x++)
			m[x] = j->mask[i0 + (size_t)x] > 0.5f ? m[x] : 0;
	/* pass 3: x = P[mask] y, the one gather */
	for (int x = 0; x < len; x++) {
		const float *P = m[x] ? lookup(p, cache, m[x]) : NULL;
		float x0 = 0, x1 = 0, x2 = 0;
		if (P)
			for (int k = 0; k < n; k++) {
				float v = sc->y[(size_t)k * CHUNK + (size_t)x];
				x0 += P[k] * v;
				x1 += P[n + k] * v;
				x2 += P[2 * n + k] * v;
			}
		float a = sqrtf(x0 * x0 + x1 * x1 + x2 * x2);
		int ok = a > 1e-12f && a < 1e30f;
		float inv = ok ? 1.0f / a : 0.0f;
		sc->nx[x] = x0 * inv;
		sc->ny[x] = x1 * inv;
		sc->nz[x] = ok ? x2 * inv : 1.0f;
		sc->a[x] = ok ? a : 0.0f;
		m[x] = ok ? m[x] : 0;
	}
	/* pass 4: shading, albedo and residual sums */
	for (int x = 0; x < len; x++)
		sc->ss[x] = sc->sr[x] = sc->sg[x] = sc->sb[x] = sc->res[x] = sc->yy[x] = sc->cnt[x] = 0.0f;
	for (int k = 0; k < n; k++) {
		const float *restrict R = f->rgb[k][0] + i0, *restrict G = f->rgb[k][1] + i0, *restrict B = f->rgb[k][2] + i0;
		const float *restrict y = sc->y + (size_t)k * CHUNK;
		const float a0 = p->a[k][0], a1 = p->a[k][1], a2 = p->a[k][2];
		for (int x = 0; x < len; x++) {
			float u = (float)((m[x] >> k) & 1);
			float s = (sc->nx[x] * a0 + sc->ny[x] * a1 + sc->nz[x] * a2) * u;
			sc->ss[x] += s * s;
			sc->sr[x] += s * R[x];
			sc->sg[x] += s * G[x];
			sc->sb[x] += s * B[x];
			float e = y[x] - sc->a[x] * s;
			sc->res[x] += e * e;
			sc->yy[x] += y[x] * y[x];
			sc->cnt[x] += u;
		}
	}
	/* pass 5: outputs and statistics */
	float *no = (float *)j->normal->data + i0 * 3;
	float *al = (float *)j->albedo->data + i0 * 3;
	float *co = (float *)j->conf->data + i0;
	for (int x = 0; x < len; x++) {
		int in = !j->mask || j->mask[i0 + (size_t)x] > 0.5f;
		*pix += in;
		no[3 * x] = sc->nx[x];
		no[3 * x + 1] = sc->ny[x];
		no[3 * x + 2] = sc->nz[x];
		if (!m[x]) {
			*fb += in;
			al[3 * x] = al[3 * x + 1] = al[3 * x + 2] = 0.0f;
			co[x] = 0.0f;
			continue;
		}
		float is = sc->ss[x] > 1e-20f ? 1.0f / sc->ss[x] : 0.0f;
		al[3 * x] = sc->sr[x] * is;
		al[3 * x + 1] = sc->sg[x] * is;
		al[3 * x + 2] = sc->sb[x] * is;
		float rel = sc->yy[x] > 0 ? sqrtf(sc->res[x] / sc->yy[x]) : 1.0f;
		float q = rel * 20.0f; /* rel / 0.05 */
		co[x] = (sc->cnt[x] - 2.0f) * inv_n2 / (1.0f + q * q);
		*used += sc->cnt[x];
		*rsum += rel;
		int bin = (int)(rel * HIST_BINS);
		hist[bin < 0 ? 0 : bin > HIST_BINS ? HIST_BINS : bin]++;
	}
}

static void solve_rows(struct job *j, struct pcache *cache, struct scratch *sc, int y0, int y1,
		       long *pix, long *fb, double *used, double *rsum, double *hist)
{
	const int w = j->f->w;
	for (int row = y0; row < y1; row++)
		for (int x = 0; x < w; x += CHUNK)
			solve_chunk(j, cache, sc, (size_t)row * (size_t)w + (size_t)x, w - x < CHUNK ? w - x : CHUNK,
				    pix, fb, used, rsum, hist);
}

static void *worker(void *arg)
{
	struct job *j = arg;
	struct pcache *cache = NULL;
	if (!j->p->table) {
		cache = sw_xcalloc(1, sizeof *cache);
		cache->mat = sw_try_malloc_array((size_t)CACHE_SLOTS * 3 * (size_t)j->p->n, sizeof(float));
		cache->scratch = sw_xmalloc(3 * (size_t)j->p->n * sizeof(float));
		if (!cache->mat) {
			free(cache->scratch);
			free(cache);
			__atomic_store_n(&j->failed, 1, __ATOMIC_RELAXED);
			return NULL;
		}
	}
	long pix = 0, fb = 0;
	double used = 0, rsum = 0;
	double *hist = sw_xcalloc(HIST_BINS + 1, sizeof(double));
	struct scratch *sc = sw_xcalloc(1, sizeof *sc);
	sc->y = sw_xcalloc((size_t)j->f->n * CHUNK, sizeof(float));
	for (;;) {
		int y0 = __atomic_fetch_add(&j->next_row, ROW_BLOCK, __ATOMIC_RELAXED);
		if (y0 >= j->f->h)
			break;
		int y1 = y0 + ROW_BLOCK > j->f->h ? j->f->h : y0 + ROW_BLOCK;
		solve_rows(j, cache, sc, y0, y1, &pix, &fb, &used, &rsum, hist);
	}
	pthread_mutex_lock(&j->lock);
	j->pixels += pix;
	j->fallback += fb;
	j->lights_used += used;
	j->resid_sum += rsum;
	for (int b = 0; b <= HIST_BINS; b++)
		j->hist[b] += hist[b];
	pthread_mutex_unlock(&j->lock);
	free(hist);
	free(sc->y);
	free(sc);
	if (cache) {
		free(cache->mat);
		free(cache->scratch);
		free(cache);
	}
	return NULL;
}

static double hist_quantile(const double *hist, double total, double q)
{
	double acc = 0, want = q * total;
	for (int b = 0; b <= HIST_BINS; b++) {
		acc += hist[b];
		if (acc >= want)
			return (b + 0.5) / HIST_BINS;
	}
	return 1.0;
}

int ps_solve(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
	     const struct ps_opts *o, struct img *normal, struct img *albedo, struct img *conf,
	     struct ps_stats *st, struct sw_err *err)
{
	memset(normal, 0, sizeof *normal);
	memset(albedo, 0, sizeof *albedo);
	memset(conf, 0, sizeof *conf);
	memset(st, 0, sizeof *st);
	double t0 = sw_now();
	if (L->n != f->n)
		return sw_err_set(err, "%d light directions for %d light frames", L->n, f->n);
	struct ps_pinv *p;
	if (ps_pinv_new(L, &p, err))
		return -1;
	if (frames_img_alloc(normal, f->w, f->h, 3, err) || frames_img_alloc(albedo, f->w, f->h, 3, err) ||
	    frames_img_alloc(conf, f->w, f->h, 1, err)) {
		img_free(normal);
		img_free(albedo);
		img_free(conf);
		ps_pinv_free(p);
		return -1;
	}
	struct job *j = sw_xcalloc(1, sizeof *j);
	j->f = f;
	j->p = p;
	j->mask = mask;
	j->shadow = (float)o->shadow;
	j->normal = normal;
	j->albedo = albedo;
	j->conf = conf;
	pthread_mutex_init(&j->lock, NULL);
	int nt = o->threads > 0 ? o->threads : (int)sysconf(_SC_NPROCESSORS_ONLN);
	nt = nt < 1 ? 1 : nt > 256 ? 256 : nt;
	int rows = (f->h + ROW_BLOCK - 1) / ROW_BLOCK;
	nt = nt > rows ? rows : nt;
	pthread_t *th = sw_xcalloc((size_t)nt, sizeof *th);
	int started = 0;
	for (int t = 1; t < nt; t++)
		if (pthread_create(&th[t], NULL, worker, j) == 0)
			started = t;
		else
			break;
	worker(j); /* this thread works too */
	for (int t = 1; t <= started; t++)
		pthread_join(th[t], NULL);
	free(th);
	int rc = 0;
	if (j->failed) {
		rc = sw_err_set(err, "out of memory for the subset cache of %d lights", f->n);
	} else {
		long solved = j->pixels - j->fallback;
		st->pixels = j->pixels;
		st->fallback = j->fallback;
		st->mean_lights = solved > 0 ? j->lights_used / (double)solved : 0;
		st->resid_mean = solved > 0 ? j->resid_sum / (double)solved : 0;
		st->resid_median = solved > 0 ? hist_quantile(j->hist, (double)solved, 0.5) : 0;
		st->resid_p90 = solved > 0 ? hist_quantile(j->hist, (double)solved, 0.9) : 0;
		st->threads = started + 1;
	}
	pthread_mutex_destroy(&j->lock);
	free(j);
	ps_pinv_free(p);
	if (rc) {
		img_free(normal);
		img_free(albedo);
		img_free(conf);
	}
	st->seconds = sw_now() - t0;
	return rc;
}
