/* matte.c: triangulation matting from two backdrops, backdrop estimation, and the push-pull
 * fill under the holes (matte.h). */
#include "solve/matte.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "img/cv.h"
#include "util/alloc.h"
#include "util/log.h"

static int same_shape(const struct img *a, const struct img *b)
{
	return a->w == b->w && a->h == b->h && a->c == b->c && a->type == IMG_F32 && b->type == IMG_F32;
}

int matte_triangulate(const struct img *iw, const struct img *ib, const struct img *bw, const struct img *bb,
		      struct img *alpha, struct sw_err *err)
{
	if (!same_shape(iw, ib) || !same_shape(iw, bw) || !same_shape(iw, bb))
		return sw_err_set(err, "matte: the four backdrop images differ in size or type");
	if (img_alloc(alpha, iw->w, iw->h, 1, IMG_F32, err))
		return -1;
	int c = iw->c < 3 ? iw->c : 3;
	size_t n = (size_t)iw->w * iw->h;
	const float *pw = iw->data, *pb = ib->data, *qw = bw->data, *qb = bb->data;
	float *a = alpha->data;
	for (size_t i = 0; i < n; i++) {
		double num = 0, den = 0;
		for (int k = 0; k < c; k++) {
			size_t j = i * iw->c + k;
			double db = (double)qw[j] - qb[j];
			num += ((double)pw[j] - pb[j]) * db;
			den += db * db;
		}
		double v = den > 1e-8 ? 1.0 - num / den : 1.0;
		a[i] = (float)(v < 0 ? 0 : v > 1 ? 1 : v);
	}
	return 0;
}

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

#define NB 6 /* 1, u, v, u^2, uv, v^2 */

static void basis(double u, double v, double out[NB])
{
	out[0] = 1;
	out[1] = u;
	out[2] = v;
	out[3] = u * u;
	out[4] = u * v;
	out[5] = v * v;
}

/* Fits a quadratic field per channel to img over the pixels where sel is set (sampled with a
 * stride), and writes the field into out (allocated like img). Returns 0, or -1 when too few. */
static int fit_field(const struct img *im, const unsigned char *sel, int stride, struct img *out, struct sw_err *err)
{
	int c = im->c;
	double ata[NB * NB] = { 0 }, atb[4][NB] = { { 0 } };
	size_t cnt = 0;
	for (int y = 0; y < im->h; y += stride)
		for (int x = 0; x < im->w; x += stride) {
			if (!sel[(size_t)y * im->w + x])
				continue;
			double bf[NB];
			basis(2.0 * x / im->w - 1, 2.0 * y / im->h - 1, bf);
			const float *p = img_f32(im, x, y);
			for (int i = 0; i < NB; i++) {
				for (int j = 0; j < NB; j++)
					ata[i * NB + j] += bf[i] * bf[j];
				for (int k = 0; k < c; k++)
					atb[k][i] += bf[i] * p[k];
			}
			cnt++;
		}
	if (cnt < 3 * NB)
		return sw_err_set(err, "matte: too few bare backdrop pixels (%zu) to fit the backdrop", cnt);
	double coef[4][NB];
	for (int k = 0; k < c; k++) {
		double a[NB * NB], b[NB];
		memcpy(a, ata, sizeof a);
		memcpy(b, atb[k], sizeof b);
		/* a small ridge keeps a fit over a narrow bare region well posed */
		for (int i = 0; i < NB; i++)
			a[i * NB + i] += 1e-6 * (double)cnt;
		if (solve_linear(a, b, NB))
			return sw_err_set(err, "matte: the backdrop fit is singular");
		memcpy(coef[k], b, sizeof b);
	}
	if (img_alloc(out, im->w, im->h, c, IMG_F32, err))
		return -1;
	for (int y = 0; y < im->h; y++)
		for (int x = 0; x < im->w; x++) {
			double bf[NB];
			basis(2.0 * x / im->w - 1, 2.0 * y / im->h - 1, bf);
			float *o = img_f32(out, x, y);
			for (int k = 0; k < c; k++) {
				double s = 0;
				for (int i = 0; i < NB; i++)
					s += coef[k][i] * bf[i];
				o[k] = (float)s;
			}
		}
	return 0;
}

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return (x > y) - (x < y);
}

