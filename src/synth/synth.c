/* synth.c: the synthetic rig: procedural fabric, point lights at finite distance, a chrome
 * sphere, a perspective camera, noise; frames, scan.json and the truth maps. */
#include "synth/synth.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "img/img.h"
#include "scan/scan.h"

#define PLAID_N 12
static const int plaid_seq[PLAID_N] = { 0, 0, 0, 0, 1, 1, 2, 2, 1, 1, 3, 3 };
static const double plaid_pal[4][3] = {
	{ 0.55, 0.10, 0.08 }, { 0.08, 0.12, 0.35 }, { 0.75, 0.70, 0.45 }, { 0.06, 0.25, 0.10 } };

struct fabric {
	enum synth_weave weave;
	double px, py;     /* warp pitch across u, weft pitch across v (knit: wale, course) */
	double wfrac;      /* thread width / pitch */
	double thick;      /* thread crown height (px) */
	double und;        /* over/under undulation amplitude (px) */
	int plaid, holes;
	double warp_rgb[3], weft_rgb[3];
};

struct rig {
	int w, h;
	double f, cx, cy;  /* focal, principal point (pixel-centre coordinates) */
	double s;          /* mm per px on the plane */
	double zc;         /* camera height above the plane, mm */
	double rect[4];    /* swatch x0, y0, x1, y1 in pixels */
	double sc[3], sr;  /* sphere centre (camera frame, mm), radius mm */
	double scirc[3];   /* its image circle: u, v, r */
	int n;
	double lp[SCAN_MAX_LIGHTS][3]; /* light positions, mm */
	double power;      /* irradiance scale: 1 at distance dref */
	double dref;
	double bulb;       /* bulb radius mm */
	double exposure, black;
	double table_albedo;
};

void synth_opts_default(struct synth_opts *o)
{
	memset(o, 0, sizeof *o);
	o->weave = WEAVE_PLAIN;
	o->w = 768;
	o->h = 512;
	o->lights = 6;
	o->seed = 1;
	o->mask = 1;
	o->dark = 1;
	o->noise = 0.002;
	o->twill_angle = 45;
	o->mm_per_px = 0.2;
}

static const char *const weave_names[] = { "plain", "twill", "knit", "burlap" };

int synth_weave_parse(const char *name, enum synth_weave *out)
{
	for (int i = 0; i < 4; i++)
		if (strcmp(name, weave_names[i]) == 0) {
			*out = (enum synth_weave)i;
			return 0;
		}
	return -1;
}

const char *synth_weave_name(enum synth_weave w)
{
	return weave_names[w];
}

static int imod(int a, int m)
{
	int r = a % m;
	return r < 0 ? r + m : r;
}

/* ---- the fabric: height (px), colour, coverage at (u, v) in pixels ---- */

static int warp_up(const struct fabric *f, int i, int j)
{
	if (f->weave == WEAVE_TWILL)
		return imod(i - j, 4) < 2;
	return imod(i + j, 2) == 0;
}

/* Crown profile across a thread, x in thread widths (|x| < 0.5 inside). */
static double crown(double x)
{
	return cos(M_PI * x);
}

static void thread_colour(const struct fabric *f, int warp, int idx, double rgb[3])
{
	const double *c = f->plaid ? plaid_pal[plaid_seq[imod(idx, PLAID_N)]] : warp ? f->warp_rgb : f->weft_rgb;
	memcpy(rgb, c, 3 * sizeof(double));
}

/* Returns 1 where a thread covers (u, v), with its height and colour; 0 in a gap, where the
 * height and colour are those of the fabric's underside floor. */
static int woven(const struct fabric *f, double u, double v, double *h, double rgb[3])
{
	double au = u / f->px, av = v / f->py;
	int i = (int)floor(au), j = (int)floor(av);
	double fa = (au - i - 0.5) / f->wfrac, fb = (av - j - 0.5) / f->wfrac;
	double hw = -1e9, hf = -1e9;
	if (fabs(fa) < 0.5) {
		double t = av - 0.5;
		int j0 = (int)floor(t);
		double fr = t - j0;
		double s0 = warp_up(f, i, j0) ? 1 : -1, s1 = warp_up(f, i, j0 + 1) ? 1 : -1;
		double z = s0 + (s1 - s0) * (1 - cos(M_PI * fr)) * 0.5;
		hw = f->und * z + f->thick * crown(fa);
	}
	if (fabs(fb) < 0.5) {
		double t = au - 0.5;
		int i0 = (int)floor(t);
		double fr = t - i0;
		double s0 = warp_up(f, i0, j) ? -1 : 1, s1 = warp_up(f, i0 + 1, j) ? -1 : 1;
		double z = s0 + (s1 - s0) * (1 - cos(M_PI * fr)) * 0.5;
		hf = f->und * z + f->thick * crown(fb);
	}
	if (hw < -1e8 && hf < -1e8) {
		*h = -f->und - 0.3 * f->thick;
		rgb[0] = rgb[1] = rgb[2] = 0.08;
		return 0;
	}
	double shade;
	if (hw >= hf) {
		*h = hw;
		thread_colour(f, 1, i, rgb);
		shade = crown(fa);
	} else {
		*h = hf;
		thread_colour(f, 0, j, rgb);
		shade = crown(fb);
	}
	for (int c = 0; c < 3; c++)
		rgb[c] *= 0.8 + 0.2 * shade;
	return 1;
}

