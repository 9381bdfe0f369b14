/* fabgen.c: procedural fabric maps of known repeat (fabgen.h). */
#include "../lib/fabgen.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

double fab_gauss(unsigned *st)
{
	double u[2];
	for (int i = 0; i < 2; i++) {
		*st = *st * 1664525u + 1013904223u;
		u[i] = ((*st >> 8) + 0.5) / 16777216.0;
	}
	return sqrt(-2.0 * log(u[0])) * cos(2.0 * M_PI * u[1]);
}

static int over(enum fab_weave w, int i, int j)
{
	if (w == FAB_PLAIN)
		return ((i + j) & 1) == 0;
	return (((i + j) % 4) + 4) % 4 < 2;
}

struct pt {
	double h, hw, hf, alpha;
	int i, j;
};

static double course_px(const struct fab_spec *s)
{
	return s->course > 0 ? s->course : 0.8 * s->period;
}

/* A jersey knit: on each wale i and course j a loop of two legs leaning to the middle, each a
 * round yarn; the legs meet the next course at its ends (the height fades there). */
static void eval_knit(const struct fab_spec *s, double x, double y, struct pt *o)
{
	double th = s->angle_deg * M_PI / 180.0, c = cos(th), sn = sin(th);
	double su = (c * x + sn * y) / s->period, tu = (-sn * x + c * y) / course_px(s);
	int i = (int)floor(su), j = (int)floor(tu);
	double fs = su - i - 0.5, ft = tu - j - 0.5;
	double dl = fabs(fs + 0.25 - 0.3 * ft), dr = fabs(fs - 0.25 + 0.3 * ft);
	double pl = dl < 0.22 ? cos(M_PI * dl / 0.44) : 0, pr = dr < 0.22 ? cos(M_PI * dr / 0.44) : 0;
	double env = 0.6 + 0.4 * cos(M_PI * ft);
	o->hw = pl * pl * env;
	o->hf = pr * pr * env;
	o->h = s->amp * (o->hw > o->hf ? o->hw : o->hf);
	double a = (fmin(dl, dr) - 0.2) / 0.05;
	o->alpha = 1 - (a < 0 ? 0 : a > 1 ? 1 : a);
	o->i = i;
	o->j = j;
}

static void eval(const struct fab_spec *s, double x, double y, struct pt *o)
{
	if (s->weave == FAB_KNIT) {
		eval_knit(s, x, y, o);
		return;
	}
	double th = s->angle_deg * M_PI / 180.0, c = cos(th), sn = sin(th);
	double su = (c * x + sn * y) / s->period, tu = (-sn * x + c * y) / s->period;
	int i = (int)floor(su), j = (int)floor(tu);
	double fs = su - i - 0.5, ft = tu - j - 0.5;
	double o1 = over(s->weave, i, j) ? 1 : -1;
	double on = over(s->weave, i, ft >= 0 ? j + 1 : j - 1) ? 1 : -1;
	double wc = 0.5 + 0.5 * cos(M_PI * fabs(ft));
	double uw = wc * o1 + (1 - wc) * on;
	double of = over(s->weave, i, j) ? -1 : 1;
	double onf = over(s->weave, fs >= 0 ? i + 1 : i - 1, j) ? -1 : 1;
	double wf = 0.5 + 0.5 * cos(M_PI * fabs(fs));
	double uf = wf * of + (1 - wf) * onf;
	double cw = cos(M_PI * fs) * cos(M_PI * fs), cf = cos(M_PI * ft) * cos(M_PI * ft);
	o->hw = cw * (0.6 + 0.4 * uw);
	o->hf = cf * (0.6 + 0.4 * uf);
	double d = o->hw - o->hf;
	o->h = s->amp * 0.5 * (o->hw + o->hf + sqrt(d * d + 0.01));
	double r = hypot(0.5 - fabs(fs), 0.5 - fabs(ft));
	double a = (r - 0.14) / 0.1;
	o->alpha = a < 0 ? 0 : a > 1 ? 1 : a * a * (3 - 2 * a);
	o->i = i;
	o->j = j;
}

