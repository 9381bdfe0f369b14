/* live.c: a live-view frame with the swatch and the bead outlined (live.h). */
#include "capture/live.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "capture/testshot.h"
#include "img/cv.h"
#include "img/img.h"

void live_frame_free(struct live_frame *f)
{
	free(f->jpeg);
	memset(f, 0, sizeof *f);
}

/* Otsu's threshold of v[0..n) in [0, 1], over 256 bins. */
static double otsu(const float *v, size_t n)
{
	double hist[256] = { 0 }, total = 0, sum = 0;
	for (size_t i = 0; i < n; i++) {
		int b = (int)(v[i] * 255.0f + 0.5f);
		b = b < 0 ? 0 : b > 255 ? 255 : b;
		hist[b]++;
	}
	for (int b = 0; b < 256; b++) {
		total += hist[b];
		sum += b * hist[b];
	}
	double wb = 0, sb = 0, best = -1, t = 0.5;
	for (int b = 0; b < 256; b++) {
		wb += hist[b];
		if (wb == 0 || wb == total)
			continue;
		sb += b * hist[b];
		double mb = sb / wb, mf = (sum - sb) / (total - wb);
		double between = wb * (total - wb) * (mb - mf) * (mb - mf);
		if (between > best) {
			best = between;
			t = (b + 0.5) / 255.0;
		}
	}
	return t;
}

/* The bounding box of the largest 4-connected region of lum above t (a flood fill with an
 * explicit stack). Returns its area, 0 when none. */
static size_t largest_region(const float *lum, int w, int h, double t, int box[4])
{
	size_t n = (size_t)w * h, best = 0;
	int *lab = calloc(n, sizeof *lab), *stack = malloc(n * sizeof *stack);
	if (!lab || !stack) {
		free(lab);
		free(stack);
		return 0;
	}
	int next = 0;
	for (size_t s = 0; s < n; s++) {
		if (lab[s] || lum[s] <= t)
			continue;
		next++;
		size_t sp = 0, area = 0;
		int x0 = w, y0 = h, x1 = -1, y1 = -1;
		stack[sp++] = (int)s;
		lab[s] = next;
		while (sp) {
			int i = stack[--sp], x = i % w, y = i / w;
			area++;
			x0 = x < x0 ? x : x0;
			x1 = x > x1 ? x : x1;
			y0 = y < y0 ? y : y0;
			y1 = y > y1 ? y : y1;
			int nb[4] = { x > 0 ? i - 1 : -1, x < w - 1 ? i + 1 : -1, y > 0 ? i - w : -1, y < h - 1 ? i + w : -1 };
			for (int k = 0; k < 4; k++)
				if (nb[k] >= 0 && !lab[nb[k]] && lum[nb[k]] > t) {
					lab[nb[k]] = next;
					stack[sp++] = nb[k];
				}
		}
		if (area > best) {
			best = area;
			box[0] = x0;
			box[1] = y0;
			box[2] = x1 - x0 + 1;
			box[3] = y1 - y0 + 1;
		}
	}
	free(lab);
	free(stack);
	return best;
}

static void dot(struct img *im, int x, int y, const unsigned char rgb[3])
{
	if (x < 0 || y < 0 || x >= im->w || y >= im->h)
		return;
	unsigned char *p = (unsigned char *)im->data + ((size_t)y * im->w + x) * 3;
	memcpy(p, rgb, 3);
}