/* Jersey knit: V-shaped loops, one per cell (wale px, course py); each leg a tube. */
static double seg_dist(double x, double y, double x0, double y0, double x1, double y1, double *t)
{
	double dx = x1 - x0, dy = y1 - y0, l2 = dx * dx + dy * dy;
	double s = ((x - x0) * dx + (y - y0) * dy) / l2;
	s = s < 0 ? 0 : s > 1 ? 1 : s;
	*t = s;
	return hypot(x - (x0 + s * dx), y - (y0 + s * dy));
}

static int knit(const struct fabric *f, double u, double v, double *h, double rgb[3])
{
	double cw = f->px, ch = f->py, rr = 0.25 * f->wfrac * cw;
	int i = (int)floor(u / cw), j = (int)floor(v / ch);
	double best = -1e9;
	int bj = j;
	for (int dj = -1; dj <= 1; dj++)
		for (int di = -1; di <= 1; di++) {
			double x0 = (i + di) * cw, y0 = (j + dj) * ch;
			for (int leg = 0; leg < 2; leg++) {
				double ax = x0 + (leg ? 0.78 : 0.22) * cw, ay = y0 - 0.15 * ch;
				double bx = x0 + 0.5 * cw, by = y0 + 1.05 * ch, t;
				double d = seg_dist(u, v, ax, ay, bx, by, &t);
				if (d >= rr)
					continue;
				/* the leg rises over the loop below and dips under the one above */
				double hh = f->thick * crown(0.5 * d / rr) + f->und * cos(M_PI * t);
				if (hh > best) {
					best = hh;
					bj = j + dj;
				}
			}
		}
	if (best < -1e8) {
		*h = -f->und - 0.3 * f->thick;
		rgb[0] = rgb[1] = rgb[2] = 0.08;
		return 0;
	}
	*h = best;
	thread_colour(f, 1, bj, rgb);
	return 1;
}

static int fabric_at(const struct fabric *f, double u, double v, double *h, double rgb[3])
{
	return f->weave == WEAVE_KNIT ? knit(f, u, v, h, rgb) : woven(f, u, v, h, rgb);
}

/* ---- geometry ---- */

static void norm3(double v[3])
{
	double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
	for (int i = 0; i < 3; i++)
		v[i] /= l;
}

static double dot3(const double a[3], const double b[3])
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void plane_point(const struct rig *r, double u, double v, double hpx, double P[3])
{
	P[0] = (u - r->cx) * r->s;
	P[1] = -(v - r->cy) * r->s;
	P[2] = -r->zc + hpx * r->s;
}

/* Irradiance from light k at P with normal n (1 at dref facing the light). */
static double irradiance(const struct rig *r, int k, const double P[3], const double n[3])
{
	double l[3] = { r->lp[k][0] - P[0], r->lp[k][1] - P[1], r->lp[k][2] - P[2] };
	double d2 = dot3(l, l);
	norm3(l);
	double c = dot3(n, l);
	return c > 0 ? r->power * c * r->dref * r->dref / d2 : 0.0;
}

static int in_rect(const struct rig *r, double u, double v)
{
	return u >= r->rect[0] && u < r->rect[2] && v >= r->rect[1] && v < r->rect[3];
}

/* Radiance seen along the reflected ray from X in direction R while light k is on. */
static double env_radiance(const struct rig *r, const struct fabric *fb, int k, const double X[3],
			   const double R[3], int ch)
{
	double tl[3] = { r->lp[k][0] - X[0], r->lp[k][1] - X[1], r->lp[k][2] - X[2] };
	double dl = sqrt(dot3(tl, tl));
	norm3(tl);
	double ang = acos(fmin(1.0, dot3(tl, R)));
	if (ang < r->bulb / dl)
		return 30.0; /* the bulb: far over full scale */
	if (R[2] < 0) {
		/* the table or the swatch, mirrored */
		double t = (-r->zc - X[2]) / R[2];
		double Q[3] = { X[0] + t * R[0], X[1] + t * R[1], -r->zc };
		double u = Q[0] / r->s + r->cx, v = -Q[1] / r->s + r->cy;
		double n[3] = { 0, 0, 1 }, alb = r->table_albedo;
		if (in_rect(r, u, v)) {
			double hh, rgb[3];
			fabric_at(fb, u, v, &hh, rgb);
			alb = rgb[ch];
		}
		return alb * irradiance(r, k, Q, n);
	}
	return 0.003; /* the dark room */
}

