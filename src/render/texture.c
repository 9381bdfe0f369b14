/* texture.c: the renderer's packed material texture: a mip pyramid of albedo, alpha and
 * normal in 16-bit texels, built with a wrapping box filter, sampled trilinearly over a
 * repeating tile, or over a pixel's anisotropic footprint by several trilinear probes. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/vec8.h"
#include "render/render.h"

static inline uint16_t q16(float v)
{
	if (!(v > 0.0f))
		return 0;
	if (v >= 1.0f)
		return 65535;
	return (uint16_t)(v * 65535.0f + 0.5f);
}

static int level_alloc(struct rtex_level *L, int w, int h, struct sw_err *err)
{
	L->w = w;
	L->h = h;
	L->texels = sw_try_malloc_array((size_t)w * (size_t)h, RTEX_CH * sizeof(uint16_t));
	if (!L->texels)
		return sw_err_set(err, "out of memory for a %dx%d texture level", w, h);
	return 0;
}

/* Box-filter weights of parent cells for child cell i when n parent cells shrink to m:
 * the child covers [i * n / m, (i + 1) * n / m). At most 4 cells (n / m < 3). */
static int box_weights(int i, int n, int m, int idx[4], float wt[4])
{
	double a = (double)i * n / m, b = (double)(i + 1) * n / m;
	int k = 0;
	for (int p = (int)floor(a); p < b && k < 4; p++) {
		double lo = p > a ? p : a, hi = p + 1 < b ? p + 1 : b;
		if (hi <= lo)
			continue;
		idx[k] = p % n;
		wt[k] = (float)((hi - lo) / (b - a));
		k++;
	}
	return k;
}

static void downsample(const struct rtex_level *P, struct rtex_level *C)
{
	for (int y = 0; y < C->h; y++) {
		int iy[4], ix[4];
		float wy[4], wx[4];
		int ny = box_weights(y, P->h, C->h, iy, wy);
		for (int x = 0; x < C->w; x++) {
			int nx = box_weights(x, P->w, C->w, ix, wx);
			float acc[RTEX_CH] = { 0 };
			for (int a = 0; a < ny; a++)
				for (int b = 0; b < nx; b++) {
					const uint16_t *t = P->texels + ((size_t)iy[a] * P->w + ix[b]) * RTEX_CH;
					float w = wy[a] * wx[b];
					for (int c = 0; c < RTEX_CH; c++)
						acc[c] += w * t[c];
				}
			uint16_t *d = C->texels + ((size_t)y * C->w + x) * RTEX_CH;
			for (int c = 0; c < RTEX_CH; c++)
				d[c] = (uint16_t)(acc[c] + 0.5f);
		}
	}
}

int rtex_build(struct rtex *t, const struct img *albedo, const struct img *normal,
	       const struct img *alpha, struct sw_err *err)
{
	memset(t, 0, sizeof *t);
	if (!albedo || !normal || !albedo->data || !normal->data || albedo->type != IMG_F32 ||
	    normal->type != IMG_F32 || normal->c < 3 || (albedo->c != 1 && albedo->c < 3))
		return sw_err_set(err, "texture: albedo (1 or 3 channels) and normal (3) must be float maps");
	int w = albedo->w, h = albedo->h;
	if (normal->w != w || normal->h != h)
		return sw_err_set(err, "texture: albedo is %dx%d but normal is %dx%d", w, h,
				  normal->w, normal->h);
	if (alpha && alpha->data && (alpha->w != w || alpha->h != h || alpha->type != IMG_F32))
		return sw_err_set(err, "texture: alpha is %dx%d, not %dx%d float", alpha->w,
				  alpha->h, w, h);
	if (level_alloc(&t->lv[0], w, h, err))
		return -1;
	t->nlevels = 1;
	t->has_alpha = alpha && alpha->data;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			const float *a = img_f32(albedo, x, y), *n = img_f32(normal, x, y);
			uint16_t *d = t->lv[0].texels + ((size_t)y * w + x) * RTEX_CH;
			if (albedo->c == 1) {
				d[0] = d[1] = d[2] = q16(a[0]);
			} else {
				d[0] = q16(a[0]);
				d[1] = q16(a[1]);
				d[2] = q16(a[2]);
			}
			d[3] = t->has_alpha ? q16(img_f32(alpha, x, y)[0]) : 65535;
			float len = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
			float s = len > 1e-12f ? 1.0f / len : 0.0f;
			float nx = len > 1e-12f ? n[0] * s : 0.0f, ny = len > 1e-12f ? n[1] * s : 0.0f;
			float nz = len > 1e-12f ? n[2] * s : 1.0f;
			d[4] = q16((nx + 1.0f) * 0.5f);
			d[5] = q16((ny + 1.0f) * 0.5f);
			d[6] = q16((nz + 1.0f) * 0.5f);
			d[7] = 0;
		}
	while (t->nlevels < RTEX_MAX_LEVELS) {
		const struct rtex_level *P = &t->lv[t->nlevels - 1];
		if (P->w == 1 && P->h == 1)
			break;
		struct rtex_level *C = &t->lv[t->nlevels];
		if (level_alloc(C, P->w > 1 ? P->w / 2 : 1, P->h > 1 ? P->h / 2 : 1, err)) {
			rtex_free(t);
			return -1;
		}
		t->nlevels++;
		downsample(P, C);
	}
	return 0;
}

