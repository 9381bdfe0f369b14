/* raster.c: the preview renderer proper: camera, triangle setup, binning into bands of rows,
 * a pthread band scheduler, a per-band sample buffer (depth, triangle, perspective-correct
 * barycentrics) with alpha-to-coverage cut-out, then shading of every sample: normal mapping
 * in the interpolated tangent frame, Lambert, Blinn-Phong or Ward over texels filtered for
 * the sample's footprint (1 / sqrt(spp) of the pixel's; rtex_footprint). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "maps/mapio.h"
#include "math/par.h"
#include "render/render.h"

#define PI 3.14159265358979323846
#define BAND_ROWS 8
#define NEAR_MM 1.0
#define PREVIEW_ZLIB_LEVEL 6 /* the preview's PNG: as large as OpenCV's (libpng at 6) made it */

void render_light_azel(struct render_light *l, double az_deg, double el_deg, double intensity)
{
	double az = az_deg * PI / 180, el = el_deg * PI / 180;
	l->dir[0] = cos(el) * cos(az);
	l->dir[1] = sin(el);
	l->dir[2] = cos(el) * sin(az);
	l->intensity = intensity;
}

static void vset(double *d, double x, double y, double z)
{
	d[0] = x;
	d[1] = y;
	d[2] = z;
}

void render_default_camera(enum render_shape shape, int width, int height, struct render_camera *c)
{
	(void)width;
	(void)height;
	memset(c, 0, sizeof *c);
	vset(c->up, 0, 1, 0);
	switch (shape) {
	case RENDER_DRAPE:
		vset(c->eye, 330, 260, 1050);
		vset(c->target, 0, -185, -20);
		c->fov_deg = 29;
		break;
	case RENDER_SPHERE:
		vset(c->eye, 0, 90, 470);
		vset(c->target, 0, 0, 0);
		c->fov_deg = 30;
		break;
	case RENDER_PLANE:
		vset(c->eye, 0, 240, 300);
		vset(c->target, 0, 0, -40);
		c->fov_deg = 50;
		break;
	}
}

void render_opts_default(struct render_opts *o)
{
	memset(o, 0, sizeof *o);
	o->shape = RENDER_DRAPE;
	o->width = 1280;
	o->height = 720;
	o->spp = 4;
	o->exposure = 1.0;
	const float top[3] = { 0.20f, 0.21f, 0.23f }, bottom[3] = { 0.045f, 0.045f, 0.05f };
	memcpy(o->backdrop_top, top, sizeof top);
	memcpy(o->backdrop_bottom, bottom, sizeof bottom);
}

/* ---- the frame of one render ---- */

struct vtx {
	float sx, sy;  /* screen position in pixels (y down) */
	float q;       /* 1 / view depth (perspective), 1 (orthographic) */
	float z;       /* depth key, larger is nearer; linear in screen space */
	int ok;        /* in front of the near plane */
};

struct tsetup {
	float ox, oy;           /* vertex 0 on screen */
	float A[3], B[3];       /* screen barycentrics: l_i = [i == 0] + A_i dx + B_i dy */
	int x0, y0, x1, y1;     /* pixel bounding box, clamped to the image */
	int ok;
};

struct smp {
	float z;
	int tri;
	float b1, b2;  /* perspective-correct barycentrics of vertices 1 and 2 */
};

struct frame {
	const struct render_material *m;
	const struct render_opts *o;
	struct mesh mesh;
	struct vtx *v;
	struct tsetup *ts;
	int *bin_start, *bin_tris;
	int nbands, W, H, spp;
	float fp_scale;           /* a sample's share of the pixel's footprint: 1 / sqrt(spp) */
	float off[4][2];
	int ortho;
	float eye[3], fwd[3];
	float inv_size[2];
	/* shading */
	enum render_model model;
	int nl;
	float L[RENDER_MAX_LIGHTS][3], LI[RENDER_MAX_LIGHTS];
	float ambient, ks, shin, blinn_norm;
	float ward_ix2, ward_iy2, ward_norm, acos_, asin_;
	float sheen, sheen_ir, sheen_norm; /* weight, 1 / roughness, (2 + 1/r) / (2 pi) */
	float exposure;
	struct smp *buf[64]; /* each worker's samples of one band, taken at its first band */
	struct img *out;
};

