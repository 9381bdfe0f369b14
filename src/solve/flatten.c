/* flatten.c: removing the low frequencies a real rig leaves in normals and albedo.
 *
 * The weighted Gaussian blur (normalised convolution) is evaluated on a reduced grid: the
 * weighted maps are area-averaged down by a factor f of about sigma / FLATTEN_TAPS_PER_SIGMA,
 * blurred there, and interpolated back up (bilinear). What is kept lies far below the reduced
 * grid's Nyquist frequency, so the result matches the full-size blur closely, at a cost that
 * does not grow with sigma. The reduction is OpenCV's INTER_AREA and the interpolation its
 * INTER_LINEAR (cv::resize), done here in two passes over row blocks on every core, normals
 * and albedo together, with no image-sized temporary: the first pass sums each block of
 * source rows into the reduced grid's cells, the second interpolates each row of the blurred
 * grid on the fly and rotates (or scales) the pixels of that row. */
#include "solve/flatten.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "img/cv.h"
#include "math/fft.h"
#include "math/par.h"
#include "math/resample.h"
#include "math/vec8.h"

#define FLATTEN_TAPS_PER_SIGMA 4.0
#define NCH 8 /* sums per cell: weight * normal (3), weight, weight * albedo (3), weight */

/* Pass 1 keeps, per cell of its block, the sums in the lanes they were added in: the 24
 * floats of eight interleaved pixels for weight * normal and for weight * albedo (float j is
 * channel j % 3), and 8 for the weight; reduced to the cell's channels once, at the block's
 * end. */
enum { A_N = 0, A_A = 24, A_W = 48, A_COUNT = 56 };
#define ACC_BYTES ((size_t)1 << 20) /* at most this much of them per worker */

struct flat {
	struct img *normal, *albedo; /* NULL: not flattened */
	const float *weight;
	int w, h, sw, sh, threads;
	int rows_per_block;       /* cell rows per block of the first pass */
	struct area_axis ax, ay;
	int *run;                 /* x0, x1, cell of each run of pixels in one cell, same weight */
	float *run_a;             /* their weight */
	int nrun;
	int *single;              /* the other pixels (in two cells, or a short run) */
	int nsingle;
	int *ylo, *yhi;           /* per cell row: its source rows [ylo, yhi) */
	struct img sn, sa;        /* the reduced grids (sw x sh, 4 channels: weight * map, weight) */
	double *acc;              /* per worker: rows_per_block x sw x A_COUNT, and 32 lanes of
	                           * the albedo's mean */
	double *mean;             /* per block: weight * albedo (3), weight */
	struct img gn, ga;        /* the blurred grids (4 channels each) */
	struct lin_axis lx, ly;
	float *rowv;              /* per worker: sw x NCH */
	float *rowbuf;            /* per worker: R_COUNT planes of a row (pass 2) */
	int *spans, nspan;        /* pass 2: the spans of pixels that read the same cells */
	float amean[3];
};

/* The runs and single pixels of one row of the area reduction (the same for every row). */
static int make_runs(struct flat *F)
{
	const struct area_axis *ax = &F->ax;
	const int w = F->w;
	F->run = sw_try_malloc_array((size_t)w, 3 * sizeof(int));
	F->run_a = sw_try_malloc_array((size_t)w, sizeof(float));
	F->single = sw_try_malloc_array((size_t)w, sizeof(int));
	if (!F->run || !F->run_a || !F->single)
		return -1;
	for (int x = 0; x < w;) {
		int e = x + 1;
		if (ax->c[2 * x + 1] < 0)
			while (e < w && ax->c[2 * e + 1] < 0 && ax->c[2 * e] == ax->c[2 * x] && ax->a[2 * e] == ax->a[2 * x])
				e++;
		if (e - x >= 4) {
			F->run[3 * F->nrun] = x;
			F->run[3 * F->nrun + 1] = e;
			F->run[3 * F->nrun + 2] = ax->c[2 * x];
			F->run_a[F->nrun++] = ax->a[2 * x];
		} else {
			for (int i = x; i < e; i++)
				F->single[F->nsingle++] = i;
		}
		x = e;
	}
	return 0;
}

/* Eight pixels' products at n, a (24 floats each) and weights wt into the float sums: the
 * lanes of m only (the others add nothing, whatever they hold). */
