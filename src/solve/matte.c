/* matte.c: triangulation matting from two backdrops, backdrop estimation, and the push-pull
 * fill under the holes (matte.h).
 *
 * The frames stay as they were decoded (8 or 16 bits, or float), each read row by row as
 * linear float through a table (the same values img_to_float and img_srgb_to_linear give);
 * estimated backdrops stay the coefficients of their quadratic fields, evaluated where they
 * are needed. Every full-frame pass runs over row blocks on every core. */
#include "solve/matte.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/log.h"
#include "img/cv.h"
#include "math/par.h"

#define NB 6 /* 1, u, v, u^2, uv, v^2 */

/* A frame read as linear float: ch channels (1 to 3) of im's c for the matte, fitch of them
 * for a backdrop field, through lut for integers. */
struct mframe {
	struct img im;
	int owned;
	int ch, fitch;
	const float *lut; /* U8: 256 entries, U16: 65536; NULL for F32 */
};

/* Row y of f as ch floats a pixel into out. */
static void mf_row(const struct mframe *f, int y, float *out)
{
	const int w = f->im.w, c = f->im.c, ch = f->ch;
	const size_t at = (size_t)y * w * c;
	switch (f->im.type) {
	case IMG_U8: {
		const uint8_t *s = (const uint8_t *)f->im.data + at;
		for (int x = 0; x < w; x++)
			for (int k = 0; k < ch; k++)
				out[x * ch + k] = f->lut[s[(size_t)x * c + k]];
		break;
	}
	case IMG_U16: {
		const uint16_t *s = (const uint16_t *)f->im.data + at;
		for (int x = 0; x < w; x++)
			for (int k = 0; k < ch; k++)
				out[x * ch + k] = f->lut[s[(size_t)x * c + k]];
		break;
	}
	case IMG_F32: {
		const float *s = (const float *)f->im.data + at;
		for (int x = 0; x < w; x++)
			for (int k = 0; k < ch; k++)
				out[x * ch + k] = s[(size_t)x * c + k];
		break;
	}
	}
}

/* Pixel i, channel k of f. */
static float mf_at(const struct mframe *f, size_t i, int k)
{
	size_t j = i * (size_t)f->im.c + (size_t)k;
	switch (f->im.type) {
	case IMG_U8:
		return f->lut[((const uint8_t *)f->im.data)[j]];
	case IMG_U16:
		return f->lut[((const uint16_t *)f->im.data)[j]];
	default:
		return ((const float *)f->im.data)[j];
	}
}

static void mf_free(struct mframe *f)
{
	if (f->owned)
		img_free(&f->im);
	memset(f, 0, sizeof *f);
}

/* A borrowed F32 image as a frame: min(c, 3) channels matted, all c fitted. */
static struct mframe mf_wrap(const struct img *im)
{
	struct mframe f;
	memset(&f, 0, sizeof f);
	f.im = *im;
	f.ch = im->c < 3 ? im->c : 3;
	f.fitch = im->c;
	return f;
}

static void basis(double u, double v, double out[NB])
{
	out[0] = 1;
	out[1] = u;
	out[2] = v;
	out[3] = u * u;
	out[4] = u * v;
	out[5] = v * v;
}

/* A smooth backdrop: per channel a quadratic in (2x/w - 1, 2y/h - 1). */
struct field {
	double coef[4][NB];
	int ch;
};

/* The first nch channels of the field at (x, y). */
static void field_at(const struct field *fd, int nch, int x, int y, int w, int h, float *out)
{
	double bf[NB];
	basis(2.0 * x / w - 1, 2.0 * y / h - 1, bf);
	for (int k = 0; k < nch; k++) {
		double s = 0;
		for (int i = 0; i < NB; i++)
			s += fd->coef[k][i] * bf[i];
		out[k] = (float)s;
	}
}

/* ---- the triangulation pass ---------------------------------------------------------------- */

/* alpha = 1 - ((Iw - Ib) . (Bw - Bb)) / |Bw - Bb|^2, clamped, over rows: the backdrops from
 * frames (bw, bb) or from fields (fw, fb). Writes alpha (may be NULL), counts alpha < 0.02
 * (and marks it on the stride grid in sel), sums alpha and counts alpha < 0.5, per block. */
struct tri_job {
	const struct mframe *iw, *ib, *bw, *bb;
	const struct field *fw, *fb;
	int w, h, ch;
	float *alpha;
	int raw;            /* alpha receives the transmission t = num / den itself, unclamped */
	unsigned char *sel; /* the stride grid, gw wide; NULL: not marked */
	int stride, gw;
	float *rows;        /* per worker: 4 rows of w * 3 floats */
	double *sum;        /* per block */
	size_t *open, *bare;
};
#define TRI_ROWS 16

static void tri_rows(void *ctx, int b, int worker)
{
	const struct tri_job *J = ctx;
	const int w = J->w, ch = J->ch;
	float *r = J->rows + (size_t)worker * 4 * (size_t)w * 3;
	float *pw = r, *pb = r + (size_t)w * 3, *qw = r + 2 * (size_t)w * 3, *qb = r + 3 * (size_t)w * 3;
	double sum = 0;
	size_t open = 0, bare = 0;
	for (int y = b * TRI_ROWS; y < (b + 1) * TRI_ROWS && y < J->h; y++) {
		mf_row(J->iw, y, pw);
		mf_row(J->ib, y, pb);
		if (J->bw) {
			mf_row(J->bw, y, qw);
			mf_row(J->bb, y, qb);
		} else {
			for (int x = 0; x < w; x++) {
				field_at(J->fw, ch, x, y, w, J->h, qw + (size_t)x * ch);
				field_at(J->fb, ch, x, y, w, J->h, qb + (size_t)x * ch);
			}
		}
		for (int x = 0; x < w; x++) {
			double num = 0, den = 0;
			for (int k = 0; k < ch; k++) {
				size_t j = (size_t)x * ch + k;
				double db = (double)qw[j] - qb[j];
				num += ((double)pw[j] - pb[j]) * db;
				den += db * db;
			}
			double v = den > 1e-8 ? 1.0 - num / den : 1.0;
			float a = (float)(v < 0 ? 0 : v > 1 ? 1 : v);
			if (J->alpha)
				J->alpha[(size_t)y * w + x] = J->raw ? (float)(1.0 - v) : a;
			sum += a;
			open += a < 0.5f;
			bare += a < 0.02f;
			if (J->sel && y % J->stride == 0 && x % J->stride == 0)
				J->sel[(size_t)(y / J->stride) * J->gw + (size_t)(x / J->stride)] = a < 0.02f;
		}
	}
	J->sum[b] = sum;
	J->open[b] = open;
	J->bare[b] = bare;
}

