/* tile.c: the repeat of a fabric's maps and the seamless tile (tile.h). The repeat comes from
 * the autocorrelation (through the DFT) of each map group in a central window; the tile from
 * two lattice vectors matched across the borders by normalised cross-correlation over strips,
 * and one affine warp of every map. */
#include "solve/tile.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/log.h"
#include "img/cv.h"
#include "math/fft.h"
#include "math/par.h"
#include "math/resample.h"
#include "math/vec8.h"

/* Feature channels: albedo R, G, B; normal x, y; alpha. */
enum { F_R, F_G, F_B, F_NX, F_NY, F_A, F_COUNT };

static const int feat_group[F_COUNT] = { TILE_G_ALBEDO, TILE_G_ALBEDO, TILE_G_ALBEDO,
					 TILE_G_NORMAL, TILE_G_NORMAL, TILE_G_ALPHA };

static double pix_diff(const float *a, const float *b, int c)
{
	double s = 0;
	for (int k = 0; k < c; k++) {
		double d = (double)a[k] - b[k];
		s += d * d;
	}
	return sqrt(s);
}

void tile_opts_default(struct tile_opts *o)
{
	memset(o, 0, sizeof *o);
	o->max_skew_deg = 1.0;
	o->min_px = 32;
	o->analysis_px = 1024;
	o->interp = CVW_CUBIC;
}

static int feat_present(const struct material *m, int f)
{
	if (f <= F_B)
		return m->albedo.data != NULL;
	if (f <= F_NY)
		return m->normal.data != NULL;
	return m->alpha.data != NULL;
}

/* The map image and channel behind a feature. */
static const struct img *feat_img(const struct material *m, int f, int *ch)
{
	const struct img *im;
	if (f <= F_B) {
		im = &m->albedo;
		*ch = im->c >= 3 ? f - F_R : 0;
	} else if (f <= F_NY) {
		im = &m->normal;
		*ch = f - F_NX;
	} else {
		im = &m->alpha;
		*ch = 0;
	}
	return im;
}

/* Copies a rectangle of one feature channel (clamped to the image) into out. */
static int feat_rect(const struct material *m, int f, int x0, int y0, int w, int h, struct img *out,
		     struct sw_err *err)
{
	int ch;
	const struct img *im = feat_img(m, f, &ch);
	if (img_alloc(out, w, h, 1, IMG_F32, err))
		return -1;
	float *d = out->data;
	for (int y = 0; y < h; y++) {
		int sy = y0 + y < 0 ? 0 : y0 + y >= im->h ? im->h - 1 : y0 + y;
		for (int x = 0; x < w; x++) {
			int sx = x0 + x < 0 ? 0 : x0 + x >= im->w ? im->w - 1 : x0 + x;
			d[(size_t)y * w + x] = img_f32(im, sx, sy)[ch];
		}
	}
	return 0;
}

/* The region to work in: the bounding box of the mask, or the whole map; the mask's rows in
 * blocks on every core. */
struct bbox_job {
	const struct img *mask;
	int (*box)[4]; /* per block: x0, y0, x1, y1 (x1 < x0: none) */
};
#define BBOX_ROWS 64

static void bbox_rows(void *ctx, int b, int worker)
{
	(void)worker;
	const struct bbox_job *J = ctx;
	const int w = J->mask->w, ya = b * BBOX_ROWS, yb = ya + BBOX_ROWS < J->mask->h ? ya + BBOX_ROWS : J->mask->h;
	int x0 = w, y0 = J->mask->h, x1 = -1, y1 = -1;
	for (int y = ya; y < yb; y++) {
		const float *r = (const float *)J->mask->data + (size_t)y * w;
		int first = -1, last = -1;
		for (int x = 0; x < w; x++)
			if (r[x] > 0.5f) {
				first = x;
				break;
			}
		if (first < 0)
			continue;
		for (int x = w - 1; x >= first; x--)
			if (r[x] > 0.5f) {
				last = x;
				break;
			}
		x0 = first < x0 ? first : x0;
		x1 = last > x1 ? last : x1;
		y0 = y < y0 ? y : y0;
		y1 = y;
	}
	J->box[b][0] = x0;
	J->box[b][1] = y0;
	J->box[b][2] = x1;
	J->box[b][3] = y1;
}

static void valid_region(const struct material *m, int threads, int r[4])
{
	const struct img *ref = m->normal.data ? &m->normal : &m->albedo;
	r[0] = 0;
	r[1] = 0;
	r[2] = ref->w;
	r[3] = ref->h;
	if (!m->mask.data || m->mask.w != ref->w || m->mask.h != ref->h)
		return;
	int blocks = (ref->h + BBOX_ROWS - 1) / BBOX_ROWS;
	struct bbox_job J = { &m->mask, sw_xcalloc((size_t)blocks, sizeof *J.box) };
	par_for(threads, blocks, &J, bbox_rows);
	int x0 = ref->w, y0 = ref->h, x1 = -1, y1 = -1;
	for (int b = 0; b < blocks; b++) {
		if (J.box[b][2] < J.box[b][0])
			continue;
		x0 = J.box[b][0] < x0 ? J.box[b][0] : x0;
		y0 = J.box[b][1] < y0 ? J.box[b][1] : y0;
		x1 = J.box[b][2] > x1 ? J.box[b][2] : x1;
		y1 = J.box[b][3] > y1 ? J.box[b][3] : y1;
	}
	free(J.box);
	if (x1 < x0)
		return;
	r[0] = x0;
	r[1] = y0;
	r[2] = x1 - x0 + 1;
	r[3] = y1 - y0 + 1;
}

/* Autocorrelation of one map group over the analysis window, normalised so that 1 is a
 * perfect match at every shift: R(s) / overlap(s) / (R(0) / area). */
struct acorr {
	int pw, ph;   /* padded (DFT) size */
	int aw, ah;   /* analysis window size */
	float *r;     /* pw x ph, circular index */
};

static float ac_at(const struct acorr *ac, int sx, int sy)
{
	int x = sx < 0 ? sx + ac->pw : sx, y = sy < 0 ? sy + ac->ph : sy;
	if ((unsigned)x >= (unsigned)ac->pw || (unsigned)y >= (unsigned)ac->ph) {
		x = ((sx % ac->pw) + ac->pw) % ac->pw;
		y = ((sy % ac->ph) + ac->ph) % ac->ph;
	}
	return ac->r[(size_t)y * ac->pw + x];
}

/* The analysis window's features, reduced by the area weights (OpenCV's INTER_AREA, as
 * cv::resize would), mean-free and zero-padded, two at a time in one complex image: feature
 * fa in the real part, fb (or nothing) in the imaginary part. */
struct acjob {
	const struct material *m;
	const int *win;
	int aw, ah, pw, ph;
	struct area_axis ax, ay;
	int *y0, *y1;      /* per reduced row: its source rows [y0, y1) */
	int feat[2];       /* -1: none */
	int halve;         /* the columns reduce 2:1, each sample into one cell at 1/2 */
	double *sums;      /* per reduced row and part: the row's sum (for the means) */
	double mean[2];
	double *acc;       /* per worker: 3 x aw doubles */
	float *red[F_COUNT]; /* each feature present reduced: aw x ah (NULL: absent) */
	double *rsum[F_COUNT]; /* and the sums of its rows */
	float *redbuf;
	double *rsumbuf;
	float *z;          /* pw x ph complex */
	float *pow[3];     /* per group: power spectrum, then autocorrelation */
	int g[2];          /* the groups of feat[] (power), or of the two inverses */
};

/* acc[k][x] += hb (r[2x] + r[2x + 1]) for x < n and the nk channels ch[k] of c, r the
 * samples of one channel (p: the first pixel): for 1 and 3 channels eight cells at a time (3:
 * split in registers), the two samples summed in double as one at a time. */
PAR_CLONES
static void halve_row(const float *restrict p, int c, int nk, const int *ch, int n, double hb, double *const *acc)
{
	int x = 0;
	if (c == 3 || c == 1) {
		for (; x + 8 <= n; x += 8) {
			v8f t[3], u[3];
			if (c == 3) {
				V8_LOAD3(p + 6 * (size_t)x, t[0], t[1], t[2]);
				V8_LOAD3(p + 6 * (size_t)x + 24, u[0], u[1], u[2]);
			} else {
				t[0] = V8_LD(p + 2 * (size_t)x);
				u[0] = V8_LD(p + 2 * (size_t)x + 8);
			}
			for (int k = 0; k < nk; k++) {
				const v8f a = t[ch[k]], b = u[ch[k]];
				v8f e = V8_SHUF(a, b, 0, 2, 4, 6, 8, 10, 12, 14), o = V8_SHUF(a, b, 1, 3, 5, 7, 9, 11, 13, 15);
				double *d = acc[k] + x;
				V4D_ST(d, V4D_LD(d) + hb * (V8_TO_V4D(e, 0) + V8_TO_V4D(o, 0)));
				V4D_ST(d + 4, V4D_LD(d + 4) + hb * (V8_TO_V4D(e, 1) + V8_TO_V4D(o, 1)));
			}
		}
	}
	for (int k = 0; k < nk; k++) {
		const float *r = p + ch[k];
		for (int i = x; i < n; i++)
			acc[k][i] += hb * ((double)r[(size_t)(2 * i) * c] + (double)r[(size_t)(2 * i + 1) * c]);
	}
}