/* Sphere hit along ray d from the camera: returns 1 with the point and normal. */
static int sphere_hit(const struct rig *r, const double d[3], double X[3], double N[3])
{
	double dc = dot3(d, r->sc), disc = dc * dc - (dot3(r->sc, r->sc) - r->sr * r->sr);
	if (disc < 0)
		return 0;
	double t = dc - sqrt(disc);
	for (int i = 0; i < 3; i++) {
		X[i] = t * d[i];
		N[i] = (X[i] - r->sc[i]) / r->sr;
	}
	return 1;
}

static void pixel_ray(const struct rig *r, double u, double v, double d[3])
{
	d[0] = (u - r->cx) / r->f;
	d[1] = -(v - r->cy) / r->f;
	d[2] = -1;
	norm3(d);
}

static void project(const struct rig *r, const double X[3], double *u, double *v)
{
	*u = r->cx + r->f * X[0] / -X[2];
	*v = r->cy - r->f * X[1] / -X[2];
}

/* The sphere's image circle along the radial direction: the tangent rays' projections. */
static void sphere_circle(struct rig *r)
{
	double a[3] = { r->sc[0], r->sc[1], r->sc[2] };
	double dist = sqrt(dot3(a, a));
	norm3(a);
	double beta = asin(r->sr / dist);
	/* rotate a by +-beta in the plane of a and the optical axis */
	double z[3] = { 0, 0, -1 }, p[3];
	double az = dot3(a, z);
	for (int i = 0; i < 3; i++)
		p[i] = z[i] - az * a[i]; /* toward the optical axis, perpendicular to a */
	double pl = sqrt(dot3(p, p));
	if (pl < 1e-9) {
		p[0] = 1;
		p[1] = p[2] = 0;
	} else {
		for (int i = 0; i < 3; i++)
			p[i] /= pl;
	}
	double e1[3], e2[3], u1, v1, u2, v2;
	for (int i = 0; i < 3; i++) {
		e1[i] = cos(beta) * a[i] + sin(beta) * p[i];
		e2[i] = cos(beta) * a[i] - sin(beta) * p[i];
	}
	project(r, e1, &u1, &v1);
	project(r, e2, &u2, &v2);
	r->scirc[0] = 0.5 * (u1 + u2);
	r->scirc[1] = 0.5 * (v1 + v2);
	r->scirc[2] = 0.5 * hypot(u1 - u2, v1 - v2);
}

/* ---- noise ---- */

static uint64_t rng_next(uint64_t *s)
{
	*s ^= *s << 13;
	*s ^= *s >> 7;
	*s ^= *s << 17;
	return *s;
}

static double rng_unit(uint64_t *s)
{
	return ((double)(rng_next(s) >> 11) + 0.5) / 9007199254740992.0;
}

static double rng_gauss(uint64_t *s)
{
	double a = rng_unit(s), b = rng_unit(s);
	return sqrt(-2.0 * log(a)) * cos(2 * M_PI * b);
}

/* ---- writing ---- */

static int write_frame(const char *dir, const char *name, const float *lin, int w, int h, int jpeg,
		       double noise, double black, uint64_t *rng, struct scan *s, enum frame_role role,
		       int light, enum backdrop bd, struct sw_err *err)
{
	char rel[128], path[PATH_MAX];
	snprintf(rel, sizeof rel, "frames/%s.%s", name, jpeg ? "jpg" : "png");
	snprintf(path, sizeof path, "%s/%s", dir, rel);
	struct img im;
	if (img_alloc(&im, w, h, 3, IMG_F32, err))
		return -1;
	float *d = im.data;
	for (size_t i = 0; i < (size_t)w * (size_t)h * 3; i++) {
		double v = lin[i] + black + noise * rng_gauss(rng);
		v = v < 0 ? 0 : v > 1 ? 1 : v;
		d[i] = (float)(jpeg ? linear_to_srgb((float)v) : v);
	}
	int rc = jpeg ? img_write(path, &im, err) : img_write_png(path, &im, 1, err);
	img_free(&im);
	if (rc)
		return -1;
	return scan_add_frame(s, role, light, bd, rel, err);
}

static int write_truth_map(const char *dir, const char *name, float *data, int w, int h, int c,
			   struct sw_err *err)
{
	struct img im = { w, h, c, IMG_F32, data };
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/truth/%s.exr", dir, name);
	return img_write_exr(path, &im, err);
}

/* ---- the scan, stage by stage ---- */

/* One synthetic scan being made: the fabric, the rig, the truth maps, the frame being
 * rendered and the scan folder's record. */