/* Runs the pass; sums into *sum, *open, *bare when not NULL. */
static void tri_run(struct tri_job *J, int threads, double *sum, size_t *open, size_t *bare)
{
	int blocks = (J->h + TRI_ROWS - 1) / TRI_ROWS, nt = par_threads(threads);
	J->rows = sw_xmalloc(sizeof(float) * 4 * (size_t)J->w * 3 * (size_t)nt);
	J->sum = sw_xcalloc((size_t)blocks, sizeof *J->sum);
	J->open = sw_xcalloc((size_t)blocks, sizeof *J->open);
	J->bare = sw_xcalloc((size_t)blocks, sizeof *J->bare);
	par_for(nt, blocks, J, tri_rows);
	double s = 0;
	size_t o = 0, n = 0;
	for (int b = 0; b < blocks; b++) {
		s += J->sum[b];
		o += J->open[b];
		n += J->bare[b];
	}
	if (sum)
		*sum = s;
	if (open)
		*open = o;
	if (bare)
		*bare = n;
	SW_FREE(J->rows);
	SW_FREE(J->sum);
	SW_FREE(J->open);
	SW_FREE(J->bare);
}

static int same_shape(const struct img *a, const struct img *b)
{
	return a->w == b->w && a->h == b->h && a->c == b->c && a->type == IMG_F32 && b->type == IMG_F32;
}

int matte_triangulate(const struct img *iw, const struct img *ib, const struct img *bw, const struct img *bb,
		      struct img *alpha, struct sw_err *err)
{
	if (!same_shape(iw, ib) || !same_shape(iw, bw) || !same_shape(iw, bb))
		return sw_err_set(err, "matte: the four backdrop images differ in size or type");
	if (par_img_alloc(alpha, iw->w, iw->h, 1, err))
		return -1;
	struct mframe f[4] = { mf_wrap(iw), mf_wrap(ib), mf_wrap(bw), mf_wrap(bb) };
	struct tri_job J = { &f[0], &f[1], &f[2], &f[3], NULL, NULL, iw->w, iw->h, f[0].ch, alpha->data, 0, NULL, 1, 0,
			     NULL, NULL, NULL, NULL };
	tri_run(&J, 0, NULL, NULL, NULL);
	return 0;
}

/* ---- estimated backdrops ------------------------------------------------------------------- */

/* Solves the n x n system a x = b in place (Gaussian elimination, partial pivoting). */
static int solve_linear(double *a, double *b, int n)
{
	for (int col = 0; col < n; col++) {
		int piv = col;
		for (int r = col + 1; r < n; r++)
			if (fabs(a[r * n + col]) > fabs(a[piv * n + col]))
				piv = r;
		if (fabs(a[piv * n + col]) < 1e-12)
			return -1;
		if (piv != col) {
			for (int k = 0; k < n; k++) {
				double t = a[col * n + k];
				a[col * n + k] = a[piv * n + k];
				a[piv * n + k] = t;
			}
			double t = b[col];
			b[col] = b[piv];
			b[piv] = t;
		}
		for (int r = col + 1; r < n; r++) {
			double f = a[r * n + col] / a[col * n + col];
			for (int k = col; k < n; k++)
				a[r * n + k] -= f * a[col * n + k];
			b[r] -= f * b[col];
		}
	}
	for (int r = n - 1; r >= 0; r--) {
		double s = b[r];
		for (int k = r + 1; k < n; k++)
			s -= a[r * n + k] * b[k];
		b[r] = s / a[r * n + r];
	}
	return 0;
}

/* Fits a quadratic field per channel to f over the stride grid's pixels marked in sel (gw
 * wide). Returns 0, or -1 when too few. */
static int fit_field(const struct mframe *f, const unsigned char *sel, int stride, int gw, struct field *fd,
		     struct sw_err *err)
{
	const int c = f->fitch, w = f->im.w, h = f->im.h;
	double ata[NB * NB] = { 0 }, atb[4][NB] = { { 0 } };
	size_t cnt = 0;
	for (int y = 0; y < h; y += stride)
		for (int x = 0; x < w; x += stride) {
			if (!sel[(size_t)(y / stride) * gw + (size_t)(x / stride)])
				continue;
			double bf[NB];
			basis(2.0 * x / w - 1, 2.0 * y / h - 1, bf);
			size_t i = (size_t)y * w + x;
			for (int a = 0; a < NB; a++) {
				for (int b = 0; b < NB; b++)
					ata[a * NB + b] += bf[a] * bf[b];
				for (int k = 0; k < c; k++)
					atb[k][a] += bf[a] * mf_at(f, i, k);
			}
			cnt++;
		}
	if (cnt < 3 * NB)
		return sw_err_set(err, "matte: too few bare backdrop pixels (%zu) to fit the backdrop", cnt);
	fd->ch = c;
	for (int k = 0; k < c; k++) {
		double a[NB * NB], b[NB];
		memcpy(a, ata, sizeof a);
		memcpy(b, atb[k], sizeof b);
		/* a small ridge keeps a fit over a narrow bare region well posed */
		for (int i = 0; i < NB; i++)
			a[i * NB + i] += 1e-6 * (double)cnt;
		if (solve_linear(a, b, NB))
			return sw_err_set(err, "matte: the backdrop fit is singular");
		memcpy(fd->coef[k], b, sizeof b);
	}
	return 0;
}

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return (x > y) - (x < y);
}

