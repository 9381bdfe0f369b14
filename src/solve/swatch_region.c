/* swatch_region.c: the swatch's region from the relief, for scans without a mask
 * (swatch_region.h). */
#include "solve/swatch_region.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "img/cv.h"
#include "math/par.h"
#include "maps/material.h"
#include "solve/tile.h"

/* Cells at most this many a side: the energy is smooth at that scale, and the steps after it
 * (classes, parts, erosion) cost nothing beside the one pass over the normals. */
#define REGION_CELLS 768
#define HIST_BINS 256
/* A cell repeats when its difference at the lattice's vectors is under this share of that at
 * their halves (a weave's cells: 0.15 on the rendered fold, its 99th percentile 0.45; the
 * table, the bead and the shadows of the swatch's edge: 0.4 to 1) */
#define REGION_REPEAT 0.35f

struct energy_job {
	const struct img *n;
	int cs, lag, gw, gh;
	int nv;            /* lattice vectors given (0 to 2) */
	int v[2][2], hv[2][2]; /* each rounded, and its half */
	float *e, *f, *hf; /* gw x gh each: the cell's mean energy, and its mean difference at the
	                    * lattice's vectors and at their halves (f, hf: NULL without vectors) */
};

/* d[x] = |n(x + dx, y + dy) - n(x, y)|^2 over the x and y components for x in [xa, xb), the
 * shifted pixel's x in the frame there; p is row y of the normals, q row y + dy. */
PAR_CLONES PAR_VECTORISE static void diff_row(const float *restrict p, const float *restrict q, int xa, int xb,
					      int dx, double *restrict d)
{
	for (int x = xa; x < xb; x++) {
		double a = (double)q[3 * (x + dx)] - p[3 * x], b = (double)q[3 * (x + dx) + 1] - p[3 * x + 1];
		d[x] = a * a + b * b;
	}
}

/* Row y's differences at (dx, dy) added to the cells of the row of cells (sum[cx], cnt[cx]),
 * the terms whose shifted pixel is in the frame. d: the row's scratch, w doubles. */
static void diff_cells(const struct energy_job *J, int y, int dx, int dy, double *d, double *sum, long *cnt)
{
	const struct img *n = J->n;
	const int w = n->w, cs = J->cs;
	if (y + dy < 0 || y + dy >= n->h)
		return;
	const int xa = dx < 0 ? -dx : 0, xb = dx > 0 ? w - dx : w;
	if (xa >= xb)
		return;
	diff_row(img_f32(n, 0, y), img_f32(n, 0, y + dy), xa, xb, dx, d);
	for (int cx = xa / cs; cx < J->gw; cx++) {
		const int lo = cx * cs > xa ? cx * cs : xa, hi = (cx + 1) * cs < xb ? (cx + 1) * cs : xb;
		if (lo >= hi)
			break;
		double s = 0;
		for (int x = lo; x < hi; x++)
			s += d[x];
		sum[cx] += s;
		cnt[cx] += hi - lo;
	}
}

/* One row of cells: each pixel's |n(x + lag) - n(x)|^2 + |n(y + lag) - n(y)|^2 over the x and y
 * components, averaged over the cell's pixels (the terms that stay in the frame); and with
 * lattice vectors, the same differences at each vector and at its half. Row by row and
 * shift by shift, each a pass along the row. */