#define REDUCE8(n, a, wt, m, has_n, has_a, sn0, sn1, sn2, sa0, sa1, sa2, sw8)                     \
	do {                                                                                       \
		v8i m_ = (m), m0_, m1_, m2_;                                                       \
		v8f w_ = V8_SEL(m_, (wt), (v8f){ 0 }), w0_, w1_, w2_;                              \
		V8_SPREAD3(w_, w0_, w1_, w2_);                                                     \
		V8_SPREAD3(m_, m0_, m1_, m2_);                                                     \
		if (has_n) {                                                                       \
			sn0 += V8_SEL(m0_, V8_LD(n) * w0_, (v8f){ 0 });                            \
			sn1 += V8_SEL(m1_, V8_LD((n) + 8) * w1_, (v8f){ 0 });                      \
			sn2 += V8_SEL(m2_, V8_LD((n) + 16) * w2_, (v8f){ 0 });                     \
		}                                                                                  \
		if (has_a) {                                                                       \
			sa0 += V8_SEL(m0_, V8_LD(a) * w0_, (v8f){ 0 });                            \
			sa1 += V8_SEL(m1_, V8_LD((a) + 8) * w1_, (v8f){ 0 });                      \
			sa2 += V8_SEL(m2_, V8_LD((a) + 16) * w2_, (v8f){ 0 });                     \
		}                                                                                  \
		sw8 += w_;                                                                         \
	} while (0)

/* d[0..7] += s * v (two double vectors) */
#define ACC8(d, s, v)                                                                              \
	do {                                                                                       \
		V4D_ST(d, V4D_LD(d) + (s) * V8_TO_V4D(v, 0));                                      \
		V4D_ST((d) + 4, V4D_LD((d) + 4) + (s) * V8_TO_V4D(v, 1));                          \
	} while (0)

/* The float sums of a run (at most 64 pixels of it) into the cells' double sums: acc0, acc1
 * (the cell in one or two cell rows, NULL: none) scaled by s0, s1; into mean (the albedo's
 * and the weight's 32 lanes) unscaled (NULL: not this block's row). */
#define FLUSH(has_n, has_a)                                                                        \
	do {                                                                                       \
		for (int e_ = 0; e_ < 2; e_++) {                                                   \
			double *d_ = e_ ? acc1 : acc0;                                             \
			if (!d_)                                                                   \
				continue;                                                          \
			d_ += (size_t)cell * A_COUNT;                                              \
			const double s_ = (e_ ? s1 : s0) * ra;                                     \
			if (has_n) {                                                               \
				ACC8(d_ + A_N, s_, sn0);                                           \
				ACC8(d_ + A_N + 8, s_, sn1);                                       \
				ACC8(d_ + A_N + 16, s_, sn2);                                      \
			}                                                                          \
			if (has_a) {                                                               \
				ACC8(d_ + A_A, s_, sa0);                                           \
				ACC8(d_ + A_A + 8, s_, sa1);                                       \
				ACC8(d_ + A_A + 16, s_, sa2);                                      \
			}                                                                          \
			ACC8(d_ + A_W, s_, sw8);                                                   \
		}                                                                                  \
		if (mean && has_a) {                                                               \
			ACC8(mean, 1.0, sa0);                                                      \
			ACC8(mean + 8, 1.0, sa1);                                                  \
			ACC8(mean + 16, 1.0, sa2);                                                 \
			ACC8(mean + 24, 1.0, sw8);                                                 \
		}                                                                                  \
		sn0 = sn1 = sn2 = sa0 = sa1 = sa2 = sw8 = (v8f){ 0 };                              \
	} while (0)

/* One source row (normals n and albedo a, either NULL; weights wt, NULL: 1) into the sums of
 * the cell rows it adds to: acc0 scaled by s0 and acc1 by s1 (NULL: not in this block), and
 * into mean when it is this block's to count. */