static inline float dot3f(const float *a, const float *b)
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline void norm3f(float *v)
{
	float l = sqrtf(dot3f(v, v));
	if (l > 1e-20f) {
		float k = 1.0f / l;
		v[0] *= k;
		v[1] *= k;
		v[2] *= k;
	}
}

static inline void cross3f(const float *a, const float *b, float *o)
{
	o[0] = a[1] * b[2] - a[2] * b[1];
	o[1] = a[2] * b[0] - a[0] * b[2];
	o[2] = a[0] * b[1] - a[1] * b[0];
}

static void project(struct frame *f, const struct render_camera *c)
{
	double fw[3], up[3], rt[3];
	for (int k = 0; k < 3; k++)
		fw[k] = c->target[k] - c->eye[k];
	double l = sqrt(fw[0] * fw[0] + fw[1] * fw[1] + fw[2] * fw[2]);
	for (int k = 0; k < 3; k++)
		fw[k] /= l;
	rt[0] = fw[1] * c->up[2] - fw[2] * c->up[1];
	rt[1] = fw[2] * c->up[0] - fw[0] * c->up[2];
	rt[2] = fw[0] * c->up[1] - fw[1] * c->up[0];
	l = sqrt(rt[0] * rt[0] + rt[1] * rt[1] + rt[2] * rt[2]);
	for (int k = 0; k < 3; k++)
		rt[k] /= l;
	up[0] = rt[1] * fw[2] - rt[2] * fw[1];
	up[1] = rt[2] * fw[0] - rt[0] * fw[2];
	up[2] = rt[0] * fw[1] - rt[1] * fw[0];
	for (int k = 0; k < 3; k++) {
		f->eye[k] = (float)c->eye[k];
		f->fwd[k] = (float)fw[k];
	}
	f->ortho = c->ortho;
	double focal = (f->H / 2.0) / tan(c->fov_deg * PI / 360.0);
	double oscale = c->ortho_height > 0 ? f->H / c->ortho_height : 1.0;
	for (int i = 0; i < f->mesh.nv; i++) {
		const float *p = f->mesh.pos + 3 * i;
		double d[3] = { p[0] - c->eye[0], p[1] - c->eye[1], p[2] - c->eye[2] };
		double xc = d[0] * rt[0] + d[1] * rt[1] + d[2] * rt[2];
		double yc = d[0] * up[0] + d[1] * up[1] + d[2] * up[2];
		double zc = d[0] * fw[0] + d[1] * fw[1] + d[2] * fw[2];
		struct vtx *v = &f->v[i];
		if (c->ortho) {
			v->sx = (float)(f->W / 2.0 + xc * oscale);
			v->sy = (float)(f->H / 2.0 - yc * oscale);
			v->q = 1.0f;
			v->z = (float)-zc;
			v->ok = 1;
		} else {
			v->ok = zc > NEAR_MM;
			double iz = v->ok ? 1.0 / zc : 0.0;
			v->sx = (float)(f->W / 2.0 + xc * focal * iz);
			v->sy = (float)(f->H / 2.0 - yc * focal * iz);
			v->q = (float)iz;
			v->z = (float)iz;
		}
	}
}

static void setup(struct frame *f)
{
	for (int t = 0; t < f->mesh.nt; t++) {
		struct tsetup *s = &f->ts[t];
		const int *ix = f->mesh.tri + 3 * t;
		const struct vtx *a = &f->v[ix[0]], *b = &f->v[ix[1]], *c = &f->v[ix[2]];
		s->ok = 0;
		if (!a->ok || !b->ok || !c->ok)
			continue;
		double x1 = b->sx - a->sx, y1 = b->sy - a->sy, x2 = c->sx - a->sx, y2 = c->sy - a->sy;
		double area = x1 * y2 - x2 * y1;
		if (fabs(area) < 1e-9)
			continue;
		double mnx = fmin(a->sx, fmin(b->sx, c->sx)), mxx = fmax(a->sx, fmax(b->sx, c->sx));
		double mny = fmin(a->sy, fmin(b->sy, c->sy)), mxy = fmax(a->sy, fmax(b->sy, c->sy));
		if (mxx < 0 || mxy < 0 || mnx >= f->W || mny >= f->H)
			continue;
		s->x0 = mnx < 0 ? 0 : (int)mnx;
		s->y0 = mny < 0 ? 0 : (int)mny;
		s->x1 = mxx >= f->W ? f->W - 1 : (int)mxx;
		s->y1 = mxy >= f->H ? f->H - 1 : (int)mxy;
		s->ox = a->sx;
		s->oy = a->sy;
		s->A[1] = (float)(y2 / area);
		s->B[1] = (float)(-x2 / area);
		s->A[2] = (float)(-y1 / area);
		s->B[2] = (float)(x1 / area);
		s->A[0] = -(s->A[1] + s->A[2]);
		s->B[0] = -(s->B[1] + s->B[2]);
		s->ok = 1;
	}
}

