/* check.c: the leave-one-light-out check: solve without light k, relight light k, compare
 * with the capture; flag the outliers; the contact sheet and check.json. */
#include "render/check.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/fs.h"
#include "img/cv.h"
#include "render/render.h"

#define GAP 4
#define BORDER 3

static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* 3x3 inverse; returns 0, or -1 when singular. */
static int inv3(const double m[9], double o[9])
{
	double d = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
		   m[2] * (m[3] * m[7] - m[4] * m[6]);
	if (fabs(d) < 1e-12)
		return -1;
	o[0] = (m[4] * m[8] - m[5] * m[7]) / d;
	o[1] = (m[2] * m[7] - m[1] * m[8]) / d;
	o[2] = (m[1] * m[5] - m[2] * m[4]) / d;
	o[3] = (m[5] * m[6] - m[3] * m[8]) / d;
	o[4] = (m[0] * m[8] - m[2] * m[6]) / d;
	o[5] = (m[2] * m[3] - m[0] * m[5]) / d;
	o[6] = (m[3] * m[7] - m[4] * m[6]) / d;
	o[7] = (m[1] * m[6] - m[0] * m[7]) / d;
	o[8] = (m[0] * m[4] - m[1] * m[3]) / d;
	return 0;
}

int check_solve_lstsq(void *user, const struct img *const *frames, const double (*lights)[3],
		      const double *gains, int n, const struct img *mask, struct img *albedo,
		      struct img *normal, struct sw_err *err)
{
	(void)user;
	memset(albedo, 0, sizeof *albedo);
	memset(normal, 0, sizeof *normal);
	if (n < 3)
		return sw_err_set(err, "photometric stereo needs 3 lights, not %d", n);
	double ata[9] = { 0 }, inv[9];
	for (int i = 0; i < n; i++)
		for (int r = 0; r < 3; r++)
			for (int c = 0; c < 3; c++)
				ata[3 * r + c] += lights[i][r] * lights[i][c];
	if (inv3(ata, inv))
		return sw_err_set(err, "the %d light directions are coplanar", n);
	const struct img *f0 = frames[0];
	int C = f0->c;
	if (img_alloc(albedo, f0->w, f0->h, C, IMG_F32, err) ||
	    img_alloc(normal, f0->w, f0->h, 3, IMG_F32, err)) {
		img_free(albedo);
		return -1;
	}
	double b[CHECK_MAX_LIGHTS][4];
	for (int y = 0; y < f0->h; y++)
		for (int x = 0; x < f0->w; x++) {
			float *pn = img_f32(normal, x, y), *pa = img_f32(albedo, x, y);
			pn[2] = 1;
			if (mask && mask->data && !(img_f32(mask, x, y)[0] > 0.5f))
				continue;
			double atb[3] = { 0, 0, 0 };
			for (int i = 0; i < n; i++) {
				const float *p = img_f32(frames[i], x, y);
				double g = gains ? gains[i] : 1.0, grey = 0;
				for (int c = 0; c < C && c < 4; c++) {
					b[i][c] = p[c] / g;
					grey += b[i][c] / C;
				}
				for (int r = 0; r < 3; r++)
					atb[r] += lights[i][r] * grey;
			}
			double v[3];
			for (int r = 0; r < 3; r++)
				v[r] = inv[3 * r] * atb[0] + inv[3 * r + 1] * atb[1] + inv[3 * r + 2] * atb[2];
			double len = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
			if (!(len > 1e-12))
				continue;
			for (int r = 0; r < 3; r++)
				pn[r] = (float)(v[r] / len);
			for (int c = 0; c < C && c < 4; c++) {
				double num = 0, den = 0;
				for (int i = 0; i < n; i++) {
					double s = pn[0] * lights[i][0] + pn[1] * lights[i][1] + pn[2] * lights[i][2];
					if (s <= 0)
						continue;
					num += b[i][c] * s;
					den += s * s;
				}
				pa[c] = den > 0 ? (float)(num / den) : 0.0f;
			}
		}
	return 0;
}

/* Pastes src (F32, 1 or 3 channels, shown as grey or colour) into the sheet at (x0, y0). */
static void paste(struct img *sheet, const struct img *src, int x0, int y0)
{
	for (int y = 0; y < src->h; y++)
		for (int x = 0; x < src->w; x++) {
			const float *s = img_f32(src, x, y);
			float *d = img_f32(sheet, x0 + x, y0 + y);
			for (int c = 0; c < 3; c++)
				d[c] = s[src->c >= 3 ? c : 0];
		}
}

