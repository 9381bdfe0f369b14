/* flatten.c: removing the low frequencies a real rig leaves in normals and albedo.
 *
 * The weighted Gaussian blur (normalised convolution) is evaluated on a reduced grid: the
 * weighted maps are area-averaged down by a factor f of about sigma / FLATTEN_TAPS_PER_SIGMA,
 * blurred there, and interpolated back up (bilinear). What is kept lies far below the reduced
 * grid's Nyquist frequency, so the result matches the full-size blur closely, at a cost that
 * does not grow with sigma. The reduction is OpenCV's INTER_AREA and the interpolation its
 * INTER_LINEAR (cv::resize), done here in two passes over row blocks on every core, normals
 * and albedo together, with no image-sized temporary: the first pass sums each block of
 * source rows into the reduced grid's cells, the second interpolates each row of the blurred
 * grid on the fly and rotates (or scales) the pixels of that row. */
#include "solve/flatten.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "img/cv.h"
#include "solve/fft.h"
#include "solve/par.h"
#include "solve/resample.h"
#include "util/alloc.h"

#define FLATTEN_TAPS_PER_SIGMA 4.0
#define NCH 8 /* row sums per cell: weight * normal (3), weight, weight * albedo (3), weight */

struct flat {
	struct img *normal, *albedo; /* NULL: not flattened */
	const float *weight;
	int w, h, sw, sh, threads;
	int rows_per_block;       /* cell rows per block of the first pass */
	struct area_axis ax, ay;
	struct img sn, sa;        /* the reduced grids (sw x sh, 4 channels: weight * map, weight) */
	double *rowacc;           /* per worker: sw x NCH */
	double *mean;             /* per block: weight * albedo (3), weight */
	struct img gn, ga;        /* the blurred grids (4 channels each) */
	struct lin_axis lx, ly;
	float *rowv;              /* per worker: sw x NCH */
	float *rowbuf;            /* per worker: R_COUNT planes of a row (pass 2) */
	float amean[3];
};

/* Pass 1: the cells of rows [cy0, cy0 + rows_per_block). */
static void reduce_block(void *ctx, int b, int worker)
{
	struct flat *F = ctx;
	const int w = F->w, sw = F->sw;
	const int cy0 = b * F->rows_per_block;
	const int cy1 = cy0 + F->rows_per_block < F->sh ? cy0 + F->rows_per_block : F->sh;
	double *acc = F->rowacc + (size_t)worker * sw * NCH, *mean = F->mean + (size_t)b * 4;
	mean[0] = mean[1] = mean[2] = mean[3] = 0;
	const float *nd = F->normal ? F->normal->data : NULL, *ad = F->albedo ? F->albedo->data : NULL;
	for (int y = 0; y < F->h; y++) {
		const int *yc = F->ay.c + 2 * y;
		int in0 = yc[0] >= cy0 && yc[0] < cy1, in1 = yc[1] >= cy0 && yc[1] < cy1;
		if (!in0 && !in1)
			continue;
		memset(acc, 0, (size_t)sw * NCH * sizeof(double));
		/* the albedo's mean: each row once, by the block holding its first cell */
		int own = in0;
		double m0 = 0, m1 = 0, m2 = 0, m3 = 0;
		for (int x = 0; x < w; x++) {
			size_t i = (size_t)y * w + x;
			float wt = F->weight ? F->weight[i] : 1.0f;
			double v[NCH] = { 0 };
			if (nd) {
				v[0] = wt * nd[3 * i];
				v[1] = wt * nd[3 * i + 1];
				v[2] = wt * nd[3 * i + 2];
			}
			v[3] = wt;
			if (ad) {
				v[4] = wt * ad[3 * i];
				v[5] = wt * ad[3 * i + 1];
				v[6] = wt * ad[3 * i + 2];
				v[7] = wt;
				if (own) {
					m0 += v[4];
					m1 += v[5];
					m2 += v[6];
					m3 += wt;
				}
			}
			const int *xc = F->ax.c + 2 * x;
			const float *xa = F->ax.a + 2 * x;
			double *a0 = acc + (size_t)xc[0] * NCH;
			for (int k = 0; k < NCH; k++)
				a0[k] += xa[0] * v[k];
			if (xc[1] >= 0) {
				double *a1 = acc + (size_t)xc[1] * NCH;
				for (int k = 0; k < NCH; k++)
					a1[k] += xa[1] * v[k];
			}
		}
		if (own) {
			mean[0] += m0;
			mean[1] += m1;
			mean[2] += m2;
			mean[3] += m3;
		}
		for (int e = 0; e < 2; e++) {
			int cy = yc[e];
			if (cy < cy0 || cy >= cy1)
				continue;
			double beta = F->ay.a[2 * y + e];
			for (int m = 0; m < 2; m++) {
				struct img *g = m ? &F->sa : &F->sn;
				if (!g->data)
					continue;
				float *gr = (float *)g->data + (size_t)cy * sw * 4;
				for (int cx = 0; cx < sw; cx++)
					for (int c = 0; c < 4; c++)
						gr[4 * cx + c] += (float)(beta * acc[(size_t)cx * NCH + 4 * m + c]);
			}
		}
	}
}

