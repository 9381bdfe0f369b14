/* testshot.c: the operator's test frame: exposure, black level, focus, bead (testshot.h). */
#include "capture/testshot.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "capture/beadfind.h"

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

void testshot_find_bead(const struct img *frame, double focal_px, struct testshot *t)
{
	struct bead_found b;
	struct sw_err e = { { 0 }, 0 };
	if (bead_find_frame(frame, focal_px, &b, &e) == 0) {
		t->bead = 1;
		t->bead_center[0] = b.center[0];
		t->bead_center[1] = b.center[1];
		t->bead_radius = b.radius;
	} else {
		snprintf(t->bead_error, sizeof t->bead_error, "%s", e.msg[0] ? e.msg : "no bead found");
	}
}

int testshot_measure(const struct img *frame, double saturation, double focal_px, struct testshot *t,
		     struct sw_err *err)
{
	memset(t, 0, sizeof *t);
	int w = frame->w, h = frame->h, ch = frame->c < 3 ? 1 : 3;
	if (w < 8 || h < 8) {
		sw_err_set(err, "the test frame is %dx%d: too small to measure", w, h);
		return -1;
	}
	t->w = w;
	t->h = h;
	t->channels = ch;
	testshot_find_bead(frame, focal_px, t);
	/* the swatch: every pixel but the bead's disc (a margin of a fifth of its radius) */
	double cx = t->bead_center[0], cy = t->bead_center[1], r2 = t->bead ? pow(t->bead_radius * 1.2, 2) : -1;
	size_t n = (size_t)w * h, step = n > 2000000 ? n / 2000000 + 1 : 1, m = 0, all = 0;
	double *vals = malloc(sizeof *vals * (n / step + 1)), *every = malloc(sizeof *every * (n / step + 1));
	float *lum = calloc((size_t)(w / 2) * (h / 2), sizeof *lum);
	if (!vals || !every || !lum) {
		free(vals);
		free(every);
		free(lum);
		sw_err_set(err, "out of memory measuring the test frame");
		return -1;
	}
	for (int k = 0; k < ch; k++) {
		size_t clipped = 0, in = 0;
		m = all = 0;
		for (size_t i = 0; i < n; i += step) {
			int x = (int)(i % (size_t)w), y = (int)(i / (size_t)w);
			double v = img_unit(frame, i * (size_t)frame->c + (size_t)k);
			every[all++] = v;
			if (r2 > 0 && (x - cx) * (x - cx) + (y - cy) * (y - cy) < r2)
				continue;
			in++;
			clipped += v >= saturation;
			vals[m++] = v;
		}
		qsort(vals, m, sizeof *vals, cmp_double);
		qsort(every, all, sizeof *every, cmp_double);
		double p999 = m ? vals[(size_t)((m - 1) * 0.999)] : 0;
		t->clipped[k] = in ? (double)clipped / (double)in : 0;
		t->headroom[k] = p999 > 0 ? log2(1.0 / p999) : 99;
		t->black[k] = all ? every[(size_t)((all - 1) * 0.001)] : 0;
	}
	if (ch == 1)
		for (int k = 1; k < 3; k++) {
			t->clipped[k] = t->clipped[0];
			t->headroom[k] = t->headroom[0];
			t->black[k] = t->black[0];
		}
	/* focus: the Laplacian's variance over the mean squared, on the 2x reduced luminance */
	int lw = w / 2, lh = h / 2;
	for (int y = 0; y < lh; y++)
		for (int x = 0; x < lw; x++) {
			double s = 0;
			for (int dy = 0; dy < 2; dy++)
				for (int dx = 0; dx < 2; dx++) {
					size_t i = ((size_t)(2 * y + dy) * w + (size_t)(2 * x + dx)) * (size_t)frame->c;
					s += img_unit_lum(frame, i);
				}
			lum[(size_t)y * lw + x] = (float)(s / 4);
		}
	double sum = 0, sum2 = 0, mean = 0;
	size_t cnt = 0;
	for (int y = 1; y < lh - 1; y++)
		for (int x = 1; x < lw - 1; x++) {
			double X = 2.0 * x + 1, Y = 2.0 * y + 1;
			if (r2 > 0 && (X - cx) * (X - cx) + (Y - cy) * (Y - cy) < r2)
				continue;
			const float *p = lum + (size_t)y * lw + x;
			double lap = p[-1] + p[1] + p[-lw] + p[lw] - 4.0 * p[0];
			sum += lap;
			sum2 += lap * lap;
			mean += p[0];
			cnt++;
		}
	if (cnt) {
		double mu = sum / cnt, var = sum2 / cnt - mu * mu, lm = mean / cnt;
		t->focus = lm > 0 ? var / (lm * lm) : 0;
	}
	free(vals);
	free(every);
	free(lum);
	return 0;
}