static void energy_row(void *ctx, int cy, int worker)
{
	(void)worker;
	const struct energy_job *J = ctx;
	const struct img *n = J->n;
	const int L = J->lag, gw = J->gw, y0 = cy * J->cs, y1 = y0 + J->cs < n->h ? y0 + J->cs : n->h;
	double *d = sw_xmalloc((size_t)n->w * sizeof *d), *acc = sw_xcalloc((size_t)gw * 3, sizeof *acc);
	long *cnt = sw_xcalloc((size_t)gw * 3, sizeof *cnt);
	double *s = acc, *sf = acc + gw, *sh = acc + 2 * gw;
	long *c = cnt, *cf = cnt + gw, *ch = cnt + 2 * gw;
	for (int y = y0; y < y1; y++) {
		diff_cells(J, y, L, 0, d, s, c);
		diff_cells(J, y, 0, L, d, s, c);
		for (int k = 0; k < J->nv; k++) {
			diff_cells(J, y, J->v[k][0], J->v[k][1], d, sf, cf);
			diff_cells(J, y, J->hv[k][0], J->hv[k][1], d, sh, ch);
		}
	}
	for (int cx = 0; cx < gw; cx++) {
		const size_t i = (size_t)cy * gw + cx;
		J->e[i] = c[cx] ? (float)(s[cx] / (double)c[cx]) : 0.0f;
		if (J->f) {
			J->f[i] = cf[cx] ? (float)(sf[cx] / (double)cf[cx]) : 0.0f;
			J->hf[i] = ch[cx] ? (float)(sh[cx] / (double)ch[cx]) : 0.0f;
		}
	}
	free(d);
	free(acc);
	free(cnt);
}

/* The largest 4-connected part of the cells with in[i] set, into out (1 there, else 0); its
 * size. queue: gw * gh ints of scratch; lab: gw * gh ints of scratch. */
static size_t largest_part(const unsigned char *in, int gw, int gh, int *queue, int *lab, unsigned char *out)
{
	const size_t nc = (size_t)gw * gh;
	memset(lab, 0, nc * sizeof *lab);
	int k = 0, best = 0;
	size_t bestn = 0;
	for (size_t s = 0; s < nc; s++) {
		if (!in[s] || lab[s])
			continue;
		k++;
		size_t head = 0, tail = 0;
		queue[tail++] = (int)s;
		lab[s] = k;
		while (head < tail) {
			int i = queue[head++], x = i % gw, y = i / gw;
			const int nb[4] = { x > 0 ? i - 1 : -1, x + 1 < gw ? i + 1 : -1, y > 0 ? i - gw : -1,
					    y + 1 < gh ? i + gw : -1 };
			for (int d = 0; d < 4; d++)
				if (nb[d] >= 0 && in[nb[d]] && !lab[nb[d]]) {
					lab[nb[d]] = k;
					queue[tail++] = nb[d];
				}
		}
		if (tail > bestn) {
			bestn = tail;
			best = k;
		}
	}
	for (size_t i = 0; i < nc; i++)
		out[i] = best && lab[i] == best;
	return bestn;
}

/* Fills the holes of the part in r: the cells outside it that do not reach the frame's border
 * through cells outside it. */
static void fill_holes(unsigned char *r, int gw, int gh, int *queue)
{
	const size_t nc = (size_t)gw * gh;
	unsigned char *seen = sw_xcalloc(nc, 1);
	size_t head = 0, tail = 0;
	for (int y = 0; y < gh; y++)
		for (int x = 0; x < gw; x++) {
			size_t i = (size_t)y * gw + x;
			if ((x == 0 || y == 0 || x == gw - 1 || y == gh - 1) && !r[i] && !seen[i]) {
				seen[i] = 1;
				queue[tail++] = (int)i;
			}
		}
	while (head < tail) {
		int i = queue[head++], x = i % gw, y = i / gw;
		const int nb[4] = { x > 0 ? i - 1 : -1, x + 1 < gw ? i + 1 : -1, y > 0 ? i - gw : -1,
				    y + 1 < gh ? i + gw : -1 };
		for (int d = 0; d < 4; d++)
			if (nb[d] >= 0 && !r[nb[d]] && !seen[nb[d]]) {
				seen[nb[d]] = 1;
				queue[tail++] = nb[d];
			}
	}
	for (size_t i = 0; i < nc; i++)
		r[i] = !seen[i];
	free(seen);
}

/* k steps of 4-neighbour erosion; the frame's border is no edge (a swatch that runs off the
 * frame keeps its cells there). */