static inline __attribute__((always_inline)) void reduce_row_body(const struct flat *F, const float *restrict n,
								   const float *restrict a, const float *restrict wt,
								   double *acc0, double s0, double *acc1, double s1,
								   double *mean, const int has_n, const int has_a)
{
	const int w = F->w;
	const v8f ones = { 1, 1, 1, 1, 1, 1, 1, 1 };
	const v8i iota = { 0, 1, 2, 3, 4, 5, 6, 7 };
	v8f sn0 = { 0 }, sn1 = { 0 }, sn2 = { 0 }, sa0 = { 0 }, sa1 = { 0 }, sa2 = { 0 }, sw8 = { 0 };
	for (int r = 0; r < F->nrun; r++) {
		const int x0 = F->run[3 * r], x1 = F->run[3 * r + 1], cell = F->run[3 * r + 2];
		const double ra = F->run_a[r];
		int x = x0, k = 0;
		for (; x + 8 <= x1; x += 8) {
			REDUCE8(n + 3 * (size_t)x, a + 3 * (size_t)x, wt ? V8_LD(wt + x) : ones, ~(v8i){ 0 }, has_n,
				has_a, sn0, sn1, sn2, sa0, sa1, sa2, sw8);
			if (++k == 8) {
				FLUSH(has_n, has_a);
				k = 0;
			}
		}
		if (x < x1) {
			const v8i m = iota < x1 - x;
			if (x + 8 <= w) {
				REDUCE8(n + 3 * (size_t)x, a + 3 * (size_t)x, wt ? V8_LD(wt + x) : ones, m, has_n,
					has_a, sn0, sn1, sn2, sa0, sa1, sa2, sw8);
			} else {
				/* the row's last pixels: a copy padded to eight */
				float pn[24] = { 0 }, pa[24] = { 0 }, pw[8] = { 0 };
				for (int i = 0; i < x1 - x; i++) {
					for (int c = 0; c < 3; c++) {
						pn[3 * i + c] = has_n ? n[3 * (size_t)(x + i) + c] : 0;
						pa[3 * i + c] = has_a ? a[3 * (size_t)(x + i) + c] : 0;
					}
					pw[i] = wt ? wt[x + i] : 1.0f;
				}
				REDUCE8(pn, pa, V8_LD(pw), m, has_n, has_a, sn0, sn1, sn2, sa0, sa1, sa2, sw8);
			}
		}
		FLUSH(has_n, has_a);
	}
	for (int i = 0; i < F->nsingle; i++) {
		const int x = F->single[i];
		const float wv = wt ? wt[x] : 1.0f;
		double v[7];
		for (int c = 0; c < 3; c++) {
			v[c] = has_n ? (double)(wv * n[3 * (size_t)x + c]) : 0;
			v[3 + c] = has_a ? (double)(wv * a[3 * (size_t)x + c]) : 0;
		}
		v[6] = wv;
		for (int e = 0; e < 2; e++) {
			const int cell = F->ax.c[2 * x + e];
			if (cell < 0)
				continue;
			const double xa = F->ax.a[2 * x + e];
			for (int r = 0; r < 2; r++) {
				double *d = r ? acc1 : acc0;
				if (!d)
					continue;
				d += (size_t)cell * A_COUNT;
				const double s = (r ? s1 : s0) * xa;
				for (int c = 0; c < 3; c++) {
					d[A_N + c] += s * v[c];
					d[A_A + c] += s * v[3 + c];
				}
				d[A_W] += s * v[6];
			}
		}
		if (mean && has_a) {
			mean[0] += v[3];
			mean[1] += v[4];
			mean[2] += v[5];
			mean[24] += v[6];
		}
	}
}

PAR_CLONES
static void reduce_row(const struct flat *F, const float *restrict n, const float *restrict a,
		       const float *restrict wt, double *acc0, double s0, double *acc1, double s1, double *mean)
{
	if (n && a)
		reduce_row_body(F, n, a, wt, acc0, s0, acc1, s1, mean, 1, 1);
	else if (n)
		reduce_row_body(F, n, a, wt, acc0, s0, acc1, s1, mean, 1, 0);
	else
		reduce_row_body(F, n, a, wt, acc0, s0, acc1, s1, mean, 0, 1);
}

/* Pass 1: the cells of rows [cy0, cy0 + rows_per_block). Each source row is read once for
 * the cell rows of this block it adds to (a row on a block's border: by both blocks). */