static void fill_rect(struct img *im, int x0, int y0, int w, int h, const float col[3])
{
	for (int y = y0; y < y0 + h; y++)
		for (int x = x0; x < x0 + w; x++) {
			if (x < 0 || y < 0 || x >= im->w || y >= im->h)
				continue;
			float *d = img_f32(im, x, y);
			d[0] = col[0];
			d[1] = col[1];
			d[2] = col[2];
		}
}

void check_sheet_layout(int n, int frame_w, int frame_h, int thumb_w, struct check_sheet_layout *L)
{
	int tw = thumb_w > 0 ? thumb_w : 320;
	tw = tw < frame_w ? tw : frame_w;
	int th = (int)((double)frame_h * tw / frame_w + 0.5);
	th = th < 1 ? 1 : th;
	L->tw = tw;
	L->th = th;
	/* text: a seventh of a thumbnail's height, 9 to 14 px */
	double px = th / 7.0;
	L->text_px = px < 9 ? 9 : px > 14 ? 14 : px;
	L->line = (int)(L->text_px * 1.7 + 0.5);
	/* the label column holds "light 63", "99.99 dB", "w/o 63: 99.99" (Hershey simplex is
	 * about 0.8 of its height wide a character) */
	L->label_w = (int)(13 * 0.8 * L->text_px + 0.5) + 2 * GAP;
	L->x0 = GAP + L->label_w;
	L->y0 = 2 * GAP + 3 * L->line;
	L->w = L->x0 + 3 * (tw + GAP);
	L->h = L->y0 + n * (th + GAP);
}

/* The row of light k: captured | predicted | |difference| * 4, thumbnails of tw x th. */
static int sheet_row(struct img *sheet, const struct check_sheet_layout *L, int row,
		     const struct img *cap, const struct img *pred, struct sw_err *err)
{
	int tw = L->tw, th = L->th;
	struct img diff, t;
	if (img_alloc(&diff, cap->w, cap->h, cap->c, IMG_F32, err))
		return -1;
	size_t n = (size_t)cap->w * cap->h * cap->c;
	const float *a = cap->data, *b = pred->data;
	float *d = diff.data;
	for (size_t i = 0; i < n; i++) {
		float v = 4.0f * fabsf(a[i] - b[i]);
		d[i] = v < 1.0f ? v : 1.0f;
	}
	const struct img *cols[3] = { cap, pred, &diff };
	int y0 = L->y0 + row * (th + GAP);
	for (int c = 0; c < 3; c++) {
		if (cvw_resize(cols[c], &t, tw, th, err)) {
			img_free(&diff);
			return -1;
		}
		paste(sheet, &t, L->x0 + c * (tw + GAP), y0);
		img_free(&t);
	}
	img_free(&diff);
	return 0;
}

static const float red[3] = { 0.9f, 0.02f, 0.02f };
static const float white[3] = { 0.9f, 0.9f, 0.9f };
static const float amber[3] = { 0.9f, 0.45f, 0.02f };

/* A flagged row, its label and thumbnails, framed in red. */
static void frame_row(struct img *sheet, const struct check_sheet_layout *L, int row)
{
	int th = L->th;
	int y0 = L->y0 + row * (th + GAP);
	int x1 = sheet->w - GAP;
	fill_rect(sheet, GAP - BORDER, y0 - BORDER, x1 - GAP + 2 * BORDER, BORDER, red);
	fill_rect(sheet, GAP - BORDER, y0 + th, x1 - GAP + 2 * BORDER, BORDER, red);
	fill_rect(sheet, GAP - BORDER, y0, BORDER, th, red);
	fill_rect(sheet, x1, y0, BORDER, th, red);
}

/* Text at (x, baseline y), made smaller until it fits in width w (no smaller than 6 px). */
static int text_fit(struct img *sheet, const char *text, int x, int y, int w, double px,
		    const float col[3], struct sw_err *err)
{
	int tw, th, base;
	if (cvw_text_size(text, px, 1, &tw, &th, &base, err))
		return -1;
	if (tw > w && w > 0)
		px = px * w / tw;
	if (px < 6)
		px = 6;
	return cvw_put_text(sheet, text, x, y, px, 1, col, err);
}

int check_sheet_label(const struct check_result *res, int k, char lines[3][32])
{
	const struct check_light *cl = &res->lights[k];
	snprintf(lines[0], 32, "light %d", cl->index);
	snprintf(lines[1], 32, "%.2f dB", cl->psnr);
	if (cl->flagged || k == res->worst || cl->recheck_psnr == cl->psnr)
		snprintf(lines[2], 32, "%s", cl->flagged ? "FLAGGED" : k == res->worst ? "worst" : "");
	else
		snprintf(lines[2], 32, "w/o %d: %.2f", res->lights[res->worst].index, cl->recheck_psnr);
	return cl->flagged ? 2 : k == res->worst ? 1 : 0;
}