static void erode(unsigned char *r, int gw, int gh, int k)
{
	const size_t nc = (size_t)gw * gh;
	unsigned char *t = sw_xmalloc(nc);
	for (int it = 0; it < k; it++) {
		memcpy(t, r, nc);
		for (int y = 0; y < gh; y++)
			for (int x = 0; x < gw; x++) {
				size_t i = (size_t)y * gw + x;
				if (t[i] && ((x > 0 && !t[i - 1]) || (x + 1 < gw && !t[i + 1]) || (y > 0 && !t[i - gw]) ||
					     (y + 1 < gh && !t[i + gw])))
					r[i] = 0;
			}
	}
	free(t);
}

struct fill_job {
	struct img *mask;
	const unsigned char *reg; /* gw x gh cells */
	int cs, gw;
};

/* The mask's rows of one row of cells: 1 in the region's cells, else 0. */
static void fill_cells(void *ctx, int cy, int worker)
{
	(void)worker;
	const struct fill_job *J = ctx;
	const int w = J->mask->w, y0 = cy * J->cs, y1 = y0 + J->cs < J->mask->h ? y0 + J->cs : J->mask->h;
	const unsigned char *rr = J->reg + (size_t)cy * J->gw;
	for (int y = y0; y < y1; y++) {
		float *m = img_f32(J->mask, 0, y);
		for (int cx = 0; cx < J->gw; cx++) {
			const float v = rr[cx] ? 1.0f : 0.0f;
			for (int x = cx * J->cs, x1 = x + J->cs < w ? x + J->cs : w; x < x1; x++)
				m[x] = v;
		}
	}
}