/* Bins each visible triangle into the bands of rows its box touches. */
static int bin(struct frame *f, struct sw_err *err)
{
	f->bin_start = sw_try_calloc((size_t)f->nbands + 1, sizeof(int));
	if (!f->bin_start)
		return sw_err_set(err, "out of memory for the render bins");
	size_t total = 0;
	for (int t = 0; t < f->mesh.nt; t++)
		if (f->ts[t].ok) {
			for (int b = f->ts[t].y0 / BAND_ROWS; b <= f->ts[t].y1 / BAND_ROWS; b++)
				f->bin_start[b + 1]++;
			total += (size_t)(f->ts[t].y1 / BAND_ROWS - f->ts[t].y0 / BAND_ROWS + 1);
		}
	for (int b = 0; b < f->nbands; b++)
		f->bin_start[b + 1] += f->bin_start[b];
	f->bin_tris = sw_try_malloc_array(total ? total : 1, sizeof(int));
	int *fill = sw_try_malloc_array((size_t)f->nbands, sizeof(int));
	if (!f->bin_tris || !fill) {
		free(fill);
		return sw_err_set(err, "out of memory for the render bins");
	}
	memcpy(fill, f->bin_start, (size_t)f->nbands * sizeof(int));
	for (int t = 0; t < f->mesh.nt; t++)
		if (f->ts[t].ok)
			for (int b = f->ts[t].y0 / BAND_ROWS; b <= f->ts[t].y1 / BAND_ROWS; b++)
				f->bin_tris[fill[b]++] = t;
	free(fill);
	return 0;
}

/* uv (in repeats) and the footprint of a sample on the texture (from uv's screen
 * derivatives) at perspective-correct barycentrics b. */
static inline void uv_at(const struct frame *f, int t, const float b[3], float uv[2],
			 struct rtex_fp *fp)
{
	const int *ix = f->mesh.tri + 3 * t;
	const struct tsetup *s = &f->ts[t];
	float u[3], v[3], q[3];
	for (int k = 0; k < 3; k++) {
		u[k] = f->mesh.uv[2 * ix[k]] * f->inv_size[0];
		v[k] = f->mesh.uv[2 * ix[k] + 1] * f->inv_size[1];
		q[k] = f->v[ix[k]].q;
	}
	uv[0] = b[0] * u[0] + b[1] * u[1] + b[2] * u[2];
	uv[1] = b[0] * v[0] + b[1] * v[1] + b[2] * v[2];
	float Q = 1.0f / (b[0] / q[0] + b[1] / q[1] + b[2] / q[2]);
	float dudx = 0, dudy = 0, dvdx = 0, dvdy = 0;
	for (int k = 0; k < 3; k++) {
		float aq = s->A[k] * q[k], bq = s->B[k] * q[k];
		dudx += aq * (u[k] - uv[0]);
		dvdx += aq * (v[k] - uv[1]);
		dudy += bq * (u[k] - uv[0]);
		dvdy += bq * (v[k] - uv[1]);
	}
	float iq = f->fp_scale / Q;
	rtex_footprint(&f->m->tex, dudx * iq, dvdx * iq, dudy * iq, dvdy * iq, fp);
}

static inline unsigned hash2(unsigned x, unsigned y)
{
	unsigned h = x * 0x8da6b343u ^ y * 0xd8163841u;
	h ^= h >> 13;
	h *= 0x85ebca6bu;
	h ^= h >> 16;
	return h;
}