int live_frame_from(const struct img *src, double focal_px, struct live_frame *out, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	struct img fl = { 0 }, sm = { 0 }, rgb = { 0 }, u8 = { 0 };
	float *lum = NULL;
	int rc = -1;
	if (img_to_float(src, &fl, err))
		goto out;
	out->src_w = fl.w;
	out->src_h = fl.h;
	double s = fl.w > LIVE_MAX_PX || fl.h > LIVE_MAX_PX ? (double)LIVE_MAX_PX / (fl.w > fl.h ? fl.w : fl.h) : 1;
	int w = (int)lround(fl.w * s), h = (int)lround(fl.h * s);
	w = w < 1 ? 1 : w;
	h = h < 1 ? 1 : h;
	if (cvw_resize(&fl, &sm, w, h, err))
		goto out;
	/* RGB (a grey preview's channel three times) */
	if (img_alloc(&rgb, w, h, 3, IMG_F32, err))
		goto out;
	lum = malloc((size_t)w * h * sizeof *lum);
	if (!lum) {
		sw_err_set(err, "out of memory");
		goto out;
	}
	const float *ps = sm.data;
	float *pd = rgb.data;
	for (size_t i = 0; i < (size_t)w * h; i++) {
		for (int k = 0; k < 3; k++)
			pd[3 * i + k] = ps[i * (size_t)sm.c + (size_t)(sm.c >= 3 ? k : 0)];
		lum[i] = 0.2126f * pd[3 * i] + 0.7152f * pd[3 * i + 1] + 0.0722f * pd[3 * i + 2];
	}
	struct testshot t;
	memset(&t, 0, sizeof t);
	testshot_find_bead(src, focal_px, &t);
	out->bead = t.bead;
	snprintf(out->bead_error, sizeof out->bead_error, "%s", t.bead_error);
	if (t.bead) {
		out->bead_center[0] = t.bead_center[0] * s;
		out->bead_center[1] = t.bead_center[1] * s;
		out->bead_radius = t.bead_radius * s;
		/* the bead is not the swatch */
		for (int y = 0; y < h; y++)
			for (int x = 0; x < w; x++)
				if (hypot(x - out->bead_center[0], y - out->bead_center[1]) < out->bead_radius * 1.3)
					lum[(size_t)y * w + x] = 0;
	}
	/* the weave's threads and gaps blurred into one region: sigma a 100th of the width */
	struct img li = { w, h, 1, IMG_F32, lum }, lb = { 0 };
	if (cvw_gaussian_blur(&li, &lb, w / 100.0 > 1 ? w / 100.0 : 1, 0, err))
		goto out;
	memcpy(lum, lb.data, (size_t)w * h * sizeof *lum);
	img_free(&lb);
	size_t area = largest_region(lum, w, h, otsu(lum, (size_t)w * h), out->box);
	/* a region of a hundredth of the frame at least, not the whole frame (nothing stands out) */
	out->swatch = area >= (size_t)w * h / 100 && !(out->box[2] == w && out->box[3] == h && area == (size_t)w * h);
	if (img_from_float(&rgb, IMG_U8, &u8, err))
		goto out;
	static const unsigned char green[3] = { 0, 255, 0 }, red[3] = { 255, 0, 0 };
	if (out->swatch) {
		int x0 = out->box[0], y0 = out->box[1], x1 = x0 + out->box[2] - 1, y1 = y0 + out->box[3] - 1;
		for (int d = 0; d < 2; d++) {
			for (int x = x0; x <= x1; x++) {
				dot(&u8, x, y0 + d, green);
				dot(&u8, x, y1 - d, green);
			}
			for (int y = y0; y <= y1; y++) {
				dot(&u8, x0 + d, y, green);
				dot(&u8, x1 - d, y, green);
			}
		}
	}
	if (out->bead)
		for (int a = 0; a < 720; a++)
			for (int d = 0; d < 2; d++)
				dot(&u8, (int)lround(out->bead_center[0] + (out->bead_radius + d) * cos(a * M_PI / 360)),
				    (int)lround(out->bead_center[1] + (out->bead_radius + d) * sin(a * M_PI / 360)), red);
	if (cvw_encode(&u8, ".jpg", -1, &out->jpeg, &out->len, err))
		goto out;
	out->w = w;
	out->h = h;
	rc = 0;
out:
	free(lum);
	img_free(&fl);
	img_free(&sm);
	img_free(&rgb);
	img_free(&u8);
	if (rc)
		live_frame_free(out);
	return rc;
}

int live_frame_take(struct camera *c, double focal_px, struct live_frame *out, struct sw_err *err)
{
	struct cam_file f;
	memset(out, 0, sizeof *out);
	if (camera_preview(c, &f, err))
		return -1;
	struct img im = { 0 };
	int rc = img_decode(f.data, f.size, f.name[0] ? f.name : "preview", &im, err);
	free(f.data);
	/* the focal length in the preview's pixels, when the camera tells its frames' width */
	struct cam_frame_info fi;
	struct sw_err ferr;
	double fp = rc == 0 && focal_px > 0 && camera_frame_info(c, &fi, &ferr) == 0 && fi.w > 0 ? focal_px * im.w / fi.w : 0;
	if (rc == 0)
		rc = live_frame_from(&im, fp, out, err);
	img_free(&im);
	return rc;
}
