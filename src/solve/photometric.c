/* photometric.c: the per-pixel least-squares solve over the blocked 16-bit stack, threaded
 * over tasks of blocks that stay in L1/L2; pseudo-inverses per light subset (bit mask)
 * tabulated once or cached lazily beyond 12 lights. The portable kernel is here; x86-64
 * with AVX2 runs ps_kernel_avx2.c's, with AVX-512 ps_kernel_avx512.c's (ps_kernel_pick). */
#include "solve/photometric.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "math/mat3.h"
#include "math/par.h"
#include "solve/ps_kernel.h"

#define CACHE_PROBE 8
#define BLOCKS_PER_TASK 2048  /* 16 Ki pixels a task: 0.6 MiB of six-light input */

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
	double inv[3][3];
	if (!mat3_inverse(M, inv))
		return 0;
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

const float *ps_pinv_cached(const struct ps_pinv *p, struct ps_pcache *c, uint64_t m)
{
	size_t h = (size_t)((m * 0x9E3779B97F4A7C15ull) >> 52) & (PS_CACHE_SLOTS - 1);
	for (int i = 0; i < CACHE_PROBE; i++) {
		size_t s = (h + (size_t)i) & (PS_CACHE_SLOTS - 1);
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

void ps_pinv_free(struct ps_pinv *p)
{
	if (!p)
		return;
	free(p->tab);
	free(p->ok);
	free(p);
}

/* The portable kernel: eight pixels at a time, every light folded in registers, in GCC/Clang
 * vector extensions (the compiler picks the instructions; on x86-64 without AVX2, SSE2). */
#define LANES PS_LANES
typedef float v8f __attribute__((vector_size(32)));
typedef int32_t v8i __attribute__((vector_size(32)));
typedef uint16_t v8h __attribute__((vector_size(16)));
typedef int16_t v8hs __attribute__((vector_size(16)));

/* (macros: a function returning a vector would change the baseline ABI) */
#ifdef __clang__
#define SHUF(a, b, i0, i1, i2, i3, i4, i5, i6, i7) __builtin_shufflevector(a, b, i0, i1, i2, i3, i4, i5, i6, i7)
#else
#define SHUF(a, b, i0, i1, i2, i3, i4, i5, i6, i7) __builtin_shuffle(a, b, (v8i){ i0, i1, i2, i3, i4, i5, i6, i7 })
#endif
/* x, y, z of 8 pixels to 24 interleaved floats at out (three vector stores) */
#define STORE3(out, x, y, z)                                                        \
	do {                                                                        \
		v8f lo_ = SHUF(x, y, 0, 8, 1, 9, 2, 10, 3, 11);                     \
		v8f hi_ = SHUF(x, y, 4, 12, 5, 13, 6, 14, 7, 15);                   \
		v8f o0_ = SHUF(lo_, z, 0, 1, 8, 2, 3, 9, 4, 5);                     \
		v8f t_ = SHUF(lo_, hi_, 0, 6, 7, 0, 8, 9, 0, 10);                   \
		v8f o1_ = SHUF(t_, z, 10, 1, 2, 11, 4, 5, 12, 7);                   \
		v8f o2_ = SHUF(hi_, z, 3, 13, 4, 5, 14, 6, 7, 15);                  \
		memcpy((out), &o0_, sizeof o0_);                                    \
		memcpy((out) + 8, &o1_, sizeof o1_);                                \
		memcpy((out) + 16, &o2_, sizeof o2_);                               \
	} while (0)
#define vsel(c, a, b) ((v8f)(((c) & (v8i)(a)) | (~(c) & (v8i)(b))))
#define vsplat(v) ((v8f){ (v), (v), (v), (v), (v), (v), (v), (v) })

/* Per lane, over one task (folded into the tally after it). */
struct lanes {
	v8i pix, fb;
	v8f used, rsum;
};

/* Where one block of LANES pixels reads and writes: the stack's block and the outputs at
 * its pixels, or (the frame's last, partial block) padded copies. */
struct block {
	const uint16_t *q;     /* the block: frame s at q + s * 3 * LANES */
	const float *mask;
	float *no, *al, *co;
	int cnt;  /* pixels that are real: LANES but in the last block */
};

/* One block; n is a parameter so that the common light counts get a copy of their own with
 * the loops over lights unrolled (see ps_blocks_portable). */
static inline __attribute__((always_inline)) void solve_block(const struct ps_task *t, struct ps_pcache *cache,
							       const struct block *b, struct ps_tally *st,
							       struct lanes *ln, const int n)
{
	const struct ps_frames *f = t->f;
	const struct ps_pinv *p = t->p;
	const float full = 1.0f / f->unit, sat_y = 4.0f * full;
	const v8f lr = vsplat(0.2126f), lg = vsplat(0.7152f), lb = vsplat(0.0722f), zero = vsplat(0.0f);
	v8f R[SCAN_MAX_LIGHTS], G[SCAN_MAX_LIGHTS], B[SCAN_MAX_LIGHTS], Y[SCAN_MAX_LIGHTS];
	v8i U[SCAN_MAX_LIGHTS];
	v8f ymax = zero;
	/* samples in codes, dark subtracted; a saturated sample's luminance reads as sat_y and
	 * counts as full scale for the pixel's brightest */
	const uint16_t *dq = f->dark ? b->q + (size_t)f->dark_slot * 3 * LANES : NULL;
	for (int k = 0; k < n; k++) {
		const uint16_t *fq = b->q + (size_t)f->slot[k] * 3 * LANES;
		v8h r, g, bb;
		memcpy(&r, fq, sizeof r);
		memcpy(&g, fq + LANES, sizeof g);
		memcpy(&bb, fq + 2 * LANES, sizeof bb);
		v8i sat = __builtin_convertvector((v8hs)(r == (v8h){ 0xffff, 0xffff, 0xffff, 0xffff, 0xffff, 0xffff, 0xffff, 0xffff }), v8i);
		if (dq) {
			v8h dr, dg, db;
			memcpy(&dr, dq, sizeof dr);
			memcpy(&dg, dq + LANES, sizeof dg);
			memcpy(&db, dq + 2 * LANES, sizeof db);
			r = (r - dr) & (v8h)(r > dr);
			g = (g - dg) & (v8h)(g > dg);
			bb = (bb - db) & (v8h)(bb > db);
		}
		/* through int32: a signed conversion is one instruction, an unsigned one several */
		R[k] = __builtin_convertvector(__builtin_convertvector(r, v8i), v8f);
		G[k] = __builtin_convertvector(__builtin_convertvector(g, v8i), v8f);
		B[k] = __builtin_convertvector(__builtin_convertvector(bb, v8i), v8f);
		v8f v = lr * R[k] + lg * G[k] + lb * B[k];
		Y[k] = vsel(sat, vsplat(sat_y), v);
		v = vsel(sat, vsplat(full), v);
		ymax = vsel(v > ymax, v, ymax);
	}
	/* the usable lights: not saturated, above shadow x the brightest, above zero; their
	 * set as a bit mask (lights 32 and up in mhi) */
	const v8f thr = ymax * vsplat(t->shadow);
	const v8i iota = { 0, 1, 2, 3, 4, 5, 6, 7 };
	v8i inside = iota < (v8i){ b->cnt, b->cnt, b->cnt, b->cnt, b->cnt, b->cnt, b->cnt, b->cnt };
	if (b->mask) {
		v8f mk;
		memcpy(&mk, b->mask, sizeof mk);
		inside &= mk > vsplat(0.5f);
	}
	v8i mlo = iota - iota, mhi = mlo;
	for (int k = 0; k < n; k++) {
		v8i ok = (Y[k] < vsplat(sat_y)) & (Y[k] > thr) & (Y[k] > zero) & inside;
		U[k] = ok;
		Y[k] = vsel(ok, Y[k], zero);
		if (k < 32)
			mlo |= (ok & 1) << k;
		else
			mhi |= (ok & 1) << (k - 32);
	}
	/* x = P[subset] y: one table row per distinct subset in the block (one, mostly; two or
	 * three at a shadow's edge), applied to all lanes and kept where the lanes use it */
	v8f x0 = zero, x1 = zero, x2 = zero;
	v8i pend = (mlo | mhi) != (iota - iota);
	for (int l = 0; l < LANES; l++) {
		if (!pend[l])
			continue;
		v8i sel = (mlo == (v8i){ mlo[l], mlo[l], mlo[l], mlo[l], mlo[l], mlo[l], mlo[l], mlo[l] }) &
			  (mhi == (v8i){ mhi[l], mhi[l], mhi[l], mhi[l], mhi[l], mhi[l], mhi[l], mhi[l] });
		pend &= ~sel;
		const float *P = ps_pinv_for(p, cache, (uint64_t)(uint32_t)mhi[l] << 32 | (uint32_t)mlo[l]);
		if (!P)
			continue;
		v8f s0 = zero, s1 = zero, s2 = zero;
		for (int k = 0; k < n; k++) {
			s0 += vsplat(P[k]) * Y[k];
			s1 += vsplat(P[n + k]) * Y[k];
			s2 += vsplat(P[2 * n + k]) * Y[k];
		}
		x0 = vsel(sel, s0, x0);
		x1 = vsel(sel, s1, x1);
		x2 = vsel(sel, s2, x2);
	}
	/* normal and albedo from x = rho N */
	v8f a2 = x0 * x0 + x1 * x1 + x2 * x2, al;
	for (int l = 0; l < LANES; l++)
		al[l] = sqrtf(a2[l]);
	v8i solved = (al > vsplat(1e-12f)) & (al < vsplat(1e30f)) & ((mlo | mhi) != 0);
	v8f inv = vsel(solved, vsplat(1.0f) / al, zero);
	v8f nx = x0 * inv, ny = x1 * inv, nz = vsel(solved, x2 * inv, vsplat(1.0f));
	al = vsel(solved, al, zero);
	/* shading, per-channel albedo and residual over the used lights */
	v8f ss = zero, sr = zero, sg = zero, sb = zero, res = zero, yy = zero, cnt = zero;
	for (int k = 0; k < n; k++) {
		v8f s = vsel(U[k], nx * vsplat(p->a[k][0]) + ny * vsplat(p->a[k][1]) + nz * vsplat(p->a[k][2]), zero);
		ss += s * s;
		sr += s * R[k];
		sg += s * G[k];
		sb += s * B[k];
		v8f e = Y[k] - al * s;
		res += e * e;
		yy += Y[k] * Y[k];
		cnt += vsel(U[k], vsplat(1.0f), zero);
	}
	/* albedo back from codes to linear values */
	v8f is = vsel(solved & (ss > vsplat(1e-20f)), vsplat(f->unit) / ss, zero);
	v8i lit = yy > zero;
	v8f rel2 = vsel(lit, res / vsel(lit, yy, vsplat(1.0f)), vsplat(1.0f)), rel;
	for (int l = 0; l < LANES; l++)
		rel[l] = sqrtf(rel2[l]);
	v8f q = rel * vsplat(20.0f); /* rel / 0.05 */
	v8f conf = vsel(solved, (cnt - vsplat(2.0f)) * vsplat(n > 2 ? 1.0f / (float)(n - 2) : 1.0f) /
					(vsplat(1.0f) + q * q), zero);
	sr *= is, sg *= is, sb *= is;
	/* out, interleaved (a partial block writes into padding) */
	STORE3(b->no, nx, ny, nz);
	STORE3(b->al, sr, sg, sb);
	memcpy(b->co, &conf, sizeof conf);
	/* statistics; the histogram is one per lane, interleaved: neighbours' residuals fall in
	 * one bin, and eight increments of one counter would wait on each other */
	v8i bin = __builtin_convertvector(rel * vsplat((float)PS_HIST_BINS), v8i);
	v8i top = iota - iota + PS_HIST_BINS;
	bin &= bin > iota - iota;
	bin = ((bin > top) & top) | ((bin <= top) & bin);
	bin = ((solved & bin) | (~solved & (top + 1))) * LANES + iota;
	ln->pix -= inside;
	ln->fb -= inside & ~solved;
	ln->used += vsel(solved, cnt, zero);
	ln->rsum += vsel(solved, rel, zero);
	for (int l = 0; l < LANES; l += PS_HIST_STEP)
		st->hist[bin[l]]++;
}

static inline __attribute__((always_inline)) void blocks(const struct ps_task *t, struct ps_pcache *cache, size_t b0,
							  size_t b1, struct ps_tally *st, const int n)
{
	const struct ps_frames *f = t->f;
	const size_t np = (size_t)f->w * (size_t)f->h;
	struct block b;
	struct lanes ln;
	memset(&ln, 0, sizeof ln);
	for (size_t blk = b0; blk < b1; blk++) {
		size_t i = blk * LANES;
		b.q = ps_block(f, blk, 0);
		b.cnt = np - i < LANES ? (int)(np - i) : LANES;
		if (b.cnt == LANES) {
			b.mask = t->mask ? t->mask + i : NULL;
			b.no = t->normal + 3 * i;
			b.al = t->albedo + 3 * i;
			b.co = t->conf + i;
			solve_block(t, cache, &b, st, &ln, n);
			continue;
		}
		/* the last block: padded outputs and mask */
		float padm[LANES] = { 0 }, pado[3 * LANES], pada[3 * LANES], padc[LANES];
		size_t cnt = (size_t)b.cnt;
		if (t->mask)
			memcpy(padm, t->mask + i, cnt * sizeof(float));
		b.mask = t->mask ? padm : NULL;
		b.no = pado;
		b.al = pada;
		b.co = padc;
		solve_block(t, cache, &b, st, &ln, n);
		memcpy(t->normal + 3 * i, pado, cnt * 3 * sizeof(float));
		memcpy(t->albedo + 3 * i, pada, cnt * 3 * sizeof(float));
		memcpy(t->conf + i, padc, cnt * sizeof(float));
	}
	for (int l = 0; l < LANES; l++) {
		st->pix += ln.pix[l];
		st->fb += ln.fb[l];
		st->used += ln.used[l];
		st->rsum += ln.rsum[l];
	}
}

/* Six lights (the rig's) get the unrolled copy. */
void ps_blocks_portable(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1, struct ps_tally *st)
{
	if (t->f->n == 6)
		blocks(t, c, b0, b1, st, 6);
	else
		blocks(t, c, b0, b1, st, t->f->n);
}

/* One worker's share of a solve: its subset cache (when the lights are too many for the
 * shared table) and its tally, taken at its first task. A cache line of its own: the kernels
 * add to the tally block by block, and two workers' tallies in one line cost the solve a
 * fifth of its time (6 MP, 2 cores). */
struct ps_worker {
	int ready;
	struct ps_pcache *cache;
	struct ps_tally st;
} __attribute__((aligned(64)));

struct job {
	struct ps_task t;
	int kernel;  /* enum ps_kernel, not AUTO */
	struct ps_worker *w; /* one a worker */
};

static void worker_free(struct ps_worker *w)
{
	free(w->st.hist);
	if (w->cache) {
		free(w->cache->mat);
		free(w->cache->scratch);
		free(w->cache);
	}
}

/* Task b (BLOCKS_PER_TASK pixel blocks) by worker (par_for_err). */
static int task(void *ctx, int b, int worker, struct sw_err *err)
{
	struct job *j = ctx;
	const struct ps_task *t = &j->t;
	struct ps_worker *w = &j->w[worker];
	if (!w->ready) {
		w->ready = 1;
		w->st.hist = sw_xcalloc((size_t)PS_HIST_ROWS * PS_LANES, sizeof(uint32_t));
		if (!t->p->table) {
			w->cache = sw_xcalloc(1, sizeof *w->cache);
			w->cache->mat = sw_try_malloc_array((size_t)PS_CACHE_SLOTS * 3 * (size_t)t->p->n, sizeof(float));
			w->cache->scratch = sw_xmalloc(3 * (size_t)t->p->n * sizeof(float));
			if (!w->cache->mat)
				return sw_err_set(err, "out of memory for the subset cache of %d lights", t->p->n);
		}
	}
	size_t b0 = (size_t)b * BLOCKS_PER_TASK;
	size_t b1 = b0 + BLOCKS_PER_TASK > t->f->nblocks ? t->f->nblocks : b0 + BLOCKS_PER_TASK;
	if (j->kernel == PS_KERNEL_AVX512)
		ps_blocks_avx512(t, w->cache, b0, b1, &w->st);
	else if (j->kernel == PS_KERNEL_AVX2)
		ps_blocks_avx2(t, w->cache, b0, b1, &w->st);
	else
		ps_blocks_portable(t, w->cache, b0, b1, &w->st);
	return 0;
}

int ps_kernel_pick(int want)
{
	if (want == PS_KERNEL_AUTO)
		want = PS_KERNEL_AVX512;
	if (want >= PS_KERNEL_AVX512 && ps_have_avx512())
		return PS_KERNEL_AVX512;
	if (want >= PS_KERNEL_AVX2 && ps_have_avx2())
		return PS_KERNEL_AVX2;
	return PS_KERNEL_PORTABLE;
}

const char *ps_kernel_name(int kernel)
{
	switch (kernel) {
	case PS_KERNEL_PORTABLE: return "portable";
	case PS_KERNEL_AVX2: return "avx2";
	case PS_KERNEL_AVX512: return "avx512";
	default: return "auto";
	}
}

static double hist_quantile(const double *hist, double total, double q)
{
	double acc = 0, want = q * total;
	for (int b = 0; b <= PS_HIST_BINS; b++) {
		acc += hist[b];
		if (acc >= want)
			return (b + 0.5) / PS_HIST_BINS;
	}
	return 1.0;
}

/* Touches every page of n bytes (4 KiB apart: right for small pages and huge ones). */
int ps_outputs_alloc(int w, int h, struct img *normal, struct img *albedo, struct img *conf,
		     int fault_in, struct sw_err *err)
{
	memset(normal, 0, sizeof *normal);
	memset(albedo, 0, sizeof *albedo);
	memset(conf, 0, sizeof *conf);
	if (par_img_alloc(normal, w, h, 3, err) || par_img_alloc(albedo, w, h, 3, err) ||
	    par_img_alloc(conf, w, h, 1, err)) {
		img_free(normal);
		img_free(albedo);
		img_free(conf);
		return -1;
	}
	if (fault_in) {
		par_prefault(normal->data, img_bytes(normal), 0);
		par_prefault(albedo->data, img_bytes(albedo), 0);
		par_prefault(conf->data, img_bytes(conf), 0);
	}
	return 0;
}

int ps_solve(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
	     const struct ps_opts *o, struct img *normal, struct img *albedo, struct img *conf,
	     struct ps_stats *st, struct sw_err *err)
{
	memset(st, 0, sizeof *st);
	if (ps_outputs_alloc(f->w, f->h, normal, albedo, conf, 0, err))
		return -1;
	if (ps_solve_into(f, L, mask, o, normal, albedo, conf, st, err)) {
		img_free(normal);
		img_free(albedo);
		img_free(conf);
		return -1;
	}
	return 0;
}

int ps_solve_into(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
		  const struct ps_opts *o, struct img *normal, struct img *albedo, struct img *conf,
		  struct ps_stats *st, struct sw_err *err)
{
	memset(st, 0, sizeof *st);
	double t0 = sw_now();
	if (L->n != f->n)
		return sw_err_set(err, "%d light directions for %d light frames", L->n, f->n);
	const struct img *outs[3] = { normal, albedo, conf };
	for (int i = 0; i < 3; i++)
		if (!outs[i]->data || outs[i]->w != f->w || outs[i]->h != f->h || outs[i]->type != IMG_F32 ||
		    outs[i]->c != (i == 2 ? 1 : 3))
			return sw_err_set(err, "ps_solve_into: output %d is not a %dx%d float map", i, f->w, f->h);
	struct ps_pinv *p;
	if (ps_pinv_new(L, &p, err))
		return -1;
	struct job j = { .t.f = f, .t.p = p, .t.mask = mask, .t.shadow = (float)o->shadow,
			 .t.normal = normal->data, .t.albedo = albedo->data, .t.conf = conf->data,
			 .kernel = ps_kernel_pick(o->kernel) };
	long tasks = (long)((f->nblocks + BLOCKS_PER_TASK - 1) / BLOCKS_PER_TASK);
	int nt = par_threads(o->threads);
	nt = nt > tasks ? (int)tasks : nt;
	nt = nt < 1 ? 1 : nt;
	j.w = aligned_alloc(64, (size_t)nt * sizeof *j.w);
	if (!j.w) {
		ps_pinv_free(p);
		return sw_err_set(err, "out of memory for %d workers", nt);
	}
	memset(j.w, 0, (size_t)nt * sizeof *j.w);
	int rc = par_for_err(nt, (int)tasks, &j, task, err);
	if (!rc) {
		long pixels = 0, fallback = 0;
		double lights_used = 0, resid_sum = 0, hist[PS_HIST_BINS + 1] = { 0 };
		int used = 0;
		for (int t = 0; t < nt; t++) {
			const struct ps_tally *ta = &j.w[t].st;
			if (!j.w[t].ready)
				continue;
			used++;
			pixels += ta->pix;
			fallback += ta->fb;
			lights_used += ta->used;
			resid_sum += ta->rsum;
			for (int b = 0; b <= PS_HIST_BINS; b++)
				for (int l = 0; l < PS_LANES; l++)
					hist[b] += ta->hist[b * PS_LANES + l];
		}
		long solved = pixels - fallback;
		st->pixels = pixels;
		st->fallback = fallback;
		st->mean_lights = solved > 0 ? lights_used / (double)solved : 0;
		st->resid_mean = solved > 0 ? resid_sum / (double)solved : 0;
		/* (the histogram holds every PS_HIST_STEP-th solved pixel) */
		double sampled = 0;
		for (int b = 0; b <= PS_HIST_BINS; b++)
			sampled += hist[b];
		st->resid_median = sampled > 0 ? hist_quantile(hist, sampled, 0.5) : 0;
		st->resid_p90 = sampled > 0 ? hist_quantile(hist, sampled, 0.9) : 0;
		st->threads = used;
		st->kernel = j.kernel;
	}
	for (int t = 0; t < nt; t++)
		worker_free(&j.w[t]);
	free(j.w);
	ps_pinv_free(p);
	st->seconds = sw_now() - t0;
	return rc;
}