struct synth {
	const struct synth_opts *o;
	const char *dir;
	int w, h;
	size_t np;
	struct fabric fb;
	struct rig r;
	double C[3];          /* the swatch's centre on the table (camera frame, mm) */
	uint64_t rng;         /* one stream for the light layout and then every frame's noise */
	int no_sphere, want_mask;
	float *tn, *ta, *th, *tal; /* truth: normal, albedo, height, coverage */
	float *frame;
	unsigned char *onsphere;   /* the bead's pixels, flat in the truth normal */
	struct scan s;
	int have_scan;
};

/* The fabric of o: weave, pitch, thread width and relief, colours. */
static void fabric_setup(struct fabric *fb, const struct synth_opts *o)
{
	memset(fb, 0, sizeof *fb);
	fb->weave = o->weave;
	fb->plaid = o->plaid;
	fb->holes = o->holes || o->weave == WEAVE_BURLAP;
	double pitch = o->pitch_px > 0 ? o->pitch_px : o->weave == WEAVE_BURLAP ? 14 : o->weave == WEAVE_KNIT ? 12 : 8;
	fb->px = pitch;
	fb->py = o->weave == WEAVE_TWILL ? pitch * tan(o->twill_angle * M_PI / 180.0)
	       : o->weave == WEAVE_KNIT ? pitch * 0.8 : pitch;
	fb->wfrac = fb->holes ? 0.62 : 0.92;
	if (o->weave == WEAVE_KNIT)
		fb->wfrac = fb->holes ? 0.6 : 0.95;
	fb->thick = 0.2 * pitch;
	fb->und = 0.12 * pitch;
	double warp[3] = { 0.62, 0.42, 0.30 }, weft[3] = { 0.45, 0.45, 0.52 };
	if (o->weave == WEAVE_BURLAP) {
		double b1[3] = { 0.55, 0.42, 0.25 }, b2[3] = { 0.50, 0.38, 0.22 };
		memcpy(warp, b1, sizeof warp);
		memcpy(weft, b2, sizeof weft);
	}
	memcpy(fb->warp_rgb, warp, sizeof warp);
	memcpy(fb->weft_rgb, weft, sizeof weft);
}

/* The rig: camera, the swatch's rectangle, the bead resting on the table, the lights around
 * the swatch's centre (from the seeded stream), exposure; a white card instead when asked. */
static void rig_setup(struct synth *y)
{
	const struct synth_opts *o = y->o;
	struct rig *r = &y->r;
	int w = y->w, h = y->h;
	memset(r, 0, sizeof *r);
	r->w = w;
	r->h = h;
	r->f = o->focal_px > 0 ? o->focal_px : (double)w;
	r->cx = (w - 1) * 0.5;
	r->cy = (h - 1) * 0.5;
	r->s = o->mm_per_px > 0 ? o->mm_per_px : 0.2;
	r->zc = r->f * r->s;
	double rpx = fmax(10.0, 0.06 * fmin(w, h));
	r->sr = rpx * r->s;
	double su, sv;
	if (o->sphere_corner) {
		su = w - 1.9 * rpx;
		sv = 1.9 * rpx;
		r->rect[0] = 0.03 * w;
		r->rect[1] = 0.04 * h;
		r->rect[2] = w - 4.2 * rpx;
		r->rect[3] = 0.96 * h;
	} else {
		su = w - 2.2 * rpx;
		sv = 0.5 * h;
		r->rect[0] = 0.03 * w;
		r->rect[1] = 0.04 * h;
		r->rect[2] = w - 4.6 * rpx;
		r->rect[3] = 0.96 * h;
	}
	/* the sphere rests on the table: its centre one radius above the plane point under it */
	double base[3];
	plane_point(r, su, sv, 0, base);
	/* the centre's projection moves outward with height; aim the base so it projects near (su, sv) */
	double k = (r->zc - r->sr) / r->zc;
	r->sc[0] = base[0] * k;
	r->sc[1] = base[1] * k;
	r->sc[2] = -r->zc + r->sr;
	sphere_circle(r);
	/* lights */
	double swc_u = 0.5 * (r->rect[0] + r->rect[2]), swc_v = 0.5 * (r->rect[1] + r->rect[3]);
	plane_point(r, swc_u, swc_v, 0, y->C);
	double swatch_mm = (r->rect[2] - r->rect[0]) * r->s;
	double D = o->light_distance > 0 ? o->light_distance : 3.0 * swatch_mm;
	y->rng = 0x9E3779B97F4A7C15ull ^ ((uint64_t)o->seed * 0xD1B54A32D192ED03ull);
	if (!y->rng)
		y->rng = 1;
	r->n = o->lights;
	double phase = 2 * M_PI * rng_unit(&y->rng);
	for (int i = 0; i < r->n; i++) {
		double az = phase + 2 * M_PI * i / r->n + 0.15 * (rng_unit(&y->rng) - 0.5);
		double el = (40.0 + 20.0 * ((i % 2) ? 1 : 0) + 6.0 * (rng_unit(&y->rng) - 0.5)) * M_PI / 180.0;
		r->lp[i][0] = y->C[0] + D * cos(el) * cos(az);
		r->lp[i][1] = y->C[1] + D * cos(el) * sin(az);
		r->lp[i][2] = y->C[2] + D * sin(el);
	}
	r->dref = D;
	r->power = 1.0;
	r->bulb = 0.1 * D;
	r->exposure = 0.9;
	r->black = o->dark ? 0.01 : 0.0;
	r->table_albedo = 0.2;
	y->no_sphere = o->no_sphere;
	y->want_mask = o->mask;
	if (o->white_card) {
		/* the same lights (placed from the swatch rectangle above) over a white card */
		memset(r->rect, 0, sizeof r->rect);
		r->table_albedo = 0.8;
		y->fb.holes = 0;
		y->no_sphere = 1;
		y->want_mask = 0;
	}
}