int swatch_region_find(const struct img *n, const double bead[3], const double lattice[][2], int nv,
		       int threads, struct img *mask, struct swatch_region *out, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	memset(mask, 0, sizeof *mask);
	if (!n->data || n->type != IMG_F32 || n->c != 3 || n->w < 1 || n->h < 1)
		return sw_err_set(err, "swatch region: the normal map is not a 3-channel float image");
	const int w = n->w, h = n->h, side = w > h ? w : h;
	const int cs = (side + REGION_CELLS - 1) / REGION_CELLS;
	const int gw = (w + cs - 1) / cs, gh = (h + cs - 1) / cs;
	const size_t nc = (size_t)gw * gh;
	out->cell_px = cs;
	/* smoothing: over a few weave periods at least (a thread's crest and the gap beside it
	 * one level), a 64th of the frame's short side */
	const double sigma_px = fmax(4.0, (w < h ? w : h) / 64.0), sigma = fmax(1.0, sigma_px / cs);
	struct energy_job J;
	memset(&J, 0, sizeof J);
	J.n = n;
	J.cs = cs;
	J.lag = cs > 2 ? cs : 2;
	J.gw = gw;
	J.gh = gh;
	for (int k = 0; k < nv && k < 2 && lattice; k++) {
		int vx = (int)lround(lattice[k][0]), vy = (int)lround(lattice[k][1]);
		int hx = (int)lround(lattice[k][0] / 2), hy = (int)lround(lattice[k][1] / 2);
		/* a vector too short to have a half apart from it says nothing */
		if (abs(hx) + abs(hy) < 1 || (hx == vx && hy == vy))
			continue;
		J.v[J.nv][0] = vx;
		J.v[J.nv][1] = vy;
		J.hv[J.nv][0] = hx;
		J.hv[J.nv][1] = hy;
		J.nv++;
	}
	out->lattice_vectors = J.nv;
	struct img e = { 0 }, eb = { 0 }, f = { 0 }, fb = { 0 }, hf = { 0 }, hb = { 0 };
	int rc = -1;
	if (img_alloc(&e, gw, gh, 1, IMG_F32, err) ||
	    (J.nv && (img_alloc(&f, gw, gh, 1, IMG_F32, err) || img_alloc(&hf, gw, gh, 1, IMG_F32, err)))) {
		img_free(&e);
		img_free(&f);
		img_free(&hf);
		return sw_err_prefix(err, "swatch region");
	}
	J.e = e.data;
	J.f = f.data;
	J.hf = hf.data;
	par_for(threads, gh, &J, energy_row);
	rc = cvw_gaussian_blur(&e, &eb, sigma, 0, err);
	if (!rc && J.nv)
		rc = cvw_gaussian_blur(&f, &fb, sigma, 0, err) || cvw_gaussian_blur(&hf, &hb, sigma, 0, err) ? -1 : 0;
	img_free(&e);
	img_free(&f);
	img_free(&hf);
	if (rc) {
		img_free(&eb);
		img_free(&fb);
		img_free(&hb);
		return sw_err_prefix(err, "swatch region");
	}
	float *lg = eb.data;
	unsigned char *bead_cell = sw_xcalloc(nc, 1), *in = sw_xmalloc(nc), *reg = sw_xmalloc(nc);
	int *queue = sw_xmalloc(nc * sizeof *queue), *lab = sw_xmalloc(nc * sizeof *lab);
	double lo = DBL_MAX, hi = -DBL_MAX;
	for (size_t i = 0; i < nc; i++) {
		lg[i] = (float)log10((double)lg[i] + 1e-12);
		int x = (int)(i % gw), y = (int)(i / gw);
		if (bead && bead[2] > 0 &&
		    hypot((x + 0.5) * cs - bead[0], (y + 0.5) * cs - bead[1]) <= bead[2] * 1.3 + 2 + cs)
			bead_cell[i] = 1;
		else {
			lo = lg[i] < lo ? lg[i] : lo;
			hi = lg[i] > hi ? lg[i] : hi;
		}
	}
	rc = 0;
	if (!(hi > lo)) {
		snprintf(out->why, sizeof out->why, "the relief's energy is the same everywhere: the frame is the swatch");
		for (size_t i = 0; i < nc; i++)
			reg[i] = !bead_cell[i];
		out->fills = 1;
		goto region;
	}
	/* two classes of log energy (Otsu over a histogram) */
	long hist[HIST_BINS] = { 0 }, total = 0;
	const double bw = (hi - lo) / HIST_BINS;
	for (size_t i = 0; i < nc; i++)
		if (!bead_cell[i]) {
			int b = (int)((lg[i] - lo) / bw);
			hist[b < 0 ? 0 : b >= HIST_BINS ? HIST_BINS - 1 : b]++;
			total++;
		}
	double sum_all = 0;
	for (int b = 0; b < HIST_BINS; b++)
		sum_all += hist[b] * (lo + (b + 0.5) * bw);
	double best = -1, m0 = 0, m1 = 0, c0 = 0, s0 = 0;
	int tb = 0;
	for (int b = 0; b + 1 < HIST_BINS; b++) {
		c0 += hist[b];
		s0 += hist[b] * (lo + (b + 0.5) * bw);
		if (c0 <= 0 || c0 >= total)
			continue;
		double a0 = s0 / c0, a1 = (sum_all - s0) / (total - c0);
		double v = c0 * (double)(total - c0) * (a1 - a0) * (a1 - a0);
		if (v > best) {
			best = v;
			tb = b;
			m0 = a0;
			m1 = a1;
		}
	}
	out->decades = m1 - m0;
	if (!(best > 0) || m1 - m0 < 1.0) {
		/* nothing stands out: the swatch is the frame, the bead left out */
		snprintf(out->why, sizeof out->why,
			 "the relief's energy does not split in two (%.2f powers of ten apart, at least 1 needed): "
			 "the swatch fills the frame, or nothing in it has relief",
			 m1 - m0);
		for (size_t i = 0; i < nc; i++)
			reg[i] = !bead_cell[i];
		out->fills = 1;
		goto region;
	}
	/* the upper class's median, and the cells within half a power of ten of it */
	long above = 0, half = 0;
	for (int b = tb + 1; b < HIST_BINS; b++)
		above += hist[b];
	int mb = tb + 1;
	for (; mb < HIST_BINS; mb++) {
		half += hist[mb];
		if (2 * half >= above)
			break;
	}
	double thr = fmax(lo + (tb + 1) * bw, lo + (mb + 0.5) * bw - 0.5);
	/* where the relief repeats: its difference at the lattice's vectors well under that at
	 * their halves (a weave matches itself a cell on; the table's noise, the shadows of the
	 * swatch's edge and the bead's on it, and the bead, do not) */
	const float *fv = fb.data, *hv = hb.data;
	for (size_t i = 0; i < nc; i++)
		in[i] = !bead_cell[i] && lg[i] > thr && (!J.nv || fv[i] < REGION_REPEAT * hv[i]);
	largest_part(in, gw, gh, queue, lab, reg);
	fill_holes(reg, gw, gh, queue);
	/* the energy's threshold crosses half a sigma outside the swatch's edge, where the
	 * fabric's energy blurs out over the table, the repeat's near the edge: a sigma in (half
	 * of one with the repeat) is on the fabric */
	erode(reg, gw, gh, (int)ceil(J.nv ? sigma / 2 : sigma));
region:;
	size_t cnt = 0;
	int bx0 = gw, by0 = gh, bx1 = -1, by1 = -1;
	for (int y = 0; y < gh; y++)
		for (int x = 0; x < gw; x++)
			if (reg[(size_t)y * gw + x]) {
				cnt++;
				bx0 = x < bx0 ? x : bx0;
				bx1 = x > bx1 ? x : bx1;
				by0 = y < by0 ? y : by0;
				by1 = y > by1 ? y : by1;
			}
	out->fraction = (double)cnt / (double)nc;
	if (cnt == 0) {
		out->fills = 0;
		snprintf(out->why, sizeof out->why, "the bead covers the frame");
		goto out;
	}
	if (out->fraction < 0.1 && !out->fills) {
		snprintf(out->why, sizeof out->why, "the relief's largest part holds %.1f%% of the frame, under 10%%",
			 100 * out->fraction);
		goto out;
	}
	if (par_img_alloc(mask, w, h, 1, err)) {
		rc = sw_err_prefix(err, "swatch region");
		goto out;
	}
	struct fill_job fj = { mask, reg, cs, gw };
	par_for(threads, gh, &fj, fill_cells);
	out->found = !out->fills;
	out->box[0] = bx0 * cs;
	out->box[1] = by0 * cs;
	out->box[2] = ((bx1 + 1) * cs < w ? (bx1 + 1) * cs : w) - out->box[0];
	out->box[3] = ((by1 + 1) * cs < h ? (by1 + 1) * cs : h) - out->box[1];
	if (!out->fills)
		snprintf(out->why, sizeof out->why,
			 "the relief's energy on the swatch lies %.2f powers of ten above the rest's; its largest "
			 "part, %.1f%% of the frame",
			 out->decades, 100 * out->fraction);
out:
	img_free(&eb);
	img_free(&fb);
	img_free(&hb);
	free(bead_cell);
	free(in);
	free(reg);
	free(queue);
	free(lab);
	return rc;
}