static void reduce_block(void *ctx, int b, int worker)
{
	struct flat *F = ctx;
	const int w = F->w, sw = F->sw;
	const int cy0 = b * F->rows_per_block;
	const int cy1 = cy0 + F->rows_per_block < F->sh ? cy0 + F->rows_per_block : F->sh;
	double *acc = F->acc + (size_t)worker * (F->rows_per_block * (size_t)sw * A_COUNT + 32), *mean = acc + F->rows_per_block * (size_t)sw * A_COUNT;
	memset(acc, 0, (F->rows_per_block * (size_t)sw * A_COUNT + 32) * sizeof(double));
	const float *nd = F->normal ? F->normal->data : NULL, *ad = F->albedo ? F->albedo->data : NULL;
	for (int y = F->ylo[cy0]; y < F->yhi[cy1 - 1]; y++) {
		const int *yc = F->ay.c + 2 * y;
		double *ac[2] = { NULL, NULL };
		double s[2] = { 0, 0 };
		for (int e = 0; e < 2; e++)
			if (yc[e] >= cy0 && yc[e] < cy1) {
				ac[e] = acc + (size_t)(yc[e] - cy0) * sw * A_COUNT;
				s[e] = F->ay.a[2 * y + e];
			}
		if (!ac[0] && !ac[1])
			continue;
		/* the albedo's mean: each row once, by the block holding its first cell */
		const size_t at = (size_t)y * w;
		reduce_row(F, nd ? nd + 3 * at : NULL, ad ? ad + 3 * at : NULL, F->weight ? F->weight + at : NULL, ac[0],
			   s[0], ac[1], s[1], ac[0] ? mean : NULL);
	}
	double *bm = F->mean + (size_t)b * 4;
	bm[0] = bm[1] = bm[2] = bm[3] = 0;
	for (int j = 0; j < 24; j++)
		bm[j % 3] += mean[j];
	for (int j = 24; j < 32; j++)
		bm[3] += mean[j];
	/* the lanes to channels: float j of the 24 is channel j % 3 */
	for (int cy = cy0; cy < cy1; cy++)
		for (int cx = 0; cx < sw; cx++) {
			const double *d = acc + ((size_t)(cy - cy0) * sw + cx) * A_COUNT;
			double ch[7] = { 0, 0, 0, 0, 0, 0, 0 };
			for (int j = 0; j < 24; j++) {
				ch[j % 3] += d[A_N + j];
				ch[3 + j % 3] += d[A_A + j];
			}
			for (int j = 0; j < 8; j++)
				ch[6] += d[A_W + j];
			const size_t g = ((size_t)cy * sw + cx) * 4;
			if (F->sn.data) {
				float *o = (float *)F->sn.data + g;
				o[0] = (float)ch[0];
				o[1] = (float)ch[1];
				o[2] = (float)ch[2];
				o[3] = (float)ch[6];
			}
			if (F->sa.data) {
				float *o = (float *)F->sa.data + g;
				o[0] = (float)ch[3];
				o[1] = (float)ch[4];
				o[2] = (float)ch[5];
				o[3] = (float)ch[6];
			}
		}
}

/* ---- pass 2, eight pixels at a time, on the interleaved rows ---- */

/* Per worker, the interpolated low-pass B of one row in planes (8 channels), each padded to
 * a multiple of 8 pixels. */
enum { R_B = 0, R_COUNT = 8 };

/* Normals: each is turned by the rotation that takes its blurred neighbourhood B to z (axis
 * v = B x z = (by, -bx, 0), cos = bz: R N = N + v x N + v x (v x N) / (1 + bz)), where the
 * weight and B allow it. Eight pixels: 24 floats at d, their weights at wt, B at rb + x. */
#define TURN8(rb, n8, x, d, wt)                                                                    \
	do {                                                                                       \
		v8f bw = V8_LD(rb + 3 * (size_t)n8 + x), ibw = 1.0f / bw;                          \
		v8f bx = V8_LD(rb + x) * ibw, by = V8_LD(rb + (size_t)n8 + x) * ibw;               \
		v8f bz = V8_LD(rb + 2 * (size_t)n8 + x) * ibw;                                     \
		v8f l2 = bx * bx + by * by + bz * bz, il = V8_RSQRT(l2);                           \
		bx *= il;                                                                          \
		by *= il;                                                                          \
		bz *= il;                                                                          \
		v8i ok = (V8_LD(wt) > 0) & (bw > 1e-6f) & (l2 > 1e-18f) & (bz >= -0.999f);         \
		v8f px, py, pz;                                                                    \
		V8_LOAD3(d, px, py, pz);                                                           \
		v8f vx = by, vy = -bx;                                                             \
		v8f cx = vy * pz, cy = -vx * pz, cz = vx * py - vy * px;                           \
		v8f ccx = vy * cz, ccy = -vx * cz, ccz = vx * cy - vy * cx;                        \
		v8f k = 1.0f / (1.0f + bz);                                                        \
		v8f ox = px + cx + ccx * k, oy = py + cy + ccy * k, oz = pz + cz + ccz * k;        \
		v8f ol2 = ox * ox + oy * oy + oz * oz, iol = V8_RSQRT(ol2);                        \
		ok &= ol2 > 1e-24f;                                                                \
		V8_STORE3(d, V8_SEL(ok, ox * iol, px), V8_SEL(ok, oy * iol, py), V8_SEL(ok, oz * iol, pz)); \
	} while (0)