/* The truth maps: the fabric's normal (from its height by central differences), albedo,
 * height and coverage (3 x 3 samples a pixel) inside the swatch; the flat table outside. */
static void truth_maps(struct synth *y)
{
	const struct rig *r = &y->r;
	const struct fabric *fb = &y->fb;
	for (int v = 0; v < y->h; v++)
		for (int u = 0; u < y->w; u++) {
			size_t i = (size_t)v * (size_t)y->w + (size_t)u;
			double n[3] = { 0, 0, 1 }, rgb[3] = { r->table_albedo, r->table_albedo, r->table_albedo }, hh = 0;
			double cover = 0;
			if (in_rect(r, u, v)) {
				fabric_at(fb, u, v, &hh, rgb);
				const double e = 0.25;
				double h1, h2, h3, h4, tmp[3];
				fabric_at(fb, u + e, v, &h1, tmp);
				fabric_at(fb, u - e, v, &h2, tmp);
				fabric_at(fb, u, v + e, &h3, tmp);
				fabric_at(fb, u, v - e, &h4, tmp);
				n[0] = -(h1 - h2) / (2 * e);
				n[1] = (h3 - h4) / (2 * e);
				n[2] = 1;
				norm3(n);
				int in = 0;
				for (int a = 0; a < 3; a++)
					for (int b = 0; b < 3; b++) {
						double dh, dc[3];
						in += fabric_at(fb, u + (a - 1) / 3.0, v + (b - 1) / 3.0, &dh, dc);
					}
				cover = fb->holes ? in / 9.0 : 1.0;
			}
			y->tn[3 * i] = (float)n[0];
			y->tn[3 * i + 1] = (float)n[1];
			y->tn[3 * i + 2] = (float)n[2];
			for (int c = 0; c < 3; c++)
				y->ta[3 * i + (size_t)c] = (float)rgb[c];
			y->th[i] = (float)hh;
			y->tal[i] = (float)cover;
		}
}

/* The scan's record (scan.json's keys before the frames) and the swatch mask when asked. */
static int scan_begin(struct synth *y, struct sw_err *err)
{
	const struct rig *r = &y->r;
	scan_init(&y->s, y->dir, "synth");
	y->have_scan = 1;
	y->s.srgb = y->o->jpeg;
	y->s.focal_px = r->f;
	y->s.mm_per_px = r->s;
	snprintf(y->s.status, sizeof y->s.status, "captured");
	if (y->o->sphere_hint && !y->no_sphere) {
		y->s.has_sphere = 1;
		y->s.sphere_center[0] = r->scirc[0];
		y->s.sphere_center[1] = r->scirc[1];
		y->s.sphere_radius = r->scirc[2];
	}
	if (!y->want_mask)
		return 0;
	struct img m;
	if (img_alloc(&m, y->w, y->h, 1, IMG_U8, err))
		return -1;
	for (int v = 0; v < y->h; v++)
		for (int u = 0; u < y->w; u++)
			((uint8_t *)m.data)[(size_t)v * (size_t)y->w + (size_t)u] = in_rect(r, u, v) ? 255 : 0;
	char mp[PATH_MAX];
	snprintf(mp, sizeof mp, "%s/swatch-mask.png", y->dir);
	int mrc = img_write_png(mp, &m, 1, err);
	img_free(&m);
	if (mrc)
		return -1;
	snprintf(y->s.mask, sizeof y->s.mask, "swatch-mask.png");
	return 0;
}

/* Light kl's frame without the bead: the fabric (over the table through its gaps) and the
 * table, each lit by the lamp at its distance. */