static void colour(const struct fab_spec *s, int idx, int warp, double out[3])
{
	static const double pal[4][3] = { { 0.50, 0.08, 0.08 }, { 0.08, 0.12, 0.40 }, { 0.70, 0.68, 0.55 },
					  { 0.08, 0.30, 0.10 } };
	static const int stripes[8] = { 0, 0, 1, 1, 1, 2, 0, 3 };
	int per = warp ? (s->stripe_x > 0 ? s->stripe_x : s->plaid) : (s->stripe_y > 0 ? s->stripe_y : s->plaid);
	if (s->check > 0) {
		int k = (((idx % (2 * s->check)) + 2 * s->check) % (2 * s->check)) / s->check;
		memcpy(out, pal[k ? 2 : 1], 3 * sizeof *out);
		return;
	}
	if (per > 0) {
		int k = ((idx % per) + per) % per;
		const double *p = pal[stripes[k * 8 / per]];
		memcpy(out, p, 3 * sizeof *out);
		return;
	}
	static const double wa[3] = { 0.55, 0.45, 0.35 }, we[3] = { 0.45, 0.40, 0.32 };
	memcpy(out, warp ? wa : we, 3 * sizeof *out);
}

int fab_make(const struct fab_spec *s, struct material *m, struct img *height, double lat[2][2])
{
	memset(m, 0, sizeof *m);
	img_alloc(&m->albedo, s->w, s->h, 3, IMG_F32, NULL);
	img_alloc(&m->normal, s->w, s->h, 3, IMG_F32, NULL);
	img_alloc(&m->confidence, s->w, s->h, 1, IMG_F32, NULL);
	if (s->holes)
		img_alloc(&m->alpha, s->w, s->h, 1, IMG_F32, NULL);
	if (height)
		img_alloc(height, s->w, s->h, 1, IMG_F32, NULL);
	unsigned st = s->seed ? s->seed : 12345u;
	const double e = 0.25;
	/* the print: blobs of random size, place and colour (a tint over the yarn colours) */
	enum { NBLOB = 48 };
	double blob[NBLOB][6];
	unsigned bs = st ^ 0x9e3779b9u;
	for (int b = 0; b < NBLOB && s->print; b++) {
		for (int k = 0; k < 6; k++) {
			bs = bs * 1664525u + 1013904223u;
			blob[b][k] = ((bs >> 8) + 0.5) / 16777216.0;
		}
		blob[b][0] *= s->w;
		blob[b][1] *= s->h;
		blob[b][2] = 6 + 0.08 * (s->w < s->h ? s->w : s->h) * blob[b][2];
	}
	for (int y = 0; y < s->h; y++)
		for (int x = 0; x < s->w; x++) {
			struct pt p, px0, px1, py0, py1;
			eval(s, x, y, &p);
			eval(s, x - e, y, &px0);
			eval(s, x + e, y, &px1);
			eval(s, x, y - e, &py0);
			eval(s, x, y + e, &py1);
			double gx = (px1.h - px0.h) / (2 * e), gr = (py1.h - py0.h) / (2 * e);
			double n[3] = { -gx, gr, 1 };
			for (int k = 0; k < 3; k++)
				n[k] += (k < 2 ? s->noise : 0) * fab_gauss(&st);
			double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
			float *nd = img_f32(&m->normal, x, y);
			for (int k = 0; k < 3; k++)
				nd[k] = (float)(n[k] / l);
			double cw[3], cf[3];
			if (s->weave == FAB_KNIT) {
				/* one yarn a course: the stripes and checks run by course (and wale) */
				double ck[3];
				colour(s, p.j, 0, cw);
				if (s->stripe_x > 0 || s->plaid > 0) {
					colour(s, p.i, 1, ck);
					for (int k = 0; k < 3; k++)
						cw[k] = 0.5 * (cw[k] + ck[k]);
				}
				memcpy(cf, cw, sizeof cw);
			} else {
				colour(s, p.i, 1, cw);
				colour(s, p.j, 0, cf);
			}
			for (int b = 0; b < NBLOB && s->print; b++) {
				double r2 = ((x - blob[b][0]) * (x - blob[b][0]) + (y - blob[b][1]) * (y - blob[b][1])) /
					    (blob[b][2] * blob[b][2]);
				double wgt = exp(-r2);
				for (int k = 0; k < 3; k++) {
					cw[k] = (1 - wgt) * cw[k] + wgt * (0.1 + 0.8 * blob[b][3 + k]);
					cf[k] = (1 - wgt) * cf[k] + wgt * (0.1 + 0.8 * blob[b][3 + k]);
				}
			}
			double t = 1.0 / (1.0 + exp(-12.0 * (p.hw - p.hf)));
			double shade = 0.7 + 0.3 * (p.hw > p.hf ? p.hw : p.hf);
			if (s->printed) {
				/* the pattern alone, half warp and half weft colour */
				for (int k = 0; k < 3; k++)
					cw[k] = cf[k] = 0.5 * (cw[k] + cf[k]);
				t = 1;
				shade = 1;
			}
			float *ad = img_f32(&m->albedo, x, y);
			for (int k = 0; k < 3; k++)
				ad[k] = (float)(shade * (t * cw[k] + (1 - t) * cf[k]) + s->noise * fab_gauss(&st));
			*img_f32(&m->confidence, x, y) = (float)(0.5 + 0.5 * shade);
			if (s->holes)
				*img_f32(&m->alpha, x, y) = (float)p.alpha;
			if (height)
				*img_f32(height, x, y) = (float)p.h;
		}
	if (lat) {
		/* the weave's primitive lattice in thread units (knit: wales, courses) */
		double u[2][2];
		if (s->weave == FAB_PLAIN) {
			/* a plain weave repeats on the diagonals (the holes on every thread) */
			u[0][0] = 1; u[0][1] = 1;
			u[1][0] = 1; u[1][1] = -1;
		} else if (s->weave == FAB_TWILL) {
			u[0][0] = 1; u[0][1] = -1;
			u[1][0] = 2; u[1][1] = 2;
		} else {
			u[0][0] = 1; u[0][1] = 0;
			u[1][0] = 0; u[1][1] = 1;
		}
		/* with a colour pattern: the weave's vectors on whole colour repeats along each axis
		 * (by enumeration: the shortest, then the least cell with it) */
		int px = s->check > 0 ? 2 * s->check : s->stripe_x > 0 ? s->stripe_x : s->plaid;
		int py = s->check > 0 ? 2 * s->check : s->stripe_y > 0 ? s->stripe_y : s->plaid;
		if (s->print)
			px = py = 0;
		if (px > 0 || py > 0) {
			double best[2][2] = { { 0, 0 }, { 0, 0 } }, bl = 1e30, ba = 1e30;
			int have = 0;
			for (int pass = 0; pass < 2; pass++)
				for (int m = -80; m <= 80; m++)
					for (int n = -80; n <= 80; n++) {
						double v0 = m * u[0][0] + n * u[1][0], v1 = m * u[0][1] + n * u[1][1];
						if ((m == 0 && n == 0) || (px > 0 && fmod(fabs(v0), px) != 0) ||
						    (py > 0 && fmod(fabs(v1), py) != 0))
							continue;
						double l = hypot(v0, v1);
						if (pass == 0 && l < bl) {
							bl = l;
							best[0][0] = v0;
							best[0][1] = v1;
							have = 1;
						}
						double ar = fabs(best[0][0] * v1 - best[0][1] * v0);
						if (pass == 1 && ar > 1e-9 && (ar < ba - 1e-9 || (fabs(ar - ba) <= 1e-9 && l < hypot(best[1][0], best[1][1])))) {
							ba = ar;
							best[1][0] = v0;
							best[1][1] = v1;
						}
					}
			if (have)
				memcpy(u, best, sizeof u);
		}
		double th = s->angle_deg * M_PI / 180.0, c = cos(th), sn = sin(th);
		double sy = s->weave == FAB_KNIT ? course_px(s) : s->period;
		for (int k = 0; k < 2; k++) {
			lat[k][0] = c * s->period * u[k][0] - sn * sy * u[k][1];
			lat[k][1] = sn * s->period * u[k][0] + c * sy * u[k][1];
		}
	}
	return 0;
}

