/* height.c: Frankot-Chellappa integration of a normal field (height.h). The least-squares
 * surface whose gradient is closest to the normals' slopes, found in the Fourier domain:
 * H = -i (wx P + wy Q) / (wx^2 + wy^2), with P, Q the spectra of the slopes. */
#include "solve/height.h"

#include <math.h>

#include "img/cv.h"

int height_from_normals(const struct img *normal, struct img *height, struct sw_err *err)
{
	if (normal->type != IMG_F32 || normal->c < 3)
		return sw_err_set(err, "height: needs a 3-channel float normal map");
	int w = normal->w, h = normal->h;
	struct img p = { 0 }, q = { 0 }, fp = { 0 }, fq = { 0 }, spec = { 0 };
	int rc = -1;
	if (img_alloc(&p, w, h, 1, IMG_F32, err) || img_alloc(&q, w, h, 1, IMG_F32, err))
		goto out;
	float *pd = p.data, *qd = q.data;
	for (size_t i = 0; i < (size_t)w * h; i++) {
		const float *n = (const float *)normal->data + i * normal->c;
		double nz = n[2] > 0.1 ? n[2] : 0.1;
		/* slopes along x (columns) and along rows (down); the normal's y points up */
		double sx = -n[0] / nz, sr = n[1] / nz;
		pd[i] = (float)(sx > 10 ? 10 : sx < -10 ? -10 : sx);
		qd[i] = (float)(sr > 10 ? 10 : sr < -10 ? -10 : sr);
	}
	if (cvw_dft(&p, &fp, 0, err) || cvw_dft(&q, &fq, 0, err))
		goto out;
	img_free(&p);
	img_free(&q);
	if (img_alloc(&spec, w, h, 2, IMG_F32, err))
		goto out;
	float *P = fp.data, *Q = fq.data, *H = spec.data;
	for (int y = 0; y < h; y++) {
		int ky = y <= h / 2 ? y : y - h;
		double wy = 2.0 * M_PI * ky / h;
		for (int x = 0; x < w; x++) {
			int kx = x <= w / 2 ? x : x - w;
			double wx = 2.0 * M_PI * kx / w;
			size_t i = 2 * ((size_t)y * w + x);
			double d = wx * wx + wy * wy;
			if (d <= 0) {
				H[i] = H[i + 1] = 0;
				continue;
			}
			/* -i (wx P + wy Q) / d */
			double re = wx * P[i] + wy * Q[i], im = wx * P[i + 1] + wy * Q[i + 1];
			H[i] = (float)(im / d);
			H[i + 1] = (float)(-re / d);
		}
	}
	if (cvw_dft(&spec, height, 1, err))
		goto out;
	rc = 0;
out:
	img_free(&p);
	img_free(&q);
	img_free(&fp);
	img_free(&fq);
	img_free(&spec);
	return rc ? sw_err_prefix(err, "height") : 0;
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