/* Albedo: each channel times its mean over its blurred self, where that is not ~0. */
#define SCALE8(rb, n8, x, d, wt, mean)                                                             \
	do {                                                                                       \
		v8f bw = V8_LD(rb + 7 * (size_t)n8 + x), ibw = 1.0f / bw;                          \
		v8i ok = (V8_LD(wt) > 0) & (bw > 1e-6f);                                           \
		v8f p[3];                                                                          \
		V8_LOAD3(d, p[0], p[1], p[2]);                                                     \
		for (int c = 0; c < 3; c++) {                                                      \
			v8f low = V8_LD(rb + (size_t)(4 + c) * n8 + x) * ibw;                      \
			v8i okc = ok & (low > 1e-6f * (mean[c] + 1e-12f));                         \
			p[c] = V8_SEL(okc, p[c] * mean[c] / low, p[c]);                            \
		}                                                                                  \
		V8_STORE3(d, p[0], p[1], p[2]);                                                    \
	} while (0)

/* One row of w pixels (d: interleaved, wt: weights, NULL all 1), the row's B in rb; the
 * last pixels (w not a multiple of 8) through a copy padded with weight 0. */
PAR_CLONES
static void turn_row(int w, int n8, const float *restrict rb, float *restrict d, const float *restrict wt)
{
	const float ones[8] = { 1, 1, 1, 1, 1, 1, 1, 1 };
	int x = 0;
	for (; x + 8 <= w; x += 8)
		TURN8(rb, n8, x, d + 3 * (size_t)x, wt ? wt + x : ones);
	if (x < w) {
		float pd[24] = { 0 }, pw[8] = { 0 };
		memcpy(pd, d + 3 * (size_t)x, (size_t)(w - x) * 3 * sizeof(float));
		for (int i = 0; i < w - x; i++)
			pw[i] = wt ? wt[x + i] : 1.0f;
		TURN8(rb, n8, x, pd, pw);
		memcpy(d + 3 * (size_t)x, pd, (size_t)(w - x) * 3 * sizeof(float));
	}
}

PAR_CLONES
static void scale_row(int w, int n8, const float *restrict rb, float *restrict d, const float *restrict wt,
		      const float *restrict mean)
{
	const float ones[8] = { 1, 1, 1, 1, 1, 1, 1, 1 };
	int x = 0;
	for (; x + 8 <= w; x += 8)
		SCALE8(rb, n8, x, d + 3 * (size_t)x, wt ? wt + x : ones, mean);
	if (x < w) {
		float pd[24] = { 0 }, pw[8] = { 0 };
		memcpy(pd, d + 3 * (size_t)x, (size_t)(w - x) * 3 * sizeof(float));
		for (int i = 0; i < w - x; i++)
			pw[i] = wt ? wt[x + i] : 1.0f;
		SCALE8(rb, n8, x, pd, pw, mean);
		memcpy(d + 3 * (size_t)x, pd, (size_t)(w - x) * 3 * sizeof(float));
	}
}

/* The blurred grid's row interpolated to the pixels of one row: per span of pixels that read
 * the same two cells (spans: where each starts, nspan + 1 entries), B = (1 - fx) r0 + fx r1. */
PAR_CLONES
static void interp_row(const struct lin_axis *lx, const int *spans, int nspan, int w, int n8, int sw,
		       const float *restrict rv, int c0, int c1, float *restrict rb)
{
	for (int sp = 0; sp < nspan; sp++) {
		const int x = spans[sp], e = spans[sp + 1];
		const int k = lx->k[x], k1 = k + 1 < sw ? k + 1 : k;
		for (int c = c0; c < c1; c++) {
			const float r0 = rv[(size_t)k * NCH + c], r1 = rv[(size_t)k1 * NCH + c];
			float *d = rb + (size_t)c * n8;
			int i = x;
			for (; i + 8 <= e; i += 8) {
				v8f f = V8_LD(lx->f + i);
				V8_ST(d + i, (1.0f - f) * r0 + f * r1);
			}
			for (; i < e; i++)
				d[i] = (1.0f - lx->f[i]) * r0 + lx->f[i] * r1;
		}
	}
	for (int c = c0; c < c1; c++)
		for (int i = w; i < n8; i++)
			rb[(size_t)c * n8 + i] = 0;
}