/* ---- pass 2, eight pixels at a time (GCC/Clang vector extensions) ---- */

typedef float v8 __attribute__((vector_size(8 * sizeof(float))));
typedef int v8i __attribute__((vector_size(8 * sizeof(int))));
typedef unsigned v8u __attribute__((vector_size(8 * sizeof(unsigned))));
typedef float v8_mem __attribute__((vector_size(8 * sizeof(float)), aligned(4), may_alias));
#define LD(p) (*(const v8_mem *)(p))
#define ST(p, v) (*(v8_mem *)(p) = (v))

/* (Macros, not functions: 32-byte vectors as arguments would change the ABI between the
 * clones.) m ? a : b, lane by lane, for a mask m of all-ones or zero lanes. */
#define SEL(m, a, b) ((v8)(((v8i)(a) & (m)) | ((v8i)(b) & ~(m))))

/* 1 / sqrt(x) for normal positive x: the classic bit estimate and two Newton steps (relative
 * error under 1e-7, the float rounding). */
#define RSQRT(x)                                                                                   \
	({                                                                                         \
		v8 x_ = (x), y_ = (v8)(0x5f3759dfu - ((v8u)x_ >> 1));                             \
		y_ = y_ * (1.5f - 0.5f * x_ * y_ * y_);                                            \
		y_ * (1.5f - 0.5f * x_ * y_ * y_);                                                 \
	})

/* Per worker, one row in planes: the interpolated low-pass B (8 channels), the maps' channels
 * and the weight, each padded to a multiple of 8 pixels. */
enum { R_B = 0, R_N = 8, R_A = 11, R_W = 14, R_COUNT = 15 };

/* Normals: each is turned by the rotation that takes its blurred neighbourhood B to z (axis
 * v = B x z = (by, -bx, 0), cos = bz: R N = N + v x N + v x (v x N) / (1 + bz)), where the
 * weight and B allow it. */