static void raster_band(const struct frame *f, int band, struct smp *buf)
{
	int by0 = band * BAND_ROWS, by1 = by0 + BAND_ROWS < f->H ? by0 + BAND_ROWS : f->H;
	size_t n = (size_t)(by1 - by0) * f->W * f->spp;
	for (size_t i = 0; i < n; i++) {
		buf[i].z = -INFINITY;
		buf[i].tri = -1;
	}
	const int cut = f->m->tex.has_alpha;
	for (int k = f->bin_start[band]; k < f->bin_start[band + 1]; k++) {
		int t = f->bin_tris[k];
		const struct tsetup *s = &f->ts[t];
		const int *ix = f->mesh.tri + 3 * t;
		const struct vtx *va = &f->v[ix[0]], *vb = &f->v[ix[1]], *vc = &f->v[ix[2]];
		int y0 = s->y0 > by0 ? s->y0 : by0, y1 = s->y1 < by1 - 1 ? s->y1 : by1 - 1;
		for (int py = y0; py <= y1; py++)
			for (int px = s->x0; px <= s->x1; px++)
				for (int si = 0; si < f->spp; si++) {
					float dx = px + f->off[si][0] - s->ox, dy = py + f->off[si][1] - s->oy;
					float l1 = s->A[1] * dx + s->B[1] * dy, l2 = s->A[2] * dx + s->B[2] * dy;
					float l0 = 1.0f - l1 - l2;
					const float eps = -1e-6f;
					if (l0 < eps || l1 < eps || l2 < eps)
						continue;
					float z = l0 * va->z + l1 * vb->z + l2 * vc->z;
					struct smp *S = &buf[((size_t)(py - by0) * f->W + px) * f->spp + si];
					if (z <= S->z)
						continue;
					float a0 = l0 * va->q, a1 = l1 * vb->q, a2 = l2 * vc->q;
					float iq = 1.0f / (a0 + a1 + a2);
					float b[3] = { a0 * iq, a1 * iq, a2 * iq };
					if (cut) {
						float uv[2];
						struct rtex_fp fp;
						uv_at(f, t, b, uv, &fp);
						float a = rtex_sample_alpha_fp(&f->m->tex, uv[0], uv[1], &fp);
						/* alpha to coverage: a per-pixel rotation of per-sample thresholds */
						unsigned r = hash2((unsigned)px, (unsigned)py);
						float th = ((float)((si + (r & 3u)) % (unsigned)f->spp) +
							    (f->spp == 1 ? (float)(r >> 8 & 255u) / 256.0f : 0.5f)) /
							   (float)f->spp;
						if (a <= th)
							continue;
					}
					S->z = z;
					S->tri = t;
					S->b1 = b[1];
					S->b2 = b[2];
				}
	}
}