/* Cell row cy of the features fs[0 .. nk) of one map im (channels ch[]) into acc[k] (aw each,
 * zeroed here): every source row read once for all of them. */
static void reduce_map_row(const struct acjob *J, const struct img *im, int nk, const int *ch, int cy,
			   double *const *acc)
{
	for (int k = 0; k < nk; k++)
		memset(acc[k], 0, (size_t)J->aw * sizeof(double));
	const int inside = J->win[0] >= 0 && J->win[0] + J->win[2] <= im->w;
	for (int y = J->y0[cy]; y < J->y1[cy]; y++) {
		const int e = J->ay.c[2 * y] == cy ? 0 : 1;
		const double beta = J->ay.a[2 * y + e];
		int sy = J->win[1] + y;
		sy = sy < 0 ? 0 : sy >= im->h ? im->h - 1 : sy;
		const float *row = (const float *)im->data + (size_t)sy * im->w * im->c;
		const int *xc = J->ax.c;
		const float *xa = J->ax.a;
		if (J->halve && inside) {
			/* exactly two samples a cell, each weighing 1/2 (the same sums) */
			halve_row(row + (size_t)J->win[0] * im->c, im->c, nk, ch, J->aw, 0.5 * beta, acc);
			continue;
		}
		for (int k = 0; k < nk; k++) {
			double *a = acc[k];
			const int c = im->c;
			if (inside) {
				/* inside the map (the window always is): no clamping */
				const float *r = row + (size_t)J->win[0] * c + ch[k];
				for (int x = 0; x < J->win[2]; x++) {
					const double v = beta * r[(size_t)x * c];
					a[xc[2 * x]] += xa[2 * x] * v;
					if (xc[2 * x + 1] >= 0)
						a[xc[2 * x + 1]] += xa[2 * x + 1] * v;
				}
				continue;
			}
			for (int x = 0; x < J->win[2]; x++) {
				int sx = J->win[0] + x;
				sx = sx < 0 ? 0 : sx >= im->w ? im->w - 1 : sx;
				const double v = beta * row[(size_t)sx * c + ch[k]];
				a[xc[2 * x]] += xa[2 * x] * v;
				if (xc[2 * x + 1] >= 0)
					a[xc[2 * x + 1]] += xa[2 * x + 1] * v;
			}
		}
	}
}

/* Cell row cy of every feature present into its reduced plane (red) and its row sum (rsum),
 * each map's rows read once. */
static void ac_reduce_row(void *ctx, int cy, int worker)
{
	struct acjob *J = ctx;
	double *acc[3];
	for (int k = 0; k < 3; k++)
		acc[k] = J->acc + ((size_t)worker * 3 + k) * J->aw;
	const int first[3] = { F_R, F_NX, F_A }, last[3] = { F_B, F_NY, F_A };
	for (int g = 0; g < 3; g++) {
		int fs[3], ch[3], nk = 0;
		const struct img *im = NULL;
		for (int f = first[g]; f <= last[g]; f++) {
			if (!J->red[f])
				continue;
			im = feat_img(J->m, f, &ch[nk]);
			fs[nk++] = f;
		}
		/* a gray albedo: its three features are one channel, each reduced on its own */
		for (int k0 = 0; k0 < nk;) {
			int k1 = k0 + 1;
			while (k1 < nk && ch[k1] > ch[k1 - 1])
				k1++;
			reduce_map_row(J, im, k1 - k0, ch + k0, cy, acc);
			for (int k = k0; k < k1; k++) {
				float *d = J->red[fs[k]] + (size_t)cy * J->aw;
				double sum = 0;
				for (int x = 0; x < J->aw; x++) {
					float v = (float)acc[k - k0][x];
					d[x] = v;
					sum += v;
				}
				J->rsum[fs[k]][cy] = sum;
			}
			k0 = k1;
		}
	}
}

/* A pair of reduced features into z's row cy (real and imaginary parts), padded with zeros. */
static void ac_fill_row(void *ctx, int cy, int worker)
{
	(void)worker;
	struct acjob *J = ctx;
	float *zr = J->z + (size_t)cy * J->pw * 2;
	for (int part = 0; part < 2; part++) {
		const float *r = J->feat[part] >= 0 ? J->red[J->feat[part]] + (size_t)cy * J->aw : NULL;
		for (int x = 0; x < J->aw; x++)
			zr[2 * x + part] = r ? r[x] : 0.0f;
		J->sums[2 * cy + part] = r ? J->rsum[J->feat[part]][cy] : 0;
	}
	memset(zr + 2 * J->aw, 0, (size_t)(J->pw - J->aw) * 2 * sizeof(float));
}

static void ac_center_row(void *ctx, int cy, int worker)
{
	(void)worker;
	struct acjob *J = ctx;
	float *zr = J->z + (size_t)cy * J->pw * 2;
	for (int x = 0; x < J->aw; x++) {
		zr[2 * x] = (float)(zr[2 * x] - J->mean[0]);
		zr[2 * x + 1] = (float)(zr[2 * x + 1] - J->mean[1]);
	}
}

/* Z = A + iB: |A(k)|^2 = |Z(k) + conj Z(-k)|^2 / 4 and |B(k)|^2 = |Z(k) - conj Z(-k)|^2 / 4.
 * Both are even in k: row ky gives row -ky too. Eight kx at a time, Z(-k) read backwards;
 * pa and pb (and pam and pbm) may be one array (two features of one group): each sum gets
 * va, then vb. */
#define POWER1(kx, xm)                                                                             \
	do {                                                                                       \
		const float ar = z[2 * (kx)], ai = z[2 * (kx) + 1], br = zm[2 * (xm)], bi = -zm[2 * (xm) + 1]; \
		const float sr = ar + br, si = ai + bi, dr = ar - br, di = ai - bi;                \
		const float va = 0.25f * (sr * sr + si * si), vb = 0.25f * (dr * dr + di * di);    \
		pa[kx] += va;                                                                      \
		if (pam)                                                                           \
			pam[xm] += va;                                                             \
		if (pb) {                                                                          \
			pb[kx] += vb;                                                              \
			if (pbm)                                                                   \
				pbm[xm] += vb;                                                     \
		}                                                                                  \
	} while (0)

PAR_CLONES
static void power_row(int pw, const float *restrict z, const float *restrict zm, float *pa, float *pb, float *pam,
		      float *pbm)
{
	POWER1(0, 0);
	int kx = 1;
	for (; kx + 8 <= pw; kx += 8) {
		const int xm = pw - kx - 7; /* the lowest of the eight -kx */
		v8f lo = V8_LD(z + 2 * (size_t)kx), hi = V8_LD(z + 2 * (size_t)kx + 8);
		v8f ml = V8_LD(zm + 2 * (size_t)xm), mh = V8_LD(zm + 2 * (size_t)xm + 8);
		v8f ar = V8_SHUF(lo, hi, 0, 2, 4, 6, 8, 10, 12, 14), ai = V8_SHUF(lo, hi, 1, 3, 5, 7, 9, 11, 13, 15);
		v8f br = V8_SHUF(ml, mh, 14, 12, 10, 8, 6, 4, 2, 0), bi = -V8_SHUF(ml, mh, 15, 13, 11, 9, 7, 5, 3, 1);
		v8f sr = ar + br, si = ai + bi, dr = ar - br, di = ai - bi;
		v8f va = 0.25f * (sr * sr + si * si), vb = 0.25f * (dr * dr + di * di);
		V8_ST(pa + kx, V8_LD(pa + kx) + va);
		if (pam)
			V8_ST(pam + xm, V8_LD(pam + xm) + V8_SHUF(va, va, 7, 6, 5, 4, 3, 2, 1, 0));
		if (pb) {
			V8_ST(pb + kx, V8_LD(pb + kx) + vb);
			if (pbm)
				V8_ST(pbm + xm, V8_LD(pbm + xm) + V8_SHUF(vb, vb, 7, 6, 5, 4, 3, 2, 1, 0));
		}
	}
	for (; kx < pw; kx++)
		POWER1(kx, pw - kx);
}

static void ac_power_row(void *ctx, int ky, int worker)
{
	(void)worker;
	const struct acjob *J = ctx;
	const int pw = J->pw, km = ky ? J->ph - ky : 0;
	const float *z = J->z + (size_t)ky * pw * 2, *zm = J->z + (size_t)km * pw * 2;
	float *pa = J->pow[J->g[0]] + (size_t)ky * pw, *pb = J->feat[1] >= 0 ? J->pow[J->g[1]] + (size_t)ky * pw : NULL;
	float *pam = km != ky ? J->pow[J->g[0]] + (size_t)km * pw : NULL;
	float *pbm = km != ky && pb ? J->pow[J->g[1]] + (size_t)km * pw : NULL;
	power_row(pw, z, zm, pa, pb, pam, pbm);
}

static void ac_pack_row(void *ctx, int y, int worker)
{
	(void)worker;
	const struct acjob *J = ctx;
	float *z = J->z + (size_t)y * J->pw * 2;
	const float *a = J->pow[J->g[0]] + (size_t)y * J->pw, *b = J->g[1] >= 0 ? J->pow[J->g[1]] + (size_t)y * J->pw : NULL;
	for (int x = 0; x < J->pw; x++) {
		z[2 * x] = a[x];
		z[2 * x + 1] = b ? b[x] : 0.0f;
	}
}