int swatch_region_of(const struct img *n, const double bead[3], int threads, struct img *mask,
		     struct swatch_region *out, struct sw_err *err)
{
	struct material nm;
	memset(&nm, 0, sizeof nm);
	nm.normal = *n;
	struct tile_opts to;
	tile_opts_default(&to);
	to.threads = threads;
	struct tile_lattice lat;
	if (tile_find_lattice(&nm, &to, &lat, err))
		return sw_err_prefix(err, "swatch region");
	const double lv[2][2] = { { lat.relief.a[0], lat.relief.a[1] }, { lat.relief.b[0], lat.relief.b[1] } };
	return swatch_region_find(n, bead, lv, lat.relief.dim == 2 ? 2 : 0, threads, mask, out, err);
}

json_t *swatch_region_json(const struct swatch_region *r)
{
	json_t *j = json_pack("{s:s, s:s, s:f, s:f, s:b}", "from", r->found ? "relief" : r->fills ? "frame" : "none", "why",
			      r->why, "decades", r->decades, "cell_px", r->cell_px, "repeat", r->lattice_vectors > 0);
	if (j && (r->found || r->fills)) {
		json_object_set_new(j, "box_px", json_pack("[i, i, i, i]", r->box[0], r->box[1], r->box[2], r->box[3]));
		json_object_set_new(j, "fraction", json_real(r->fraction));
	}
	return j;
}
