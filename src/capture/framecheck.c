/* framecheck.c: per-frame checks after download: light fired, saturation, camera shift. */
#include "capture/framecheck.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/fft.h"
#include "math/par.h"

/* The reduced frame is at most this many pixels along its longer side. */
#define FC_SIDE 512
/* Frequencies (cycles per reduced pixel) above about this are left out of the shift estimate:
 * the weave lives there, and its shading moves with the light. */
#define FC_MAX_FREQ (1.0 / 24.0)
/* ... and below about this (the shading across the frame, which moves with the light). */
#define FC_MIN_FREQ (1.0 / 96.0)
/* Below this correlation peak the shift estimate is not trusted (no texture to match). */
#define FC_MIN_PEAK 0.03

void fc_opts_default(struct fc_opts *o)
{
	o->min_gain = 1.05;
	o->max_saturated = 0.25;
	o->max_shift_px = 4.0;
	o->saturation = 0.98;
}

void fc_init(struct fc_state *st)
{
	memset(st, 0, sizeof *st);
	st->prev_light = -1;
}

void fc_fini(struct fc_state *st)
{
	img_free(&st->prev);
	img_free(&st->lit_sum);
	img_free(&st->backdrop);
	fc_init(st);
}

static inline __attribute__((always_inline)) double at(const void *d, enum img_type t, size_t i)
{
	return t == IMG_U8 ? ((const uint8_t *)d)[i] : t == IMG_U16 ? ((const uint16_t *)d)[i] : ((const float *)d)[i];
}

/* Frame rows [y0, y1) from src, whose first row is frame row sy0, of type t (a constant where
 * inlined): their luminance summed into *sum, their saturated pixels counted into *nsat, and
 * added to m's reduced image (each reduced pixel's sum made in row order). */
static inline __attribute__((always_inline)) void span_t(struct fc_meas *m, const struct img *src, int sy0,
							 int y0, int y1, double *sum, size_t *nsat, enum img_type t)
{
	const int c = src->c, scale = m->scale, sw = m->small.w, sh = m->small.h;
	const double limit = m->limit, inv = 1.0 / m->fs, wt = 1.0 / ((double)scale * scale);
	double acc = 0;
	size_t ns = 0;
	for (int y = y0; y < y1; y++) {
		const int ys = y / scale;
		float *srow = ys < sh ? img_f32(&m->small, 0, ys) : NULL;
		size_t base = (size_t)(y - sy0) * (size_t)src->w * (size_t)c;
		for (int x = 0; x < src->w; x++, base += (size_t)c) {
			double l;
			int sat;
			if (c >= 3) {
				double r = at(src->data, t, base), g = at(src->data, t, base + 1), b = at(src->data, t, base + 2);
				l = 0.2126 * r + 0.7152 * g + 0.0722 * b;
				sat = r >= limit || g >= limit || b >= limit;
			} else {
				l = at(src->data, t, base);
				sat = l >= limit;
			}
			l *= inv;
			acc += l;
			ns += (size_t)sat;
			int xs = x / scale;
			if (srow && xs < sw)
				srow[xs] += (float)(l * wt);
		}
	}
	*sum = acc;
	*nsat = ns;
}

/* span_t for 8- and 16-bit colour (a camera's frames): channel sums in integers, a reduced
 * pixel's row of `scale` samples at a time; the same sums as span_t's to rounding. */