/* The inverse of power + i power' is autocorrelation + i autocorrelation' (both real),
 * normalised here: R(s) / overlap(s) / (R(0) / area), R(0) from the transform's first
 * element; a group whose R(0) is ~0 (no variance) stays as it is, and is left out. */
static void ac_unpack_row(void *ctx, int y, int worker)
{
	(void)worker;
	const struct acjob *J = ctx;
	const float *z = J->z + (size_t)y * J->pw * 2;
	const float s = (float)(1.0 / ((double)J->pw * J->ph));
	const double area = (double)J->aw * J->ah;
	const double r0a = (double)(J->z[0] * s) / area, r0b = (double)(J->z[1] * s) / area;
	const int na = r0a > 1e-12, nb = r0b > 1e-12;
	float *a = J->pow[J->g[0]] + (size_t)y * J->pw, *b = J->g[1] >= 0 ? J->pow[J->g[1]] + (size_t)y * J->pw : NULL;
	const int sy = y <= J->ph / 2 ? y : y - J->ph;
	const double oy = (double)(J->ah - abs(sy));
	for (int x = 0; x < J->pw; x++) {
		const int sx = x <= J->pw / 2 ? x : x - J->pw;
		const double ov = (double)(J->aw - abs(sx)) * oy;
		const float va = z[2 * x] * s, vb = z[2 * x + 1] * s;
		a[x] = na ? (ov >= 1 ? (float)(va / ov / r0a) : 0.0f) : va;
		if (b)
			b[x] = nb ? (ov >= 1 ? (float)(vb / ov / r0b) : 0.0f) : vb;
	}
}

/* Autocorrelation of each map group over the analysis window, normalised so that 1 is a
 * perfect match at every shift: R(s) / overlap(s) / (R(0) / area). Every feature pair takes
 * one complex FFT, every pair of groups one inverse. st[g]: 1 computed, 0 no feature or no
 * variance. Returns 0, or -1 with err. */
static int window_acorr(const struct material *m, const int win[4], int f, int threads, struct acorr ac[3],
			int st[3], struct sw_err *err)
{
	struct acjob J;
	memset(&J, 0, sizeof J);
	J.m = m;
	J.win = win;
	J.aw = win[2] / f;
	J.ah = win[3] / f;
	/* Zero padding: the shifts read later reach |sx| <= aw/2 + 1, -2 <= sy <= ah/2 + 1 (peaks
	 * within half the window, 3x3 neighbourhoods, one-pixel climbs); with a period of at
	 * least 1.5 times the window plus 4 the circular correlation equals the linear one there. */
	J.pw = fft_good_size(J.aw + J.aw / 2 + 4);
	J.ph = fft_good_size(J.ah + J.ah / 2 + 4);
	const int groups[3] = { TILE_G_ALBEDO, TILE_G_NORMAL, TILE_G_ALPHA };
	int feats[F_COUNT], nf = 0, rc = -1, nt = par_threads(threads);
	int has[3] = { 0, 0, 0 };
	for (int g = 0; g < 3; g++) {
		ac[g] = (struct acorr){ J.pw, J.ph, J.aw, J.ah, NULL };
		st[g] = 0;
	}
	for (int fi = 0; fi < F_COUNT; fi++)
		if (feat_present(m, fi)) {
			feats[nf++] = fi;
			for (int g = 0; g < 3; g++)
				has[g] |= feat_group[fi] == groups[g];
		}
	size_t np = (size_t)J.pw * J.ph;
	J.z = sw_mul_overflows(np, 2, sizeof(float)) ? NULL : par_alloc_big(np * 2 * sizeof(float));
	J.sums = sw_try_malloc_array((size_t)J.ah * 2, sizeof(double));
	J.acc = sw_try_malloc_array((size_t)J.aw * 3, nt * sizeof(double));
	J.redbuf = sw_mul_overflows((size_t)J.aw * J.ah, (size_t)nf, sizeof(float))
			   ? NULL
			   : par_alloc_big((size_t)J.aw * J.ah * (size_t)nf * sizeof(float));
	J.rsumbuf = sw_try_malloc_array((size_t)J.ah * (size_t)(nf ? nf : 1), sizeof(double));
	for (int i = 0; i < nf && J.redbuf && J.rsumbuf; i++) {
		J.red[feats[i]] = J.redbuf + (size_t)i * J.aw * J.ah;
		J.rsum[feats[i]] = J.rsumbuf + (size_t)i * J.ah;
	}
	J.y0 = sw_try_malloc_array((size_t)J.ah, sizeof(int));
	J.y1 = sw_try_malloc_array((size_t)J.ah, sizeof(int));
	int bad = !J.z || !J.sums || !J.acc || (nf && !J.redbuf) || !J.rsumbuf || !J.y0 || !J.y1 || area_axis_init(&J.ax, win[2], J.aw) ||
		  area_axis_init(&J.ay, win[3], J.ah);
	for (int g = 0; g < 3 && !bad; g++)
		if (has[g]) {
			/* huge pages: calloc's fresh 4 KB pages took about 4 ms a MB to fault in */
			J.pow[g] = sw_mul_overflows(np, 1, sizeof(float)) ? NULL : par_alloc_big(np * sizeof(float));
			bad |= !J.pow[g];
			if (J.pow[g])
				memset(J.pow[g], 0, np * sizeof(float));
		}
	if (bad) {
		sw_err_set(err, "tile: out of memory for the %dx%d autocorrelation", J.pw, J.ph);
		goto out;
	}
	J.halve = win[2] == 2 * J.aw;
	for (int x = 0; x < win[2] && J.halve; x++)
		J.halve = J.ax.c[2 * x] == x / 2 && J.ax.c[2 * x + 1] < 0 && J.ax.a[2 * x] == 0.5f;
	for (int cy = 0; cy < J.ah; cy++) {
		J.y0[cy] = win[3];
		J.y1[cy] = 0;
	}
	for (int y = 0; y < win[3]; y++)
		for (int e = 0; e < 2; e++) {
			int cy = J.ay.c[2 * y + e];
			if (cy < 0)
				continue;
			J.y0[cy] = y < J.y0[cy] ? y : J.y0[cy];
			J.y1[cy] = y + 1 > J.y1[cy] ? y + 1 : J.y1[cy];
		}
	par_for(nt, J.ah, &J, ac_reduce_row);
	for (int i = 0; i < nf; i += 2) {
		/* the padding rows: zero, and left out of the transform's row pass */
		memset(J.z + (size_t)J.ah * J.pw * 2, 0, (np - (size_t)J.ah * J.pw) * 2 * sizeof(float));
		J.feat[0] = feats[i];
		J.feat[1] = i + 1 < nf ? feats[i + 1] : -1;
		for (int k = 0; k < 2; k++)
			for (int g = 0; g < 3; g++)
				if (J.feat[k] >= 0 && feat_group[J.feat[k]] == groups[g])
					J.g[k] = g;
		par_for(nt, J.ah, &J, ac_fill_row);
		for (int part = 0; part < 2; part++) {
			double s = 0;
			for (int cy = 0; cy < J.ah; cy++)
				s += J.sums[2 * cy + part];
			J.mean[part] = s / ((double)J.aw * J.ah);
		}
		par_for(nt, J.ah, &J, ac_center_row);
		if (fft_2d_part(J.z, J.pw, J.ph, J.ah, 0, nt, err))
			goto out;
		par_for(nt, J.ph / 2 + 1, &J, ac_power_row);
	}
	int gl[3], ng = 0;
	double r0[3] = { 0, 0, 0 }; /* R(0) / area per group */
	for (int g = 0; g < 3; g++)
		if (has[g])
			gl[ng++] = g;
	for (int i = 0; i < ng; i += 2) {
		J.g[0] = gl[i];
		J.g[1] = i + 1 < ng ? gl[i + 1] : -1;
		par_for(nt, J.ph, &J, ac_pack_row);
		if (fft_2d(J.z, J.pw, J.ph, 1, nt, err))
			goto out;
		const float sc = (float)(1.0 / ((double)J.pw * J.ph));
		r0[J.g[0]] = (double)(J.z[0] * sc) / ((double)J.aw * J.ah);
		if (J.g[1] >= 0)
			r0[J.g[1]] = (double)(J.z[1] * sc) / ((double)J.aw * J.ah);
		par_for(nt, J.ph, &J, ac_unpack_row);
	}
	for (int g = 0; g < 3; g++) {
		float *r = J.pow[g];
		if (!r || !(r0[g] > 1e-12))
			continue;
		ac[g].r = r;
		J.pow[g] = NULL;
		st[g] = 1;
	}
	rc = 0;
out:
	free(J.z);
	free(J.sums);
	free(J.acc);
	free(J.redbuf);
	free(J.rsumbuf);
	free(J.y0);
	free(J.y1);
	area_axis_free(&J.ax);
	area_axis_free(&J.ay);
	for (int g = 0; g < 3; g++)
		free(J.pow[g]);
	return rc;
}

/* Joint autocorrelation of the groups that repeat: the minimum (a shift is a repeat only when
 * every group matches), and their mean (smooth, for sub-pixel peaks). */
struct joint {
	struct acorr g[3];
	int used[3];
	int n;
};

static float joint_min(const struct joint *j, int sx, int sy)
{
	float v = FLT_MAX;
	for (int i = 0; i < 3; i++)
		if (j->used[i]) {
			float a = ac_at(&j->g[i], sx, sy);
			v = a < v ? a : v;
		}
	return v;
}

