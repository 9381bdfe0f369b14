/* tile_acorr.c: the autocorrelation of the maps' feature channels over a central analysis
 * window (tile_parts.h), through the DFT: the window reduced by area weights, two features a
 * complex transform, their power spectra, and one inverse a pair of groups. */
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
#include "solve/tile_parts.h"

const int tile_feat_group[F_COUNT] = { TILE_G_ALBEDO, TILE_G_ALBEDO, TILE_G_ALBEDO,
				    TILE_G_NORMAL, TILE_G_NORMAL, TILE_G_ALPHA };

int tile_feat_present(const struct material *m, int f)
{
	if (f <= F_B)
		return m->albedo.data != NULL;
	if (f <= F_NY)
		return m->normal.data != NULL;
	return m->alpha.data != NULL;
}

/* The map image and channel behind a feature. */
static const struct img *tile_feat_img(const struct material *m, int f, int *ch)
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
int tile_feat_rect(const struct material *m, int f, int x0, int y0, int w, int h, struct img *out,
		     struct sw_err *err)
{
	int ch;
	const struct img *im = tile_feat_img(m, f, &ch);
	if (img_alloc(out, w, h, 1, IMG_F32, err))
		return -1;
	float *d = out->data;
	/* the albedo in [0, 1], as its map is written (a glint's residue is no pattern) */
	const float lo = f <= F_B ? 0.0f : -FLT_MAX, hi = f <= F_B ? 1.0f : FLT_MAX;
	for (int y = 0; y < h; y++) {
		int sy = y0 + y < 0 ? 0 : y0 + y >= im->h ? im->h - 1 : y0 + y;
		for (int x = 0; x < w; x++) {
			int sx = x0 + x < 0 ? 0 : x0 + x >= im->w ? im->w - 1 : x0 + x;
			float v = img_f32(im, sx, sy)[ch];
			d[(size_t)y * w + x] = v < lo ? lo : v > hi ? hi : v;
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

void tile_valid_region(const struct material *m, int threads, int r[4])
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
			im = tile_feat_img(J->m, f, &ch[nk]);
			fs[nk++] = f;
		}
		/* a gray albedo: its three features are one channel, each reduced on its own */
		for (int k0 = 0; k0 < nk;) {
			int k1 = k0 + 1;
			while (k1 < nk && ch[k1] > ch[k1 - 1])
				k1++;
			reduce_map_row(J, im, k1 - k0, ch + k0, cy, acc);
			/* the albedo (reduced) as its map is written, in [0, 1]: a glint's residue
			 * far above white (a shiny fabric's albedo) would take the variance and hide
			 * the pattern's repeat (tile_feat_rect clamps it too) */
			const float hi = g == 0 ? 1.0f : FLT_MAX, lo = g == 0 ? 0.0f : -FLT_MAX;
			for (int k = k0; k < k1; k++) {
				float *d = J->red[fs[k]] + (size_t)cy * J->aw;
				double sum = 0;
				for (int x = 0; x < J->aw; x++) {
					float v = (float)acc[k - k0][x];
					v = v < lo ? lo : v > hi ? hi : v;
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
int tile_window_acorr(const struct material *m, const int win[4], int f, int threads, struct acorr ac[3],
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
		if (tile_feat_present(m, fi)) {
			feats[nf++] = fi;
			for (int g = 0; g < 3; g++)
				has[g] |= tile_feat_group[fi] == groups[g];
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
				if (J.feat[k] >= 0 && tile_feat_group[J.feat[k]] == groups[g])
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