static void shade(const struct frame *f, const struct smp *S, float col[3])
{
	int t = S->tri;
	const int *ix = f->mesh.tri + 3 * t;
	float b[3] = { 1.0f - S->b1 - S->b2, S->b1, S->b2 };
	float P[3] = { 0 }, N[3] = { 0 }, T[3] = { 0 };
	for (int k = 0; k < 3; k++) {
		const float *p = f->mesh.pos + 3 * ix[k], *n = f->mesh.nrm + 3 * ix[k],
			    *tg = f->mesh.tan + 4 * ix[k];
		for (int c = 0; c < 3; c++) {
			P[c] += b[k] * p[c];
			N[c] += b[k] * n[c];
			T[c] += b[k] * tg[c];
		}
	}
	float hand = f->mesh.tan[4 * ix[0] + 3];
	norm3f(N);
	float tn = dot3f(T, N);
	for (int c = 0; c < 3; c++)
		T[c] -= tn * N[c];
	norm3f(T);
	float B[3];
	cross3f(N, T, B);
	for (int c = 0; c < 3; c++)
		B[c] *= hand;

	float uv[2], tx[RTEX_CH];
	struct rtex_fp fp;
	uv_at(f, t, b, uv, &fp);
	rtex_sample_fp(&f->m->tex, uv[0], uv[1], &fp, tx);

	float V[3];
	if (f->ortho) {
		for (int c = 0; c < 3; c++)
			V[c] = -f->fwd[c];
	} else {
		for (int c = 0; c < 3; c++)
			V[c] = f->eye[c] - P[c];
		norm3f(V);
	}
	float nt[3] = { tx[4] * 2 - 1, tx[5] * 2 - 1, tx[6] * 2 - 1 };
	float n[3];
	for (int c = 0; c < 3; c++)
		n[c] = nt[0] * T[c] + nt[1] * B[c] + nt[2] * N[c];
	norm3f(n);
	/* Seen from behind: mirror the shading normal through the surface. */
	if (dot3f(N, V) < 0) {
		float d = dot3f(n, N);
		for (int c = 0; c < 3; c++) {
			n[c] -= 2 * d * N[c];
			N[c] = -N[c];
		}
	}
	const float *alb = tx;
	col[0] = f->ambient * alb[0];
	col[1] = f->ambient * alb[1];
	col[2] = f->ambient * alb[2];
	float ndv = dot3f(n, V);
	float Tw[3] = { 0 }, Bw[3] = { 0 };
	if (f->model == RENDER_WARD) {
		float d[3];
		for (int c = 0; c < 3; c++)
			d[c] = f->acos_ * T[c] + f->asin_ * B[c];
		float dn = dot3f(d, n);
		for (int c = 0; c < 3; c++)
			Tw[c] = d[c] - dn * n[c];
		norm3f(Tw);
		cross3f(n, Tw, Bw);
	}
	for (int i = 0; i < f->nl; i++) {
		const float *L = f->L[i];
		float ndl = dot3f(n, L), gdl = dot3f(N, L);
		if (ndl <= 0 || gdl <= 0)
			continue;
		/* soft terminator where the geometry turns away from the light */
		float E = f->LI[i] * (gdl < 0.1f ? gdl * 10.0f : 1.0f);
		float dif = ndl * E;
		col[0] += alb[0] * dif;
		col[1] += alb[1] * dif;
		col[2] += alb[2] * dif;
		float H[3] = { L[0] + V[0], L[1] + V[1], L[2] + V[2] };
		norm3f(H);
		float hn = dot3f(H, n);
		if (f->sheen > 0 && ndv > 0) {
			/* the sheen (maps/lobe.h's lobe_sheen): the Charlie distribution of sin(theta_h)
			 * with the Ashikhmin visibility */
			float s2 = 1 - hn * hn;
			float D = f->sheen_norm * powf(s2 > 0 ? sqrtf(s2) : 0, f->sheen_ir);
			float sh = f->sheen * D * ndl / (4 * (ndl + ndv - ndl * ndv)) * E;
			col[0] += sh;
			col[1] += sh;
			col[2] += sh;
		}
		if (f->model == RENDER_LAMBERT || ndv <= 0)
			continue;
		if (hn <= 0)
			continue;
		float spec;
		if (f->model == RENDER_BLINN) {
			spec = f->ks * f->blinn_norm * powf(hn, f->shin) * ndl;
		} else {
			float hx = dot3f(H, Tw), hy = dot3f(H, Bw);
			float ex = (hx * hx * f->ward_ix2 + hy * hy * f->ward_iy2) / (hn * hn);
			float nv = ndv > 0.05f ? ndv : 0.05f;
			spec = f->ward_norm * sqrtf(ndl / nv) * expf(-ex);
		}
		spec *= E;
		col[0] += spec;
		col[1] += spec;
		col[2] += spec;
	}
}

static void shade_band(const struct frame *f, int band, const struct smp *buf)
{
	int by0 = band * BAND_ROWS, by1 = by0 + BAND_ROWS < f->H ? by0 + BAND_ROWS : f->H;
	const struct render_opts *o = f->o;
	float is = 1.0f / (float)f->spp;
	for (int py = by0; py < by1; py++) {
		float g = ((float)py + 0.5f) / (float)f->H, bg[3];
		for (int c = 0; c < 3; c++)
			bg[c] = o->backdrop_top[c] + (o->backdrop_bottom[c] - o->backdrop_top[c]) * g;
		for (int px = 0; px < f->W; px++) {
			float acc[3] = { 0, 0, 0 };
			const struct smp *S = &buf[((size_t)(py - by0) * f->W + px) * f->spp];
			for (int si = 0; si < f->spp; si++) {
				if (S[si].tri < 0) {
					acc[0] += bg[0];
					acc[1] += bg[1];
					acc[2] += bg[2];
					continue;
				}
				float c[3];
				shade(f, &S[si], c);
				acc[0] += c[0] * f->exposure;
				acc[1] += c[1] * f->exposure;
				acc[2] += c[2] * f->exposure;
			}
			float *d = img_f32(f->out, px, py);
			d[0] = acc[0] * is;
			d[1] = acc[1] * is;
			d[2] = acc[2] * is;
		}
	}
}