static float diff2(const struct mframe *iw, const struct mframe *ib, size_t i)
{
	double s = 0;
	for (int k = 0; k < iw->ch; k++) {
		double d = (double)mf_at(iw, i, k) - mf_at(ib, i, k);
		s += d * d;
	}
	return (float)s;
}

/* The backdrops' fields from iw and ib alone (matte.h, matte_estimate_backdrops). Returns 1
 * with fw, fb and *bare, 0 when no backdrop shows, -1 with err. */
static int estimate(const struct mframe *iw, const struct mframe *ib, int threads, struct field *fw,
		    struct field *fb, double *bare, struct sw_err *err)
{
	const int w = iw->im.w, h = iw->im.h;
	const size_t n = (size_t)w * h;
	*bare = 0;
	/* the 99th percentile of the difference, over a sample */
	size_t step = n / 65536 + 1, ns = 0;
	float *smp = sw_xmalloc((n / step + 1) * sizeof *smp);
	for (size_t i = 0; i < n; i += step)
		smp[ns++] = diff2(iw, ib, i);
	qsort(smp, ns, sizeof *smp, cmp_float);
	double top = smp[(size_t)(0.99 * (ns - 1))];
	free(smp);
	/* a backdrop difference under 2% of full scale is none: the swatch covers the frame */
	if (top < 0.02 * 0.02) {
		LOG_I("matte: no bare backdrop seen (largest difference %.4f): opaque", sqrt(top));
		return 0;
	}
	/* the fits read the pixels on a stride grid only: the selection lives there */
	int stride = (int)sqrt((double)n / 250000.0) + 1;
	int gw = (w + stride - 1) / stride, gh = (h + stride - 1) / stride;
	unsigned char *sel = sw_xcalloc((size_t)gw * gh, 1);
	for (int y = 0; y < h; y += stride)
		for (int x = 0; x < w; x += stride)
			sel[(size_t)(y / stride) * gw + (size_t)(x / stride)] = diff2(iw, ib, (size_t)y * w + x) >= 0.6 * top;
	int rc = -1;
	size_t nb = 0;
	for (int pass = 0; pass < 2; pass++) {
		struct field nw, nbk;
		if (fit_field(iw, sel, stride, gw, &nw, err) || fit_field(ib, sel, stride, gw, &nbk, err))
			goto out;
		*fw = nw;
		*fb = nbk;
		if (pass == 1)
			break;
		/* the pixels the first matte calls open */
		struct tri_job J = { iw, ib, NULL, NULL, fw, fb, w, h, iw->ch, NULL, 0, sel, stride, gw,
				     NULL, NULL, NULL, NULL };
		tri_run(&J, threads, NULL, NULL, &nb);
		if (nb < 1000 && nb < n / 100) {
			/* too few: keep the first fit */
			break;
		}
	}
	*bare = (double)nb / (double)n;
	rc = 1;
out:
	free(sel);
	return rc;
}

static int field_img(const struct field *fd, int w, int h, struct img *out, struct sw_err *err)
{
	if (img_alloc(out, w, h, fd->ch, IMG_F32, err))
		return -1;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++)
			field_at(fd, fd->ch, x, y, w, h, img_f32(out, x, y));
	return 0;
}

int matte_estimate_backdrops(const struct img *iw, const struct img *ib, struct img *bw, struct img *bb,
			     double *bare, struct sw_err *err)
{
	memset(bw, 0, sizeof *bw);
	memset(bb, 0, sizeof *bb);
	*bare = 0;
	if (!same_shape(iw, ib))
		return sw_err_set(err, "matte: the two backdrop frames differ in size or type");
	struct mframe fw = mf_wrap(iw), fb = mf_wrap(ib);
	struct field w, b;
	int r = estimate(&fw, &fb, 0, &w, &b, bare, err);
	if (r <= 0)
		return r;
	if (field_img(&w, iw->w, iw->h, bw, err) || field_img(&b, iw->w, iw->h, bb, err)) {
		img_free(bw);
		img_free(bb);
		return -1;
	}
	return 0;
}

/* ---- the shadow model (lit cards) ---------------------------------------------------------- */

/* The guided filter (3x3 windows, edges replicated) of p with guide g: in each window p is
 * taken as a g + b, a and b averaged over the windows of a pixel. Pass 1 writes a and b. */
struct gf_job {
	const float *g;
	float *p, *a, *b;
	int w, h;
	double eps;
};

static void gf_coef(void *ctx, int y, int worker)
{
	(void)worker;
	const struct gf_job *G = ctx;
	const int w = G->w, h = G->h;
	for (int x = 0; x < w; x++) {
		double si = 0, sp = 0, sip = 0, sii = 0;
		for (int dy = -1; dy <= 1; dy++) {
			int yy = y + dy < 0 ? 0 : y + dy >= h ? h - 1 : y + dy;
			for (int dx = -1; dx <= 1; dx++) {
				int xx = x + dx < 0 ? 0 : x + dx >= w ? w - 1 : x + dx;
				size_t j = (size_t)yy * w + xx;
				double gi = G->g[j], pi = G->p[j];
				si += gi;
				sp += pi;
				sip += gi * pi;
				sii += gi * gi;
			}
		}
		double mi = si / 9, mp = sp / 9, var = sii / 9 - mi * mi, cov = sip / 9 - mi * mp;
		double a = cov / ((var > 0 ? var : 0) + G->eps);
		G->a[(size_t)y * w + x] = (float)a;
		G->b[(size_t)y * w + x] = (float)(mp - a * mi);
	}
}