static void render_fabric(struct synth *y, int kl)
{
	const struct rig *r = &y->r;
	for (int v = 0; v < y->h; v++)
		for (int u = 0; u < y->w; u++) {
			size_t i = (size_t)v * (size_t)y->w + (size_t)u;
			double n[3] = { y->tn[3 * i], y->tn[3 * i + 1], y->tn[3 * i + 2] }, P[3];
			plane_point(r, u, v, y->th[i], P);
			double E = irradiance(r, kl, P, n);
			double fl[3] = { 0, 0, 1 }, Pf[3];
			plane_point(r, u, v, 0, Pf);
			double Et = irradiance(r, kl, Pf, fl);
			for (int c = 0; c < 3; c++) {
				double fab = y->ta[3 * i + (size_t)c] * E;
				double val = in_rect(r, u, v) ? y->tal[i] * fab + (1 - y->tal[i]) * r->table_albedo * Et
							       : r->table_albedo * Et;
				y->frame[3 * i + (size_t)c] = (float)(r->exposure * val);
			}
		}
}

/* The chrome bead over light kl's frame: 5 x 5 rays a pixel in the box around its image
 * circle, each reflected into the lamp, the fabric and the table (env_radiance); the box is
 * empty when there is no bead. Marks the bead's pixels in onsphere. */
static void render_bead(struct synth *y, int kl)
{
	const struct rig *r = &y->r;
	int w = y->w, h = y->h;
	int bx0 = (int)floor(r->scirc[0] - r->scirc[2] * 1.3 - 2), bx1 = (int)ceil(r->scirc[0] + r->scirc[2] * 1.3 + 2);
	int by0 = (int)floor(r->scirc[1] - r->scirc[2] * 1.3 - 2), by1 = (int)ceil(r->scirc[1] + r->scirc[2] * 1.3 + 2);
	bx0 = bx0 < 0 ? 0 : bx0;
	by0 = by0 < 0 ? 0 : by0;
	bx1 = bx1 > w - 1 ? w - 1 : bx1;
	by1 = by1 > h - 1 ? h - 1 : by1;
	const int SS = 5;
	if (y->no_sphere)
		by1 = by0 - 1; /* an empty box: no bead */
	for (int v = by0; v <= by1; v++)
		for (int u = bx0; u <= bx1; u++) {
			double acc[3] = { 0, 0, 0 };
			int hits = 0;
			for (int a = 0; a < SS; a++)
				for (int b = 0; b < SS; b++) {
					double d[3], X[3], N[3];
					pixel_ray(r, u + (a + 0.5) / SS - 0.5, v + (b + 0.5) / SS - 0.5, d);
					if (!sphere_hit(r, d, X, N))
						continue;
					hits++;
					double dn = dot3(d, N), R[3];
					for (int q = 0; q < 3; q++)
						R[q] = d[q] - 2 * dn * N[q];
					for (int c = 0; c < 3; c++)
						acc[c] += 0.9 * env_radiance(r, &y->fb, kl, X, R, c);
				}
			if (!hits)
				continue;
			size_t i = (size_t)v * (size_t)w + (size_t)u;
			y->onsphere[i] = 1;
			double cov = hits / (double)(SS * SS);
			for (int c = 0; c < 3; c++) {
				double bg = y->frame[3 * i + (size_t)c];
				y->frame[3 * i + (size_t)c] = (float)(acc[c] / (SS * SS) * r->exposure + (1 - cov) * bg);
			}
		}
}

static int put_frame(struct synth *y, const char *name, enum frame_role role, int light, enum backdrop bd,
		     struct sw_err *err)
{
	return write_frame(y->dir, name, y->frame, y->w, y->h, y->o->jpeg, y->o->noise, y->r.black, &y->rng,
			   &y->s, role, light, bd, err);
}

/* One frame a light, then the dark frame when asked. */
static int light_frames(struct synth *y, struct sw_err *err)
{
	for (int kl = 0; kl < y->r.n; kl++) {
		render_fabric(y, kl);
		render_bead(y, kl);
		char name[32];
		snprintf(name, sizeof name, "light-%d", kl);
		if (put_frame(y, name, ROLE_LIGHT, kl, BACKDROP_NONE, err))
			return -1;
	}
	if (y->o->dark) {
		memset(y->frame, 0, y->np * 3 * sizeof(float));
		if (put_frame(y, "dark", ROLE_DARK, -1, BACKDROP_NONE, err))
			return -1;
	}
	return 0;
}

/* Perforated fabric's backdrops: every light on at 1/n power; the swatch over a black and a
 * white sheet, then the sheets alone. */
