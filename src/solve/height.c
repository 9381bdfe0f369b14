/* height.c: Frankot-Chellappa integration of a normal field (height.h). The least-squares
 * surface whose gradient is closest to the normals' slopes, found in the Fourier domain:
 * H = -i (wx P + wy Q) / (wx^2 + wy^2), with P, Q the spectra of the slopes p, q.
 *
 * One complex transform carries both slopes: z = p + i q, and P(k) = (Z(k) + conj Z(-k)) / 2,
 * Q(k) = (Z(k) - conj Z(-k)) / 2i. The rows are transformed first; then each block of columns
 * kx <= w/2 is transformed with its mirror columns -kx, filtered, and transformed back; the
 * spectrum being Hermitian, the columns past w/2 follow by conjugation, and the inverse rows
 * are real: two rows per complex transform. Memory: one complex image (8 bytes a pixel)
 * besides the result. The Nyquist row and column (even sizes) keep only the part of the
 * filter that gives a real height (the real part of the inverse of the full filter). */
#include "solve/height.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/fft.h"
#include "math/par.h"
#include "math/range.h"
#include "math/vec8.h"

#define L FFT_LANES

struct hjob {
	const struct img *normal;
	float *z;   /* w x h complex, interleaved */
	float *out; /* the height, w x h */
	int w, h, nh;
	struct fft_plan *pw, *ph;
	float *scratch;
	size_t per_worker, lanes_off;
};

static void worker_bufs(const struct hjob *j, int worker, float **lanes, float **work)
{
	*lanes = j->scratch + (size_t)worker * j->per_worker;
	*work = *lanes + j->lanes_off;
}

/* Slopes along x (columns) and along rows (down), the normal's y pointing up, clamped at 10:
 * of one pixel, and of eight in vectors. */
#define SLOPE1(v, sx, sr)                                                                          \
	do {                                                                                       \
		float nz_ = (v)[2] > 0.1f ? (v)[2] : 0.1f, a_ = -(v)[0] / nz_, b_ = (v)[1] / nz_;    \
		sx = a_ > 10 ? 10 : a_ < -10 ? -10 : a_;                                           \
		sr = b_ > 10 ? 10 : b_ < -10 ? -10 : b_;                                           \
	} while (0)
#define CLAMP10(a) V8_SEL((a) > 10, ten, V8_SEL((a) < -10, -ten, (a)))

/* Rows y0 .. y0 + L - 1 (those below h: zeros) of slopes into the lanes: re the slope along
 * x, im along rows. Eight pixels of the eight rows at a time, transposed in registers. */
PAR_CLONES
static void slopes_rows(const struct hjob *j, int y0, float *restrict re, float *restrict im)
{
	const int w = j->w, c = j->normal->c;
	const float *n[L];
	for (int l = 0; l < L; l++)
		n[l] = y0 + l < j->h ? (const float *)j->normal->data + (size_t)(y0 + l) * w * c : NULL;
	int x = 0;
	if (c == 3) {
		const v8f ten = { 10, 10, 10, 10, 10, 10, 10, 10 }, tenth = { 0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f };
		for (; x + 8 <= w; x += 8) {
			v8f a[L], b[L];
			for (int l = 0; l < L; l++) {
				if (!n[l]) {
					a[l] = b[l] = (v8f){ 0 };
					continue;
				}
				v8f vx, vy, vz;
				V8_LOAD3(n[l] + 3 * (size_t)x, vx, vy, vz);
				v8f nz = V8_SEL(vz > 0.1f, vz, tenth), sx = -vx / nz, sr = vy / nz;
				a[l] = CLAMP10(sx);
				b[l] = CLAMP10(sr);
			}
			V8_TO_LANES(a, b, re, im, x, L);
		}
	}
	for (int l = 0; l < L; l++)
		for (int i = x; i < w; i++) {
			float sx = 0, sr = 0;
			if (n[l])
				SLOPE1(n[l] + (size_t)i * c, sx, sr);
			re[(size_t)i * L + l] = sx;
			im[(size_t)i * L + l] = sr;
		}
}