/* Pass 2: output rows [32 b, 32 b + 32). */
#define APPLY_ROWS 32
static void apply_block(void *ctx, int b, int worker)
{
	struct flat *F = ctx;
	const int w = F->w, sw = F->sw, n8 = (w + 7) / 8 * 8;
	float *rv = F->rowv + (size_t)worker * sw * NCH;
	float *rb = F->rowbuf + (size_t)worker * R_COUNT * n8;
	const float *gn = F->gn.data, *ga = F->ga.data;
	float *nd = F->normal ? F->normal->data : NULL, *ad = F->albedo ? F->albedo->data : NULL;
	for (int y = b * APPLY_ROWS; y < (b + 1) * APPLY_ROWS && y < F->h; y++) {
		int k0 = F->ly.k[y], k1 = k0 + 1 < F->sh ? k0 + 1 : k0;
		float fy = F->ly.f[y], gy = 1.0f - fy;
		for (int cx = 0; cx < sw; cx++)
			for (int c = 0; c < 4; c++) {
				size_t i0 = ((size_t)k0 * sw + cx) * 4 + c, i1 = ((size_t)k1 * sw + cx) * 4 + c;
				if (gn)
					rv[(size_t)cx * NCH + c] = gy * gn[i0] + fy * gn[i1];
				if (ga)
					rv[(size_t)cx * NCH + 4 + c] = gy * ga[i0] + fy * ga[i1];
			}
		interp_row(&F->lx, F->spans, F->nspan, w, n8, sw, rv, gn ? 0 : 4, ga ? 8 : 4, rb);
		const float *wt = F->weight ? F->weight + (size_t)y * w : NULL;
		if (nd)
			turn_row(w, n8, rb, nd + (size_t)y * w * 3, wt);
		if (ad)
			scale_row(w, n8, rb, ad + (size_t)y * w * 3, wt, F->amean);
	}
}

static int check_map(const struct img *m, const char *what, struct sw_err *err)
{
	if (m && (m->type != IMG_F32 || m->c != 3))
		return sw_err_set(err, "flatten: the %s map must be float RGB", what);
	return 0;
}

/* Blurs one reduced grid (sums) into out and frees the sums. */
static int blur_grid(struct img *sums, double sigma_s, struct img *out, struct sw_err *err)
{
	int rc = cvw_gaussian_blur(sums, out, sigma_s, 0, err);
	img_free(sums);
	return rc;
}

/* Normals and albedo (either may be NULL) flattened with one weight and sigma. */
static int flatten_run(struct img *normal, struct img *albedo, const float *weight, double sigma, int threads,
		       struct sw_err *err)
{
	const struct img *ref = normal ? normal : albedo;
	struct flat F;
	memset(&F, 0, sizeof F);
	F.normal = normal;
	F.albedo = albedo;
	F.weight = weight;
	F.w = ref->w;
	F.h = ref->h;
	int f = (int)(sigma / FLATTEN_TAPS_PER_SIGMA);
	if (f < 2)
		f = 1; /* a blur at full size */
	F.sw = (F.w + f - 1) / f;
	F.sh = (F.h + f - 1) / f;
	F.threads = par_threads(threads);
	/* about 64 source rows a block, fewer when the cells' sums would take too much memory */
	F.rows_per_block = (64 + f - 1) / f;
	size_t cell_row = (size_t)F.sw * A_COUNT * sizeof(double);
	if ((size_t)F.rows_per_block * cell_row > ACC_BYTES)
		F.rows_per_block = ACC_BYTES / cell_row > 0 ? (int)(ACC_BYTES / cell_row) : 1;
	int blocks = (F.sh + F.rows_per_block - 1) / F.rows_per_block;
	int rc = -1;
	if ((normal && img_alloc(&F.sn, F.sw, F.sh, 4, IMG_F32, err)) ||
	    (albedo && img_alloc(&F.sa, F.sw, F.sh, 4, IMG_F32, err)))
		goto out;
	F.acc = sw_try_malloc_array((size_t)F.rows_per_block * F.sw * A_COUNT + 32, F.threads * sizeof(double));
	F.mean = sw_try_malloc_array((size_t)blocks * 4, sizeof(double));
	F.rowv = sw_try_malloc_array((size_t)F.sw * NCH * F.threads, sizeof(float));
	F.rowbuf = sw_try_malloc_array((size_t)(F.w + 7) / 8 * 8 * R_COUNT, F.threads * sizeof(float));
	F.ylo = sw_try_malloc_array((size_t)F.sh, sizeof(int));
	F.yhi = sw_try_malloc_array((size_t)F.sh, sizeof(int));
	if (!F.acc || !F.mean || !F.rowv || !F.rowbuf || !F.ylo || !F.yhi || area_axis_init(&F.ax, F.w, F.sw) ||
	    area_axis_init(&F.ay, F.h, F.sh) || lin_axis_init(&F.lx, F.w, F.sw) || lin_axis_init(&F.ly, F.h, F.sh) ||
	    make_runs(&F)) {
		sw_err_set(err, "out of memory");
		goto out;
	}
	F.spans = sw_try_malloc_array((size_t)F.w + 1, sizeof(int));
	if (!F.spans) {
		sw_err_set(err, "out of memory");
		goto out;
	}
	for (int x = 0; x < F.w; x++)
		if (x == 0 || F.lx.k[x] != F.lx.k[x - 1])
			F.spans[F.nspan++] = x;
	F.spans[F.nspan] = F.w;
	for (int cy = 0; cy < F.sh; cy++) {
		F.ylo[cy] = F.h;
		F.yhi[cy] = 0;
	}
	for (int y = 0; y < F.h; y++)
		for (int e = 0; e < 2; e++) {
			int cy = F.ay.c[2 * y + e];
			if (cy < 0)
				continue;
			F.ylo[cy] = y < F.ylo[cy] ? y : F.ylo[cy];
			F.yhi[cy] = y + 1 > F.yhi[cy] ? y + 1 : F.yhi[cy];
		}
	par_for(F.threads, blocks, &F, reduce_block);
	double ms[4] = { 0, 0, 0, 0 };
	for (int b = 0; b < blocks; b++)
		for (int k = 0; k < 4; k++)
			ms[k] += F.mean[4 * b + k];
	for (int k = 0; k < 3; k++)
		F.amean[k] = (float)(ms[3] > 0 ? ms[k] / ms[3] : ms[k]);
	/* The reduced grid's scale differs from f by the rounding up of its size. */
	double sx = (double)F.w / F.sw, sy = (double)F.h / F.sh, sigma_s = f > 1 ? sigma / (0.5 * (sx + sy)) : sigma;
	if (normal && blur_grid(&F.sn, sigma_s, &F.gn, err))
		goto out;
	if (albedo && blur_grid(&F.sa, sigma_s, &F.ga, err))
		goto out;
	par_for(F.threads, (F.h + APPLY_ROWS - 1) / APPLY_ROWS, &F, apply_block);
	rc = 0;
out:
	img_free(&F.sn);
	img_free(&F.sa);
	free(F.acc);
	free(F.mean);
	free(F.run);
	free(F.run_a);
	free(F.single);
	free(F.ylo);
	free(F.yhi);
	free(F.rowv);
	free(F.rowbuf);
	free(F.spans);
	area_axis_free(&F.ax);
	area_axis_free(&F.ay);
	lin_axis_free(&F.lx);
	lin_axis_free(&F.ly);
	img_free(&F.gn);
	img_free(&F.ga);
	return rc;
}