static int backdrop_frames(struct synth *y, struct sw_err *err)
{
	const struct rig *r = &y->r;
	const double bd_alb[2] = { 0.03, 0.85 };
	const enum backdrop bds[2] = { BACKDROP_BLACK, BACKDROP_WHITE };
	for (int clean = 0; clean < 2; clean++)
		for (int b = 0; b < 2; b++) {
			for (int v = 0; v < y->h; v++)
				for (int u = 0; u < y->w; u++) {
					size_t i = (size_t)v * (size_t)y->w + (size_t)u;
					double n[3] = { y->tn[3 * i], y->tn[3 * i + 1], y->tn[3 * i + 2] }, P[3], Pf[3];
					double fl[3] = { 0, 0, 1 };
					plane_point(r, u, v, y->th[i], P);
					plane_point(r, u, v, 0, Pf);
					double E = 0, Et = 0;
					for (int kl = 0; kl < r->n; kl++) {
						E += irradiance(r, kl, P, n) / r->n;
						Et += irradiance(r, kl, Pf, fl) / r->n;
					}
					double a = (!clean && in_rect(r, u, v)) ? y->tal[i] : 0.0;
					for (int c = 0; c < 3; c++)
						y->frame[3 * i + (size_t)c] = (float)(r->exposure * (a * y->ta[3 * i + (size_t)c] * E +
							(1 - a) * bd_alb[b] * Et));
				}
			char name[48];
			snprintf(name, sizeof name, "%s-%s", clean ? "clean" : "backdrop", b ? "white" : "black");
			if (put_frame(y, name, clean ? ROLE_CLEAN : ROLE_BACKDROP, -1, bds[b], err))
				return -1;
		}
	return 0;
}

/* truth/lights.json: each lamp's position and its direction from the swatch's centre and
 * from the bead, the bead itself. */
static int truth_lights(const struct synth *y, struct sw_err *err)
{
	const struct rig *r = &y->r;
	const double *C = y->C;
	json_t *lj = json_object(), *la = json_array();
	for (int kl = 0; kl < r->n; kl++) {
		json_t *e = json_object();
		double d1[3] = { r->lp[kl][0] - C[0], r->lp[kl][1] - C[1], r->lp[kl][2] - C[2] };
		double d2[3] = { r->lp[kl][0] - r->sc[0], r->lp[kl][1] - r->sc[1], r->lp[kl][2] - r->sc[2] };
		norm3(d1);
		norm3(d2);
		json_object_set_new(e, "index", json_integer(kl));
		json_object_set_new(e, "direction", sw_json_vec(d1, 3));
		json_object_set_new(e, "direction_at_sphere", sw_json_vec(d2, 3));
		json_object_set_new(e, "position_mm", sw_json_vec(r->lp[kl], 3));
		json_object_set_new(e, "intensity", json_real(r->power));
		json_array_append_new(la, e);
	}
	json_object_set_new(lj, "frame", json_string("camera: x right, y up, z toward the camera; mm; "
						    "the camera at the origin looking down -z"));
	json_object_set_new(lj, "lights", la);
	json_t *sp = json_object();
	json_object_set_new(sp, "center_mm", sw_json_vec(r->sc, 3));
	json_object_set_new(sp, "radius_mm", json_real(r->sr));
	json_object_set_new(sp, "center", sw_json_vec(r->scirc, 2));
	json_object_set_new(sp, "radius", json_real(r->scirc[2]));
	json_object_set_new(lj, "sphere", sp);
	json_object_set_new(lj, "swatch_center_mm", sw_json_vec(C, 3));
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/truth/lights.json", y->dir);
	int rc = sw_json_write_atomic(path, lj, err);
	json_decref(lj);
	return rc;
}

/* truth/truth.json: the weave, the exact lattice of its repeat and the rig's figures. */
static int truth_pattern(const struct synth *y, struct sw_err *err)
{
	const struct synth_opts *o = y->o;
	const struct fabric *fb = &y->fb;
	json_t *tj = json_object();
	double a1[2], a2[2];
	if (o->weave == WEAVE_KNIT) {
		a1[0] = fb->px; a1[1] = 0;
		a2[0] = 0; a2[1] = fb->py * (fb->plaid ? PLAID_N : 1);
	} else if (fb->plaid) {
		a1[0] = PLAID_N * fb->px; a1[1] = 0;
		a2[0] = 0; a2[1] = PLAID_N * fb->py;
	} else if (o->weave == WEAVE_TWILL) {
		a1[0] = 4 * fb->px; a1[1] = 0;
		a2[0] = fb->px; a2[1] = fb->py;
	} else {
		a1[0] = 2 * fb->px; a1[1] = 0;
		a2[0] = fb->px; a2[1] = fb->py;
	}
	json_object_set_new(tj, "weave", json_string(weave_names[o->weave]));
	json_t *lat = json_array();
	json_array_append_new(lat, sw_json_vec(a1, 2));
	json_array_append_new(lat, sw_json_vec(a2, 2));
	json_object_set_new(tj, "lattice_px", lat);
	json_object_set_new(tj, "lattice_note", json_string("two vectors in pixels (x right, y down the rows) "
							    "spanning the exact repeat of height, normal and albedo"));
	json_object_set_new(tj, "pitch_px", json_real(fb->px));
	json_object_set_new(tj, "weft_pitch_px", json_real(fb->py));
	if (o->weave == WEAVE_TWILL)
		json_object_set_new(tj, "twill_angle_deg", json_real(o->twill_angle));
	json_object_set_new(tj, "plaid", json_boolean(fb->plaid));
	json_object_set_new(tj, "holes", json_boolean(fb->holes));
	json_object_set_new(tj, "mm_per_px", json_real(y->r.s));
	json_object_set_new(tj, "focal_px", json_real(y->r.f));
	json_object_set_new(tj, "swatch_rect_px", sw_json_vec(y->r.rect, 4));
	double sz[2] = { y->w, y->h };
	json_object_set_new(tj, "size", sw_json_vec(sz, 2));
	json_object_set_new(tj, "seed", json_integer(o->seed));
	json_object_set_new(tj, "noise", json_real(o->noise));
	json_object_set_new(tj, "jpeg", json_boolean(o->jpeg));
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/truth/truth.json", y->dir);
	int rc = sw_json_write_atomic(path, tj, err);
	json_decref(tj);
	return rc;
}