/* The sheet's words: what it shows (title, figures, column heads) and each row's label. */
static int sheet_text(struct img *sheet, const struct check_sheet_layout *L,
		      const struct check_result *res, double flag, struct sw_err *err)
{
	char buf[160];
	double px = L->text_px;
	int tw = sheet->w - 2 * GAP, base = GAP + L->line - (int)(0.45 * L->line);
	snprintf(buf, sizeof buf, "leave one light out: each light's frame predicted from the "
		 "other lights' solve (Lambert)");
	if (text_fit(sheet, buf, GAP, base, tw, px, white, err))
		return -1;
	if (res->n >= 5)
		snprintf(buf, sizeof buf, "PSNR median %.2f dB; without the worst (light %d) %.2f dB; "
			 "flagged below %.2f dB", res->median_psnr, res->lights[res->worst].index,
			 res->recheck_psnr, res->recheck_psnr - flag);
	else
		snprintf(buf, sizeof buf, "PSNR median %.2f dB; flagged below %.2f dB",
			 res->median_psnr, res->recheck_psnr - flag);
	if (text_fit(sheet, buf, GAP, base + L->line, tw, px, white, err))
		return -1;
	static const char *heads[3] = { "captured", "predicted", "|difference| x 4" };
	for (int c = 0; c < 3; c++)
		if (text_fit(sheet, heads[c], L->x0 + c * (L->tw + GAP), base + 2 * L->line, L->tw,
			     px, white, err))
			return -1;
	for (int k = 0; k < res->n; k++) {
		char lines[3][32];
		int kind = check_sheet_label(res, k, lines);
		const float *col = kind == 2 ? red : kind == 1 ? amber : white;
		int y0 = L->y0 + k * (L->th + GAP);
		for (int i = 0; i < 3; i++) {
			int y = y0 + (i + 1) * L->line - (int)(0.45 * L->line);
			if (!lines[i][0] || y > y0 + L->th)
				continue;
			if (text_fit(sheet, lines[i], GAP, y, L->label_w - GAP, px, col, err))
				return -1;
		}
	}
	return 0;
}

/* Solves from every light but k and skip (-1: none), relights light k and compares it with
 * frame k. pred, when not NULL, keeps the prediction. */
static int leave_out(const struct check_input *in, int k, int skip, check_solve_fn solve,
		     void *user, struct check_light *cl, struct img *pred, struct sw_err *err)
{
	const struct img *sub[CHECK_MAX_LIGHTS];
	double sl[CHECK_MAX_LIGHTS][3], sg[CHECK_MAX_LIGHTS];
	int m = 0;
	for (int i = 0; i < in->n; i++) {
		if (i == k || i == skip)
			continue;
		sub[m] = in->frames[i];
		memcpy(sl[m], in->lights[i], sizeof sl[m]);
		sg[m] = in->gains ? in->gains[i] : 1.0;
		m++;
	}
	struct img albedo, normal, p;
	cl->index = in->index ? in->index[k] : k;
	if (solve(user, sub, (const double (*)[3])sl, sg, m, in->mask, &albedo, &normal, err))
		return sw_err_prefix(err, "solving without light %d", cl->index);
	const struct img *ln = in->lobe_normal && in->lobe_normal->data ? in->lobe_normal : NULL;
	int rc = render_relight_lobe(&albedo, &normal, ln, in->lights[k], in->gains ? in->gains[k] : 1.0, in->lobe,
				     &p, err);
	img_free(&albedo);
	img_free(&normal);
	if (rc)
		return -1;
	if (p.c != in->frames[k]->c) {
		img_free(&p);
		return sw_err_set(err, "the solve gave %d albedo channels for %d-channel frames",
				  p.c, in->frames[k]->c);
	}
	cl->pixels = render_compare(&p, in->frames[k], in->mask, &cl->rmse, &cl->psnr);
	if (!cl->pixels) {
		img_free(&p);
		return sw_err_set(err, "no pixel to compare for light %d (empty mask?)", cl->index);
	}
	if (pred)
		*pred = p;
	else
		img_free(&p);
	return 0;
}

static double median(const double *v, int n)
{
	double s[CHECK_MAX_LIGHTS];
	memcpy(s, v, (size_t)n * sizeof *s);
	qsort(s, (size_t)n, sizeof *s, cmp_dbl);
	return n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
}