static float joint_mean(const struct joint *j, int sx, int sy)
{
	float v = 0;
	for (int i = 0; i < 3; i++)
		if (j->used[i])
			v += ac_at(&j->g[i], sx, sy);
	return j->n ? v / (float)j->n : 0.0f;
}

typedef float (*ac_fn)(const struct joint *, int, int);

static int is_local_max(const struct joint *j, ac_fn fn, int sx, int sy, float v)
{
	for (int dy = -1; dy <= 1; dy++)
		for (int dx = -1; dx <= 1; dx++) {
			if (!dx && !dy)
				continue;
			float u = fn(j, sx + dx, sy + dy);
			/* strict on one side so that a flat pair yields one maximum */
			if (u > v || (u == v && (dy < 0 || (dy == 0 && dx < 0))))
				return 0;
		}
	return 1;
}

/* Largest local maximum of one group away from the origin, within the half window. */
static float group_peak(const struct acorr *ac)
{
	float best = -1;
	int hw = ac->aw / 2, hh = ac->ah / 2;
	for (int sy = 0; sy <= hh; sy++)
		for (int sx = -hw; sx <= hw; sx++) {
			if (sy == 0 && sx <= 0)
				continue;
			if (sx * sx + sy * sy < 4)
				continue;
			float v = ac_at(ac, sx, sy);
			if (v <= best)
				continue;
			int ok = 1;
			for (int dy = -1; dy <= 1 && ok; dy++)
				for (int dx = -1; dx <= 1 && ok; dx++)
					if ((dx || dy) && ac_at(ac, sx + dx, sy + dy) > v)
						ok = 0;
			if (ok)
				best = v;
		}
	return best;
}

/* Parabola through three samples: the offset of its vertex from the middle one, in [-0.5, 0.5]. */
static double parabola(double l, double c, double r)
{
	double d = l - 2 * c + r;
	if (!(d < 0))
		return 0;
	double o = 0.5 * (l - r) / d;
	return o < -0.5 ? -0.5 : o > 0.5 ? 0.5 : o;
}

/* Sub-pixel peak from the 3x3 samples v[dy+1][dx+1] around a maximum: the vertex of the
 * quadratic through them (cross term included: peaks of a weave at an angle are elongated
 * along a diagonal, where separate parabolas in x and y are biased). */
static void peak2d(const double v[3][3], double off[2])
{
	double bx = 0.5 * (v[1][2] - v[1][0]), by = 0.5 * (v[2][1] - v[0][1]);
	double axx = v[1][2] + v[1][0] - 2 * v[1][1], ayy = v[2][1] + v[0][1] - 2 * v[1][1];
	double axy = 0.25 * (v[2][2] - v[2][0] - v[0][2] + v[0][0]);
	double det = axx * ayy - axy * axy;
	if (axx < 0 && ayy < 0 && det > 1e-12) {
		off[0] = -(ayy * bx - axy * by) / det;
		off[1] = -(axx * by - axy * bx) / det;
		if (fabs(off[0]) <= 1 && fabs(off[1]) <= 1)
			return;
	}
	off[0] = parabola(v[1][0], v[1][1], v[1][2]);
	off[1] = parabola(v[0][1], v[1][1], v[2][1]);
}

/* Climbs the smooth joint correlation from (sx, sy) to a local maximum within rad pixels;
 * returns its value and the sub-pixel position. */
static float climb(const struct joint *j, int sx, int sy, int rad, double pos[2])
{
	int x = sx, y = sy;
	float v = joint_mean(j, x, y);
	for (int it = 0; it < 4 * rad + 4; it++) {
		int bx = x, by = y;
		float bv = v;
		for (int dy = -1; dy <= 1; dy++)
			for (int dx = -1; dx <= 1; dx++) {
				if (abs(x + dx - sx) > rad || abs(y + dy - sy) > rad)
					continue;
				float u = joint_mean(j, x + dx, y + dy);
				if (u > bv) {
					bv = u;
					bx = x + dx;
					by = y + dy;
				}
			}
		if (bx == x && by == y)
			break;
		x = bx;
		y = by;
		v = bv;
	}
	double nb[3][3], off[2];
	for (int dy = -1; dy <= 1; dy++)
		for (int dx = -1; dx <= 1; dx++)
			nb[dy + 1][dx + 1] = joint_mean(j, x + dx, y + dy);
	peak2d(nb, off);
	pos[0] = x + off[0];
	pos[1] = y + off[1];
	return v;
}

static double len2(const double v[2])
{
	return sqrt(v[0] * v[0] + v[1] * v[1]);
}

static double cross2(const double a[2], const double b[2])
{
	return a[0] * b[1] - a[1] * b[0];
}

/* Lagrange-Gauss reduction of a 2-D basis. */
static void reduce_basis(double a[2], double b[2])
{
	for (int it = 0; it < 64; it++) {
		if (len2(b) < len2(a)) {
			double t[2] = { a[0], a[1] };
			a[0] = b[0];
			a[1] = b[1];
			b[0] = t[0];
			b[1] = t[1];
		}
		double aa = a[0] * a[0] + a[1] * a[1];
		if (aa <= 0)
			return;
		double mu = round((a[0] * b[0] + a[1] * b[1]) / aa);
		if (mu == 0)
			break;
		b[0] -= mu * a[0];
		b[1] -= mu * a[1];
	}
	/* a canonical orientation: a points right (or down), b makes a right-handed pair in
	 * image coordinates with a positive y part when it can */
	if (a[0] < 0 || (a[0] == 0 && a[1] < 0)) {
		a[0] = -a[0];
		a[1] = -a[1];
	}
	if (b[1] < 0 || (b[1] == 0 && b[0] < 0)) {
		b[0] = -b[0];
		b[1] = -b[1];
	}
}

struct cand {
	int sx, sy;
	float v;
};

int tile_find_lattice(const struct material *m, const struct tile_opts *o, struct tile_lattice *lat,
		      struct sw_err *err)
{
	memset(lat, 0, sizeof *lat);
	int reg[4];
	valid_region(m, o->threads, reg);
	int side = o->analysis_px > 0 ? o->analysis_px : 1024;
	/* A window up to twice the analysis side, halved when that large. */
	int ww = reg[2] < 2 * side ? reg[2] : 2 * side, wh = reg[3] < 2 * side ? reg[3] : 2 * side;
	int f = (ww > side || wh > side) ? 2 : 1;
	int win[4] = { reg[0] + (reg[2] - ww) / 2, reg[1] + (reg[3] - wh) / 2, ww, wh };
	if (ww / f < 16 || wh / f < 16)
		return 0;

	struct joint j;
	memset(&j, 0, sizeof j);
	int groups[3] = { TILE_G_ALBEDO, TILE_G_NORMAL, TILE_G_ALPHA };
	int rc = -1;
	struct cand *cands = NULL;
	int st[3];
	if (window_acorr(m, win, f, o->threads, j.g, st, err))
		goto out;
	for (int g = 0; g < 3; g++) {
		if (!st[g])
			continue;
		float pk = group_peak(&j.g[g]);
		LOG_D("tile: group %d autocorrelation peak %.3f", groups[g], pk);
		/* A group that does not repeat (noise, a plain colour) has no say. */
		if (pk >= 0.25f) {
			j.used[g] = 1;
			j.n++;
			lat->groups |= groups[g];
		}
	}
	if (!j.n) {
		rc = 0;
		goto out;
	}

	/* Candidate lattice points: local maxima of the joint correlation in the half plane. */
	int hw = j.g[0].aw / 2 - 2, hh = j.g[0].ah / 2 - 2;
	for (int g = 0; g < 3; g++)
		if (j.used[g]) {
			hw = j.g[g].aw / 2 - 2;
			hh = j.g[g].ah / 2 - 2;
		}
	size_t ncand = 0, capc = 256;
	cands = sw_xmalloc(capc * sizeof *cands);
	float vmax = -1;
	for (int sy = 0; sy <= hh; sy++)
		for (int sx = -hw; sx <= hw; sx++) {
			if ((sy == 0 && sx <= 0) || sx * sx + sy * sy < 4)
				continue;
			float v = joint_min(&j, sx, sy);
			if (v < 0.2f || !is_local_max(&j, joint_min, sx, sy, v))
				continue;
			if (ncand == capc) {
				capc *= 2;
				cands = sw_xrealloc_array(cands, capc, sizeof *cands);
			}
			cands[ncand++] = (struct cand){ sx, sy, v };
			vmax = v > vmax ? v : vmax;
		}
	if (ncand == 0) {
		rc = 0;
		goto out;
	}
	/* The repeat: the shortest strong peak, then the shortest strong one not along it. */
	float thr = 0.8f * vmax;
	int ia = -1, ib = -1;
	for (size_t i = 0; i < ncand; i++) {
		if (cands[i].v < thr)
			continue;
		double l = hypot(cands[i].sx, cands[i].sy);
		if (ia < 0 || l < hypot(cands[ia].sx, cands[ia].sy))
			ia = (int)i;
	}
	for (size_t i = 0; i < ncand; i++) {
		if (cands[i].v < thr || (int)i == ia)
			continue;
		double c = fabs((double)cands[ia].sx * cands[i].sy - (double)cands[ia].sy * cands[i].sx);
		double l = hypot(cands[i].sx, cands[i].sy);
		if (c < 0.25 * l * hypot(cands[ia].sx, cands[ia].sy))
			continue;
		if (ib < 0 || l < hypot(cands[ib].sx, cands[ib].sy))
			ib = (int)i;
	}
	if (ib < 0) {
		/* Stripes repeat along one direction only: no lattice for a tile. */
		rc = 0;
		goto out;
	}
	double a[2] = { cands[ia].sx, cands[ia].sy }, b[2] = { cands[ib].sx, cands[ib].sy };
	reduce_basis(a, b);