static inline __attribute__((always_inline)) void span_int(struct fc_meas *m, const struct img *src, int sy0,
							   int y0, int y1, double *sum, size_t *nsat,
							   enum img_type t)
{
	const int c = src->c, scale = m->scale, sw = m->small.w, sh = m->small.h, w = src->w;
	const unsigned limit = (unsigned)ceil(m->limit); /* v >= limit for an integer v */
	const double inv = 1.0 / m->fs, wt = inv / ((double)scale * scale);
	uint64_t tr = 0, tg = 0, tb = 0;
	size_t ns = 0;
	for (int y = y0; y < y1; y++) {
		const int ys = y / scale;
		float *srow = ys < sh ? img_f32(&m->small, 0, ys) : NULL;
		const size_t base = (size_t)(y - sy0) * (size_t)w * (size_t)c;
		for (int x0 = 0; x0 < w; x0 += scale) {
			const int x1 = x0 + scale < w ? x0 + scale : w;
			uint32_t r = 0, g = 0, b = 0;
			unsigned sat = 0;
			for (int x = x0; x < x1; x++) {
				size_t i = base + (size_t)x * (size_t)c;
				unsigned vr, vg, vb;
				if (t == IMG_U8) {
					const uint8_t *p = (const uint8_t *)src->data + i;
					vr = p[0], vg = p[1], vb = p[2];
				} else {
					const uint16_t *p = (const uint16_t *)src->data + i;
					vr = p[0], vg = p[1], vb = p[2];
				}
				r += vr, g += vg, b += vb;
				unsigned mx = vr > vg ? vr : vg;
				mx = mx > vb ? mx : vb;
				sat += mx >= limit;
			}
			tr += r, tg += g, tb += b;
			ns += sat;
			if (srow && x0 / scale < sw)
				srow[x0 / scale] += (float)((0.2126 * r + 0.7152 * g + 0.0722 * b) * wt);
		}
	}
	*sum = (0.2126 * (double)tr + 0.7152 * (double)tg + 0.0722 * (double)tb) * inv;
	*nsat = ns;
}

static void span(struct fc_meas *m, const struct img *src, int sy0, int y0, int y1, double *sum, size_t *nsat)
{
	if (src->c >= 3 && src->type == IMG_U16)
		return span_int(m, src, sy0, y0, y1, sum, nsat, IMG_U16);
	if (src->c >= 3 && src->type == IMG_U8)
		return span_int(m, src, sy0, y0, y1, sum, nsat, IMG_U8);
	switch (src->type) {
	case IMG_U8: span_t(m, src, sy0, y0, y1, sum, nsat, IMG_U8); break;
	case IMG_U16: span_t(m, src, sy0, y0, y1, sum, nsat, IMG_U16); break;
	default: span_t(m, src, sy0, y0, y1, sum, nsat, IMG_F32); break;
	}
}

int fc_meas_begin(struct fc_meas *m, const struct fc_opts *o, int w, int h, struct sw_err *err)
{
	memset(m, 0, sizeof *m);
	int side = w > h ? w : h;
	m->scale = (side + FC_SIDE - 1) / FC_SIDE;
	m->scale = m->scale < 1 ? 1 : m->scale;
	m->w = w;
	m->h = h;
	m->saturation = o->saturation;
	if (w / m->scale < 1 || h / m->scale < 1)
		return sw_err_set(err, "frame too small (%dx%d)", w, h);
	return img_alloc(&m->small, w / m->scale, h / m->scale, 1, IMG_F32, err);
}

/* The full scale and saturation level follow the samples' type (the first band's). */
static int meas_type(struct fc_meas *m, const struct img *src)
{
	if (m->rows && src->type != m->type)
		return -1;
	m->type = src->type;
	m->fs = src->type == IMG_U8 ? 255.0 : src->type == IMG_U16 ? 65535.0 : 1.0;
	m->limit = m->saturation * m->fs;
	return 0;
}

int fc_meas_rows(struct fc_meas *m, const struct img *band, int y0)
{
	if (y0 == 0 && m->rows > 0 && m->small.data) { /* the frame again, from the top */
		memset(m->small.data, 0, img_bytes(&m->small));
		m->sum = 0;
		m->nsat = 0;
		m->rows = 0;
	}
	if (!m->small.data || band->w != m->w || y0 != m->rows || y0 + band->h > m->h || meas_type(m, band))
		return -1;
	double sum;
	size_t nsat;
	span(m, band, y0, y0, y0 + band->h, &sum, &nsat);
	m->sum += sum;
	m->nsat += nsat;
	m->rows += band->h;
	return 0;
}

void fc_meas_free(struct fc_meas *m)
{
	img_free(&m->small);
	memset(m, 0, sizeof *m);
}