static void gf_out(void *ctx, int y, int worker)
{
	(void)worker;
	const struct gf_job *G = ctx;
	const int w = G->w, h = G->h;
	for (int x = 0; x < w; x++) {
		double sa = 0, sb = 0;
		for (int dy = -1; dy <= 1; dy++) {
			int yy = y + dy < 0 ? 0 : y + dy >= h ? h - 1 : y + dy;
			for (int dx = -1; dx <= 1; dx++) {
				int xx = x + dx < 0 ? 0 : x + dx >= w ? w - 1 : x + dx;
				size_t j = (size_t)yy * w + xx;
				sa += G->a[j];
				sb += G->b[j];
			}
		}
		size_t i = (size_t)y * w + x;
		G->p[i] = (float)(sa / 9 * G->g[i] + sb / 9);
	}
}

/* The shadow field S from t over the cores (marked 1 in wt, t * wt in vw): a normalised
 * Gaussian average of t over the cores, at the finest scale that has cores near enough
 * (weight over 0.05), the coarsest wherever it reaches, else 1 (no shadow). */
static int shadow_field(const struct img *wt, const struct img *vw, float *S, struct sw_err *err)
{
	static const double sigmas[] = { 36, 12, 4, 1.5 };
	const size_t n = (size_t)wt->w * wt->h;
	for (size_t i = 0; i < n; i++)
		S[i] = 1.0f;
	for (size_t k = 0; k < sizeof sigmas / sizeof *sigmas; k++) {
		struct img bw, bv;
		if (cvw_gaussian_blur(wt, &bw, sigmas[k], 0, err))
			return -1;
		if (cvw_gaussian_blur(vw, &bv, sigmas[k], 0, err)) {
			img_free(&bw);
			return -1;
		}
		const float *W = bw.data, *V = bv.data;
		const float floor = k == 0 ? 1e-6f : 0.05f;
		for (size_t i = 0; i < n; i++)
			if (W[i] > floor)
				S[i] = V[i] / W[i];
		img_free(&bw);
		img_free(&bv);
	}
	return 0;
}

static float shadow_alpha(float t, float S)
{
	float v = 1.0f - t / (S > 1e-3f ? S : 1e-3f);
	return v < 0 ? 0 : v > 1 ? 1 : v;
}

static float pctile_sample(const float *v, size_t n, double q)
{
	size_t step = n / 65536 + 1, ns = 0;
	float *smp = sw_xmalloc((n / step + 1) * sizeof *smp);
	for (size_t i = 0; i < n; i += step)
		smp[ns++] = v[i];
	qsort(smp, ns, sizeof *smp, cmp_float);
	float r = smp[(size_t)(q * (double)(ns - 1))];
	free(smp);
	return r;
}

int matte_shadow(float *t, const float *guide, int w, int h, float *alpha, int threads, struct sw_err *err)
{
	const size_t n = (size_t)w * h;
	if (w < 1 || h < 1)
		return sw_err_set(err, "matte: empty frame");
	int rc = -1;
	float *g = sw_try_malloc_array(n, sizeof *g), *a = sw_try_malloc_array(n, sizeof *a),
	      *b = sw_try_malloc_array(n, sizeof *b);
	struct img wt = { 0 }, vw = { 0 };
	if (!g || !a || !b) {
		sw_err_set(err, "matte: out of memory for the shadow model (%dx%d)", w, h);
		goto out;
	}
	/* the guide on a unit scale, so that eps means the same for every exposure */
	float top = pctile_sample(guide, n, 0.99);
	float sc = top > 1e-6f ? 1.0f / top : 1.0f;
	for (size_t i = 0; i < n; i++)
		g[i] = guide[i] * sc;
	struct gf_job G = { g, t, a, b, w, h, 1e-4 };
	for (int pass = 0; pass < 2; pass++) {
		par_for(threads, h, &G, gf_coef);
		par_for(threads, h, &G, gf_out);
	}
	free(g);
	g = NULL;
	free(b);
	b = NULL;
	/* a is the shadow field from here */
	float *S = a;
	if (img_alloc(&wt, w, h, 1, IMG_F32, err) || img_alloc(&vw, w, h, 1, IMG_F32, err))
		goto out;
	for (size_t i = 0; i < n; i++)
		S[i] = 1.0f;
	/* the cores of the holes: open (alpha under the threshold) with all 8 neighbours; the
	 * first thresholds find the bright holes, the shadow they give finds the dim ones */
	static const float thr[] = { 0.8f, 0.3f, 0.15f };
	for (size_t k = 0; k < sizeof thr / sizeof *thr; k++) {
		float *W = wt.data, *V = vw.data;
		for (size_t i = 0; i < n; i++)
			alpha[i] = shadow_alpha(t[i], S[i]);
		for (int y = 0; y < h; y++)
			for (int x = 0; x < w; x++) {
				int core = 1;
				for (int dy = -1; dy <= 1 && core; dy++) {
					int yy = y + dy < 0 ? 0 : y + dy >= h ? h - 1 : y + dy;
					for (int dx = -1; dx <= 1; dx++) {
						int xx = x + dx < 0 ? 0 : x + dx >= w ? w - 1 : x + dx;
						if (!(alpha[(size_t)yy * w + xx] < thr[k])) {
							core = 0;
							break;
						}
					}
				}
				size_t i = (size_t)y * w + x;
				W[i] = (float)core;
				V[i] = core ? t[i] : 0.0f;
			}
		if (shadow_field(&wt, &vw, S, err))
			goto out;
	}
	for (size_t i = 0; i < n; i++)
		alpha[i] = shadow_alpha(t[i], S[i]);
	rc = 0;
out:
	free(g);
	free(a);
	free(b);
	img_free(&wt);
	img_free(&vw);
	return rc;
}