/* The truth folder: the maps (outside the swatch the flat table; the bead flat too), the
 * lights and the pattern. */
static int write_truth(struct synth *y, struct sw_err *err)
{
	for (size_t i = 0; i < y->np; i++)
		if (y->onsphere[i]) {
			/* the bead is no fabric: mark it in the truth alpha-free normal as flat */
			y->tn[3 * i] = 0;
			y->tn[3 * i + 1] = 0;
			y->tn[3 * i + 2] = 1;
		}
	if (write_truth_map(y->dir, "normal", y->tn, y->w, y->h, 3, err) ||
	    write_truth_map(y->dir, "albedo", y->ta, y->w, y->h, 3, err) ||
	    write_truth_map(y->dir, "height", y->th, y->w, y->h, 1, err))
		return -1;
	if (y->fb.holes && write_truth_map(y->dir, "alpha", y->tal, y->w, y->h, 1, err))
		return -1;
	return truth_lights(y, err) || truth_pattern(y, err) ? -1 : 0;
}

int synth_scan(const char *dir, const struct synth_opts *o, struct sw_err *err)
{
	if (o->w < 64 || o->h < 64 || (size_t)o->w * (size_t)o->h > (64u << 20))
		return sw_err_set(err, "synth: size %dx%d out of range (64x64 .. 64 MP)", o->w, o->h);
	if (o->lights < 1 || o->lights > SCAN_MAX_LIGHTS)
		return sw_err_set(err, "synth: %d lights out of range (1..%d)", o->lights, SCAN_MAX_LIGHTS);
	if (!(o->twill_angle > 5 && o->twill_angle < 85))
		return sw_err_set(err, "synth: twill angle %g out of range (5..85 degrees)", o->twill_angle);
	char sub[PATH_MAX];
	snprintf(sub, sizeof sub, "%s/frames", dir);
	if (sw_mkdir_p(sub, 0755, err))
		return -1;
	snprintf(sub, sizeof sub, "%s/truth", dir);
	if (sw_mkdir_p(sub, 0755, err))
		return -1;

	struct synth y;
	memset(&y, 0, sizeof y);
	y.o = o;
	y.dir = dir;
	y.w = o->w;
	y.h = o->h;
	y.np = (size_t)y.w * (size_t)y.h;
	fabric_setup(&y.fb, o);
	rig_setup(&y);
	y.tn = sw_try_malloc_array(y.np * 3, sizeof(float));
	y.ta = sw_try_malloc_array(y.np * 3, sizeof(float));
	y.th = sw_try_malloc_array(y.np, sizeof(float));
	y.tal = sw_try_malloc_array(y.np, sizeof(float));
	y.frame = sw_try_malloc_array(y.np * 3, sizeof(float));
	y.onsphere = sw_try_calloc(y.np, 1);
	int rc = -1;
	if (!y.tn || !y.ta || !y.th || !y.tal || !y.frame || !y.onsphere) {
		sw_err_set(err, "synth: out of memory for %dx%d", y.w, y.h);
		goto out;
	}
	truth_maps(&y);
	if (scan_begin(&y, err) || light_frames(&y, err) || (y.fb.holes && backdrop_frames(&y, err)) ||
	    scan_save(&y.s, err) || write_truth(&y, err))
		goto out;
	rc = 0;
out:
	if (y.have_scan)
		scan_free(&y.s);
	free(y.tn);
	free(y.ta);
	free(y.th);
	free(y.tal);
	free(y.frame);
	free(y.onsphere);
	return rc;
}