static void rows_forward(void *ctx, int b, int worker)
{
	const struct hjob *j = ctx;
	float *re, *im, *work;
	worker_bufs(j, worker, &re, &work);
	const int w = j->w, y0 = b * L;
	im = re + (size_t)w * L;
	slopes_rows(j, y0, re, im);
	fft_lanes(j->pw, re, im, work);
	fft_lanes_to_rows(re, im, w, j->h - y0 < L ? j->h - y0 : L, j->z + (size_t)y0 * w * 2);
}

/* Lanes l = columns col[l] (-1: zeros) of z; run is 1 when they are col[0] + l, -1 when
 * col[0] - l, 0 otherwise. */
PAR_CLONES
static void gather_cols(const struct hjob *j, const int *col, int run, float *restrict re, float *restrict im)
{
	for (int y = 0; y < j->h; y++) {
		const float *s = j->z + (size_t)y * j->w * 2;
		float *r = re + (size_t)y * L, *i = im + (size_t)y * L;
		if (run) {
			v8f vr, vi;
			if (run > 0)
				V8_LOAD2(s + 2 * col[0], vr, vi);
			else
				V8_LOAD2_REV(s + 2 * (col[0] - 7), vr, vi);
			V8_ST(r, vr);
			V8_ST(i, vi);
		} else {
			for (int l = 0; l < L; l++) {
				r[l] = col[l] >= 0 ? s[2 * col[l]] : 0.0f;
				i[l] = col[l] >= 0 ? s[2 * col[l] + 1] : 0.0f;
			}
		}
	}
}

/* The lanes back into L columns from col of z. */
PAR_CLONES
static void scatter_cols(const struct hjob *j, int col, const float *restrict re, const float *restrict im)
{
	for (int y = 0; y < j->h; y++)
		V8_STORE2(j->z + ((size_t)y * j->w + col) * 2, V8_LD(re + (size_t)y * L), V8_LD(im + (size_t)y * L));
}

/* The filter on the lanes of A (columns kx) from A and B (their mirrors -kx), in place in A,
 * scaled by 1/(w h) for the inverse. */
PAR_CLONES
static void filter_cols(int h, const float *restrict wx, const float *restrict wxn, float scale,
			float *restrict ar, float *restrict ai, const float *restrict br, const float *restrict bi)
{
	for (int ky = 0; ky < h; ky++) {
		const int km = ky ? h - ky : 0, kys = ky <= h / 2 ? ky : ky - h;
		const float wy = (float)(2.0 * M_PI * kys / h);
		const float wyn = (h % 2 == 0 && ky == h / 2) ? 0.0f : wy;
		for (int l = 0; l < L; l++) {
			const size_t i = (size_t)ky * L + l, im = (size_t)km * L + l;
			const float d = wx[l] * wx[l] + wy * wy;
			const float f = d > 0 ? 0.5f * scale / d : 0.0f;
			/* A = Z(k), B = conj Z(-k); S = A + B, D = A - B; H = f (-i wx S - wy D) */
			const float sr = ar[i] + br[im], si = ai[i] - bi[im];
			const float dr = ar[i] - br[im], di = ai[i] + bi[im];
			ar[i] = f * (wxn[l] * si - wyn * dr);
			ai[i] = f * (-wxn[l] * sr - wyn * di);
		}
	}
}

