/* test_flatten.c: flattening (src/solve/flatten.c) against the method it evaluates, written
 * here the plain way with OpenCV (cv::resize INTER_AREA down by sigma / 4, Gaussian blur,
 * INTER_LINEAR up, on full-size weighted 4-channel images; the full-size blur below 8 px):
 * on a tilted, unevenly lit weave with a weight map that has holes, at sizes whose reduced
 * grid does not divide them, for 1 and 3 threads, normals and albedo together and apart.
 * The normals must agree within 0.001 degree and the albedo within 1e-5 (relative); the
 * weave period must be the reference's; the errors are printed. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "img/cv.h"
#include "solve/flatten.h"

/* ---- the reference ---- */

static void ref_low_pass(const struct img *src, double sigma, struct img *out)
{
	struct sw_err err;
	int f = (int)(sigma / 4.0);
	if (f < 2) {
		assert_int_equal(cvw_gaussian_blur(src, out, sigma, 0, &err), 0);
		return;
	}
	int sw = (src->w + f - 1) / f, sh = (src->h + f - 1) / f;
	struct img small, blurred;
	assert_int_equal(cvw_resize(src, &small, sw, sh, &err), 0);
	double sx = (double)src->w / sw, sy = (double)src->h / sh;
	assert_int_equal(cvw_gaussian_blur(&small, &blurred, sigma / (0.5 * (sx + sy)), 0, &err), 0);
	img_free(&small);
	assert_int_equal(cvw_resize(&blurred, out, src->w, src->h, &err), 0);
	img_free(&blurred);
}

static void ref_blur(const struct img *m, const float *weight, double sigma, struct img *out)
{
	struct img tmp;
	assert_int_equal(img_alloc(&tmp, m->w, m->h, 4, IMG_F32, NULL), 0);
	size_t np = (size_t)m->w * m->h;
	const float *s = m->data;
	float *d = tmp.data;
	for (size_t i = 0; i < np; i++) {
		float wt = weight ? weight[i] : 1.0f;
		for (int c = 0; c < 3; c++)
			d[4 * i + c] = wt * s[3 * i + c];
		d[4 * i + 3] = wt;
	}
	ref_low_pass(&tmp, sigma, out);
	img_free(&tmp);
}

static void ref_normals(struct img *normal, const float *weight, double sigma)
{
	struct img b;
	ref_blur(normal, weight, sigma, &b);
	float *n = normal->data;
	const float *bl = b.data;
	for (size_t i = 0; i < (size_t)normal->w * normal->h; i++) {
		if (weight && !(weight[i] > 0))
			continue;
		float bw = bl[4 * i + 3];
		if (!(bw > 1e-6f))
			continue;
		double bx = bl[4 * i] / bw, by = bl[4 * i + 1] / bw, bz = bl[4 * i + 2] / bw;
		double l = sqrt(bx * bx + by * by + bz * bz);
		bx /= l;
		by /= l;
		bz /= l;
		if (!(l > 1e-9) || bz < -0.999)
			continue;
		double vx = by, vy = -bx, nx = n[3 * i], ny = n[3 * i + 1], nz = n[3 * i + 2];
		double cx = vy * nz, cy = -vx * nz, cz = vx * ny - vy * nx;
		double ccx = vy * cz, ccy = -vx * cz, ccz = vx * cy - vy * cx, k = 1.0 / (1.0 + bz);
		double ox = nx + cx + ccx * k, oy = ny + cy + ccy * k, oz = nz + cz + ccz * k;
		double ol = sqrt(ox * ox + oy * oy + oz * oz);
		n[3 * i] = (float)(ox / ol);
		n[3 * i + 1] = (float)(oy / ol);
		n[3 * i + 2] = (float)(oz / ol);
	}
	img_free(&b);
}

static void ref_albedo(struct img *albedo, const float *weight, double sigma)
{
	struct img b;
	ref_blur(albedo, weight, sigma, &b);
	size_t np = (size_t)albedo->w * albedo->h;
	float *a = albedo->data;
	const float *bl = b.data;
	double mean[3] = { 0, 0, 0 }, ws = 0;
	for (size_t i = 0; i < np; i++) {
		float wt = weight ? weight[i] : 1.0f;
		for (int c = 0; c < 3; c++)
			mean[c] += wt * a[3 * i + c];
		ws += wt;
	}
	for (int c = 0; c < 3; c++)
		mean[c] /= ws;
	for (size_t i = 0; i < np; i++) {
		if ((weight && !(weight[i] > 0)) || !(bl[4 * i + 3] > 1e-6f))
			continue;
		for (int c = 0; c < 3; c++) {
			double low = bl[4 * i + c] / bl[4 * i + 3];
			if (low > 1e-6 * (mean[c] + 1e-12))
				a[3 * i + c] = (float)(a[3 * i + c] * mean[c] / low);
		}
	}
	img_free(&b);
}