/* ---- the fill ------------------------------------------------------------------------------ */

/* Push-pull: values v (c channels) known where w > 0 spread into the unknown pixels. Level by
 * level, each over rows on every core (levels under 64k pixels on one). */
struct pp_job {
	float *v, *w, *cv, *cwt;
	int width, height, cw, ch, c;
};

static void pp_push(void *ctx, int j, int worker)
{
	(void)worker;
	const struct pp_job *P = ctx;
	for (int y = 2 * j; y < 2 * j + 2 && y < P->height; y++)
		for (int x = 0; x < P->width; x++) {
			size_t i = (size_t)y * P->width + x, k = (size_t)j * P->cw + x / 2;
			float wt = P->w[i];
			if (wt <= 0)
				continue;
			for (int c = 0; c < P->c; c++)
				P->cv[k * P->c + c] += wt * P->v[i * P->c + c];
			P->cwt[k] += wt;
		}
	for (size_t k = (size_t)j * P->cw; k < (size_t)(j + 1) * P->cw; k++)
		if (P->cwt[k] > 0)
			for (int c = 0; c < P->c; c++)
				P->cv[k * P->c + c] /= P->cwt[k];
}

static void pp_pull(void *ctx, int y, int worker)
{
	(void)worker;
	const struct pp_job *P = ctx;
	for (int x = 0; x < P->width; x++) {
		size_t i = (size_t)y * P->width + x, k = (size_t)(y / 2) * P->cw + x / 2;
		if (P->w[i] > 0)
			continue;
		for (int c = 0; c < P->c; c++)
			P->v[i * P->c + c] = P->cv[k * P->c + c];
		P->w[i] = P->cwt[k] > 0 ? 1e-3f : 0.0f;
	}
}

static void push_pull(float *v, float *w, int width, int height, int c, int threads)
{
	if (width <= 1 && height <= 1)
		return;
	int cw = (width + 1) / 2, ch = (height + 1) / 2;
	struct pp_job P = { v, w, sw_xcalloc((size_t)cw * ch * c, sizeof(float)), sw_xcalloc((size_t)cw * ch, sizeof(float)),
			    width, height, cw, ch, c };
	int nt = (size_t)width * height < 65536 ? 1 : threads;
	par_for(nt, ch, &P, pp_push);
	push_pull(P.cv, P.cwt, cw, ch, c, threads);
	par_for(nt, height, &P, pp_pull);
	free(P.cv);
	free(P.cwt);
}

/* The top level reads the map itself (known where alpha >= 0.5) and blends the filled coarse
 * level into it, with no full-size copy. */
struct fill_job {
	struct img *map;
	const float *a;
	float *cv, *cwt;
	int cw, unit;
};

static void fill_push(void *ctx, int j, int worker)
{
	(void)worker;
	const struct fill_job *F = ctx;
	const int W = F->map->w, H = F->map->h, c = F->map->c;
	const float *d = F->map->data;
	for (int y = 2 * j; y < 2 * j + 2 && y < H; y++)
		for (int x = 0; x < W; x++) {
			size_t i = (size_t)y * W + x, k = (size_t)j * F->cw + x / 2;
			if (!(F->a[i] >= 0.5f))
				continue;
			for (int q = 0; q < c; q++)
				F->cv[k * c + q] += 1.0f * d[i * c + q];
			F->cwt[k] += 1.0f;
		}
	for (size_t k = (size_t)j * F->cw; k < (size_t)(j + 1) * F->cw; k++)
		if (F->cwt[k] > 0)
			for (int q = 0; q < c; q++)
				F->cv[k * c + q] /= F->cwt[k];
}

static void fill_blend(void *ctx, int y, int worker)
{
	(void)worker;
	const struct fill_job *F = ctx;
	const int W = F->map->w, c = F->map->c;
	float *d = F->map->data;
	for (int x = 0; x < W; x++) {
		size_t i = (size_t)y * W + x, k = (size_t)(y / 2) * F->cw + x / 2;
		if (F->a[i] >= 0.5f)
			continue;
		float t = F->a[i] / 0.5f;
		double l2 = 0;
		for (int q = 0; q < c; q++) {
			float v = t * d[i * c + q] + (1 - t) * F->cv[k * c + q];
			d[i * c + q] = v;
			l2 += (double)v * v;
		}
		if (F->unit) {
			if (l2 > 1e-12) {
				float s = (float)(1.0 / sqrt(l2));
				for (int q = 0; q < c; q++)
					d[i * c + q] *= s;
			} else if (c >= 3) {
				d[i * c] = d[i * c + 1] = 0;
				d[i * c + 2] = 1;
			}
		}
	}
}

/* The albedo the solve finds where the yarn covers part of a pixel is the yarn's times alpha
 * plus the backdrop's (the black card, as the light frames saw it: K, the mean over the open
 * pixels, alpha < 0.02) times 1 - alpha. Unpremultiplied and the backdrop taken out where alpha
 * >= 0.25 (below, the division would multiply the noise more than 4 times: those pixels are
 * blended toward the fill anyway), clamped at 0. */