struct weight_job {
	const float *conf, *mask;
	float *weight;
	size_t n;
};
#define WEIGHT_BLOCK ((size_t)1 << 18)

PAR_CLONES
static void weight_block(void *ctx, int b, int worker)
{
	(void)worker;
	const struct weight_job *J = ctx;
	size_t i0 = (size_t)b * WEIGHT_BLOCK, i1 = i0 + WEIGHT_BLOCK < J->n ? i0 + WEIGHT_BLOCK : J->n;
	const float *restrict conf = J->conf, *restrict mask = J->mask;
	float *restrict wt = J->weight;
	const v8f one = { 1, 1, 1, 1, 1, 1, 1, 1 };
	size_t i = i0;
	for (; i + 8 <= i1; i += 8) {
		v8i ok = V8_LD(conf + i) > 0;
		if (mask)
			ok &= V8_LD(mask + i) > 0.5f;
		V8_ST(wt + i, (v8f)((v8i)one & ok));
	}
	for (; i < i1; i++)
		wt[i] = conf[i] > 0 && (!mask || mask[i] > 0.5f) ? 1.0f : 0.0f;
}

float *flatten_weight(const float *confidence, const float *mask, size_t np, int threads)
{
	float *weight = np > SIZE_MAX / sizeof(float) ? NULL : par_alloc_big(np * sizeof(float));
	if (!weight)
		return NULL;
	struct weight_job J = { confidence, mask, weight, np };
	par_for(threads, (int)((np + WEIGHT_BLOCK - 1) / WEIGHT_BLOCK), &J, weight_block);
	return weight;
}