	/* Sub-pixel: fit the basis to the lattice points whose peaks are clear in the window,
	 * near ones first, each ring predicted from the fit of the rings inside it. */
	double pa[2], pb[2];
	float va = climb(&j, (int)lround(a[0]), (int)lround(a[1]), 1, pa);
	float vb = climb(&j, (int)lround(b[0]), (int)lround(b[1]), 1, pb);
	float vref = va < vb ? va : vb;
	double det0 = fabs(cross2(a, b));
	memcpy(a, pa, sizeof a);
	memcpy(b, pb, sizeof b);
	int fitted = 0;
	double reach = hypot(hw, hh);
	for (double lim = 2.5 * len2(b);; lim *= 1.6) {
		double sii = 0, sij = 0, sjj = 0, sip[2] = { 0, 0 }, sjp[2] = { 0, 0 };
		int kmax = (int)ceil(lim * len2(b) / det0) + 1, n = 0;
		for (int bj = -kmax; bj <= kmax; bj++)
			for (int ai = -kmax; ai <= kmax; ai++) {
				double v[2] = { ai * a[0] + bj * b[0], ai * a[1] + bj * b[1] };
				if (v[1] < 0 || (v[1] == 0 && v[0] <= 0) || len2(v) > lim)
					continue;
				if (fabs(v[0]) > hw - 1 || v[1] > hh - 1)
					continue;
				double pos[2];
				float pv = climb(&j, (int)lround(v[0]), (int)lround(v[1]), 1, pos);
				if (hypot(pos[0] - v[0], pos[1] - v[1]) > 1.0 || pv < 0.5f * vref ||
				    joint_min(&j, (int)lround(pos[0]), (int)lround(pos[1])) < 0.5f * thr)
					continue;
				double w = pv;
				sii += w * ai * ai;
				sij += w * ai * bj;
				sjj += w * bj * bj;
				for (int k = 0; k < 2; k++) {
					sip[k] += w * ai * pos[k];
					sjp[k] += w * bj * pos[k];
				}
				n++;
			}
		double det = sii * sjj - sij * sij;
		if (n >= 2 && det > 1e-9) {
			double na[2], nb[2];
			for (int k = 0; k < 2; k++) {
				na[k] = (sjj * sip[k] - sij * sjp[k]) / det;
				nb[k] = (sii * sjp[k] - sij * sip[k]) / det;
			}
			/* keep the fit only when it is the same lattice, moved less than a pixel */
			if (fabs(fabs(cross2(na, nb)) - det0) < 0.1 * det0 && hypot(na[0] - a[0], na[1] - a[1]) < 1.0 &&
			    hypot(nb[0] - b[0], nb[1] - b[1]) < 1.0) {
				memcpy(a, na, sizeof a);
				memcpy(b, nb, sizeof b);
				fitted = n;
			}
		}
		if (lim >= reach)
			break;
	}
	for (int c = 0; c < 2; c++) {
		lat->a[c] = a[c] * f;
		lat->b[c] = b[c] * f;
	}
	lat->found = 1;
	lat->peak = vref;
	lat->peaks_fitted = fitted;
	rc = 0;
out:
	free(cands);
	for (int g = 0; g < 3; g++)
		free(j.g[g].r);
	if (rc == 0 && !lat->found)
		lat->groups = 0;
	return rc;
}

/* Normalised cross-correlation of the template rectangle t (x, y, w, h) against the maps
 * shifted by about v0, within +-r pixels: the best shift to sub-pixel in v, its score. The
 * channels are weighted so each group counts once. */
static int match_shift(const struct material *m, int groups, const int t[4], const double v0[2], int r,
		       double v[2], double *score, struct sw_err *err)
{
	int n = 2 * r + 1;
	double *acc = sw_xcalloc((size_t)n * n, sizeof *acc);
	double wsum = 0;
	int gcount[8] = { 0 };
	for (int fi = 0; fi < F_COUNT; fi++)
		if ((groups & feat_group[fi]) && feat_present(m, fi))
			gcount[feat_group[fi]]++;
	int ix = (int)lround(v0[0]), iy = (int)lround(v0[1]);
	for (int fi = 0; fi < F_COUNT; fi++) {
		if (!(groups & feat_group[fi]) || !feat_present(m, fi))
			continue;
		struct img tp, sr, res;
		if (feat_rect(m, fi, t[0], t[1], t[2], t[3], &tp, err)) {
			free(acc);
			return -1;
		}
		/* a flat channel has no correlation to give */
		double s1 = 0, s2 = 0;
		const float *td = tp.data;
		for (size_t i = 0; i < (size_t)t[2] * t[3]; i++) {
			s1 += td[i];
			s2 += (double)td[i] * td[i];
		}
		double var = s2 / ((double)t[2] * t[3]) - (s1 / ((double)t[2] * t[3])) * (s1 / ((double)t[2] * t[3]));
		if (!(var > 1e-10)) {
			img_free(&tp);
			continue;
		}
		if (feat_rect(m, fi, t[0] + ix - r, t[1] + iy - r, t[2] + 2 * r, t[3] + 2 * r, &sr, err)) {
			img_free(&tp);
			free(acc);
			return -1;
		}
		int rc = cvw_match_template(&sr, &tp, &res, err);
		img_free(&tp);
		img_free(&sr);
		if (rc) {
			free(acc);
			return -1;
		}
		double w = 1.0 / gcount[feat_group[fi]];
		const float *rd = res.data;
		for (int i = 0; i < n * n; i++)
			acc[i] += w * (isfinite(rd[i]) ? rd[i] : 0.0);
		wsum += w;
		img_free(&res);
	}
	if (wsum <= 0) {
		free(acc);
		v[0] = v0[0];
		v[1] = v0[1];
		*score = 0;
		return 0;
	}
	int bi = 0;
	for (int i = 1; i < n * n; i++)
		if (acc[i] > acc[bi])
			bi = i;
	int bx = bi % n, by = bi / n;
	double ox = 0, oy = 0;
	if (bx > 0 && bx < n - 1 && by > 0 && by < n - 1) {
		double nb[3][3], off[2];
		for (int dy = -1; dy <= 1; dy++)
			for (int dx = -1; dx <= 1; dx++)
				nb[dy + 1][dx + 1] = acc[(by + dy) * n + bx + dx];
		peak2d(nb, off);
		ox = off[0];
		oy = off[1];
	}
	v[0] = ix + bx - r + ox;
	v[1] = iy + by - r + oy;
	*score = acc[bi] / wsum;
	free(acc);
	return 0;
}

/* The lattice vector closest to the axis (axis 0: x, 1: y) in direction, no longer than lmax:
 * the shortest one within max_skew of it and at least min_len long, else the least skewed;
 * never one 45 degrees or more off the axis (that edge would run along the other axis). With
 * other (the edge picked already), only vectors that span a cell of the lattice with it: the
 * two edges of a tile must not be parallel. Returns -1 when there is none. */
static int pick_vector(const struct tile_lattice *lat, int axis, double lmax, double min_len, double max_skew,
		       const double *other, double out[2])
{
	double la = len2(lat->a), lb = len2(lat->b);
	double lmin = la < lb ? la : lb;
	if (lmin <= 0)
		return -1;
	/* |i| and |j| are bounded by lmax over the lattice's smallest height */
	double area = fabs(cross2(lat->a, lat->b));
	int k = (int)ceil(lmax * (la > lb ? la : lb) / area) + 1;
	if (k > 4096)
		k = 4096;
	double best_good = DBL_MAX, best_skew = DBL_MAX, best_skew_len = DBL_MAX;
	int have_good = 0, have_any = 0;
	double good[2] = { 0, 0 }, any[2] = { 0, 0 };
	double tol = tan(max_skew * M_PI / 180.0);
	for (int j = -k; j <= k; j++)
		for (int i = -k; i <= k; i++) {
			double v[2] = { i * lat->a[0] + j * lat->b[0], i * lat->a[1] + j * lat->b[1] };
			double along = v[axis], across = fabs(v[1 - axis]);
			if (along <= 0)
				continue;
			double l = len2(v);
			if (l > lmax)
				continue;
			double skew = across / along;
			if (skew >= 1.0)
				continue;
			if (other && fabs(cross2(other, v)) < 0.5 * area)
				continue;
			if (skew <= tol && l >= min_len && l < best_good) {
				best_good = l;
				good[0] = v[0];
				good[1] = v[1];
				have_good = 1;
			}
			if (skew < best_skew - 1e-9 || (fabs(skew - best_skew) <= 1e-9 && l < best_skew_len)) {
				best_skew = skew;
				best_skew_len = l;
				any[0] = v[0];
				any[1] = v[1];
				have_any = 1;
			}
		}
	if (have_good) {
		out[0] = good[0];
		out[1] = good[1];
		return 0;
	}
	if (have_any) {
		out[0] = any[0];
		out[1] = any[1];
		return 0;
	}
	return -1;
}

