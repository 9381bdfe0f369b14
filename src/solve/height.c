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

#include "solve/fft.h"
#include "solve/par.h"
#include "util/alloc.h"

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

/* Slopes along x (columns) and along rows (down), the normal's y pointing up, clamped at 10. */
PAR_CLONES
static void slopes_row(const float *restrict n, int c, int w, int l, float *restrict re, float *restrict im)
{
	for (int x = 0; x < w; x++) {
		const float *v = n + (size_t)x * c;
		float nz = v[2] > 0.1f ? v[2] : 0.1f;
		float sx = -v[0] / nz, sr = v[1] / nz;
		re[(size_t)x * L + l] = sx > 10 ? 10 : sx < -10 ? -10 : sx;
		im[(size_t)x * L + l] = sr > 10 ? 10 : sr < -10 ? -10 : sr;
	}
}

static void rows_forward(void *ctx, int b, int worker)
{
	const struct hjob *j = ctx;
	float *re, *im, *work;
	worker_bufs(j, worker, &re, &work);
	const int w = j->w, y0 = b * L;
	im = re + (size_t)w * L;
	for (int l = 0; l < L; l++) {
		if (y0 + l < j->h) {
			const float *n = (const float *)j->normal->data + (size_t)(y0 + l) * w * j->normal->c;
			slopes_row(n, j->normal->c, w, l, re, im);
		} else {
			for (int x = 0; x < w; x++)
				re[(size_t)x * L + l] = im[(size_t)x * L + l] = 0;
		}
	}
	fft_lanes(j->pw, re, im, work);
	for (int l = 0; l < L && y0 + l < j->h; l++) {
		float *d = j->z + (size_t)(y0 + l) * w * 2;
		for (int x = 0; x < w; x++) {
			d[2 * x] = re[(size_t)x * L + l];
			d[2 * x + 1] = im[(size_t)x * L + l];
		}
	}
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
			const float *c = s + 2 * col[0];
			for (int l = 0; l < L; l++) {
				r[l] = c[2 * run * l];
				i[l] = c[2 * run * l + 1];
			}
		} else {
			for (int l = 0; l < L; l++) {
				r[l] = col[l] >= 0 ? s[2 * col[l]] : 0.0f;
				i[l] = col[l] >= 0 ? s[2 * col[l] + 1] : 0.0f;
			}
		}
	}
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
	int nl = full ? L : j->nh - g * L;
	for (int y = 0; y < h; y++) {
		float *d = j->z + ((size_t)y * w + (size_t)g * L) * 2;
		for (int l = 0; l < nl; l++) {
			d[2 * l] = ar[(size_t)y * L + l];
			d[2 * l + 1] = ai[(size_t)y * L + l];
		}
	}
}

/* Two rows per lane: X = G1 + i G2, G past w/2 the conjugate of its mirror. */
PAR_CLONES
static void pack_rows(const float *restrict g1, const float *restrict g2, int w, int nh, int l, float *restrict re,
		      float *restrict im)
{
	for (int x = 0; x < nh; x++) {
		re[(size_t)x * L + l] = g1[2 * x] - g2[2 * x + 1];
		im[(size_t)x * L + l] = g1[2 * x + 1] + g2[2 * x];
	}
	for (int x = nh; x < w; x++) {
		const int m = w - x;
		re[(size_t)x * L + l] = g1[2 * m] + g2[2 * m + 1];
		im[(size_t)x * L + l] = g2[2 * m] - g1[2 * m + 1];
	}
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
	for (int l = 0; l < L; l++) {
		int y1 = y0 + 2 * l, y2 = y1 + 1;
		const float *g1 = y1 < j->h ? j->z + (size_t)y1 * w * 2 : zero;
		const float *g2 = y2 < j->h ? j->z + (size_t)y2 * w * 2 : zero;
		pack_rows(g1, g2, w, nh, l, re, im);
	}
	fft_lanes(j->pw, im, re, work); /* inverse */
	for (int l = 0; l < L; l++) {
		int y1 = y0 + 2 * l, y2 = y1 + 1;
		if (y1 < j->h) {
			float *d = j->out + (size_t)y1 * w;
			for (int x = 0; x < w; x++)
				d[x] = re[(size_t)x * L + l];
		}
		if (y2 < j->h) {
			float *d = j->out + (size_t)y2 * w;
			for (int x = 0; x < w; x++)
				d[x] = im[(size_t)x * L + l];
		}
	}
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

void height_range(const struct img *height, double *lo, double *hi)
{
	const float *d = height->data;
	size_t n = (size_t)height->w * height->h;
	double a = n ? d[0] : 0, b = a;
	for (size_t i = 1; i < n; i++) {
		a = d[i] < a ? d[i] : a;
		b = d[i] > b ? d[i] : b;
	}
	*lo = a;
	*hi = b;
}