static void unpremultiply(struct img *map, const float *a)
{
	const size_t n = (size_t)map->w * map->h;
	const int c = map->c;
	float *d = map->data;
	double K[4] = { 0 };
	size_t cnt = 0;
	for (size_t i = 0; i < n; i++)
		if (a[i] < 0.02f) {
			for (int q = 0; q < c && q < 4; q++)
				K[q] += d[i * c + q];
			cnt++;
		}
	for (int q = 0; q < c && q < 4; q++)
		K[q] = cnt ? K[q] / (double)cnt : 0;
	for (size_t i = 0; i < n; i++) {
		float al = a[i];
		if (!(al >= 0.25f && al < 1.0f))
			continue;
		for (int q = 0; q < c && q < 4; q++) {
			float v = (float)((d[i * c + q] - (1.0 - al) * K[q]) / al);
			d[i * c + q] = v > 0 ? v : 0;
		}
	}
}

static int fill_map(struct img *map, const struct img *alpha, int unit, int threads, struct sw_err *err)
{
	const size_t n = (size_t)map->w * map->h;
	const float *a = alpha->data;
	size_t known = 0;
	for (size_t i = 0; i < n; i++)
		known += a[i] >= 0.5f;
	if (known == 0 || known == n)
		return 0;
	const int c = map->c, cw = (map->w + 1) / 2, ch = (map->h + 1) / 2;
	if (!unit)
		unpremultiply(map, a);
	struct fill_job F = { map, a, sw_try_calloc((size_t)cw * ch * c, sizeof(float)),
			      sw_try_calloc((size_t)cw * ch, sizeof(float)), cw, unit };
	if (!F.cv || !F.cwt) {
		free(F.cv);
		free(F.cwt);
		return sw_err_set(err, "matte fill: out of memory");
	}
	par_for(threads, ch, &F, fill_push);
	push_pull(F.cv, F.cwt, cw, ch, c, threads);
	par_for(threads, map->h, &F, fill_blend);
	free(F.cv);
	free(F.cwt);
	return 0;
}

int matte_fill_threads(struct material *m, int threads, struct sw_err *err)
{
	if (!m->alpha.data)
		return 0;
	if (m->albedo.data && fill_map(&m->albedo, &m->alpha, 0, threads, err))
		return -1;
	if (m->normal.data && fill_map(&m->normal, &m->alpha, 1, threads, err))
		return -1;
	return 0;
}

int matte_fill(struct material *m, struct sw_err *err)
{
	return matte_fill_threads(m, 0, err);
}

/* ---- from a scan --------------------------------------------------------------------------- */

/* Linear values of every 8- and 16-bit code (img_to_float, then img_srgb_to_linear when the
 * scan is sRGB: the same values). */
struct luts {
	float *u8, *u16;
};

static int make_lut(int codes, int srgb, float **out, struct sw_err *err)
{
	struct img t;
	if (img_alloc(&t, codes, 1, 1, IMG_F32, err))
		return -1;
	float *d = t.data;
	for (int i = 0; i < codes; i++)
		d[i] = (float)i * (codes == 256 ? 1.0f / 255.0f : 1.0f / 65535.0f);
	if (srgb)
		img_srgb_to_linear(&t);
	*out = t.data;
	return 0;
}

/* Loads a frame on the maps' grid, as decoded when it has their size. */
static int load_frame(const struct scan *s, const struct scan_frame *f, int w, int h, struct luts *lut,
		      struct mframe *out, struct sw_err *err)
{
	char path[PATH_MAX];
	memset(out, 0, sizeof *out);
	if (scan_path(s, f->file, path, sizeof path))
		return sw_err_set(err, "%s: path too long", f->file);
	struct img raw;
	if (img_load(path, &raw, NULL, err))
		return -1;
	/* an alpha channel (grey + alpha, RGBA) is not read */
	int ch = raw.c == 4 || raw.c == 2 ? raw.c - 1 : raw.c;
	ch = ch < 3 ? ch : 3;
	if (raw.w != w || raw.h != h || raw.type == IMG_F32) {
		struct img fl;
		int rc = img_to_float(&raw, &fl, err);
		img_free(&raw);
		if (rc)
			return -1;
		if (s->srgb)
			img_srgb_to_linear(&fl);
		if (fl.w != w || fl.h != h) {
			LOG_W("matte: %s is %dx%d, the maps %dx%d: resampled", f->file, fl.w, fl.h, w, h);
			rc = cvw_resize(&fl, &raw, w, h, err);
			img_free(&fl);
			if (rc)
				return -1;
		} else {
			raw = fl;
		}
	} else {
		float **t = raw.type == IMG_U8 ? &lut->u8 : &lut->u16;
		if (!*t && make_lut(raw.type == IMG_U8 ? 256 : 65536, s->srgb, t, err)) {
			img_free(&raw);
			return -1;
		}
		out->lut = *t;
	}
	out->im = raw;
	out->owned = 1;
	out->ch = ch;
	out->fitch = ch;
	return 0;
}

/* Without a mask: the swatch is what the bare backdrop encloses. The pixels that are not
 * open (alpha >= 0.5) and connect to the frame's border through such pixels (4-connected) are
 * the table, the bead and the like, seen where no backdrop is; they are set to 0. Kept only
 * when what stays holds at least a tenth of the frame (a swatch that runs off the frame
 * touches the border too): returns 1 then, 0 when alpha is left as it was. */