void rtex_free(struct rtex *t)
{
	for (int i = 0; i < t->nlevels; i++)
		SW_FREE(t->lv[i].texels);
	t->nlevels = 0;
}

float rtex_lod(const struct rtex *t, float dudx, float dvdx, float dudy, float dvdy)
{
	float W = (float)t->lv[0].w, H = (float)t->lv[0].h;
	float ax = dudx * W, ay = dvdx * H, bx = dudy * W, by = dvdy * H;
	float r2 = fmaxf(ax * ax + ay * ay, bx * bx + by * by);
	if (!(r2 > 1e-20f))
		return 0.0f;
	return 0.5f * log2f(r2);
}

/* Texel coordinates and weights of a bilinear lookup at (u, v) on level L, wrapping. */
static inline void taps(const struct rtex_level *L, float u, float v, size_t off[4], float w[4])
{
	u -= floorf(u);
	v -= floorf(v);
	float x = u * (float)L->w - 0.5f, y = (1.0f - v) * (float)L->h - 0.5f;
	float fx = floorf(x), fy = floorf(y);
	float tx = x - fx, ty = y - fy;
	int x0 = (int)fx, y0 = (int)fy;
	if (x0 < 0)
		x0 += L->w;
	if (y0 < 0)
		y0 += L->h;
	if (x0 >= L->w)
		x0 -= L->w;
	if (y0 >= L->h)
		y0 -= L->h;
	int x1 = x0 + 1 == L->w ? 0 : x0 + 1, y1 = y0 + 1 == L->h ? 0 : y0 + 1;
	off[0] = ((size_t)y0 * L->w + x0) * RTEX_CH;
	off[1] = ((size_t)y0 * L->w + x1) * RTEX_CH;
	off[2] = ((size_t)y1 * L->w + x0) * RTEX_CH;
	off[3] = ((size_t)y1 * L->w + x1) * RTEX_CH;
	w[0] = (1 - tx) * (1 - ty);
	w[1] = tx * (1 - ty);
	w[2] = (1 - tx) * ty;
	w[3] = tx * ty;
}

/* A texel's eight 16-bit channels as one vector (the eighth is always 0). */
typedef uint16_t v8u16_mem __attribute__((vector_size(8 * sizeof(uint16_t)), aligned(2), may_alias));
_Static_assert(RTEX_CH == 8, "a texel is one vector of eight channels");

/* out += scale * the bilinear lookup, the eight channels at once: each channel's sum in the
 * same order as one at a time (the eighth adds zeros). */
static inline void bilinear(const struct rtex_level *L, float u, float v, float scale, float out[RTEX_CH])
{
	size_t off[4];
	float w[4];
	taps(L, u, v, off, w);
	v8f acc = V8_LD(out);
	for (int k = 0; k < 4; k++) {
		v8f t = __builtin_convertvector(*(const v8u16_mem *)(L->texels + off[k]), v8f);
		acc = acc + (w[k] * scale) * t;
	}
	V8_ST(out, acc);
}

static inline void level_pick(const struct rtex *t, float lod, int *l0, float *f)
{
	if (!(lod > 0.0f)) {
		*l0 = 0;
		*f = 0.0f;
		return;
	}
	float top = (float)(t->nlevels - 1);
	if (lod >= top) {
		*l0 = t->nlevels - 1;
		*f = 0.0f;
		return;
	}
	*l0 = (int)lod;
	*f = lod - (float)*l0;
	if (*f < 1e-3f)
		*f = 0.0f;
}