/* A whole frame measured over every core, in bands of whole reduced rows; each band's sums
 * added in band order after, so the result does not depend on the thread count. */
#define FC_BANDS 64
struct whole_job {
	struct fc_meas *m;
	const struct img *im;
	int rows; /* reduced rows a band */
	double sum[FC_BANDS];
	size_t nsat[FC_BANDS];
};

static void whole_band(void *ctx, int band, int worker)
{
	(void)worker;
	struct whole_job *j = ctx;
	int y0 = band * j->rows * j->m->scale, y1 = y0 + j->rows * j->m->scale;
	y1 = y1 < j->im->h ? y1 : j->im->h;
	span(j->m, j->im, 0, y0, y1, &j->sum[band], &j->nsat[band]);
}

static int measure_whole(struct fc_meas *m, const struct img *im, struct sw_err *err)
{
	struct whole_job *j = calloc(1, sizeof *j);
	if (!j)
		return sw_err_set(err, "out of memory");
	meas_type(m, im);
	j->m = m;
	j->im = im;
	int rows_all = (im->h + m->scale - 1) / m->scale; /* reduced rows, the partial last one too */
	j->rows = (rows_all + FC_BANDS - 1) / FC_BANDS;
	int bands = (rows_all + j->rows - 1) / j->rows;
	par_for(0, bands, j, whole_band);
	for (int b = 0; b < bands; b++) {
		m->sum += j->sum[b];
		m->nsat += j->nsat[b];
	}
	m->rows = im->h;
	free(j);
	return 0;
}

/* A correlation peak at least this fraction of the highest is as good as it: of several, the
 * nearest to no shift is taken (a periodic weave repeats its match at every period). */
#define FC_EQUAL_PEAK 0.8

/* Which frequencies take part: those below the weave, whose shading moves with the light
 * (light frames against each other), or all but the smoothest (frames lit alike: a backdrop
 * against the other, or against the light frames' sum). */
enum fc_band { BAND_BELOW_WEAVE, BAND_ALL };

static int shift_band(const struct img *a, const struct img *b, enum fc_band band, double *dx, double *dy,
		      double *peak, struct sw_err *err);

int fc_shift(const struct img *a, const struct img *b, double *dx, double *dy, double *peak,
	     struct sw_err *err)
{
	return shift_band(a, b, BAND_BELOW_WEAVE, dx, dy, peak, err);
}