/* Difference between two pixels of one map group (Euclidean over its channels), clamped. */
static double group_diff(const struct material *m, int g, int x0, int y0, int x1, int y1)
{
	const struct img *im = g == TILE_G_ALBEDO ? &m->albedo : g == TILE_G_NORMAL ? &m->normal
			     : g == TILE_G_ALPHA ? &m->alpha : &m->height;
	if (!im->data)
		return 0;
	x0 = x0 < 0 ? 0 : x0 >= im->w ? im->w - 1 : x0;
	x1 = x1 < 0 ? 0 : x1 >= im->w ? im->w - 1 : x1;
	y0 = y0 < 0 ? 0 : y0 >= im->h ? im->h - 1 : y0;
	y1 = y1 < 0 ? 0 : y1 >= im->h ? im->h - 1 : y1;
	return pix_diff(img_f32(im, x0, y0), img_f32(im, x1, y1), im->c);
}

/* Where to cut: the borders of a periodic tile may lie anywhere along the repeat; put them
 * where the pattern itself changes least across them (between threads rather than across a
 * thread's crest or a stripe's edge), so that what remains of a mismatch is least visible.
 * axis 0 moves the left border along x (the line along B); axis 1 the top border along y. */
static int best_cut(const struct material *m, int groups, int ox, int oy, const double line[2], int period,
		    int axis, int lo, int hi)
{
	int len = (int)lround(len2(line));
	if (len < 1 || period < 2 || lo > hi)
		return 0;
	double *cost = sw_xcalloc((size_t)period, sizeof *cost);
	/* the height (when integrated already) has a say too: its seam shows in displacement */
	int gs[4] = { TILE_G_ALBEDO, TILE_G_NORMAL, TILE_G_ALPHA, TILE_G_HEIGHT };
	for (int gi = 0; gi < 4; gi++) {
		if (gs[gi] == TILE_G_HEIGHT ? !m->height.data : !(groups & gs[gi]))
			continue;
		double *cg = sw_xcalloc((size_t)period, sizeof *cg), mean = 0;
		for (int k = 0; k < period; k++) {
			int d = k - period / 2;
			for (int t = 0; t < len; t++) {
				int x = ox + (int)lround(t * line[0] / len) + (axis == 0 ? d : 0);
				int y = oy + (int)lround(t * line[1] / len) + (axis == 1 ? d : 0);
				cg[k] += group_diff(m, gs[gi], x, y, x - (axis == 0), y - (axis == 1));
			}
			mean += cg[k];
		}
		mean /= period;
		for (int k = 0; k < period && mean > 0; k++)
			cost[k] += cg[k] / mean;
		free(cg);
	}
	/* only cuts that keep the parallelogram on the map: [lo, hi] (holds 0) */
	int best = period / 2;
	for (int k = 0; k < period; k++)
		if (k - period / 2 >= lo && k - period / 2 <= hi && cost[k] < cost[best])
			best = k;
	free(cost);
	return best - period / 2;
}

int tile_make_plan(const struct material *m, const struct tile_opts *o, struct tile_plan *p,
		   struct sw_err *err)
{
	memset(p, 0, sizeof *p);
	if (!m->normal.data && !m->albedo.data)
		return sw_err_set(err, "tile: no maps");
	int reg[4];
	valid_region(m, o->threads, reg);
	if (tile_find_lattice(m, o, &p->lattice, err))
		return -1;
	int f = (reg[2] > o->analysis_px || reg[3] > o->analysis_px) ? 2 : 1;
	int rr = 2 + f; /* search radius around a lattice vector */
	/* strip half-thickness and search radius, so the parallelogram and its strips fit */
	int s = 12;
	double A0[2], B0[2];
	int groups = p->lattice.found ? p->lattice.groups : (TILE_G_ALBEDO | TILE_G_NORMAL | TILE_G_ALPHA);
	int user = o->size_px > 0;
	int size = o->size_px;
	if (!user && !p->lattice.found) {
		size = (reg[2] < reg[3] ? reg[2] : reg[3]) / 3;
		p->method = "fallback";
	}
	if (user || !p->lattice.found) {
		int lim = (reg[2] < reg[3] ? reg[2] : reg[3]) - 2 * (s + 8);
		if (size > lim * 3 / 4)
			size = lim * 3 / 4;
		if (size < 4)
			return sw_err_set(err, "tile: the maps (%dx%d) are too small for a tile", reg[2], reg[3]);
		rr = size / 16 > 2 ? size / 16 : 2;
		A0[0] = size;
		A0[1] = 0;
		B0[0] = 0;
		B0[1] = size;
		if (user)
			p->method = "size";
	} else {
		/* Each edge at most half the region, so the region holds two repeats along it; when
		 * the lattice has no such vector, as long as the tile and its border strips fit. */
		double fit_x = reg[2] - 2.0 * (s + rr + 2), fit_y = reg[3] - 2.0 * (s + rr + 2);
		if (pick_vector(&p->lattice, 0, 0.5 * fit_x, o->min_px, o->max_skew_deg, NULL, A0) &&
		    pick_vector(&p->lattice, 0, fit_x, o->min_px, o->max_skew_deg, NULL, A0))
			return sw_err_set(err, "tile: no edge of the repeat (%.1f, %.1f px) along x fits in the %dx%d maps",
					  len2(p->lattice.a), len2(p->lattice.b), reg[2], reg[3]);
		if (pick_vector(&p->lattice, 1, 0.5 * fit_y, o->min_px, o->max_skew_deg, A0, B0) &&
		    pick_vector(&p->lattice, 1, fit_y, o->min_px, o->max_skew_deg, A0, B0))
			return sw_err_set(err, "tile: no edge of the repeat (%.1f, %.1f px) along y fits in the %dx%d maps",
					  len2(p->lattice.a), len2(p->lattice.b), reg[2], reg[3]);
		p->method = "lattice";
	}
	double lA = len2(A0), lB = len2(B0);
	if (lA < 2 || lB < 2 || fabs(cross2(A0, B0)) < 1.0 || fabs(A0[0]) < 1 || fabs(B0[1]) < 1)
		return sw_err_set(err, "tile: degenerate tile edges (%.2f, %.2f) and (%.2f, %.2f)", A0[0], A0[1],
				  B0[0], B0[1]);
	int sh = (int)lround(0.25 * (lA < lB ? lA : lB));
	s = sh < 4 ? 4 : sh > 12 ? 12 : sh;
	/* origin: the parallelogram centred in the region */
	double ox = reg[0] + reg[2] * 0.5 - (A0[0] + B0[0]) * 0.5;
	double oy = reg[1] + reg[3] * 0.5 - (A0[1] + B0[1]) * 0.5;
	int oxi = (int)lround(ox), oyi = (int)lround(oy);

	/* The lower copy: a strip across the top border matched against the map shifted by B. */
	int tl = (int)lround(A0[0]);
	tl = tl > 1024 ? 1024 : tl;
	int tb[4] = { oxi + (int)lround(A0[0] * 0.5) - tl / 2, oyi - s, tl, 2 * s };
	double B[2], A[2];
	if (match_shift(m, groups, tb, B0, rr, B, &p->ncc[1], err))
		return -1;
	/* The copy beside: a strip along the left border against the map shifted by A. */
	int th = (int)lround(B[1]);
	th = th > 1024 ? 1024 : th;
	if (tl < 1 || th < 1)
		return sw_err_set(err, "tile: degenerate tile edges (%.2f, %.2f) and (%.2f, %.2f)", A0[0], A0[1],
				  B[0], B[1]);
	int ta[4] = { oxi - s, oyi + (int)lround(B0[1] * 0.5) - th / 2, 2 * s, th };
	if (match_shift(m, groups, ta, A0, rr, A, &p->ncc[0], err))
		return -1;
	memcpy(p->A, A, sizeof A);
	memcpy(p->B, B, sizeof B);
	p->w = (int)lround(len2(A));
	p->h = (int)lround(len2(B));
	if (p->w < 2 || p->h < 2 || fabs(cross2(A, B)) < 1.0)
		return sw_err_set(err, "tile: degenerate tile %dx%d, edges (%.2f, %.2f) and (%.2f, %.2f)", p->w, p->h,
				  A[0], A[1], B[0], B[1]);
	/* every corner of the parallelogram must lie on the map, wherever the cut puts it */
	double cx[4] = { 0, A[0], B[0], A[0] + B[0] }, cy[4] = { 0, A[1], B[1], A[1] + B[1] };
	double xlo = 0, xhi = 0, ylo = 0, yhi = 0;
	for (int i = 1; i < 4; i++) {
		xlo = cx[i] < xlo ? cx[i] : xlo;
		xhi = cx[i] > xhi ? cx[i] : xhi;
		ylo = cy[i] < ylo ? cy[i] : ylo;
		yhi = cy[i] > yhi ? cy[i] : yhi;
	}
	int dx = best_cut(m, groups, oxi, oyi, B, p->w, 0, (int)ceil(reg[0] - oxi - xlo),
			  (int)floor(reg[0] + reg[2] - 1 - oxi - xhi));
	int dy = best_cut(m, groups, oxi, oyi, A, p->h, 1, (int)ceil(reg[1] - oyi - ylo),
			  (int)floor(reg[1] + reg[3] - 1 - oyi - yhi));
	oxi += dx;
	oyi += dy;
	p->origin[0] = oxi;
	p->origin[1] = oyi;
	for (int i = 0; i < 4; i++) {
		double x = oxi + cx[i], y = oyi + cy[i];
		if (x < reg[0] || y < reg[1] || x > reg[0] + reg[2] - 1 || y > reg[1] + reg[3] - 1)
			return sw_err_set(err, "tile: the %dx%d tile does not fit in the %dx%d maps", p->w, p->h,
					  reg[2], reg[3]);
	}
	LOG_I("tile: %s, A (%.2f, %.2f) B (%.2f, %.2f), %dx%d px, border match %.3f %.3f", p->method, A[0],
	      A[1], B[0], B[1], p->w, p->h, p->ncc[0], p->ncc[1]);
	return 0;
}