/* The spectrum's strongest period the plain way (cv::dft per channel). */
static double ref_period(const struct img *map, const float *weight)
{
	int side = 16, lim = map->w < map->h ? map->w : map->h;
	while (side * 2 <= lim && side < 512)
		side *= 2;
	int x0 = (map->w - side) / 2, y0 = (map->h - side) / 2;
	double *acc = calloc((size_t)side * side, sizeof *acc), best = 0, bestp = 0;
	struct sw_err err;
	for (int c = 0; c < (map->c >= 3 ? 3 : 1); c++) {
		struct img crop, sp;
		assert_int_equal(img_alloc(&crop, side, side, 1, IMG_F32, NULL), 0);
		float *d = crop.data;
		double mean = 0;
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++) {
				size_t i = (size_t)(y + y0) * map->w + (size_t)(x + x0);
				float v = ((const float *)map->data)[i * map->c + c];
				d[y * side + x] = weight && !(weight[i] > 0) ? 0 : v;
				mean += d[y * side + x];
			}
		mean /= (double)side * side;
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++)
				d[y * side + x] = (float)((d[y * side + x] - mean) * (0.5 - 0.5 * cos(2 * M_PI * x / side)) *
							  (0.5 - 0.5 * cos(2 * M_PI * y / side)));
		assert_int_equal(cvw_dft(&crop, &sp, 0, &err), 0);
		const float *s = sp.data;
		for (int i = 0; i < side * side; i++)
			acc[i] += s[2 * i] * s[2 * i] + s[2 * i + 1] * s[2 * i + 1];
		img_free(&crop);
		img_free(&sp);
	}
	for (int v = 0; v < side; v++)
		for (int u = 0; u < side; u++) {
			int fu = u <= side / 2 ? u : u - side, fv = v <= side / 2 ? v : v - side;
			double fr = sqrt((double)fu * fu + (double)fv * fv);
			if (fr >= 4 && fr <= side / 3.0 && acc[v * side + u] > best) {
				best = acc[v * side + u];
				bestp = side / fr;
			}
		}
	free(acc);
	return bestp;
}

/* ---- the maps ---- */

static void make_maps(int w, int h, struct img *n, struct img *a, float **weight)
{
	assert_int_equal(img_alloc(n, w, h, 3, IMG_F32, NULL), 0);
	assert_int_equal(img_alloc(a, w, h, 3, IMG_F32, NULL), 0);
	*weight = malloc(sizeof(float) * (size_t)w * h);
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			double gx = 0.35 * sin(2 * M_PI * x / 9.3), gy = 0.35 * sin(2 * M_PI * y / 7.1 + 1);
			double t = 0.2 * sin(M_PI * x / w - M_PI / 2) + 0.07 * y / h;
			double l = sqrt(gx * gx + gy * gy + 1), nx = gx / l, nz = 1 / l;
			float *p = img_f32(n, x, y), *q = img_f32(a, x, y);
			p[0] = (float)(nx * cos(t) + nz * sin(t));
			p[1] = (float)(gy / l);
			p[2] = (float)(-nx * sin(t) + nz * cos(t));
			for (int c = 0; c < 3; c++)
				q[c] = (float)((0.4 + 0.2 * ((x / 9 + y / 7) % 2) + 0.05 * c) * (1.0 - 0.4 * x / w));
			/* holes: a disc with no solve and a stripe outside the swatch */
			int hole = hypot(x - 0.3 * w, y - 0.6 * h) < 0.08 * w || x > w - 7;
			(*weight)[(size_t)y * w + x] = hole ? 0.0f : 1.0f;
		}
}

static double angle(const float *p, const float *q)
{
	double d = (double)p[0] * q[0] + (double)p[1] * q[1] + (double)p[2] * q[2];
	d /= sqrt(((double)p[0] * p[0] + (double)p[1] * p[1] + (double)p[2] * p[2]) *
		  ((double)q[0] * q[0] + (double)q[1] * q[1] + (double)q[2] * q[2]));
	return acos(d > 1 ? 1 : d) * 180 / M_PI;
}

/* One case of the comparison with the reference: maps of w x h, flattened at sigma over
 * threads threads, normals and albedo in one call (together) or one at a time, with the
 * confidence weight or none. */
struct fcase {
	int w, h;
	double sigma;
	int threads;
	int together, weighted;
};