int testshot_take(struct lights *l, struct camera *c, int k, double saturation, double focal_px,
		  struct testshot *t, struct sw_err *err)
{
	struct cam_capture cap;
	memset(&cap, 0, sizeof cap);
	struct sw_err e2 = { { 0 }, 0 };
	if (lights_only(l, k, err))
		return -1;
	struct cam_shot shot = { .role = "light", .light = k, .backdrop = NULL, .index = 0, .sink = NULL };
	int rc = camera_capture(c, &shot, &cap, err);
	if (lights_all_off(l, rc ? &e2 : err))
		rc = -1;
	if (rc) {
		cam_capture_free(&cap);
		return -1;
	}
	struct img im = { 0 };
	if (cap.nfiles < 1) {
		cam_capture_free(&cap);
		return sw_err_set(err, "the camera gave no file"), -1;
	}
	rc = img_decode(cap.files[0].data, cap.files[0].size, cap.files[0].name, &im, err);
	if (rc == 0)
		rc = testshot_measure(&im, saturation, focal_px, t, err);
	img_free(&im);
	cam_capture_free(&cap);
	return rc;
}

json_t *testshot_json(const struct testshot *t, int light)
{
	static const char *const names[] = { "R", "G", "B" };
	json_t *j = json_object(), *chs = json_object();
	json_object_set_new(j, "light", json_integer(light));
	json_object_set_new(j, "size", json_pack("[i, i]", t->w, t->h));
	for (int k = 0; k < (t->channels == 3 ? 3 : 1); k++)
		json_object_set_new(chs, t->channels == 3 ? names[k] : "Y",
				    json_pack("{s:f, s:f, s:f}", "clipped", t->clipped[k], "headroom_stops", t->headroom[k],
					      "black", t->black[k]));
	json_object_set_new(j, "channels", chs);
	json_object_set_new(j, "focus", json_real(t->focus));
	if (t->bead)
		json_object_set_new(j, "bead", json_pack("{s:b, s:[f, f], s:f}", "found", 1, "center", t->bead_center[0],
							 t->bead_center[1], "radius", t->bead_radius));
	else
		json_object_set_new(j, "bead", json_pack("{s:b, s:s}", "found", 0, "error", t->bead_error));
	return j;
}

int testshot_clips(const struct testshot *t, int light, double max_clipped, char *msg, size_t n)
{
	static const char *const names[] = { "R", "G", "B" };
	size_t len = 0;
	int bad = 0;
	for (int k = 0; k < (t->channels == 3 ? 3 : 1); k++) {
		if (t->clipped[k] <= max_clipped)
			continue;
		len += (size_t)snprintf(msg + len, len < n ? n - len : 0, "%s%s %.1f%%", bad ? ", " : "",
					t->channels == 3 ? names[k] : "Y", 100 * t->clipped[k]);
		bad = 1;
	}
	if (bad) {
		char what[256];
		snprintf(what, sizeof what, "%s", msg);
		snprintf(msg, n, "the exposure would clip the swatch under light %d: %s of its pixels at full "
				 "scale (at most %.1f%% allowed): shorten the exposure, stop down or dim the lights",
			 light, what, 100 * max_clipped);
	}
	return bad;
}