static void clamp_img(struct img *im, float lo, float hi)
{
	float *d = im->data;
	for (size_t i = 0; i < (size_t)im->w * im->h * im->c; i++)
		d[i] = d[i] < lo ? lo : d[i] > hi ? hi : d[i];
}

/* The plan's warp into a w x h material (w, h: the tile's size, or one more to look past
 * its far borders). */
static int warp_maps(const struct material *src, const struct tile_plan *p, int interp, int w, int h,
		     struct material *dst, struct sw_err *err)
{
	memset(dst, 0, sizeof *dst);
	double M[6] = { p->A[0] / p->w, p->B[0] / p->h, p->origin[0], p->A[1] / p->w, p->B[1] / p->h, p->origin[1] };
	const struct img *in[4] = { &src->albedo, &src->normal, &src->confidence, &src->alpha };
	struct img *out[4] = { &dst->albedo, &dst->normal, &dst->confidence, &dst->alpha };
	for (int i = 0; i < 4; i++) {
		if (!in[i]->data)
			continue;
		if (cvw_warp_affine_interp(in[i], out[i], M, w, h, 0, (enum cvw_interp)interp, err)) {
			material_free(dst);
			return sw_err_prefix(err, "tile");
		}
	}
	if (dst->albedo.data)
		clamp_img(&dst->albedo, 0.0f, FLT_MAX);
	if (dst->confidence.data)
		clamp_img(&dst->confidence, 0.0f, 1.0f);
	if (dst->alpha.data)
		clamp_img(&dst->alpha, 0.0f, 1.0f);
	if (dst->normal.data) {
		/* The height field moves with the warp: its gradient in the tile's (physical)
		 * axes is J^T g, J's columns being the unit vectors along A and B. */
		double la = len2(p->A), lb = len2(p->B);
		double j00 = p->A[0] / la, j10 = p->A[1] / la, j01 = p->B[0] / lb, j11 = p->B[1] / lb;
		float *d = dst->normal.data;
		int c = dst->normal.c;
		for (size_t i = 0; i < (size_t)w * h; i++) {
			float *n = d + i * c;
			double nx = n[0], ny = n[1], nz = n[2];
			double l = sqrt(nx * nx + ny * ny + nz * nz);
			if (!(l > 1e-6)) {
				n[0] = 0;
				n[1] = 0;
				n[2] = 1;
				continue;
			}
			nx /= l;
			ny /= l;
			nz /= l;
			if (nz < 0.05)
				nz = 0.05;
			/* slopes in image axes (x right, rows down); the normal's y is up */
			double gx = -nx / nz, gr = ny / nz;
			double gu = j00 * gx + j10 * gr, gv = j01 * gx + j11 * gr;
			double mx = -gu, my = gv, mz = 1.0;
			double ml = sqrt(mx * mx + my * my + mz * mz);
			n[0] = (float)(mx / ml);
			n[1] = (float)(my / ml);
			n[2] = (float)(mz / ml);
		}
	}
	dst->mm_per_px = src->mm_per_px > 0 ? src->mm_per_px * len2(p->A) / p->w : 0;
	return 0;
}

int tile_apply(const struct material *src, const struct tile_plan *p, int interp, struct material *dst,
	       struct sw_err *err)
{
	return warp_maps(src, p, interp, p->w, p->h, dst, err);
}

/* 1 + (border difference - the source's difference across the same lines) / the mean
 * neighbour difference inside: 1.0 when the tile repeats exactly, whatever the pattern does
 * at the cut, and well-conditioned when the cut lies where the pattern is quiet. */
static double match_ratio(const struct img *e, int w, int h)
{
	double num = 0, den = 0, in = 0;
	size_t nin = 0;
	for (int v = 0; v < h; v++) {
		num += pix_diff(img_f32(e, w - 1, v), img_f32(e, 0, v), e->c);
		den += pix_diff(img_f32(e, w - 1, v), img_f32(e, w, v), e->c);
	}
	for (int u = 0; u < w; u++) {
		num += pix_diff(img_f32(e, u, h - 1), img_f32(e, u, 0), e->c);
		den += pix_diff(img_f32(e, u, h - 1), img_f32(e, u, h), e->c);
	}
	for (int v = 0; v < h; v++)
		for (int u = 0; u < w; u++) {
			if (u + 1 < w) {
				in += pix_diff(img_f32(e, u + 1, v), img_f32(e, u, v), e->c);
				nin++;
			}
			if (v + 1 < h) {
				in += pix_diff(img_f32(e, u, v + 1), img_f32(e, u, v), e->c);
				nin++;
			}
		}
	in = nin ? in / (double)nin : 0;
	return in > 0 ? 1.0 + (num - den) / (double)(w + h) / in : 1.0;
}

int tile_seam_match(const struct material *src, const struct tile_plan *p, int interp, double *albedo,
		    double *normal, struct sw_err *err)
{
	struct material e;
	if (warp_maps(src, p, interp, p->w + 1, p->h + 1, &e, err))
		return -1;
	*albedo = e.albedo.data ? match_ratio(&e.albedo, p->w, p->h) : 1.0;
	*normal = e.normal.data ? match_ratio(&e.normal, p->w, p->h) : 1.0;
	material_free(&e);
	return 0;
}

double tile_seam(const struct img *im, double *sx, double *sy)
{
	int w = im->w, h = im->h, c = im->c;
	double bx = 0, by = 0, ix = 0, iy = 0;
	for (int y = 0; y < h; y++) {
		bx += pix_diff(img_f32(im, w - 1, y), img_f32(im, 0, y), c);
		for (int x = 0; x + 1 < w; x++)
			ix += pix_diff(img_f32(im, x + 1, y), img_f32(im, x, y), c);
	}
	for (int x = 0; x < w; x++) {
		by += pix_diff(img_f32(im, x, h - 1), img_f32(im, x, 0), c);
		for (int y = 0; y + 1 < h; y++)
			iy += pix_diff(img_f32(im, x, y + 1), img_f32(im, x, y), c);
	}
	double mix = w > 1 ? ix / ((double)(w - 1) * h) : 0, miy = h > 1 ? iy / ((double)w * (h - 1)) : 0;
	if (sx)
		*sx = mix > 0 ? (bx / h) / mix : 1.0;
	if (sy)
		*sy = miy > 0 ? (by / w) / miy : 1.0;
	double inside = (ix + iy) / ((double)(w - 1) * h + (double)w * (h - 1));
	double border = (bx + by) / ((double)h + w);
	return inside > 0 ? border / inside : 1.0;
}

/* Sums of the neighbour differences over row blocks of a rectangle (with a mask: the pairs
 * inside it), per block, so that the blocks can run on every core. The differences are taken
 * eight pixels at a time in single precision and summed in double every 64 pixels: for 1 and
 * 3 channels straight from the interleaved rows (3: split into channels in registers), for
 * others from each row split into channel planes once. */
struct detail_job {
	const struct img *im, *mask;
	int x0, y0, w, h, w8;
	float *planes; /* per worker (2 or 4 channels): two rows of c planes of w8, and two mask rows */
	double *s;
	size_t *n;
};
#define DETAIL_ROWS 32

/* Row y of the rectangle into c planes of w8 floats (and its mask row, 1 or 0). */
static void detail_split(const struct detail_job *J, int y, float *pl, float *mk)
{
	const int c = J->im->c, w = J->w;
	const float *src = (const float *)J->im->data + ((size_t)y * J->im->w + J->x0) * c;
	for (int k = 0; k < c; k++)
		for (int x = 0; x < w; x++)
			pl[(size_t)k * J->w8 + x] = src[(size_t)x * c + k];
	for (int k = 0; k < c; k++)
		for (int x = w; x < J->w8; x++)
			pl[(size_t)k * J->w8 + x] = 0;
	const float *m = J->mask ? (const float *)J->mask->data + (size_t)y * J->im->w + J->x0 : NULL;
	if (m)
		for (int x = 0; x < w; x++)
			mk[x] = m[x] > 0.5f ? 1.0f : 0.0f;
	else
		for (int x = 0; x < w; x++)
			mk[x] = 1.0f;
	for (int x = w; x < J->w8; x++)
		mk[x] = 0;
}

/* sqrt(v) = v / sqrt(v): the bit estimate of 1/sqrt and two Newton steps, with the lanes of
 * ok summed into acc and counted in cnt */