void rtex_sample(const struct rtex *t, float u, float v, float lod, float out[RTEX_CH])
{
	int l0;
	float f;
	level_pick(t, lod, &l0, &f);
	for (int c = 0; c < RTEX_CH; c++)
		out[c] = 0.0f;
	const float k = 1.0f / 65535.0f;
	if (f == 0.0f) {
		bilinear(&t->lv[l0], u, v, k, out);
	} else {
		bilinear(&t->lv[l0], u, v, k * (1.0f - f), out);
		bilinear(&t->lv[l0 + 1], u, v, k * f, out);
	}
}

float rtex_sample_alpha(const struct rtex *t, float u, float v, float lod)
{
	if (!t->has_alpha)
		return 1.0f;
	int l0;
	float f;
	level_pick(t, lod, &l0, &f);
	float a = 0.0f;
	for (int l = l0; l <= l0 + (f > 0.0f); l++) {
		size_t off[4];
		float w[4];
		taps(&t->lv[l], u, v, off, w);
		float s = 0.0f;
		for (int k = 0; k < 4; k++)
			s += w[k] * (float)t->lv[l].texels[off[k] + 3];
		a += (l == l0 ? 1.0f - f : f) * s;
	}
	return a * (1.0f / 65535.0f);
}

void rtex_footprint(const struct rtex *t, float dudx, float dvdx, float dudy, float dvdy,
		    struct rtex_fp *fp)
{
	float W = (float)t->lv[0].w, H = (float)t->lv[0].h;
	float ax = dudx * W, ay = dvdx * H, bx = dudy * W, by = dvdy * H;
	float la = ax * ax + ay * ay, lb = bx * bx + by * by;
	/* the long axis, in repeats and in texels */
	float mu = la >= lb ? dudx : dudy, mv = la >= lb ? dvdx : dvdy;
	float major = sqrtf(fmaxf(la, lb)), minor = sqrtf(fminf(la, lb));
	fp->n = 1;
	fp->du = fp->dv = 0.0f;
	if (!(major > 1e-10f)) {
		fp->lod = 0.0f;
		return;
	}
	float ratio = minor > 1e-10f ? major / minor : (float)RTEX_MAX_ANISO;
	int n = (int)ceilf(ratio - 1e-3f);
	n = n < 1 ? 1 : n > RTEX_MAX_ANISO ? RTEX_MAX_ANISO : n;
	/* below a texel the probes would only repeat the same texels */
	if (major <= 1.0f)
		n = 1;
	float w = fmaxf(major / (float)n, minor);
	fp->lod = w > 1e-10f ? log2f(w) : 0.0f;
	fp->n = n;
	fp->du = mu / (float)n;
	fp->dv = mv / (float)n;
}

void rtex_sample_fp(const struct rtex *t, float u, float v, const struct rtex_fp *fp,
		    float out[RTEX_CH])
{
	if (fp->n <= 1) {
		rtex_sample(t, u, v, fp->lod, out);
		return;
	}
	int l0;
	float f;
	level_pick(t, fp->lod, &l0, &f);
	for (int c = 0; c < RTEX_CH; c++)
		out[c] = 0.0f;
	const float k = 1.0f / (65535.0f * (float)fp->n);
	float s = -0.5f * (float)(fp->n - 1);
	for (int i = 0; i < fp->n; i++, s += 1.0f) {
		float pu = u + s * fp->du, pv = v + s * fp->dv;
		if (f == 0.0f) {
			bilinear(&t->lv[l0], pu, pv, k, out);
		} else {
			bilinear(&t->lv[l0], pu, pv, k * (1.0f - f), out);
			bilinear(&t->lv[l0 + 1], pu, pv, k * f, out);
		}
	}
}

float rtex_sample_alpha_fp(const struct rtex *t, float u, float v, const struct rtex_fp *fp)
{
	if (!t->has_alpha)
		return 1.0f;
	float a = 0.0f, s = -0.5f * (float)(fp->n - 1);
	for (int i = 0; i < fp->n; i++, s += 1.0f)
		a += rtex_sample_alpha(t, u + s * fp->du, v + s * fp->dv, fp->lod);
	return a / (float)fp->n;
}