PAR_CLONES
static void turn_row(int n8, float *restrict rb, float *restrict nx, float *restrict ny, float *restrict nz,
		     const float *restrict wt)
{
	for (int x = 0; x < n8; x += 8) {
		v8 bw = LD(rb + 3 * (size_t)n8 + x), ibw = 1.0f / bw;
		v8 bx = LD(rb + x) * ibw, by = LD(rb + (size_t)n8 + x) * ibw, bz = LD(rb + 2 * (size_t)n8 + x) * ibw;
		v8 l2 = bx * bx + by * by + bz * bz, il = RSQRT(l2);
		bx *= il;
		by *= il;
		bz *= il;
		v8i ok = (LD(wt + x) > 0) & (bw > 1e-6f) & (l2 > 1e-18f) & (bz >= -0.999f);
		v8 vx = by, vy = -bx, px = LD(nx + x), py = LD(ny + x), pz = LD(nz + x);
		v8 cx = vy * pz, cy = -vx * pz, cz = vx * py - vy * px;
		v8 ccx = vy * cz, ccy = -vx * cz, ccz = vx * cy - vy * cx;
		v8 k = 1.0f / (1.0f + bz);
		v8 ox = px + cx + ccx * k, oy = py + cy + ccy * k, oz = pz + cz + ccz * k;
		v8 ol2 = ox * ox + oy * oy + oz * oz, iol = RSQRT(ol2);
		ok &= ol2 > 1e-24f;
		ST(nx + x, SEL(ok, ox * iol, px));
		ST(ny + x, SEL(ok, oy * iol, py));
		ST(nz + x, SEL(ok, oz * iol, pz));
	}
}

/* Albedo: each channel times its mean over its blurred self, where that is not ~0. */
PAR_CLONES
static void scale_row(int n8, const float *restrict rb, float *restrict a0, float *restrict a1, float *restrict a2,
		      const float *restrict wt, const float *restrict mean)
{
	float *a[3] = { a0, a1, a2 };
	for (int x = 0; x < n8; x += 8) {
		v8 bw = LD(rb + 7 * (size_t)n8 + x), ibw = 1.0f / bw;
		v8i ok = (LD(wt + x) > 0) & (bw > 1e-6f);
		for (int c = 0; c < 3; c++) {
			v8 low = LD(rb + (size_t)(4 + c) * n8 + x) * ibw, v = LD(a[c] + x);
			v8i okc = ok & (low > 1e-6f * (mean[c] + 1e-12f));
			ST(a[c] + x, SEL(okc, v * mean[c] / low, v));
		}
	}
}

/* The blurred grid's row interpolated to the pixels of one row: per span of pixels that read
 * the same two cells, B = (1 - fx) r0 + fx r1. */
PAR_CLONES
static void interp_row(const struct lin_axis *lx, int w, int n8, int sw, const float *restrict rv, int c0, int c1,
		       float *restrict rb)
{
	int x = 0;
	while (x < w) {
		const int k = lx->k[x], k1 = k + 1 < sw ? k + 1 : k;
		int e = x + 1;
		while (e < w && lx->k[e] == k)
			e++;
		for (int c = c0; c < c1; c++) {
			const float r0 = rv[(size_t)k * NCH + c], r1 = rv[(size_t)k1 * NCH + c];
			float *d = rb + (size_t)c * n8;
			int i = x;
			for (; i + 8 <= e; i += 8) {
				v8 f = LD(lx->f + i);
				ST(d + i, (1.0f - f) * r0 + f * r1);
			}
			for (; i < e; i++)
				d[i] = (1.0f - lx->f[i]) * r0 + lx->f[i] * r1;
		}
		x = e;
	}
	for (int c = c0; c < c1; c++)
		for (int i = w; i < n8; i++)
			rb[(size_t)c * n8 + i] = 0;
}