/* Band b, by worker (par_for_err): rasterised into the worker's samples, then shaded. */
static int band(void *ctx, int b, int worker, struct sw_err *err)
{
	struct frame *f = ctx;
	if (!f->buf[worker]) {
		f->buf[worker] = sw_try_malloc_array((size_t)BAND_ROWS * f->W * f->spp, sizeof *f->buf[worker]);
		if (!f->buf[worker])
			return sw_err_set(err, "out of memory for the render's sample buffers");
	}
	raster_band(f, b, f->buf[worker]);
	shade_band(f, b, f->buf[worker]);
	return 0;
}

static void shading_setup(struct frame *f, const struct render_shading *sh, const struct render_opts *o)
{
	f->model = sh->model;
	f->ambient = (float)sh->ambient;
	f->ks = (float)sh->specular;
	f->shin = (float)(sh->shininess > 0 ? sh->shininess : 1.0);
	f->blinn_norm = (f->shin + 8.0f) / 8.0f;
	double ax = sh->ward_along > 1e-3 ? sh->ward_along : 1e-3;
	double ay = sh->ward_across > 1e-3 ? sh->ward_across : 1e-3;
	f->ward_ix2 = (float)(1.0 / (ax * ax));
	f->ward_iy2 = (float)(1.0 / (ay * ay));
	f->ward_norm = (float)(sh->specular / (4.0 * ax * ay));
	double sr = sh->sheen_roughness < 0.05 ? 0.05 : sh->sheen_roughness > 1 ? 1 : sh->sheen_roughness;
	f->sheen = (float)(sh->sheen > 0 ? sh->sheen : 0);
	f->sheen_ir = (float)(1 / sr);
	f->sheen_norm = (float)((2 + 1 / sr) / (2 * PI));
	f->acos_ = (float)cos(sh->aniso_deg * PI / 180);
	f->asin_ = (float)sin(sh->aniso_deg * PI / 180);
	f->exposure = (float)o->exposure;
	if (o->nlights > 0) {
		f->nl = o->nlights < RENDER_MAX_LIGHTS ? o->nlights : RENDER_MAX_LIGHTS;
		for (int i = 0; i < f->nl; i++) {
			double l = sqrt(o->lights[i].dir[0] * o->lights[i].dir[0] +
					o->lights[i].dir[1] * o->lights[i].dir[1] +
					o->lights[i].dir[2] * o->lights[i].dir[2]);
			for (int c = 0; c < 3; c++)
				f->L[i][c] = (float)(l > 0 ? o->lights[i].dir[c] / l : 0);
			f->LI[i] = (float)o->lights[i].intensity;
		}
	} else {
		struct render_light key, fill;
		render_light_azel(&key, 55, 42, 1.0);
		render_light_azel(&fill, 160, 22, 0.3);
		f->nl = 2;
		for (int c = 0; c < 3; c++) {
			f->L[0][c] = (float)key.dir[c];
			f->L[1][c] = (float)fill.dir[c];
		}
		f->LI[0] = (float)key.intensity;
		f->LI[1] = (float)fill.intensity;
	}
}