static int shift_band(const struct img *a, const struct img *b, enum fc_band band, double *dx, double *dy,
		      double *peak, struct sw_err *err)
{
	if (a->w != b->w || a->h != b->h || a->c != 1 || b->c != 1 || a->type != IMG_F32 ||
	    b->type != IMG_F32)
		return sw_err_set(err, "shift: needs two 1-channel float images of one size");
	int w = a->w, h = a->h;
	size_t n = (size_t)w * (size_t)h;
	/* a and b windowed, as complex images (re, im interleaved), transformed in place */
	float *za = sw_try_malloc_array(2 * n, sizeof(float)), *zb = sw_try_malloc_array(2 * n, sizeof(float));
	int rc = -1;
	if (!za || !zb) {
		sw_err_set(err, "shift: out of memory for %dx%d", w, h);
		goto out;
	}
	/* Zero mean, each image divided by its own mean (exposure-independent), Hann window. */
	double ma = 0, mb = 0;
	for (int i = 0; i < w * h; i++) {
		ma += ((float *)a->data)[i];
		mb += ((float *)b->data)[i];
	}
	ma /= (double)w * h;
	mb /= (double)w * h;
	if (ma <= 0)
		ma = 1;
	if (mb <= 0)
		mb = 1;
	for (int y = 0; y < h; y++) {
		double wy = 0.5 - 0.5 * cos(2 * M_PI * (y + 0.5) / h);
		for (int x = 0; x < w; x++) {
			double wx = 0.5 - 0.5 * cos(2 * M_PI * (x + 0.5) / w);
			size_t i = (size_t)y * (size_t)w + (size_t)x;
			za[2 * i] = (float)((*img_f32(a, x, y) / ma - 1) * wx * wy);
			zb[2 * i] = (float)((*img_f32(b, x, y) / mb - 1) * wx * wy);
			za[2 * i + 1] = zb[2 * i + 1] = 0;
		}
	}
	/* one thread: the check runs beside the capture and the stream's decoding */
	if (fft_2d(za, w, h, 0, 1, err) || fft_2d(zb, w, h, 0, 1, err))
		goto out;
	/* Cross power spectrum conj(A) * B / |conj(A) * B|: its inverse peaks at the shift of b.
	 * Only a middle band of frequencies takes part: a weave's fine texture looks shifted
	 * between two lights (each thread's lit side changes), and so does the smooth shading
	 * across the whole frame (it falls away from each light); the swatch's outline, the
	 * sphere and the table's edges stay put unless the camera moved. */
	/* The band sits well below the pattern's own repeat: the strongest frequency of the
	 * reference frame with a period under a quarter of the window (the weave's fundamental)
	 * caps it, for coarse weaves in small frames. */
	double f_weave = 0.5, p_best = 0;
	for (int i = 0; i < w * h; i++) {
		int ix = i % w, iy = i / w;
		double fx = (double)(ix <= w / 2 ? ix : ix - w) / w;
		double fy = (double)(iy <= h / 2 ? iy : iy - h) / h;
		double f = sqrt(fx * fx + fy * fy);
		if (f * (w < h ? w : h) < 4.0)
			continue;
		const float *pa = za + 2 * i;
		double pw = (double)pa[0] * pa[0] + (double)pa[1] * pa[1];
		if (pw > p_best) {
			p_best = pw;
			f_weave = f;
		}
	}
	const double sigma_f = band == BAND_ALL ? 0.25 : fmin(FC_MAX_FREQ, f_weave / 3.0);
	const double sigma_l = band == BAND_ALL ? FC_MIN_FREQ : fmin(FC_MIN_FREQ, sigma_f / 2.5);
	double weight = 0; /* the peak of a perfect match, to normalise the peak to 1 */
	for (int i = 0; i < w * h; i++) {
		float *pa = za + 2 * i, *pb = zb + 2 * i;
		int ix = i % w, iy = i / w;
		double fx = (double)(ix <= w / 2 ? ix : ix - w) / w;
		double fy = (double)(iy <= h / 2 ? iy : iy - h) / h;
		double f2 = fx * fx + fy * fy;
		double lowpass = exp(-f2 / (2 * sigma_f * sigma_f)) *
				 (1.0 - exp(-f2 / (2 * sigma_l * sigma_l)));
		double re = pa[0] * pb[0] + pa[1] * pb[1];
		double im = pa[0] * pb[1] - pa[1] * pb[0];
		double mag = sqrt(re * re + im * im);
		if (mag < 1e-20)
			re = im = 0;
		else
			re *= lowpass / mag, im *= lowpass / mag;
		weight += lowpass;
		pa[0] = (float)re;
		pa[1] = (float)im;
	}
	/* the inverse, unscaled: the correlation is its real part (CORR) */
	if (fft_2d(za, w, h, 1, 1, err))
		goto out;
#define CORR(x, y) za[2 * ((size_t)(y) * (size_t)w + (size_t)(x))]
	float top = -1e30f;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++)
			top = CORR(x, y) > top ? CORR(x, y) : top;
	/* Of the local maxima nearly as high as the highest, the nearest to no shift: a pattern
	 * that repeats matches itself one period away nearly as well as in place. */
	int bx = 0, by = 0;
	float best = top;
	double bd2 = INFINITY;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			float v = CORR(x, y);
			if (v < FC_EQUAL_PEAK * top || v <= 0)
				continue;
			int local = 1;
			for (int j = -1; j <= 1 && local; j++)
				for (int i = -1; i <= 1; i++)
					if ((i || j) && CORR((x + i + w) % w, (y + j + h) % h) > v) {
						local = 0;
						break;
					}
			int sx = x > w / 2 ? x - w : x, sy = y > h / 2 ? y - h : y;
			double d2 = (double)sx * sx + (double)sy * sy;
			if (local && d2 < bd2) {
				bd2 = d2;
				best = v;
				bx = x;
				by = y;
			}
		}
	/* Parabolic refinement on the (wrapped) neighbours. */
	double fx = 0, fy = 0;
	{
		float l = CORR((bx + w - 1) % w, by), r = CORR((bx + 1) % w, by);
		float u = CORR(bx, (by + h - 1) % h), d = CORR(bx, (by + 1) % h);
		double den = l - 2.0 * best + r;
		if (fabs(den) > 1e-12)
			fx = 0.5 * (l - r) / den;
		den = u - 2.0 * best + d;
		if (fabs(den) > 1e-12)
			fy = 0.5 * (u - d) / den;
		if (fabs(fx) > 1)
			fx = 0;
		if (fabs(fy) > 1)
			fy = 0;
	}
	*dx = (bx > w / 2 ? bx - w : bx) + fx;
	*dy = (by > h / 2 ? by - h : by) + fy;