/* Pass 2: output rows [32 b, 32 b + 32). */
#define APPLY_ROWS 32
static void apply_block(void *ctx, int b, int worker)
{
	struct flat *F = ctx;
	const int w = F->w, sw = F->sw, n8 = (w + 7) / 8 * 8;
	float *rv = F->rowv + (size_t)worker * sw * NCH;
	float *rb = F->rowbuf + (size_t)worker * R_COUNT * n8;
	float *wt = rb + (size_t)R_W * n8, *pn = rb + (size_t)R_N * n8, *pa = rb + (size_t)R_A * n8;
	const float *gn = F->gn.data, *ga = F->ga.data;
	float *nd = F->normal ? F->normal->data : NULL, *ad = F->albedo ? F->albedo->data : NULL;
	for (int y = b * APPLY_ROWS; y < (b + 1) * APPLY_ROWS && y < F->h; y++) {
		int k0 = F->ly.k[y], k1 = k0 + 1 < F->sh ? k0 + 1 : k0;
		float fy = F->ly.f[y], gy = 1.0f - fy;
		for (int cx = 0; cx < sw; cx++)
			for (int c = 0; c < 4; c++) {
				size_t i0 = ((size_t)k0 * sw + cx) * 4 + c, i1 = ((size_t)k1 * sw + cx) * 4 + c;
				if (gn)
					rv[(size_t)cx * NCH + c] = gy * gn[i0] + fy * gn[i1];
				if (ga)
					rv[(size_t)cx * NCH + 4 + c] = gy * ga[i0] + fy * ga[i1];
			}
		interp_row(&F->lx, w, n8, sw, rv, gn ? 0 : 4, ga ? 8 : 4, rb);
		for (int x = 0; x < n8; x++)
			wt[x] = x >= w ? 0.0f : F->weight ? F->weight[(size_t)y * w + x] : 1.0f;
		for (int m = 0; m < 2; m++) {
			float *d = m ? ad : nd, *p = m ? pa : pn;
			if (!d)
				continue;
			d += (size_t)y * w * 3;
			for (int x = 0; x < w; x++)
				for (int c = 0; c < 3; c++)
					p[(size_t)c * n8 + x] = d[3 * x + c];
			for (int x = w; x < n8; x++)
				for (int c = 0; c < 3; c++)
					p[(size_t)c * n8 + x] = 0;
			if (m)
				scale_row(n8, rb, p, p + n8, p + 2 * (size_t)n8, wt, F->amean);
			else
				turn_row(n8, rb, p, p + n8, p + 2 * (size_t)n8, wt);
			for (int x = 0; x < w; x++)
				for (int c = 0; c < 3; c++)
					d[3 * x + c] = p[(size_t)c * n8 + x];
		}
	}
}

static int check_map(const struct img *m, const char *what, struct sw_err *err)
{
	if (m && (m->type != IMG_F32 || m->c != 3))
		return sw_err_set(err, "flatten: the %s map must be float RGB", what);
	return 0;
}

/* Blurs one reduced grid (sums) into out and frees the sums. */
static int blur_grid(struct img *sums, double sigma_s, struct img *out, struct sw_err *err)
{
	int rc = cvw_gaussian_blur(sums, out, sigma_s, 0, err);
	img_free(sums);
	return rc;
}

