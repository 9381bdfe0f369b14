/* tile_score.c: how good a tile is (tile.h): the seam across its wrap borders against the
 * source's own differences, and the detail kept (mean neighbour difference). */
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
	if (tile_warp_maps(src, p, interp, p->w + 1, p->h + 1, &e, err))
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
	float lo, hi;  /* the values clamped to [lo, hi] first */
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
	const float lo = J->lo, hi = J->hi;
	for (int k = 0; k < c; k++)
		for (int x = 0; x < w; x++) {
			float v = src[(size_t)x * c + k];
			pl[(size_t)k * J->w8 + x] = v < lo ? lo : v > hi ? hi : v;
		}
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
			  const float *restrict q, const float *restrict mq, float lo, float hi, double *s, size_t *n)
{
	const v8f vlo = { lo, lo, lo, lo, lo, lo, lo, lo }, vhi = { hi, hi, hi, hi, hi, hi, hi, hi };
#define CLAMP8(v) ((v) = V8_SEL((v) < vlo, vlo, V8_SEL((v) > vhi, vhi, (v))))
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
				CLAMP8(a0);
				CLAMP8(a1);
				CLAMP8(a2);
				CLAMP8(b0);
				CLAMP8(b1);
				CLAMP8(b2);
				b0 -= a0;
				b1 -= a1;
				b2 -= a2;
				r2 = b0 * b0 + b1 * b1 + b2 * b2;
				if (qq) {
					V8_LOAD3(qq, b0, b1, b2);
					CLAMP8(b0);
					CLAMP8(b1);
					CLAMP8(b2);
					b0 -= a0;
					b1 -= a1;
					b2 -= a2;
					d2 = b0 * b0 + b1 * b1 + b2 * b2;
				}
			} else {
				v8f a = V8_LD(pp), a1 = V8_LD(pp + 1);
				CLAMP8(a);
				CLAMP8(a1);
				v8f dr = a1 - a;
				r2 = dr * dr;
				if (qq) {
					v8f b = V8_LD(qq);
					CLAMP8(b);
					v8f dd = b - a;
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
#undef CLAMP8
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
				      down ? d + (at + iw) * c : NULL, down && m ? m + at + iw : NULL, J->lo, J->hi, &s, &n);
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

static double detail(const struct img *im, const struct img *mask, int x0, int y0, int w, int h, float lo, float hi,
		     int threads)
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
	struct detail_job J = { im, mask, x0, y0, w, h, w8, lo, hi, planes, bs, bn };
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
	return detail(im, mask, 0, 0, im->w, im->h, -FLT_MAX, FLT_MAX, threads);
}

double tile_detail(const struct img *im, int x0, int y0, int w, int h)
{
	if (w <= 0 || h <= 0) {
		x0 = 0;
		y0 = 0;
		w = im->w;
		h = im->h;
	}
	return detail(im, NULL, x0, y0, w, h, -FLT_MAX, FLT_MAX, 0);
}

/* The mask eroded by margin px (a square of side 2 margin + 1; the frame's border counts as
 * outside), in O(w h) whatever the margin: a row pass with a running count of the outside
 * pixels in the window, then a column pass sliding the same count down each band of rows. */
struct erode_job {
	const float *m;
	float *row, *out;
	int w, h, margin;
};

#define ERODE_ROWS 64

static void erode_rows(void *ctx, int block, int worker)
{
	(void)worker;
	const struct erode_job *j = ctx;
	const int w = j->w, r = j->margin;
	int y1 = (block + 1) * ERODE_ROWS < j->h ? (block + 1) * ERODE_ROWS : j->h;
	for (int y = block * ERODE_ROWS; y < y1; y++) {
		const float *m = j->m + (size_t)y * w;
		float *o = j->row + (size_t)y * w;
		int outside = 0; /* outside pixels in [x - r, x + r] within the row */
		for (int x = 0; x < r && x < w; x++)
			outside += !(m[x] > 0.5f);
		for (int x = 0; x < w; x++) {
			if (x + r < w)
				outside += !(m[x + r] > 0.5f);
			if (x - r - 1 >= 0)
				outside -= !(m[x - r - 1] > 0.5f);
			o[x] = x - r >= 0 && x + r < w && outside == 0 ? 1.0f : 0.0f;
		}
	}
}

static void erode_cols(void *ctx, int block, int worker)
{
	(void)worker;
	const struct erode_job *j = ctx;
	const int w = j->w, h = j->h, r = j->margin;
	int y0 = block * ERODE_ROWS, y1 = y0 + ERODE_ROWS < h ? y0 + ERODE_ROWS : h;
	int *outside = sw_xcalloc((size_t)w, sizeof *outside); /* per column, rows [y - r, y + r] */
	for (int yy = y0 - r - 1; yy < y0 + r; yy++) /* the window of row y0 - 1 */
		if (yy >= 0 && yy < h)
			for (int x = 0; x < w; x++)
				outside[x] += !(j->row[(size_t)yy * w + x] > 0.5f);
	for (int y = y0; y < y1; y++) {
		if (y + r < h)
			for (int x = 0; x < w; x++)
				outside[x] += !(j->row[(size_t)(y + r) * w + x] > 0.5f);
		if (y - r - 1 >= 0)
			for (int x = 0; x < w; x++)
				outside[x] -= !(j->row[(size_t)(y - r - 1) * w + x] > 0.5f);
		float *o = j->out + (size_t)y * w;
		const int rows_in = y - r >= 0 && y + r < h;
		for (int x = 0; x < w; x++)
			o[x] = rows_in && outside[x] == 0 ? 1.0f : 0.0f;
	}
	free(outside);
}

/* Returns 0, or -1 when out of memory. */
static int erode_mask(const struct img *mask, int margin, float *out, int threads)
{
	struct erode_job j = { mask->data, par_alloc_big((size_t)mask->w * mask->h * sizeof(float)), out, mask->w,
			       mask->h, margin };
	if (!j.row)
		return -1;
	int blocks = (mask->h + ERODE_ROWS - 1) / ERODE_ROWS;
	par_for(threads, blocks, &j, erode_rows);
	par_for(threads, blocks, &j, erode_cols);
	free(j.row);
	return 0;
}

int tile_mask_eroded(const struct img *mask, int margin, int threads, struct img *out)
{
	memset(out, 0, sizeof *out);
	if (!mask || !mask->data || mask->c != 1 || mask->type != IMG_F32 || margin <= 0)
		return -1;
	if (par_img_alloc(out, mask->w, mask->h, 1, NULL))
		return -1;
	if (erode_mask(mask, margin, out->data, threads)) {
		img_free(out);
		return -1;
	}
	return 0;
}

double tile_detail_clamped(const struct img *im, const struct img *mask, int margin, float lo, float hi, int threads)
{
	if (!mask || !mask->data || mask->w != im->w || mask->h != im->h)
		return detail(im, NULL, 0, 0, im->w, im->h, lo, hi, threads);
	if (margin <= 0)
		return detail(im, mask, 0, 0, im->w, im->h, lo, hi, threads);
	struct img in;
	if (tile_mask_eroded(mask, margin, threads, &in))
		return detail(im, mask, 0, 0, im->w, im->h, lo, hi, threads);
	double d = detail(im, &in, 0, 0, im->w, im->h, lo, hi, threads);
	img_free(&in);
	return d;
}

double tile_detail_inside(const struct img *im, const struct img *mask, int margin, int threads)
{
	return tile_detail_clamped(im, mask, margin, -FLT_MAX, FLT_MAX, threads);
}