static void cols_filter(void *ctx, int g, int worker)
{
	const struct hjob *j = ctx;
	float *lanes, *work;
	worker_bufs(j, worker, &lanes, &work);
	const int w = j->w, h = j->h;
	const size_t hl = (size_t)h * L;
	float *ar = lanes, *ai = lanes + hl, *br = lanes + 2 * hl, *bi = lanes + 3 * hl;
	int ca[L], cb[L];
	float wx[L], wxn[L];
	for (int l = 0; l < L; l++) {
		int kx = g * L + l;
		ca[l] = kx < j->nh ? kx : -1;
		cb[l] = kx < j->nh ? (w - kx) % w : -1;
		wx[l] = (float)(2.0 * M_PI * kx / w);
		wxn[l] = (w % 2 == 0 && kx == w / 2) ? 0.0f : wx[l];
	}
	int full = ca[L - 1] >= 0;
	gather_cols(j, ca, full, ar, ai);
	gather_cols(j, cb, full && g > 0 ? -1 : 0, br, bi);
	fft_lanes(j->ph, ar, ai, work);
	fft_lanes(j->ph, br, bi, work);
	filter_cols(h, wx, wxn, (float)(1.0 / ((double)w * h)), ar, ai, br, bi);
	fft_lanes(j->ph, ai, ar, work); /* inverse */
	if (full) {
		scatter_cols(j, g * L, ar, ai);
		return;
	}
	int nl = j->nh - g * L;
	for (int y = 0; y < h; y++) {
		float *d = j->z + ((size_t)y * w + (size_t)g * L) * 2;
		for (int l = 0; l < nl; l++) {
			d[2 * l] = ar[(size_t)y * L + l];
			d[2 * l + 1] = ai[(size_t)y * L + l];
		}
	}
}

/* Two rows per lane: X = G1 + i G2, G past w/2 the conjugate of its mirror. Lane l packs
 * rows g1[l], g2[l]; eight numbers of the eight lanes at a time, transposed in registers. */
PAR_CLONES
static void pack_rows(const float *const *g1, const float *const *g2, int w, int nh, float *restrict re,
		      float *restrict im)
{
	int x = 0;
	for (; x + 8 <= nh; x += 8) {
		v8f a[L], b[L];
		for (int l = 0; l < L; l++) {
			v8f r1, i1, r2, i2;
			V8_LOAD2(g1[l] + 2 * x, r1, i1);
			V8_LOAD2(g2[l] + 2 * x, r2, i2);
			a[l] = r1 - i2;
			b[l] = i1 + r2;
		}
		V8_TO_LANES(a, b, re, im, x, L);
	}
	for (int l = 0; l < L; l++)
		for (int i = x; i < nh; i++) {
			re[(size_t)i * L + l] = g1[l][2 * i] - g2[l][2 * i + 1];
			im[(size_t)i * L + l] = g1[l][2 * i + 1] + g2[l][2 * i];
		}
	/* past w/2: mirrors m = w - x, read backwards */
	x = nh;
	for (; x + 8 <= w; x += 8) {
		const int m = w - x - 7; /* the lowest of the eight mirrors */
		v8f a[L], b[L];
		for (int l = 0; l < L; l++) {
			v8f r1, i1, r2, i2;
			V8_LOAD2_REV(g1[l] + 2 * m, r1, i1);
			V8_LOAD2_REV(g2[l] + 2 * m, r2, i2);
			a[l] = r1 + i2;
			b[l] = r2 - i1;
		}
		V8_TO_LANES(a, b, re, im, x, L);
	}
	for (int l = 0; l < L; l++)
		for (int i = x; i < w; i++) {
			const int m = w - i;
			re[(size_t)i * L + l] = g1[l][2 * m] + g2[l][2 * m + 1];
			im[(size_t)i * L + l] = g2[l][2 * m] - g1[l][2 * m + 1];
		}
}

/* Lane l of v (x-major lanes of w) into row out[l] (NULL: none). */
PAR_CLONES
static void lanes_to_real_rows(const float *restrict v, int w, float *const *out)
{
	int x = 0;
	for (; x + 8 <= w; x += 8) {
		v8f a[L];
		for (int k = 0; k < 8; k++)
			a[k] = V8_LD(v + (size_t)(x + k) * L);
		V8_TRANSPOSE8(a);
		for (int l = 0; l < L; l++)
			if (out[l])
				V8_ST(out[l] + x, a[l]);
	}
	for (int l = 0; l < L; l++)
		if (out[l])
			for (int i = x; i < w; i++)
				out[l][i] = v[(size_t)i * L + l];
}