static int enclosed_only(float *alpha, int w, int h)
{
	const size_t n = (size_t)w * h;
	unsigned char *out = sw_try_calloc(n, 1);
	uint32_t *q = sw_try_malloc_array(n, sizeof *q);
	if (!out || !q || n > UINT32_MAX) {
		free(out);
		free(q);
		return 0;
	}
	size_t head = 0, tail = 0;
#define SEED(i)                                                   \
	do {                                                      \
		size_t i_ = (i);                                  \
		if (!out[i_] && alpha[i_] >= 0.5f) {              \
			out[i_] = 1;                              \
			q[tail++] = (uint32_t)i_;                 \
		}                                                 \
	} while (0)
	for (int x = 0; x < w; x++) {
		SEED((size_t)x);
		SEED((size_t)(h - 1) * w + x);
	}
	for (int y = 0; y < h; y++) {
		SEED((size_t)y * w);
		SEED((size_t)y * w + w - 1);
	}
	while (head < tail) {
		size_t i = q[head++];
		int x = (int)(i % (size_t)w), y = (int)(i / (size_t)w);
		if (x > 0)
			SEED(i - 1);
		if (x < w - 1)
			SEED(i + 1);
		if (y > 0)
			SEED(i - (size_t)w);
		if (y < h - 1)
			SEED(i + (size_t)w);
	}
#undef SEED
	size_t kept = 0;
	for (size_t i = 0; i < n; i++)
		kept += !out[i] && alpha[i] >= 0.5f;
	int use = kept >= n / 10;
	if (use) {
		/* the swatch: its yarn and what lies within ENCLOSED_R px of it (the edges of its
		 * holes); beyond, an open-looking pixel is no hole of it (the bead mirroring the
		 * card) */
		enum { ENCLOSED_R = 3 };
		unsigned char *yarn = (unsigned char *)q, *tmp = yarn + n; /* q holds 4 n bytes */
		for (size_t i = 0; i < n; i++)
			tmp[i] = !out[i] && alpha[i] >= 0.5f;
		for (int y = 0; y < h; y++)
			for (int x = 0; x < w; x++) {
				unsigned char v = 0;
				for (int d = -ENCLOSED_R; d <= ENCLOSED_R && !v; d++)
					v = x + d >= 0 && x + d < w && tmp[(size_t)y * w + x + d];
				yarn[(size_t)y * w + x] = v;
			}
		for (int y = 0; y < h; y++)
			for (int x = 0; x < w; x++) {
				unsigned char v = 0;
				for (int d = -ENCLOSED_R; d <= ENCLOSED_R && !v; d++)
					v = y + d >= 0 && y + d < h && yarn[(size_t)(y + d) * w + x];
				tmp[(size_t)y * w + x] = v;
			}
		for (size_t i = 0; i < n; i++)
			if (out[i] || !tmp[i])
				alpha[i] = 0;
	}
	free(out);
	free(q);
	return use;
}

int matte_alpha_threads(const struct scan *s, int w, int h, const float *mask, int threads, struct img *alpha,
			json_t *info, struct sw_err *err)
{
	const struct scan_frame *fw = scan_role_frame(s, ROLE_BACKDROP, BACKDROP_WHITE);
	const struct scan_frame *fb = scan_role_frame(s, ROLE_BACKDROP, BACKDROP_BLACK);
	if (!fw && !fb)
		return 0;
	if (!fw || !fb)
		return sw_err_set(err, "matte: the scan has a backdrop frame over %s only; both black and white are needed",
				  fw ? "white" : "black");
	json_t *mj = json_object_get(s->root, "backdrop");
	const char *mode = json_string_value(mj);
	if (mj && !mode)
		return sw_err_set(err, "matte: the scan's \"backdrop\" is not a string; it must be \"operator\" or \"backlight\"");
	if (mode && strcmp(mode, "operator") && strcmp(mode, "backlight"))
		return sw_err_set(err, "matte: the scan's \"backdrop\" is '%s'; it must be \"operator\" or \"backlight\"",
				  mode);
	int backlight = mode && !strcmp(mode, "backlight");
	const struct scan_frame *cw = scan_role_frame(s, ROLE_CLEAN, BACKDROP_WHITE);
	const struct scan_frame *cb = scan_role_frame(s, ROLE_CLEAN, BACKDROP_BLACK);
	struct mframe iw = { 0 }, ib = { 0 }, bw = { 0 }, bb = { 0 };
	struct luts lut = { NULL, NULL };
	struct field fdw, fdb;
	int rc = -1, clean = cw && cb;
	double bare = -1, sum = 0;
	size_t open = 0;
	if (load_frame(s, fw, w, h, &lut, &iw, err) || load_frame(s, fb, w, h, &lut, &ib, err))
		goto out;
	if (iw.ch != ib.ch) {
		sw_err_set(err, "matte: %s and %s differ in channels", fw->file, fb->file);
		goto out;
	}
	if (clean) {
		if (load_frame(s, cw, w, h, &lut, &bw, err) || load_frame(s, cb, w, h, &lut, &bb, err))
			goto out;
		if (bw.ch != iw.ch || bb.ch != iw.ch) {
			sw_err_set(err, "matte: the clean frames differ in channels from the backdrop frames");
			goto out;
		}
	} else {
		int r = estimate(&iw, &ib, threads, &fdw, &fdb, &bare, err);
		if (r < 0)
			goto out;
		if (r == 0) {
			/* no backdrop seen bare: the swatch is opaque where it was shot */
			img_free(alpha);
			if (info)
				json_object_set_new(info, "backdrops", json_string("none seen bare: opaque"));
			rc = 0;
			goto out;
		}
	}
	img_free(alpha);
	if (par_img_alloc(alpha, w, h, 1, err))
		goto out;
	const size_t n = (size_t)w * h;
	float *al = alpha->data;
	/* the transmission t = (Iw - Ib) . (Bw - Bb) / |Bw - Bb|^2, unclamped, into alpha's
	 * buffer; the straightforward triangulation matte is 1 - t, clamped */
	struct tri_job J = { &iw, &ib, clean ? &bw : NULL, clean ? &bb : NULL, clean ? NULL : &fdw, clean ? NULL : &fdb,
			     w, h, iw.ch, al, 1, NULL, 1, 0, NULL, NULL, NULL, NULL };
	tri_run(&J, threads, NULL, NULL, NULL);
	const float *msk = mask;
	size_t inside = 0, tri_open = 0;
	for (size_t i = 0; i < n; i++)
		if (!msk || msk[i] >= 0.5f) {
			inside++;
			tri_open += 1.0f - al[i] < 0.5f;
		}
	if (!backlight) {
		/* lit cards: the swatch shadows the card it lies over; the guide is the swatch over
		 * the black card (yarn bright, holes dark) */
		float *t = sw_try_malloc_array(n, sizeof *t), *g = sw_try_malloc_array(n, sizeof *g);
		float *row = sw_try_malloc_array((size_t)w * 3, sizeof *row);
		if (!t || !g || !row) {
			free(t);
			free(g);
			free(row);
			sw_err_set(err, "matte: out of memory for the shadow model (%dx%d)", w, h);
			goto out;
		}
		memcpy(t, al, n * sizeof *t);
		for (int y = 0; y < h; y++) {
			mf_row(&ib, y, row);
			for (int x = 0; x < w; x++) {
				float v = 0;
				for (int k = 0; k < ib.ch; k++)
					v += row[x * ib.ch + k];
				g[(size_t)y * w + x] = v / (float)ib.ch;
			}
		}
		free(row);
		int r = matte_shadow(t, g, w, h, al, threads, err);
		free(t);
		free(g);
		if (r)
			goto out;
	} else {
		for (size_t i = 0; i < n; i++) {
			float v = 1.0f - al[i];
			al[i] = v < 0 ? 0 : v > 1 ? 1 : v;
		}
	}
	/* outside the swatch there is no swatch: the table and the bead do not leak in */
	int enclosed = !msk && enclosed_only(al, w, h);
	for (size_t i = 0; i < n; i++) {
		if (msk && msk[i] < 0.5f)
			al[i] = 0;
		else {
			sum += al[i];
			open += al[i] < 0.5f;
		}
	}
	if (info) {
		double cnt = inside ? (double)inside : 1.0;
		json_object_set_new(info, "backdrops", json_string(clean ? "clean frames" : "estimated"));
		json_object_set_new(info, "backdrop_mode", json_string(backlight ? "backlight" : "operator"));
		json_object_set_new(info, "model", json_string(backlight ? "triangulation" : "shadow"));
		if (bare >= 0)
			json_object_set_new(info, "bare_fraction", json_real(bare));
		json_object_set_new(info, "swatch", json_string(msk ? "mask" : enclosed ? "enclosed" : "frame"));
		json_object_set_new(info, "over", json_string(msk ? "mask" : "frame"));
		json_object_set_new(info, "mean", json_real(sum / cnt));
		json_object_set_new(info, "open_fraction", json_real((double)open / cnt));
		json_object_set_new(info, "triangulation_open_fraction", json_real((double)tri_open / cnt));
	}
	rc = 1;
out:
	if (rc < 0)
		img_free(alpha);
	mf_free(&iw);
	mf_free(&ib);
	mf_free(&bw);
	mf_free(&bb);
	free(lut.u8);
	free(lut.u16);
	return rc;
}