/* Normals and albedo (either may be NULL) flattened with one weight and sigma. */
static int flatten_run(struct img *normal, struct img *albedo, const float *weight, double sigma, int threads,
		       struct sw_err *err)
{
	const struct img *ref = normal ? normal : albedo;
	struct flat F;
	memset(&F, 0, sizeof F);
	F.normal = normal;
	F.albedo = albedo;
	F.weight = weight;
	F.w = ref->w;
	F.h = ref->h;
	int f = (int)(sigma / FLATTEN_TAPS_PER_SIGMA);
	if (f < 2)
		f = 1; /* a blur at full size */
	F.sw = (F.w + f - 1) / f;
	F.sh = (F.h + f - 1) / f;
	F.threads = par_threads(threads);
	F.rows_per_block = (64 + f - 1) / f;
	int blocks = (F.sh + F.rows_per_block - 1) / F.rows_per_block;
	int rc = -1;
	if ((normal && img_alloc(&F.sn, F.sw, F.sh, 4, IMG_F32, err)) ||
	    (albedo && img_alloc(&F.sa, F.sw, F.sh, 4, IMG_F32, err)))
		goto out;
	F.rowacc = sw_try_malloc_array((size_t)F.sw * NCH * F.threads, sizeof(double));
	F.mean = sw_try_malloc_array((size_t)blocks * 4, sizeof(double));
	F.rowv = sw_try_malloc_array((size_t)F.sw * NCH * F.threads, sizeof(float));
	F.rowbuf = sw_try_malloc_array((size_t)(F.w + 7) / 8 * 8 * 15, F.threads * sizeof(float));
	if (!F.rowacc || !F.mean || !F.rowv || !F.rowbuf || area_axis_init(&F.ax, F.w, F.sw) ||
	    area_axis_init(&F.ay, F.h, F.sh) || lin_axis_init(&F.lx, F.w, F.sw) || lin_axis_init(&F.ly, F.h, F.sh)) {
		sw_err_set(err, "out of memory");
		goto out;
	}
	par_for(F.threads, blocks, &F, reduce_block);
	double ms[4] = { 0, 0, 0, 0 };
	for (int b = 0; b < blocks; b++)
		for (int k = 0; k < 4; k++)
			ms[k] += F.mean[4 * b + k];
	for (int k = 0; k < 3; k++)
		F.amean[k] = (float)(ms[3] > 0 ? ms[k] / ms[3] : ms[k]);
	/* The reduced grid's scale differs from f by the rounding up of its size. */
	double sx = (double)F.w / F.sw, sy = (double)F.h / F.sh, sigma_s = f > 1 ? sigma / (0.5 * (sx + sy)) : sigma;
	if (normal && blur_grid(&F.sn, sigma_s, &F.gn, err))
		goto out;
	if (albedo && blur_grid(&F.sa, sigma_s, &F.ga, err))
		goto out;
	par_for(F.threads, (F.h + APPLY_ROWS - 1) / APPLY_ROWS, &F, apply_block);
	rc = 0;
out:
	img_free(&F.sn);
	img_free(&F.sa);
	free(F.rowacc);
	free(F.mean);
	free(F.rowv);
	free(F.rowbuf);
	area_axis_free(&F.ax);
	area_axis_free(&F.ay);
	lin_axis_free(&F.lx);
	lin_axis_free(&F.ly);
	img_free(&F.gn);
	img_free(&F.ga);
	return rc;
}

struct weight_job {
	const float *conf, *mask;
	float *weight;
	size_t n;
};
#define WEIGHT_BLOCK ((size_t)1 << 18)

static void weight_block(void *ctx, int b, int worker)
{
	(void)worker;
	const struct weight_job *J = ctx;
	size_t i0 = (size_t)b * WEIGHT_BLOCK, i1 = i0 + WEIGHT_BLOCK < J->n ? i0 + WEIGHT_BLOCK : J->n;
	for (size_t i = i0; i < i1; i++)
		J->weight[i] = J->conf[i] > 0 && (!J->mask || J->mask[i] > 0.5f) ? 1.0f : 0.0f;
}

float *flatten_weight(const float *confidence, const float *mask, size_t np, int threads)
{
	float *weight = np > SIZE_MAX / sizeof(float) ? NULL : par_alloc_big(np * sizeof(float));
	if (!weight)
		return NULL;
	struct weight_job J = { confidence, mask, weight, np };
	par_for(threads, (int)((np + WEIGHT_BLOCK - 1) / WEIGHT_BLOCK), &J, weight_block);
	return weight;
}

int flatten_maps(struct img *normal, struct img *albedo, const float *weight, double sigma, int threads,
		 struct sw_err *err)
{
	if (check_map(normal, "normal", err) || check_map(albedo, "albedo", err))
		return -1;
	if (!normal && !albedo)
		return 0;
	if (!(sigma > 0))
		return sw_err_set(err, "flatten: sigma must be positive (got %g)", sigma);
	if (normal && albedo && (normal->w != albedo->w || normal->h != albedo->h))
		return sw_err_set(err, "flatten: the normal map is %dx%d but the albedo %dx%d", normal->w, normal->h,
				  albedo->w, albedo->h);
	/* At full size (sigma under 8 px) one map at a time keeps the grids' memory lower. */
	if ((int)(sigma / FLATTEN_TAPS_PER_SIGMA) < 2 && normal && albedo)
		return flatten_maps(normal, NULL, weight, sigma, threads, err) ||
		       flatten_maps(NULL, albedo, weight, sigma, threads, err) ? -1 : 0;
	if (flatten_run(normal, albedo, weight, sigma, threads, err))
		return sw_err_prefix(err, normal ? "flatten normals" : "flatten albedo");
	return 0;
}