static void rows_inverse(void *ctx, int b, int worker)
{
	const struct hjob *j = ctx;
	float *re, *im, *work;
	worker_bufs(j, worker, &re, &work);
	const int w = j->w, nh = j->nh, y0 = b * 2 * L;
	im = re + (size_t)w * L;
	/* a missing second row (odd heights) reads zeros */
	float *zero = work;
	memset(zero, 0, (size_t)w * 2 * sizeof(float));
	const float *g1[L], *g2[L];
	float *o1[L], *o2[L];
	for (int l = 0; l < L; l++) {
		int y1 = y0 + 2 * l, y2 = y1 + 1;
		g1[l] = y1 < j->h ? j->z + (size_t)y1 * w * 2 : zero;
		g2[l] = y2 < j->h ? j->z + (size_t)y2 * w * 2 : zero;
		o1[l] = y1 < j->h ? j->out + (size_t)y1 * w : NULL;
		o2[l] = y2 < j->h ? j->out + (size_t)y2 * w : NULL;
	}
	pack_rows(g1, g2, w, nh, re, im);
	fft_lanes(j->pw, im, re, work); /* inverse */
	lanes_to_real_rows(re, w, o1);
	lanes_to_real_rows(im, w, o2);
}

int height_from_normals_threads(const struct img *normal, int threads, struct img *height, struct sw_err *err)
{
	memset(height, 0, sizeof *height);
	if (normal->type != IMG_F32 || normal->c < 3)
		return sw_err_set(err, "height: needs a 3-channel float normal map");
	int w = normal->w, h = normal->h;
	struct hjob j = { normal, NULL, NULL, w, h, w / 2 + 1, NULL, NULL, NULL, 0, 0 };
	int nt = par_threads(threads), rc = -1;
	if (fft_plan_new(w, &j.pw, err) || fft_plan_new(h, &j.ph, err))
		goto out;
	size_t ww = fft_work_floats(j.pw), wh = fft_work_floats(j.ph);
	size_t rows = 2 * (size_t)w * L, cols = 4 * (size_t)h * L;
	j.lanes_off = rows > cols ? rows : cols;
	j.per_worker = j.lanes_off + (ww > wh ? ww : wh);
	j.scratch = sw_try_malloc_array(j.per_worker, (size_t)nt * sizeof(float));
	j.z = sw_mul_overflows((size_t)w, (size_t)h, 2 * sizeof(float)) ? NULL
									      : par_alloc_big((size_t)w * h * 2 * sizeof(float));
	if (!j.scratch || !j.z || par_img_alloc(height, w, h, 1, NULL)) {
		sw_err_set(err, "height: out of memory for a %dx%d map", w, h);
		goto out;
	}
	j.out = height->data;
	par_for(nt, (h + L - 1) / L, &j, rows_forward);
	par_for(nt, (j.nh + L - 1) / L, &j, cols_filter);
	par_for(nt, (h + 2 * L - 1) / (2 * L), &j, rows_inverse);
	rc = 0;
out:
	free(j.z);
	free(j.scratch);
	fft_plan_free(j.pw);
	fft_plan_free(j.ph);
	if (rc)
		img_free(height);
	return rc;
}

int height_from_normals(const struct img *normal, struct img *height, struct sw_err *err)
{
	return height_from_normals_threads(normal, 0, height, err);
}

void height_range_threads(const struct img *height, int threads, double *lo, double *hi)
{
	float a, b;
	range_f32(height->data, (size_t)height->w * (size_t)height->h, threads, &a, &b);
	*lo = a;
	*hi = b;
}

void height_range(const struct img *height, double *lo, double *hi)
{
	height_range_threads(height, 0, lo, hi);
}
