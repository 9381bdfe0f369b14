/* flatten.c: removing the low frequencies a real rig leaves in normals and albedo. */
#include "solve/flatten.h"

#include <math.h>
#include <string.h>

#include "img/cv.h"
#include "util/alloc.h"

/* A Gaussian blur for the large sigmas flattening uses (tens to hundreds of pixels): the
 * image is area-averaged down by a factor of about sigma / FLATTEN_TAPS_PER_SIGMA, blurred
 * there, and interpolated back up. What is kept lies far below the reduced grid's Nyquist
 * frequency, so the result matches the full-size blur closely, at a cost that no longer
 * grows with sigma (a 24 MP map with sigma 250 took minutes at full size). */
#define FLATTEN_TAPS_PER_SIGMA 4.0
static int low_pass(const struct img *src, double sigma, struct img *out, struct sw_err *err)
{
	int f = (int)(sigma / FLATTEN_TAPS_PER_SIGMA);
	if (f < 2)
		return cvw_gaussian_blur(src, out, sigma, 0, err);
	int sw = (src->w + f - 1) / f, sh = (src->h + f - 1) / f;
	struct img small, blurred;
	if (cvw_resize(src, &small, sw, sh, err))
		return -1;
	/* The reduced grid's scale differs from f by the rounding up of its size. */
	double sx = (double)src->w / sw, sy = (double)src->h / sh;
	int rc = cvw_gaussian_blur(&small, &blurred, sigma / (0.5 * (sx + sy)), 0, err);
	img_free(&small);
	if (rc)
		return -1;
	rc = cvw_resize(&blurred, out, src->w, src->h, err);
	img_free(&blurred);
	return rc;
}

/* A 4-channel image (weight * value[0..2], weight) blurred: the normalised convolution. */
static int weighted_blur(const struct img *m, const float *weight, double sigma, struct img *out,
			 struct sw_err *err)
{
	struct img tmp;
	if (img_alloc(&tmp, m->w, m->h, 4, IMG_F32, err))
		return -1;
	size_t np = (size_t)m->w * (size_t)m->h;
	const float *s = m->data;
	float *d = tmp.data;
	for (size_t i = 0; i < np; i++) {
		float wt = weight ? weight[i] : 1.0f;
		for (int c = 0; c < 3; c++)
			d[4 * i + (size_t)c] = wt * s[3 * i + (size_t)c];
		d[4 * i + 3] = wt;
	}
	int rc = low_pass(&tmp, sigma, out, err);
	img_free(&tmp);
	return rc;
}

int flatten_normals(struct img *normal, const float *weight, double sigma, struct sw_err *err)
{
	if (normal->type != IMG_F32 || normal->c != 3)
		return sw_err_set(err, "flatten: the normal map must be float RGB");
	if (!(sigma > 0))
		return sw_err_set(err, "flatten: sigma must be positive (got %g)", sigma);
	struct img b;
	if (weighted_blur(normal, weight, sigma, &b, err))
		return sw_err_prefix(err, "flatten normals");
	size_t np = (size_t)normal->w * (size_t)normal->h;
	float *n = normal->data;
	const float *bl = b.data;
	for (size_t i = 0; i < np; i++) {
		if (weight && !(weight[i] > 0))
			continue;
		float bw = bl[4 * i + 3];
		if (!(bw > 1e-6f))
			continue;
		double bx = bl[4 * i] / bw, by = bl[4 * i + 1] / bw, bz = bl[4 * i + 2] / bw;
		double l = sqrt(bx * bx + by * by + bz * bz);
		if (!(l > 1e-9))
			continue;
		bx /= l;
		by /= l;
		bz /= l;
		if (bz < -0.999)
			continue;
		/* R takes B to z: axis v = B x z = (by, -bx, 0), cos = bz;
		 * R N = N + v x N + v x (v x N) / (1 + bz) */
		double vx = by, vy = -bx;
		double nx = n[3 * i], ny = n[3 * i + 1], nz = n[3 * i + 2];
		double cx = vy * nz, cy = -vx * nz, cz = vx * ny - vy * nx;      /* v x N */
		double ccx = vy * cz, ccy = -vx * cz, ccz = vx * cy - vy * cx;   /* v x (v x N) */
		double k = 1.0 / (1.0 + bz);
		double ox = nx + cx + ccx * k, oy = ny + cy + ccy * k, oz = nz + cz + ccz * k;
		double ol = sqrt(ox * ox + oy * oy + oz * oz);
		if (ol > 1e-12) {
			n[3 * i] = (float)(ox / ol);
			n[3 * i + 1] = (float)(oy / ol);
			n[3 * i + 2] = (float)(oz / ol);
		}
	}
	img_free(&b);
	return 0;
}