int render_image(const struct render_material *m, const struct render_shading *sh,
		 const struct render_opts *o, struct img *out, struct render_stats *st,
		 struct sw_err *err)
{
	double t0 = sw_now();
	memset(out, 0, sizeof *out);
	if (o->width < 1 || o->height < 1 || o->width > 16384 || o->height > 16384)
		return sw_err_set(err, "render: bad size %dx%d", o->width, o->height);
	if (o->spp != 1 && o->spp != 4)
		return sw_err_set(err, "render: %d samples per pixel (1 or 4)", o->spp);
	if (!m->tex.nlevels || !(m->size_mm[0] > 0) || !(m->size_mm[1] > 0))
		return sw_err_set(err, "render: the material has no maps or no size");
	struct frame f;
	memset(&f, 0, sizeof f);
	f.m = m;
	f.o = o;
	f.W = o->width;
	f.H = o->height;
	f.spp = o->spp;
	f.fp_scale = f.spp == 4 ? 0.5f : 1.0f;
	f.nbands = (f.H + BAND_ROWS - 1) / BAND_ROWS;
	f.inv_size[0] = (float)(1.0 / m->size_mm[0]);
	f.inv_size[1] = (float)(1.0 / m->size_mm[1]);
	if (f.spp == 1) {
		f.off[0][0] = f.off[0][1] = 0.5f;
	} else {
		static const float rg[4][2] = { { 0.375f, 0.125f }, { 0.875f, 0.375f },
						{ 0.125f, 0.625f }, { 0.625f, 0.875f } };
		memcpy(f.off, rg, sizeof rg);
	}
	shading_setup(&f, sh ? sh : &m->shading, o);
	int rc = -1;
	if (mesh_make(&f.mesh, o->shape, err))
		return -1;
	f.v = sw_try_malloc_array((size_t)f.mesh.nv, sizeof *f.v);
	f.ts = sw_try_malloc_array((size_t)f.mesh.nt, sizeof *f.ts);
	if (!f.v || !f.ts) {
		sw_err_set(err, "out of memory for the render");
		goto out;
	}
	struct render_camera cam;
	if (o->has_camera)
		cam = o->camera;
	else
		render_default_camera(o->shape, f.W, f.H, &cam);
	project(&f, &cam);
	setup(&f);
	if (bin(&f, err))
		goto out;
	if (img_alloc(out, f.W, f.H, 3, IMG_F32, err))
		goto out;
	f.out = out;
	int nt = par_threads(o->threads);
	nt = nt > f.nbands ? f.nbands : nt;
	int brc = par_for_err(nt, f.nbands, &f, band, err);
	for (int t = 0; t < nt; t++)
		free(f.buf[t]);
	if (brc) {
		img_free(out);
		goto out;
	}
	if (st) {
		st->seconds = sw_now() - t0;
		st->triangles = f.mesh.nt;
		st->threads = nt;
	}
	rc = 0;
out:
	free(f.v);
	free(f.ts);
	free(f.bin_start);
	free(f.bin_tris);
	mesh_free(&f.mesh);
	return rc;
}

struct srgb_job {
	const struct img *in;
	struct img *out;
};

#define SRGB_ROWS 16

/* Rows [16 b, 16 b + 16) of the image to sRGB (img_linear_to_srgb's values). */
static void srgb_rows(void *ctx, int b, int worker)
{
	(void)worker;
	const struct srgb_job *J = ctx;
	const int y0 = b * SRGB_ROWS, y1 = y0 + SRGB_ROWS < J->in->h ? y0 + SRGB_ROWS : J->in->h;
	const size_t row = (size_t)J->in->w * (size_t)J->in->c;
	const float *s = (const float *)J->in->data + (size_t)y0 * row;
	float *d = (float *)J->out->data + (size_t)y0 * row;
	for (size_t i = 0, n = (size_t)(y1 - y0) * row; i < n; i++)
		d[i] = s[i] > 0.0f ? linear_to_srgb(s[i]) : 0.0f;
}

int render_write_png(const char *path, const struct img *linear, struct sw_err *err)
{
	struct img s;
	if (linear->type != IMG_F32)
		return sw_err_set(err, "%s: the render is not a float image", path);
	if (img_alloc(&s, linear->w, linear->h, linear->c, IMG_F32, err))
		return -1;
	struct srgb_job J = { linear, &s };
	par_for(0, (linear->h + SRGB_ROWS - 1) / SRGB_ROWS, &J, srgb_rows);
	/* the 8-bit codes img_from_float would give (clamped to [0, 1], v * 255 + 0.5 rounded
	 * down), filtered and deflated in row bands on every core by mapio's writer */
	struct mapio_png o;
	mapio_png_default(&o);
	o.bits = 8;
	o.enc = MAPIO_PLAIN;
	o.coder = MAPIO_CODER_ZLIB;
	o.level = PREVIEW_ZLIB_LEVEL;
	o.filter = MAPIO_FILTER_PAETH;
	int rc = mapio_write_png(path, &s, &o, err);
	img_free(&s);
	return rc;
}