#undef CORR
	*peak = best / (weight > 0 ? weight : 1);
	rc = 0;
out:
	free(za);
	free(zb);
	return rc;
}

/* The log of the frame: shading multiplies the swatch's albedo, so in the log it only adds a
 * smooth term (which the band-pass of fc_shift leaves out), while the swatch's outline
 * against the table stays a step of the same height whichever light is on. */
static int log_image(const struct img *in, struct img *out, struct sw_err *err)
{
	if (img_copy(in, out, err))
		return -1;
	size_t n = (size_t)out->w * (size_t)out->h;
	float *p = out->data;
	for (size_t i = 0; i < n; i++)
		p[i] = logf(p[i] + 1e-3f);
	return 0;
}

/* The gradient magnitude of a log image, in place: where its edges are, whichever side is the
 * brighter (the threads' edges against the holes, the swatch's outline, are where they are
 * over the black backdrop, over the white one and over the table, though their sign differs). */
static int edge_image(struct img *im, struct sw_err *err)
{
	struct img g;
	if (img_alloc(&g, im->w, im->h, 1, IMG_F32, err))
		return -1;
	for (int y = 0; y < im->h; y++)
		for (int x = 0; x < im->w; x++) {
			int xl = x > 0 ? x - 1 : x, xr = x < im->w - 1 ? x + 1 : x;
			int yu = y > 0 ? y - 1 : y, yd = y < im->h - 1 ? y + 1 : y;
			double gx = *img_f32(im, xr, y) - *img_f32(im, xl, y);
			double gy = *img_f32(im, x, yd) - *img_f32(im, x, yu);
			*img_f32(&g, x, y) = (float)sqrt(gx * gx + gy * gy);
		}
	img_free(im);
	*im = g;
	return 0;
}