static void check(struct fcase k)
{
	struct img n0, a0, n1, a1;
	float *wt;
	make_maps(k.w, k.h, &n0, &a0, &wt);
	const float *weight = k.weighted ? wt : NULL;
	assert_int_equal(img_copy(&n0, &n1, NULL), 0);
	assert_int_equal(img_copy(&a0, &a1, NULL), 0);
	struct sw_err err = { { 0 }, 0 };
	if (k.together) {
		assert_int_equal(flatten_maps(&n1, &a1, weight, k.sigma, k.threads, &err), 0);
	} else {
		assert_int_equal(flatten_maps(&n1, NULL, weight, k.sigma, k.threads, &err), 0);
		assert_int_equal(flatten_maps(NULL, &a1, weight, k.sigma, k.threads, &err), 0);
	}
	struct img nr, ar;
	assert_int_equal(img_copy(&n0, &nr, NULL), 0);
	assert_int_equal(img_copy(&a0, &ar, NULL), 0);
	ref_normals(&nr, weight, k.sigma);
	ref_albedo(&ar, weight, k.sigma);
	double amax = 0, asum = 0, rmax = 0, moved = 0;
	size_t cnt = (size_t)k.w * k.h;
	for (size_t i = 0; i < cnt; i++) {
		const float *p = (const float *)n1.data + 3 * i, *q = (const float *)nr.data + 3 * i;
		double e = angle(p, q);
		asum += e;
		amax = e > amax ? e : amax;
		moved += angle(q, (const float *)n0.data + 3 * i);
		for (int c = 0; c < 3; c++) {
			double r = fabs(((const float *)a1.data)[3 * i + c] / ((const float *)ar.data)[3 * i + c] - 1);
			rmax = r > rmax ? r : rmax;
		}
	}
	printf("flatten %dx%d sigma %.1f, %d threads, %s, %s: normals vs reference mean %.2e max %.2e deg "
	       "(flattening turned them %.2f deg on average); albedo max relative difference %.2e\n",
	       k.w, k.h, k.sigma, k.threads, k.together ? "together" : "one at a time",
	       k.weighted ? "weighted" : "no weight",
	       asum / cnt, amax, moved / cnt, rmax);
	assert_true(moved / cnt > 1.0); /* the case flattens something */
	assert_true(amax < 0.001);
	assert_true(rmax < 1e-5);
	double p1 = flatten_weave_period(&n0, weight), p0 = ref_period(&n0, weight);
	printf("weave period %.4f px, reference %.4f px\n", p1, p0);
	assert_true(fabs(p1 - p0) < 1e-9);
	img_free(&n0);
	img_free(&a0);
	img_free(&n1);
	img_free(&a1);
	img_free(&nr);
	img_free(&ar);
	free(wt);
}

static void test_reduced(void **state)
{
	(void)state;
	/* f = 10: a 50 x 34 grid over 500 x 333 */
	check((struct fcase){ .w = 500, .h = 333, .sigma = 40, .threads = 1, .together = 1, .weighted = 1 });
	check((struct fcase){ .w = 500, .h = 333, .sigma = 40, .threads = 3, .together = 0, .weighted = 1 });
	/* f = 9, sizes prime to it */
	check((struct fcase){ .w = 613, .h = 401, .sigma = 37.5, .threads = 2, .together = 1, .weighted = 0 });
	/* one cell row per block and then some */
	check((struct fcase){ .w = 257, .h = 700, .sigma = 130, .threads = 3, .together = 1, .weighted = 1 });
}

static void test_full_size(void **state)
{
	(void)state;
	/* sigma under 8 px: the blur at full size */
	check((struct fcase){ .w = 160, .h = 120, .sigma = 6, .threads = 1, .together = 1, .weighted = 1 });
	check((struct fcase){ .w = 160, .h = 120, .sigma = 6, .threads = 2, .together = 0, .weighted = 0 });
}

static void test_errors(void **state)
{
	(void)state;
	struct img n, a, one;
	float *wt;
	make_maps(40, 30, &n, &a, &wt);
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(flatten_maps(&n, &a, wt, 0, 0, &err), -1);
	assert_non_null(strstr(err.msg, "sigma"));
	assert_int_equal(img_alloc(&one, 40, 30, 1, IMG_F32, NULL), 0);
	assert_int_equal(flatten_maps(&one, NULL, wt, 10, 0, &err), -1);
	assert_non_null(strstr(err.msg, "normal"));
	img_free(&one);
	assert_int_equal(img_alloc(&one, 41, 30, 3, IMG_F32, NULL), 0);
	assert_int_equal(flatten_maps(&n, &one, wt, 10, 0, &err), -1);
	assert_non_null(strstr(err.msg, "41x30"));
	img_free(&one);
	img_free(&n);
	img_free(&a);
	free(wt);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_reduced),
		cmocka_unit_test(test_full_size),
		cmocka_unit_test(test_errors),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