int fab_on_lattice(const double v[2], const double ta[2], const double tb[2], double tol)
{
	double det = ta[0] * tb[1] - ta[1] * tb[0];
	double ci = (v[0] * tb[1] - v[1] * tb[0]) / det, cj = (ta[0] * v[1] - ta[1] * v[0]) / det;
	double ri = round(ci), rj = round(cj);
	double dx = v[0] - (ri * ta[0] + rj * tb[0]), dy = v[1] - (ri * ta[1] + rj * tb[1]);
	double err = hypot(dx, dy), len = hypot(v[0], v[1]);
	if (err > tol * len) {
		printf("vector (%.3f, %.3f) is %.3f px (%.2f%%) from the truth lattice point %+.0f a %+.0f b\n", v[0],
		       v[1], err, 100 * err / len, ri, rj);
		return 0;
	}
	return 1;
}

int fab_same_lattice(const double a[2], const double b[2], const double ta[2], const double tb[2], double tol)
{
	if (!fab_on_lattice(a, ta, tb, tol) || !fab_on_lattice(b, ta, tb, tol))
		return 0;
	double d = fabs(a[0] * b[1] - a[1] * b[0]), td = fabs(ta[0] * tb[1] - ta[1] * tb[0]);
	if (fabs(d / td - 1.0) > 0.1) {
		printf("found cell area %.1f px^2, truth %.1f: a different lattice (index %.2f)\n", d, td, d / td);
		return 0;
	}
	return 1;
}