int flatten_maps(struct img *normal, struct img *albedo, const float *weight, double sigma, int threads,
		 struct sw_err *err)
{
	if (check_map(normal, "normal", err) || check_map(albedo, "albedo", err))
		return -1;
	if (!normal && !albedo)
		return 0;
	if (!(sigma > 0))
		return sw_err_set(err, "flatten: sigma must be positive (got %g)", sigma);
	if (normal && albedo && (normal->w != albedo->w || normal->h != albedo->h))
		return sw_err_set(err, "flatten: the normal map is %dx%d but the albedo %dx%d", normal->w, normal->h,
				  albedo->w, albedo->h);
	/* At full size (sigma under 8 px) one map at a time keeps the grids' memory lower. */
	if ((int)(sigma / FLATTEN_TAPS_PER_SIGMA) < 2 && normal && albedo)
		return flatten_maps(normal, NULL, weight, sigma, threads, err) ||
		       flatten_maps(NULL, albedo, weight, sigma, threads, err) ? -1 : 0;
	if (flatten_run(normal, albedo, weight, sigma, threads, err))
		return sw_err_prefix(err, normal ? "flatten normals" : "flatten albedo");
	return 0;
}

int flatten_normals(struct img *normal, const float *weight, double sigma, struct sw_err *err)
{
	if (check_map(normal, "normal", err))
		return -1;
	return flatten_maps(normal, NULL, weight, sigma, 0, err);
}

int flatten_albedo(struct img *albedo, const float *weight, double sigma, struct sw_err *err)
{
	if (check_map(albedo, "albedo", err))
		return -1;
	return flatten_maps(NULL, albedo, weight, sigma, 0, err);
}

double flatten_weave_period(const struct img *map, const float *weight)
{
	int side = 16;
	int lim = map->w < map->h ? map->w : map->h;
	while (side * 2 <= lim && side < 512)
		side *= 2;
	if (side < 32)
		return 0;
	int x0 = (map->w - side) / 2, y0 = (map->h - side) / 2;
	int nch = map->c >= 3 ? 3 : 1;
	size_t n = (size_t)side * side;
	/* channels 0 + i 1 in one complex transform, channel 2 in another */
	int nz = (nch + 1) / 2;
	float *z = sw_try_malloc_array(n * 2 * (size_t)nz, sizeof(float));
	double *hann = sw_try_malloc_array((size_t)side, sizeof(double));
	double best = 0, bestp = 0;
	struct sw_err err;
	if (!z || !hann)
		goto out;
	for (int x = 0; x < side; x++)
		hann[x] = 0.5 - 0.5 * cos(2 * M_PI * x / side);
	memset(z, 0, n * 2 * (size_t)nz * sizeof(float));
	for (int c = 0; c < nch; c++) {
		float *d = z + n * 2 * (size_t)(c / 2) + (c % 2);
		double mean = 0;
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++) {
				size_t i = (size_t)(y + y0) * (size_t)map->w + (size_t)(x + x0);
				float v = ((const float *)map->data)[i * (size_t)map->c + (size_t)c];
				if (weight && !(weight[i] > 0))
					v = 0;
				d[2 * ((size_t)y * side + x)] = v;
				mean += v;
			}
		mean /= (double)side * side;
		/* remove the mean and taper with a Hann window against edge leakage */
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++) {
				float *v = &d[2 * ((size_t)y * side + x)];
				*v = (float)((*v - mean) * (hann[x] * hann[y]));
			}
	}
	for (int k = 0; k < nz; k++)
		if (fft_2d(z + n * 2 * (size_t)k, side, side, 0, 1, &err))
			goto out;
	/* the strongest frequency whose period is between 3 px and a quarter of the crop; the
	 * power of two real channels packed as a + i b is (|Z(k)|^2 + |Z(-k)|^2) / 2 */
	for (int v = 0; v < side; v++)
		for (int u = 0; u < side; u++) {
			int fu = u <= side / 2 ? u : u - side, fv = v <= side / 2 ? v : v - side;
			double fr = sqrt((double)fu * fu + (double)fv * fv);
			if (fr < 4 || fr > side / 3.0)
				continue;
			size_t i = (size_t)v * side + u, j = (size_t)((side - v) % side) * side + (size_t)((side - u) % side);
			double acc = 0;
			for (int k = 0; k < nz; k++) {
				const float *s = z + n * 2 * (size_t)k;
				acc += 0.5 * ((double)s[2 * i] * s[2 * i] + (double)s[2 * i + 1] * s[2 * i + 1] +
					      (double)s[2 * j] * s[2 * j] + (double)s[2 * j + 1] * s[2 * j + 1]);
			}
			if (acc > best) {
				best = acc;
				bestp = side / fr;
			}
		}
out:
	free(z);
	free(hann);
	return bestp;
}

double flatten_auto_sigma(int w, int h, double period)
{
	/* Several repeats of the weave (so the blur sees only its mean), at least 1/16 of the
	 * smaller side (so what goes is low-frequency), at most a third of it. */
	double s = fmin(w, h);
	double sigma = fmax(3.0 * period, s / 16.0);
	return fmin(sigma, s / 3.0);
}
