/* specfree.c: normals and albedo of a shiny swatch from its colour's part orthogonal to
 * white (specfree.h): the white share from blocks of the frames, then a solve per pixel,
 * threaded over bands of rows. */
#include "solve/specfree.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/par.h"
#include "solve/highlight.h"

#define SF_BLOCK 8
#define SF_MAX_BLOCKS 20000 /* blocks measured at most (a stride over big frames) */
#define SF_ROWS 16

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

double sf_white_share(const struct ps_frames *f, const float *mask, double chroma, long *blocks)
{
	int n = f->n, bw = f->w / SF_BLOCK, bh = f->h / SF_BLOCK;
	long nb = (long)bw * bh, stride = 1;
	while (nb / (stride * stride) > SF_MAX_BLOCKS)
		stride++;
	double *share = sw_xmalloc((size_t)(nb / (stride * stride) + bw + bh + 1) * sizeof(double));
	long m = 0;
	for (int by = 0; by < bh; by += (int)stride)
		for (int bx = 0; bx < bw; bx += (int)stride) {
			double L[SCAN_MAX_LIGHTS] = { 0 }, C[SCAN_MAX_LIGHTS] = { 0 };
			int used = 0;
			for (int y = by * SF_BLOCK; y < (by + 1) * SF_BLOCK; y++)
				for (int x = bx * SF_BLOCK; x < (bx + 1) * SF_BLOCK; x++) {
					size_t i = (size_t)y * (size_t)f->w + (size_t)x;
					if (mask && mask[i] <= 0.5f)
						continue;
					double l[SCAN_MAX_LIGHTS], c[SCAN_MAX_LIGHTS];
					int ok = 1;
					for (int k = 0; k < n && ok; k++)
						ok = sf_sample(f, k, i, &l[k], &c[k]);
					if (!ok)
						continue;
					for (int k = 0; k < n; k++) {
						L[k] += l[k];
						C[k] += c[k];
					}
					used++;
				}
			if (used < 0.9 * SF_BLOCK * SF_BLOCK)
				continue;
			double sl = 0, sc = 0, r[SCAN_MAX_LIGHTS];
			int nr = 0;
			for (int k = 0; k < n; k++) {
				sl += L[k];
				sc += C[k];
				if (C[k] > 0)
					r[nr++] = L[k] / C[k];
			}
			if (!(sl > 0) || sc < chroma * sl || nr < 3)
				continue;
			qsort(r, (size_t)nr, sizeof(double), cmp_double);
			double ex = 0;
			for (int k = 0; k < n; k++) {
				double e = L[k] - r[1] * C[k];
				ex += e > 0 ? e : 0;
			}
			share[m++] = ex / sl;
		}
	*blocks = m;
	double med = -1;
	if (m >= SF_MIN_BLOCKS) {
		qsort(share, (size_t)m, sizeof(double), cmp_double);
		med = share[m / 2];
	}
	free(share);
	return med;
}

struct sf_job {
	const struct ps_frames *f;
	const float *mask;
	double a[SCAN_MAX_LIGHTS][3]; /* E_k L_k */
	double shadow, chroma;
	float *normal, *albedo;
	uint8_t *map;                 /* sf_opts.solved (may be NULL) */
	long *solved;                 /* per band */
};