size_t matte_solid(const float *alpha, int w, int h, int r, float *solid)
{
	/* a min filter, rows then columns, over the indicator alpha >= 0.95: the run of solid
	 * pixels reaching each pixel is counted so that each pass is O(n) */
	size_t n = (size_t)w * (size_t)h, cnt = 0;
	int *run = sw_xmalloc((size_t)(w > h ? w : h) * sizeof *run);
	float *tmp = sw_xmalloc(n * sizeof *tmp);
	for (int y = 0; y < h; y++) {
		const float *a = alpha + (size_t)y * (size_t)w;
		for (int x = 0; x < w; x++)
			run[x] = a[x] >= 0.95f ? (x > 0 ? run[x - 1] : 0) + 1 : 0;
		/* solid across [x - r, x + r]: the run ending at min(x + r, w - 1) reaches back to
		 * x - r (or to the frame's edge) */
		for (int x = 0; x < w; x++) {
			int e = x + r < w ? x + r : w - 1, need = e - (x - r > 0 ? x - r : 0) + 1;
			tmp[(size_t)y * (size_t)w + (size_t)x] = run[e] >= need ? 1.0f : 0.0f;
		}
	}
	for (int x = 0; x < w; x++) {
		for (int y = 0; y < h; y++)
			run[y] = tmp[(size_t)y * (size_t)w + (size_t)x] > 0 ? (y > 0 ? run[y - 1] : 0) + 1 : 0;
		for (int y = 0; y < h; y++) {
			int e = y + r < h ? y + r : h - 1, need = e - (y - r > 0 ? y - r : 0) + 1;
			float v = run[e] >= need ? 1.0f : 0.0f;
			solid[(size_t)y * (size_t)w + (size_t)x] = v;
			cnt += v > 0;
		}
	}
	free(run);
	free(tmp);
	return cnt;
}

int matte_from_scan_threads(const struct scan *s, struct material *m, int threads, json_t *info, struct sw_err *err)
{
	const struct img *ref = m->normal.data ? &m->normal : &m->albedo;
	int w = ref->w, h = ref->h;
	const float *msk = m->mask.data && m->mask.w == w && m->mask.h == h ? m->mask.data : NULL;
	/* (the frames are freed inside, before the fill) */
	int r = matte_alpha_threads(s, w, h, msk, threads, &m->alpha, info, err);
	if (r == 1 && matte_fill_threads(m, threads, err))
		return -1;
	return r;
}

int matte_from_scan(const struct scan *s, struct material *m, json_t *info, struct sw_err *err)
{
	return matte_from_scan_threads(s, m, 0, info, err);
}