int flatten_albedo(struct img *albedo, const float *weight, double sigma, struct sw_err *err)
{
	if (albedo->type != IMG_F32 || albedo->c != 3)
		return sw_err_set(err, "flatten: the albedo map must be float RGB");
	if (!(sigma > 0))
		return sw_err_set(err, "flatten: sigma must be positive (got %g)", sigma);
	struct img b;
	if (weighted_blur(albedo, weight, sigma, &b, err))
		return sw_err_prefix(err, "flatten albedo");
	size_t np = (size_t)albedo->w * (size_t)albedo->h;
	float *a = albedo->data;
	const float *bl = b.data;
	double mean[3] = { 0, 0, 0 }, ws = 0;
	for (size_t i = 0; i < np; i++) {
		float wt = weight ? weight[i] : 1.0f;
		for (int c = 0; c < 3; c++)
			mean[c] += wt * a[3 * i + (size_t)c];
		ws += wt;
	}
	if (ws > 0)
		for (int c = 0; c < 3; c++)
			mean[c] /= ws;
	for (size_t i = 0; i < np; i++) {
		if (weight && !(weight[i] > 0))
			continue;
		float bw = bl[4 * i + 3];
		if (!(bw > 1e-6f))
			continue;
		for (int c = 0; c < 3; c++) {
			double low = bl[4 * i + (size_t)c] / bw;
			if (low > 1e-6 * (mean[c] + 1e-12))
				a[3 * i + (size_t)c] = (float)(a[3 * i + (size_t)c] * mean[c] / low);
		}
	}
	img_free(&b);
	return 0;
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
	double best = 0, bestp = 0;
	struct sw_err err;
	struct img sp[3] = { { 0 } };
	int nch = map->c >= 3 ? 3 : 1;
	double power_sum[1] = { 0 };
	(void)power_sum;
	float *acc = sw_xcalloc((size_t)side * (size_t)side, sizeof(float));
	for (int c = 0; c < nch; c++) {
		struct img crop;
		if (img_alloc(&crop, side, side, 1, IMG_F32, &err))
			goto out;
		float *d = crop.data;
		double mean = 0;
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++) {
				size_t i = (size_t)(y + y0) * (size_t)map->w + (size_t)(x + x0);
				float v = ((const float *)map->data)[i * (size_t)map->c + (size_t)c];
				if (weight && !(weight[i] > 0))
					v = 0;
				d[y * side + x] = v;
				mean += v;
			}
		mean /= (double)side * side;
		/* remove the mean and taper with a Hann window against edge leakage */
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++) {
				double hw = (0.5 - 0.5 * cos(2 * M_PI * x / side)) * (0.5 - 0.5 * cos(2 * M_PI * y / side));
				d[y * side + x] = (float)((d[y * side + x] - mean) * hw);
			}
		int rc = cvw_dft(&crop, &sp[c], 0, &err);
		img_free(&crop);
		if (rc)
			goto out;
		const float *s = sp[c].data;
		for (int i = 0; i < side * side; i++)
			acc[i] += s[2 * i] * s[2 * i] + s[2 * i + 1] * s[2 * i + 1];
	}
	/* the strongest frequency whose period is between 3 px and a quarter of the crop */
	for (int v = 0; v < side; v++)
		for (int u = 0; u < side; u++) {
			int fu = u <= side / 2 ? u : u - side, fv = v <= side / 2 ? v : v - side;
			double fr = sqrt((double)fu * fu + (double)fv * fv);
			if (fr < 4 || fr > side / 3.0)
				continue;
			if (acc[v * side + u] > best) {
				best = acc[v * side + u];
				bestp = side / fr;
			}
		}
out:
	for (int c = 0; c < 3; c++)
		img_free(&sp[c]);
	free(acc);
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