static void sf_rows(void *ctx, int band, int worker)
{
	(void)worker;
	struct sf_job *j = ctx;
	const struct ps_frames *f = j->f;
	int n = f->n, y0 = band * SF_ROWS, y1 = y0 + SF_ROWS > f->h ? f->h : y0 + SF_ROWS;
	long cnt = 0;
	for (int y = y0; y < y1; y++)
		for (int x = 0; x < f->w; x++) {
			size_t i = (size_t)y * (size_t)f->w + (size_t)x;
			if (j->mask && j->mask[i] <= 0.5f)
				continue;
			double l[SCAN_MAX_LIGHTS], c[SCAN_MAX_LIGHTS], cmax = 0, cr[SCAN_MAX_LIGHTS];
			uint64_t lit = 0;
			for (int k = 0; k < n; k++)
				if (sf_sample(f, k, i, &l[k], &c[k])) {
					lit |= 1ull << k;
					cmax = c[k] > cmax ? c[k] : cmax;
				} else {
					c[k] = 0;
				}
			uint64_t use = 0;
			int nc = 0;
			for (int k = 0; k < n; k++)
				if ((lit >> k & 1) && c[k] > j->shadow * cmax && c[k] > 0) {
					use |= 1ull << k;
					cr[nc++] = l[k] > 0 ? c[k] / l[k] : 0;
				}
			/* the colour's share of the diffuse: the second highest c_k / luminance (a
			 * highlight only adds to the luminance, so the least specular lights hold it) */
			if (nc < 3)
				continue;
			qsort(cr, (size_t)nc, sizeof(double), cmp_double);
			if (cr[nc - 2] < j->chroma)
				continue;
			double P[3][SCAN_MAX_LIGHTS];
			if (!hl_pinv((const double (*)[3])j->a, n, use, P))
				continue;
			double v[3] = { 0, 0, 0 };
			for (int k = 0; k < n; k++)
				for (int d = 0; d < 3; d++)
					v[d] += P[d][k] * c[k];
			double len = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
			if (!(len > 0) || !(v[2] > 0))
				continue;
			for (int d = 0; d < 3; d++)
				v[d] /= len;
			/* albedo: per channel, the part orthogonal to white against the shading, plus the
			 * white part of the least specular light (the second lowest) */
			double ss = 0, sp[3] = { 0, 0, 0 }, smax = 0, s[SCAN_MAX_LIGHTS], wr[SCAN_MAX_LIGHTS];
			for (int k = 0; k < n; k++) {
				s[k] = (use >> k & 1) ? v[0] * j->a[k][0] + v[1] * j->a[k][1] + v[2] * j->a[k][2] : 0;
				smax = s[k] > smax ? s[k] : smax;
			}
			int nw = 0;
			for (int k = 0; k < n; k++) {
				if (!(s[k] > 0))
					continue;
				double ch[3] = { ps_sample(f, k, 0, i), ps_sample(f, k, 1, i), ps_sample(f, k, 2, i) };
				double mk = (ch[0] + ch[1] + ch[2]) / 3.0;
				for (int d = 0; d < 3; d++)
					sp[d] += s[k] * (ch[d] - mk);
				ss += s[k] * s[k];
				if (s[k] > 0.2 * smax)
					wr[nw++] = mk / s[k];
			}
			if (!(ss > 0) || nw < 1)
				continue;
			qsort(wr, (size_t)nw, sizeof(double), cmp_double);
			double white = wr[nw > 3 ? 1 : 0];
			float *no = j->normal + 3 * i, *al = j->albedo + 3 * i;
			for (int d = 0; d < 3; d++) {
				no[d] = (float)v[d];
				double a = sp[d] / ss + white;
				al[d] = (float)(a > 0 ? a : 0);
			}
			if (j->map)
				j->map[i] = 1;
			cnt++;
		}
	j->solved[band] = cnt;
}

int sf_solve(const struct ps_frames *f, const struct ps_lights *L, const float *mask, const struct sf_opts *o,
	     struct img *normal, struct img *albedo, struct sf_stats *st, struct sw_err *err)
{
	memset(st, 0, sizeof *st);
	if (normal->w != f->w || normal->h != f->h || normal->c != 3 || albedo->w != f->w || albedo->h != f->h ||
	    albedo->c != 3 || L->n != f->n)
		return sw_err_set(err, "specular-free solve: maps of %dx%d, frames of %dx%d, %d lights for %d frames",
				  normal->w, normal->h, f->w, f->h, L->n, f->n);
	double chroma = o && o->chroma > 0 ? o->chroma : SF_CHROMA, gate = o && o->gate > 0 ? o->gate : SF_GATE;
	if (o && o->solved)
		memset(o->solved, 0, (size_t)f->w * (size_t)f->h);
	st->white_share = sf_white_share(f, mask, SF_BLOCK_CHROMA, &st->blocks);
	st->shiny = st->white_share > gate;
	if (!st->shiny)
		return 0;
	struct sf_job j = { .f = f, .mask = mask, .shadow = o ? o->shadow : 0, .chroma = chroma,
			    .normal = normal->data, .albedo = albedo->data, .map = o ? o->solved : NULL };
	for (int k = 0; k < f->n; k++) {
		double e = L->intensity[k] > 0 ? L->intensity[k] : 1.0;
		for (int d = 0; d < 3; d++)
			j.a[k][d] = e * L->dir[k][d];
	}
	int bands = (f->h + SF_ROWS - 1) / SF_ROWS;
	j.solved = sw_xcalloc((size_t)bands, sizeof(long));
	par_for(o ? o->threads : 0, bands, &j, sf_rows);
	for (int b = 0; b < bands; b++)
		st->pixels += j.solved[b];
	free(j.solved);
	return 0;
}