int check_run(const struct check_input *in, check_solve_fn solve, void *user,
	      struct check_result *res, struct img *sheet, int thumb_w, struct sw_err *err)
{
	double t0 = sw_now();
	memset(res, 0, sizeof *res);
	if (sheet)
		memset(sheet, 0, sizeof *sheet);
	int n = in->n;
	if (n < 4 || n > CHECK_MAX_LIGHTS)
		return sw_err_set(err, "the check needs 4..%d lights (3 to solve from), not %d",
				  CHECK_MAX_LIGHTS, n);
	const struct img *f0 = in->frames[0];
	for (int i = 1; i < n; i++)
		if (in->frames[i]->w != f0->w || in->frames[i]->h != f0->h ||
		    in->frames[i]->c != f0->c || in->frames[i]->type != IMG_F32)
			return sw_err_set(err, "frame of light %d differs in size or type from light %d",
					  in->index ? in->index[i] : i, in->index ? in->index[0] : 0);
	struct check_sheet_layout L;
	check_sheet_layout(n, f0->w, f0->h, thumb_w, &L);
	if (sheet && img_alloc(sheet, L.w, L.h, 3, IMG_F32, err))
		return -1;
	double ps[CHECK_MAX_LIGHTS];
	for (int k = 0; k < n; k++) {
		struct img pred;
		if (leave_out(in, k, -1, solve, user, &res->lights[k], sheet ? &pred : NULL, err))
			goto fail;
		if (sheet) {
			int rc = sheet_row(sheet, &L, k, in->frames[k], &pred, err);
			img_free(&pred);
			if (rc)
				goto fail;
		}
		ps[k] = res->lights[k].psnr;
	}
	res->n = n;
	res->median_psnr = median(ps, n);
	res->min_psnr = ps[0];
	res->worst = 0;
	for (int k = 1; k < n; k++)
		if (ps[k] < ps[res->worst])
			res->worst = k;
	res->min_psnr = ps[res->worst];
	/* A bad frame also spoils every solve it takes part in, which drags the median down.
	 * Re-check: without the worst light, predict each other light again (from n - 2); the
	 * flags compare with that median. */
	double flag = in->flag_db > 0 ? in->flag_db : CHECK_FLAG_DB;
	double q[CHECK_MAX_LIGHTS];
	int nq = 0;
	res->recheck_psnr = res->median_psnr;
	if (n >= 5) {
		for (int k = 0; k < n; k++) {
			if (k == res->worst)
				continue;
			struct check_light cl;
			if (leave_out(in, k, res->worst, solve, user, &cl, NULL, err))
				goto fail;
			q[k] = cl.psnr;
			ps[nq++] = cl.psnr;
		}
		res->recheck_psnr = median(ps, nq);
	}
	for (int k = 0; k < n; k++) {
		struct check_light *cl = &res->lights[k];
		double v = (nq && k != res->worst) ? q[k] : cl->psnr;
		cl->recheck_psnr = v;
		cl->flagged = v < res->recheck_psnr - flag;
		res->nflagged += cl->flagged;
		if (cl->flagged && sheet)
			frame_row(sheet, &L, k);
	}
	if (sheet && sheet_text(sheet, &L, res, flag, err))
		goto fail;
	res->seconds = sw_now() - t0;
	return 0;
fail:
	if (sheet)
		img_free(sheet);
	return -1;
}

json_t *check_result_json(const struct check_result *res, double flag_db)
{
	json_t *j = json_object(), *ls = json_array(), *fl = json_array();
	json_object_set_new(j, "format", json_string("swatch-check/1"));
	for (int k = 0; k < res->n; k++) {
		const struct check_light *cl = &res->lights[k];
		json_t *o = json_object();
		json_object_set_new(o, "index", json_integer(cl->index));
		json_object_set_new(o, "rmse", json_real(cl->rmse));
		json_object_set_new(o, "psnr", json_real(cl->psnr));
		json_object_set_new(o, "recheck_psnr", json_real(cl->recheck_psnr));
		json_object_set_new(o, "pixels", json_integer(cl->pixels));
		json_object_set_new(o, "flagged", json_boolean(cl->flagged));
		json_array_append_new(ls, o);
		if (cl->flagged)
			json_array_append_new(fl, json_integer(cl->index));
	}
	json_object_set_new(j, "lights", ls);
	json_object_set_new(j, "median_psnr", json_real(res->median_psnr));
	json_object_set_new(j, "min_psnr", json_real(res->min_psnr));
	json_t *rc = json_object();
	json_object_set_new(rc, "without", json_integer(res->lights[res->worst].index));
	json_object_set_new(rc, "median_psnr", json_real(res->recheck_psnr));
	json_object_set_new(j, "recheck", rc);
	json_object_set_new(j, "flag_db", json_real(flag_db > 0 ? flag_db : CHECK_FLAG_DB));
	json_object_set_new(j, "flagged", fl);
	json_object_set_new(j, "ok", json_boolean(res->nflagged == 0));
	json_object_set_new(j, "seconds", json_real(res->seconds));
	return j;
}