int matte_estimate_backdrops(const struct img *iw, const struct img *ib, struct img *bw, struct img *bb,
			     double *bare, struct sw_err *err)
{
	memset(bw, 0, sizeof *bw);
	memset(bb, 0, sizeof *bb);
	*bare = 0;
	if (!same_shape(iw, ib))
		return sw_err_set(err, "matte: the two backdrop frames differ in size or type");
	size_t n = (size_t)iw->w * iw->h;
	int c = iw->c < 3 ? iw->c : 3;
	float *d2 = sw_try_malloc_array(n, sizeof *d2);
	unsigned char *sel = sw_try_calloc(n, 1);
	if (!d2 || !sel) {
		free(d2);
		free(sel);
		return sw_err_set(err, "matte: out of memory");
	}
	const float *pw = iw->data, *pb = ib->data;
	for (size_t i = 0; i < n; i++) {
		double s = 0;
		for (int k = 0; k < c; k++) {
			double d = (double)pw[i * iw->c + k] - pb[i * iw->c + k];
			s += d * d;
		}
		d2[i] = (float)s;
	}
	/* the 99th percentile of the difference, over a sample */
	size_t step = n / 65536 + 1, ns = 0;
	float *smp = sw_xmalloc((n / step + 1) * sizeof *smp);
	for (size_t i = 0; i < n; i += step)
		smp[ns++] = d2[i];
	qsort(smp, ns, sizeof *smp, cmp_float);
	double top = smp[(size_t)(0.99 * (ns - 1))];
	free(smp);
	int rc = -1;
	struct img a = { 0 };
	int stride = (int)sqrt((double)n / 250000.0) + 1;
	/* a backdrop difference under 2% of full scale is none: the swatch covers the frame */
	if (top < 0.02 * 0.02) {
		LOG_I("matte: no bare backdrop seen (largest difference %.4f): opaque", sqrt(top));
		rc = 0;
		goto out;
	}
	size_t nb = 0;
	for (size_t i = 0; i < n; i++)
		nb += sel[i] = d2[i] >= 0.6 * top;
	for (int pass = 0; pass < 2; pass++) {
		img_free(bw);
		img_free(bb);
		if (fit_field(iw, sel, stride, bw, err) || fit_field(ib, sel, stride, bb, err))
			goto out;
		if (pass == 1)
			break;
		img_free(&a);
		if (matte_triangulate(iw, ib, bw, bb, &a, err))
			goto out;
		const float *ad = a.data;
		nb = 0;
		for (size_t i = 0; i < n; i++)
			nb += sel[i] = ad[i] < 0.02f;
		if (nb < 1000 && nb < n / 100) {
			/* too few: keep the first fit */
			break;
		}
	}
	*bare = (double)nb / (double)n;
	rc = 0;
out:
	if (rc) {
		img_free(bw);
		img_free(bb);
	}
	img_free(&a);
	free(d2);
	free(sel);
	return rc;
}

/* Push-pull: values v (c channels) known where w > 0 spread into the unknown pixels. */
static void push_pull(float *v, float *w, int width, int height, int c)
{
	if (width <= 1 && height <= 1)
		return;
	int cw = (width + 1) / 2, ch = (height + 1) / 2;
	float *cv = sw_xcalloc((size_t)cw * ch * c, sizeof *cv), *cwt = sw_xcalloc((size_t)cw * ch, sizeof *cwt);
	for (int y = 0; y < height; y++)
		for (int x = 0; x < width; x++) {
			size_t i = (size_t)y * width + x, j = (size_t)(y / 2) * cw + x / 2;
			float wt = w[i];
			if (wt <= 0)
				continue;
			for (int k = 0; k < c; k++)
				cv[j * c + k] += wt * v[i * c + k];
			cwt[j] += wt;
		}
	for (size_t j = 0; j < (size_t)cw * ch; j++)
		if (cwt[j] > 0)
			for (int k = 0; k < c; k++)
				cv[j * c + k] /= cwt[j];
	push_pull(cv, cwt, cw, ch, c);
	for (int y = 0; y < height; y++)
		for (int x = 0; x < width; x++) {
			size_t i = (size_t)y * width + x, j = (size_t)(y / 2) * cw + x / 2;
			if (w[i] > 0)
				continue;
			for (int k = 0; k < c; k++)
				v[i * c + k] = cv[j * c + k];
			w[i] = cwt[j] > 0 ? 1e-3f : 0.0f;
		}
	free(cv);
	free(cwt);
}

static int fill_map(struct img *map, const struct img *alpha, int unit, struct sw_err *err)
{
	size_t n = (size_t)map->w * map->h;
	int c = map->c;
	float *v = sw_try_malloc_array(n * c, sizeof *v), *w = sw_try_malloc_array(n, sizeof *w);
	if (!v || !w) {
		free(v);
		free(w);
		return sw_err_set(err, "matte fill: out of memory");
	}
	const float *a = alpha->data;
	float *d = map->data;
	size_t known = 0;
	for (size_t i = 0; i < n; i++) {
		w[i] = a[i] >= 0.5f ? 1.0f : 0.0f;
		known += a[i] >= 0.5f;
		for (int k = 0; k < c; k++)
			v[i * c + k] = w[i] > 0 ? d[i * c + k] : 0.0f;
	}
	if (known == 0 || known == n) {
		free(v);
		free(w);
		return 0;
	}
	push_pull(v, w, map->w, map->h, c);
	for (size_t i = 0; i < n; i++) {
		if (a[i] >= 0.5f)
			continue;
		float t = a[i] / 0.5f;
		double l2 = 0;
		for (int k = 0; k < c; k++) {
			float x = t * d[i * c + k] + (1 - t) * v[i * c + k];
			d[i * c + k] = x;
			l2 += (double)x * x;
		}
		if (unit) {
			if (l2 > 1e-12) {
				float s = (float)(1.0 / sqrt(l2));
				for (int k = 0; k < c; k++)
					d[i * c + k] *= s;
			} else if (c >= 3) {
				d[i * c] = d[i * c + 1] = 0;
				d[i * c + 2] = 1;
			}
		}
	}
	free(v);
	free(w);
	return 0;
}