/* Copies the w x h window at (x0, y0) of a 1-channel float image. */
static int crop(const struct img *src, int x0, int y0, int w, int h, struct img *dst, struct sw_err *err)
{
	if (img_alloc(dst, w, h, 1, IMG_F32, err))
		return -1;
	for (int y = 0; y < h; y++)
		memcpy(img_f32(dst, 0, y), img_f32(src, x0, y0 + y), (size_t)w * sizeof(float));
	return 0;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* The shift of the whole frame, robust to a part of it that changes with the light (the
 * chrome sphere's reflections, a highlight) or that has nothing steady to match (weave
 * alone): the shifts of the whole frame and of its four overlapping quadrant windows are
 * measured, those whose correlation peak is under half the best are dropped as unreliable,
 * and the median of the rest is taken. A camera that moved shifts every window alike. */
static int frame_shift(const struct img *a, const struct img *b, enum fc_band band, double *dx, double *dy,
		       double *peak, struct sw_err *err)
{
	int w = a->w * 5 / 8, h = a->h * 5 / 8;
	double sx[5], sy[5], pk[5], best = 0;
	int n = 0;
	if (shift_band(a, b, band, &sx[0], &sy[0], &pk[0], err))
		return -1;
	n = 1;
	best = pk[0];
	for (int q = 0; q < 4 && w >= 32 && h >= 32; q++) {
		int x0 = (q & 1) ? a->w - w : 0, y0 = (q & 2) ? a->h - h : 0;
		struct img ca, cb;
		if (crop(a, x0, y0, w, h, &ca, err))
			return -1;
		if (crop(b, x0, y0, w, h, &cb, err)) {
			img_free(&ca);
			return -1;
		}
		int rc = shift_band(&ca, &cb, band, &sx[n], &sy[n], &pk[n], err);
		img_free(&ca);
		img_free(&cb);
		if (rc)
			return -1;
		best = pk[n] > best ? pk[n] : best;
		n++;
	}
	double kx[5], ky[5];
	int m = 0;
	for (int i = 0; i < n; i++)
		if (pk[i] >= 0.5 * best) {
			kx[m] = sx[i];
			ky[m] = sy[i];
			m++;
		}
	qsort(kx, (size_t)m, sizeof *kx, cmp_double);
	qsort(ky, (size_t)m, sizeof *ky, cmp_double);
	*dx = (m % 2) ? kx[m / 2] : 0.5 * (kx[m / 2 - 1] + kx[m / 2]);
	*dy = (m % 2) ? ky[m / 2] : 0.5 * (ky[m / 2 - 1] + ky[m / 2]);
	*peak = best;
	return 0;
}

static void role_what(enum frame_role role, int light, enum backdrop bd, char *what, size_t size)
{
	if (role == ROLE_LIGHT)
		snprintf(what, size, "light %d", light);
	else if (role == ROLE_DARK)
		snprintf(what, size, "the dark frame");
	else
		snprintf(what, size, "the %s %s frame", scan_role_name(role), scan_backdrop_name(bd));
}

int fc_check(struct fc_state *st, const struct fc_opts *o, const struct img *frame,
	     enum frame_role role, int light, enum backdrop bd, struct fc_report *rep,
	     struct sw_err *err)
{
	struct fc_meas m;
	if (fc_meas_begin(&m, o, frame->w, frame->h, err) || measure_whole(&m, frame, err)) {
		char what[48];
		role_what(role, light, bd, what, sizeof what);
		fc_meas_free(&m);
		return sw_err_prefix(err, "%s", what);
	}
	return fc_check_measured(st, o, &m, role, light, bd, rep, err);
}

int fc_check_measured(struct fc_state *st, const struct fc_opts *o, struct fc_meas *m, enum frame_role role,
		      int light, enum backdrop bd, struct fc_report *rep, struct sw_err *err)
{
	struct fc_report r = { 0, 0, -1 };
	char what[48];
	role_what(role, light, bd, what, sizeof what);
	if (!m->small.data || m->rows != m->h) {
		fc_meas_free(m);
		return sw_err_set(err, "%s: measured %d of its rows, not all", what, m->rows);
	}
	if (st->w == 0) {
		st->w = m->w;
		st->h = m->h;
	} else if (m->w != st->w || m->h != st->h) {
		int rc = sw_err_set(err, "%s: frame is %dx%d but the first frame was %dx%d", what, m->w, m->h, st->w,
				    st->h);
		fc_meas_free(m);
		return rc;
	}
	int scale = m->scale;
	struct img small = m->small;
	memset(&m->small, 0, sizeof m->small);
	r.mean = m->sum / ((double)m->w * (double)m->h);
	r.saturated = (double)m->nsat / ((double)m->w * (double)m->h);
	fc_meas_free(m);
	int rc = 0;
	if (role == ROLE_DARK) {
		st->have_dark = 1;
		st->dark_mean = r.mean;
		img_free(&small);
		goto done;
	}
	if (role == ROLE_LIGHT) {
		/* A light that did not fire leaves the frame as dark as the dark frame; with no dark
		 * frame, far darker than the lit frames before it. */
		if (st->have_dark && r.mean <= st->dark_mean * o->min_gain + 0.5 / 255.0) {
			rc = sw_err_set(err, "light %d did not fire: the frame (mean %.4f) is no brighter "
					"than the dark frame (mean %.4f)", light, r.mean, st->dark_mean);
		} else if (!st->have_dark && st->max_lit_mean > 0 &&
			   r.mean * 4.0 * o->min_gain < st->max_lit_mean) {
			rc = sw_err_set(err, "light %d did not fire: the frame (mean %.4f) is far darker "
					"than the other lit frames (brightest mean %.4f)", light, r.mean,
					st->max_lit_mean);
		} else if (r.saturated > o->max_saturated) {
			rc = sw_err_set(err, "light %d: %.0f%% of the frame is saturated (at most %.0f%%): "
					"shorten the exposure or dim the light", light, 100 * r.saturated,
					100 * o->max_saturated);
		}
		if (r.mean > st->max_lit_mean)
			st->max_lit_mean = r.mean;
	}
	/* What the frame is compared with, lit as it is: a light frame with the light frame before
	 * it; the first backdrop frame (every light on) with the light frames' sum; a later one
	 * with the first backdrop frame. Clean frames (no swatch) have nothing steady to match. */
	const struct img *ref = NULL;
	char since[48];
	if (role == ROLE_LIGHT && st->prev.data && st->scale == scale) {
		ref = &st->prev;
		snprintf(since, sizeof since, "light %d", st->prev_light);
	} else if (role == ROLE_BACKDROP && st->backdrop.data && st->scale == scale) {
		ref = &st->backdrop;
		snprintf(since, sizeof since, "the backdrop %s frame", scan_backdrop_name(st->backdrop_bd));
	} else if (role == ROLE_BACKDROP && st->lit_sum.data && st->scale == scale) {
		ref = &st->lit_sum;
		snprintf(since, sizeof since, "the light frames");
	}
	if (rc == 0 && ref) {
		double dx, dy, peak;
		struct img sa = { 0 }, sb = { 0 };
		int src = log_image(ref, &sa, err);
		if (src == 0)
			src = log_image(&small, &sb, err);
		if (src == 0 && role == ROLE_BACKDROP)
			src = edge_image(&sa, err) || edge_image(&sb, err) ? -1 : 0;
		if (src == 0)
			src = frame_shift(&sa, &sb, role == ROLE_LIGHT ? BAND_BELOW_WEAVE : BAND_ALL, &dx, &dy, &peak,
					  err);
		img_free(&sa);
		img_free(&sb);
		if (src == 0) {
			if (peak >= FC_MIN_PEAK) {
				r.shift_px = sqrt(dx * dx + dy * dy) * scale;
				if (r.shift_px > o->max_shift_px)
					rc = sw_err_set(err, "%s: the camera moved %.1f px (%+.1f, %+.1f) since %s "
							"(at most %.1f)", what, r.shift_px, dx * scale,
							dy * scale, since, o->max_shift_px);
			}
		} else {
			rc = sw_err_prefix(err, "%s: shift check", what);
		}
	}
	/* A light frame is the next one's reference and adds to the light frames' sum; the first
	 * backdrop frame is the reference of the other. */
	if (role == ROLE_LIGHT && (!st->lit_sum.data || st->scale == scale)) {
		struct sw_err aerr;
		if (!st->lit_sum.data && img_alloc(&st->lit_sum, small.w, small.h, 1, IMG_F32, &aerr) && rc == 0) {
			rc = sw_err_set(err, "%s: %s", what, aerr.msg);
		}
		if (st->lit_sum.data) {
			float *d = st->lit_sum.data;
			const float *p = small.data;
			for (size_t i = 0, n = (size_t)small.w * (size_t)small.h; i < n; i++)
				d[i] += p[i];
		}
	}
	if (role == ROLE_LIGHT) {
		img_free(&st->prev);
		st->prev = small;
		st->scale = scale;
		st->prev_light = light;
	} else if (role == ROLE_BACKDROP && !st->backdrop.data && st->scale == scale) {
		st->backdrop = small;
		st->backdrop_bd = bd;
	} else {
		img_free(&small);
	}
done:
	if (rep)
		*rep = r;
	return rc;
}