int flatten_normals(struct img *normal, const float *weight, double sigma, struct sw_err *err)
{
	if (check_map(normal, "normal", err))
		return -1;
	return flatten_maps(normal, NULL, weight, sigma, 0, err);
}

int flatten_albedo(struct img *albedo, const float *weight, double sigma, struct sw_err *err)
{
	if (check_map(albedo, "albedo", err))
		return -1;
	return flatten_maps(NULL, albedo, weight, sigma, 0, err);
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
	int nch = map->c >= 3 ? 3 : 1;
	size_t n = (size_t)side * side;
	/* channels 0 + i 1 in one complex transform, channel 2 in another */
	int nz = (nch + 1) / 2;
	float *z = sw_try_malloc_array(n * 2 * (size_t)nz, sizeof(float));
	double *hann = sw_try_malloc_array((size_t)side, sizeof(double));
	double best = 0, bestp = 0;
	struct sw_err err;
	if (!z || !hann)
		goto out;
	for (int x = 0; x < side; x++)
		hann[x] = 0.5 - 0.5 * cos(2 * M_PI * x / side);
	memset(z, 0, n * 2 * (size_t)nz * sizeof(float));
	for (int c = 0; c < nch; c++) {
		float *d = z + n * 2 * (size_t)(c / 2) + (c % 2);
		double mean = 0;
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++) {
				size_t i = (size_t)(y + y0) * (size_t)map->w + (size_t)(x + x0);
				float v = ((const float *)map->data)[i * (size_t)map->c + (size_t)c];
				if (weight && !(weight[i] > 0))
					v = 0;
				d[2 * ((size_t)y * side + x)] = v;
				mean += v;
			}
		mean /= (double)side * side;
		/* remove the mean and taper with a Hann window against edge leakage */
		for (int y = 0; y < side; y++)
			for (int x = 0; x < side; x++) {
				float *v = &d[2 * ((size_t)y * side + x)];
				*v = (float)((*v - mean) * (hann[x] * hann[y]));
			}
	}
	for (int k = 0; k < nz; k++)
		if (fft_2d(z + n * 2 * (size_t)k, side, side, 0, 1, &err))
			goto out;
	/* the strongest frequency whose period is between 3 px and a quarter of the crop; the
	 * power of two real channels packed as a + i b is (|Z(k)|^2 + |Z(-k)|^2) / 2 */
	for (int v = 0; v < side; v++)
		for (int u = 0; u < side; u++) {
			int fu = u <= side / 2 ? u : u - side, fv = v <= side / 2 ? v : v - side;
			double fr = sqrt((double)fu * fu + (double)fv * fv);
			if (fr < 4 || fr > side / 3.0)
				continue;
			size_t i = (size_t)v * side + u, j = (size_t)((side - v) % side) * side + (size_t)((side - u) % side);
			double acc = 0;
			for (int k = 0; k < nz; k++) {
				const float *s = z + n * 2 * (size_t)k;
				acc += 0.5 * ((double)s[2 * i] * s[2 * i] + (double)s[2 * i + 1] * s[2 * i + 1] +
					      (double)s[2 * j] * s[2 * j] + (double)s[2 * j + 1] * s[2 * j + 1]);
			}
			if (acc > best) {
				best = acc;
				bestp = side / fr;
			}
		}
out:
	free(z);
	free(hann);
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