#define DETAIL_ADD(r2, d2, okr, okd, acc, cnt)                                                     \
	do {                                                                                       \
		v8f yr_ = (v8f)(0x5f3759dfu - ((v8u)(r2) >> 1)), yd_ = (v8f)(0x5f3759dfu - ((v8u)(d2) >> 1)); \
		yr_ = yr_ * (1.5f - 0.5f * (r2) * yr_ * yr_);                                      \
		yd_ = yd_ * (1.5f - 0.5f * (d2) * yd_ * yd_);                                      \
		yr_ = yr_ * (1.5f - 0.5f * (r2) * yr_ * yr_);                                      \
		yd_ = yd_ * (1.5f - 0.5f * (d2) * yd_ * yd_);                                      \
		v8f sr_ = (r2) * yr_, sd_ = (d2) * yd_;                                            \
		acc += (v8f)((v8i)sr_ & (okr)) + (v8f)((v8i)sd_ & (okd));                          \
		cnt -= (okr) + (okd);                                                              \
	} while (0)

/* The pairs (x, x + 1) of row p and (x, x) of rows p, q (q NULL: none) in planes. */
PAR_CLONES
static void detail_row(int w, int w8, int c, const float *restrict p, const float *restrict mp, const float *restrict q,
		       const float *restrict mq, double *s, size_t *n)
{
	double ss = 0;
	long nn = 0;
	for (int x0 = 0; x0 < w; x0 += 64) {
		v8f acc = { 0 };
		v8i cnt = { 0 };
		for (int x = x0; x < x0 + 64 && x < w; x += 8) {
			v8f r2 = { 0 }, d2 = { 0 };
			for (int k = 0; k < c; k++) {
				const float *pk = p + (size_t)k * w8 + x;
				v8f v = V8_LD(pk), dr = V8_LD(pk + 1) - v;
				r2 += dr * dr;
				if (q) {
					v8f dd = V8_LD(q + (size_t)k * w8 + x) - v;
					d2 += dd * dd;
				}
			}
			/* lanes: both pixels inside (the masks are 1 or 0; past w they are 0) */
			v8i okr = (V8_LD(mp + x) > 0.5f) & (V8_LD(mp + x + 1) > 0.5f);
			v8i okd = q ? (V8_LD(mp + x) > 0.5f) & (V8_LD(mq + x) > 0.5f) : (v8i){ 0 };
			DETAIL_ADD(r2, d2, okr, okd, acc, cnt);
		}
		double t = 0;
		for (int l = 0; l < 8; l++) {
			t += acc[l];
			nn += cnt[l];
		}
		ss += t;
	}
	*s += ss;
	*n += (size_t)nn;
}

/* The same for 1 or 3 interleaved channels (c) straight from the rows: p, q at the
 * rectangle's first pixel (q NULL: no row below), mp, mq their mask rows (NULL: none);
 * avail pixels of p (and mp) may be read from there. Eight pixels read up to the ninth; the
 * last ones go through copies padded with zeros. */
PAR_CLONES
static void detail_row_il(int w, int avail, int c, const float *restrict p, const float *restrict mp,
			  const float *restrict q, const float *restrict mq, double *s, size_t *n)
{
	const v8i iota = { 0, 1, 2, 3, 4, 5, 6, 7 };
	const v8f one = { 1, 1, 1, 1, 1, 1, 1, 1 };
	double ss = 0;
	long nn = 0;
	for (int x0 = 0; x0 < w; x0 += 64) {
		v8f acc = { 0 };
		v8i cnt = { 0 };
		for (int x = x0; x < x0 + 64 && x < w; x += 8) {
			const float *pp = p + (size_t)x * c, *qq = q ? q + (size_t)x * c : NULL;
			const float *mpp = mp ? mp + x : NULL, *mqq = mq ? mq + x : NULL;
			float tp[27], tq[24], tmp[9], tmq[8];
			if (x + 9 > avail) {
				/* pixels x .. x + 8 that exist, zeros after */
				int np = avail - x < 9 ? avail - x : 9;
				memset(tp, 0, sizeof tp);
				memset(tq, 0, sizeof tq);
				memset(tmp, 0, sizeof tmp);
				memset(tmq, 0, sizeof tmq);
				memcpy(tp, pp, (size_t)np * c * sizeof(float));
				if (qq)
					memcpy(tq, qq, (size_t)(np < 8 ? np : 8) * c * sizeof(float));
				if (mpp)
					memcpy(tmp, mpp, (size_t)np * sizeof(float));
				if (mqq)
					memcpy(tmq, mqq, (size_t)(np < 8 ? np : 8) * sizeof(float));
				pp = tp;
				qq = qq ? tq : NULL;
				mpp = mpp ? tmp : NULL;
				mqq = mqq ? tmq : NULL;
			}
			v8f r2, d2 = { 0 };
			if (c == 3) {
				v8f a0, a1, a2, b0, b1, b2;
				V8_LOAD3(pp, a0, a1, a2);
				V8_LOAD3(pp + 3, b0, b1, b2);
				b0 -= a0;
				b1 -= a1;
				b2 -= a2;
				r2 = b0 * b0 + b1 * b1 + b2 * b2;
				if (qq) {
					V8_LOAD3(qq, b0, b1, b2);
					b0 -= a0;
					b1 -= a1;
					b2 -= a2;
					d2 = b0 * b0 + b1 * b1 + b2 * b2;
				}
			} else {
				v8f a = V8_LD(pp), dr = V8_LD(pp + 1) - a;
				r2 = dr * dr;
				if (qq) {
					v8f dd = V8_LD(qq) - a;
					d2 = dd * dd;
				}
			}
			/* lanes: both pixels inside the rectangle and the mask */
			v8i in = iota < w - x, inr = iota < w - 1 - x;
			v8f m0 = mpp ? V8_LD(mpp) : one, m1 = mpp ? V8_LD(mpp + 1) : one;
			v8i okr = inr & (m0 > 0.5f) & (m1 > 0.5f);
			v8i okd = qq ? in & (m0 > 0.5f) & ((mqq ? V8_LD(mqq) : one) > 0.5f) : (v8i){ 0 };
			DETAIL_ADD(r2, d2, okr, okd, acc, cnt);
		}
		double t = 0;
		for (int l = 0; l < 8; l++) {
			t += acc[l];
			nn += cnt[l];
		}
		ss += t;
	}
	*s += ss;
	*n += (size_t)nn;
}

static void detail_rows(void *ctx, int b, int worker)
{
	const struct detail_job *J = ctx;
	const int c = J->im->c, yend = J->y0 + J->h;
	const int ya = J->y0 + b * DETAIL_ROWS, yb = ya + DETAIL_ROWS < yend ? ya + DETAIL_ROWS : yend;
	double s = 0;
	size_t n = 0;
	if (c == 1 || c == 3) {
		const float *d = J->im->data, *m = J->mask ? J->mask->data : NULL;
		const size_t iw = (size_t)J->im->w;
		for (int y = ya; y < yb; y++) {
			int down = y + 1 < yend;
			const size_t at = (size_t)y * iw + J->x0;
			detail_row_il(J->w, J->im->w - J->x0, c, d + at * c, m ? m + at : NULL,
				      down ? d + (at + iw) * c : NULL, down && m ? m + at + iw : NULL, &s, &n);
		}
		J->s[b] = s;
		J->n[b] = n;
		return;
	}
	const size_t row = (size_t)c * J->w8 + J->w8;
	float *buf = J->planes + (size_t)worker * 2 * row, *cur = buf, *nxt = buf + row;
	detail_split(J, ya, cur, cur + (size_t)c * J->w8);
	for (int y = ya; y < yb; y++) {
		int down = y + 1 < yend;
		if (down)
			detail_split(J, y + 1, nxt, nxt + (size_t)c * J->w8);
		detail_row(J->w, J->w8, c, cur, cur + (size_t)c * J->w8, down ? nxt : NULL,
			   down ? nxt + (size_t)c * J->w8 : NULL, &s, &n);
		float *t = cur;
		cur = nxt;
		nxt = t;
	}
	J->s[b] = s;
	J->n[b] = n;
}

static double detail(const struct img *im, const struct img *mask, int x0, int y0, int w, int h, int threads)
{
	int blocks = (h + DETAIL_ROWS - 1) / DETAIL_ROWS;
	if (blocks <= 0 || w <= 0)
		return 0;
	/* small images (a tile) are not worth a thread */
	int nt = par_threads((size_t)w * h < ((size_t)1 << 20) ? 1 : threads);
	int w8 = (w + 1 + 7) / 8 * 8 + 8;
	double *bs = sw_xcalloc((size_t)blocks, sizeof *bs);
	size_t *bn = sw_xcalloc((size_t)blocks, sizeof *bn);
	float *planes = im->c == 1 || im->c == 3 ? NULL
						 : sw_xmalloc(sizeof(float) * 2 * (size_t)(im->c + 1) * (size_t)w8 * (size_t)nt);
	struct detail_job J = { im, mask, x0, y0, w, h, w8, planes, bs, bn };
	par_for(nt, blocks, &J, detail_rows);
	double s = 0;
	size_t n = 0;
	for (int b = 0; b < blocks; b++) {
		s += bs[b];
		n += bn[b];
	}
	free(bs);
	free(bn);
	free(planes);
	return n ? s / (double)n : 0;
}

double tile_detail_masked(const struct img *im, const struct img *mask, int threads)
{
	if (!mask || !mask->data || mask->w != im->w || mask->h != im->h)
		mask = NULL;
	return detail(im, mask, 0, 0, im->w, im->h, threads);
}

double tile_detail(const struct img *im, int x0, int y0, int w, int h)
{
	if (w <= 0 || h <= 0) {
		x0 = 0;
		y0 = 0;
		w = im->w;
		h = im->h;
	}
	return detail(im, NULL, x0, y0, w, h, 0);
}