int matte_fill(struct material *m, struct sw_err *err)
{
	if (!m->alpha.data)
		return 0;
	if (m->albedo.data && fill_map(&m->albedo, &m->alpha, 0, err))
		return -1;
	if (m->normal.data && fill_map(&m->normal, &m->alpha, 1, err))
		return -1;
	return 0;
}

/* Loads a frame as linear F32 RGB on the maps' grid. */
static int load_frame(const struct scan *s, const struct scan_frame *f, int w, int h, struct img *out,
		      struct sw_err *err)
{
	char path[PATH_MAX];
	struct img raw, fl;
	memset(out, 0, sizeof *out);
	if (scan_path(s, f->file, path, sizeof path))
		return sw_err_set(err, "%s: path too long", f->file);
	if (img_load(path, &raw, NULL, err))
		return -1;
	int rc = img_to_float(&raw, &fl, err);
	img_free(&raw);
	if (rc)
		return -1;
	if (s->srgb)
		img_srgb_to_linear(&fl);
	if (fl.c == 4 || fl.c == 2) {
		/* drop an alpha channel */
		struct img t;
		int c = fl.c - 1;
		if (img_alloc(&t, fl.w, fl.h, c, IMG_F32, err)) {
			img_free(&fl);
			return -1;
		}
		for (size_t i = 0; i < (size_t)fl.w * fl.h; i++)
			for (int k = 0; k < c; k++)
				((float *)t.data)[i * c + k] = ((float *)fl.data)[i * fl.c + k];
		img_free(&fl);
		fl = t;
	}
	if (fl.w != w || fl.h != h) {
		LOG_W("matte: %s is %dx%d, the maps %dx%d: resampled", f->file, fl.w, fl.h, w, h);
		rc = cvw_resize(&fl, out, w, h, err);
		img_free(&fl);
		return rc;
	}
	*out = fl;
	return 0;
}

int matte_from_scan(const struct scan *s, struct material *m, json_t *info, struct sw_err *err)
{
	const struct scan_frame *fw = scan_role_frame(s, ROLE_BACKDROP, BACKDROP_WHITE);
	const struct scan_frame *fb = scan_role_frame(s, ROLE_BACKDROP, BACKDROP_BLACK);
	if (!fw && !fb)
		return 0;
	if (!fw || !fb)
		return sw_err_set(err, "matte: the scan has a backdrop frame over %s only; both black and white are needed",
				  fw ? "white" : "black");
	const struct scan_frame *cw = scan_role_frame(s, ROLE_CLEAN, BACKDROP_WHITE);
	const struct scan_frame *cb = scan_role_frame(s, ROLE_CLEAN, BACKDROP_BLACK);
	const struct img *ref = m->normal.data ? &m->normal : &m->albedo;
	int w = ref->w, h = ref->h;
	struct img iw = { 0 }, ib = { 0 }, bw = { 0 }, bb = { 0 };
	int rc = -1;
	double bare = -1;
	if (load_frame(s, fw, w, h, &iw, err) || load_frame(s, fb, w, h, &ib, err))
		goto out;
	if (iw.c != ib.c) {
		sw_err_set(err, "matte: %s and %s differ in channels", fw->file, fb->file);
		goto out;
	}
	if (cw && cb) {
		if (load_frame(s, cw, w, h, &bw, err) || load_frame(s, cb, w, h, &bb, err))
			goto out;
		if (bw.c != iw.c || bb.c != iw.c) {
			sw_err_set(err, "matte: the clean frames differ in channels from the backdrop frames");
			goto out;
		}
	} else {
		if (matte_estimate_backdrops(&iw, &ib, &bw, &bb, &bare, err))
			goto out;
	}
	img_free(&m->alpha);
	if (!bw.data) {
		/* no backdrop seen bare: the swatch is opaque where it was shot */
		if (info)
			json_object_set_new(info, "backdrops", json_string("none seen bare: opaque"));
		rc = 0;
		goto out;
	}
	if (matte_triangulate(&iw, &ib, &bw, &bb, &m->alpha, err))
		goto out;
	if (matte_fill(m, err))
		goto out;
	if (info) {
		const float *a = m->alpha.data;
		double sum = 0;
		size_t open = 0, n = (size_t)w * h;
		for (size_t i = 0; i < n; i++) {
			sum += a[i];
			open += a[i] < 0.5f;
		}
		json_object_set_new(info, "backdrops", json_string(cw && cb ? "clean frames" : "estimated"));
		if (bare >= 0)
			json_object_set_new(info, "bare_fraction", json_real(bare));
		json_object_set_new(info, "mean", json_real(sum / (double)n));
		json_object_set_new(info, "open_fraction", json_real((double)open / (double)n));
	}
	rc = 1;
out:
	img_free(&iw);
	img_free(&ib);
	img_free(&bw);
	img_free(&bb);
	return rc;
}
