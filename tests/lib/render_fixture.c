/* render_fixture.c: see render_fixture.h. */
#include "render_fixture.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "base/fs.h"
#include "base/json.h"
#include "maps/material.h"

#define PI 3.14159265358979323846

/* Height of the weave at (x, y) in threads (period 2 each way), and which thread is on top
 * (1 warp, 0 weft, -1 none). */
static double weave_height(double x, double y, int *top)
{
	int i = (int)floor(x), j = (int)floor(y);
	double fx = x - i, fy = y - j;
	int warp_over = ((i + j) & 1) == 0;
	double pw = 1 - (2 * fx - 1) * (2 * fx - 1), pf = 1 - (2 * fy - 1) * (2 * fy - 1);
	pw = pw > 0 ? sqrt(pw) : 0;
	pf = pf > 0 ? sqrt(pf) : 0;
	/* each thread dips where it passes under the other */
	double hw = pw * (warp_over ? 0.75 + 0.25 * sin(PI * fy) : 0.35);
	double hf = pf * (warp_over ? 0.35 : 0.75 + 0.25 * sin(PI * fx));
	if (pw < 0.25 && pf < 0.25) {
		*top = -1;
		return 0;
	}
	*top = hw >= hf;
	return hw > hf ? hw : hf;
}

int rf_weave(int size, int threads, struct img *albedo, struct img *normal, struct img *alpha,
	     struct sw_err *err)
{
	memset(normal, 0, sizeof *normal);
	if (alpha)
		memset(alpha, 0, sizeof *alpha);
	if (img_alloc(albedo, size, size, 3, IMG_F32, err) ||
	    img_alloc(normal, size, size, 3, IMG_F32, err) ||
	    (alpha && img_alloc(alpha, size, size, 1, IMG_F32, err))) {
		img_free(albedo);
		img_free(normal);
		return -1;
	}
	double k = (double)threads / size, amp = 0.9;
	for (int y = 0; y < size; y++)
		for (int x = 0; x < size; x++) {
			double tx = (x + 0.5) * k, ty = (y + 0.5) * k, e = 0.5 * k;
			int top, t2;
			double h = weave_height(fmod(tx, threads), fmod(ty, threads), &top);
			double hx1 = weave_height(fmod(tx + e, threads), fmod(ty, threads), &t2);
			double hx0 = weave_height(fmod(tx - e + threads, threads), fmod(ty, threads), &t2);
			double hy1 = weave_height(fmod(tx, threads), fmod(ty + e, threads), &t2);
			double hy0 = weave_height(fmod(tx, threads), fmod(ty - e + threads, threads), &t2);
			/* image rows go down: +y in the normal map is toward row 0 */
			double gx = (hx1 - hx0) / (2 * e) * amp * k, gy = -(hy1 - hy0) / (2 * e) * amp * k;
			double n[3] = { -gx * threads, -gy * threads, 1 };
			double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
			float *pn = img_f32(normal, x, y), *pa = img_f32(albedo, x, y);
			for (int c = 0; c < 3; c++)
				pn[c] = (float)(n[c] / l);
			static const float warp[3] = { 0.50f, 0.09f, 0.07f }, weft[3] = { 0.72f, 0.62f, 0.42f };
			const float *col = top == 1 ? warp : weft;
			float shade = top < 0 ? 0.15f : (float)(0.55 + 0.45 * h);
			for (int c = 0; c < 3; c++)
				pa[c] = col[c] * shade;
			if (alpha)
				img_f32(alpha, x, y)[0] = top < 0 ? 0.0f : 1.0f;
		}
	return 0;
}

int rf_write_material(const char *dir, const struct img *albedo, const struct img *normal,
		      const struct img *alpha, double size_mm, int as_tile, struct sw_err *err)
{
	struct material m;
	memset(&m, 0, sizeof m);
	m.albedo = *albedo;
	m.normal = *normal;
	if (alpha)
		m.alpha = *alpha;
	char mapdir[4096], path[4096];
	snprintf(mapdir, sizeof mapdir, as_tile ? "%s/tile" : "%s", dir);
	struct export_opts eo;
	export_opts_default(&eo);
	eo.formats = EXPORT_PNG | EXPORT_EXR;
	if (sw_mkdir_p(dir, 0755, err) || export_maps_as(mapdir, &m, &eo, NULL, err))
		return -1;
	json_t *mj = json_object();
	json_object_set_new(mj, "format", json_string("swatch-material/1"));
	if (size_mm > 0) {
		if (as_tile) {
			json_t *t = json_object();
			double v[2] = { size_mm, size_mm * albedo->h / albedo->w };
			json_object_set_new(t, "size_mm", sw_json_vec(v, 2));
			json_object_set_new(mj, "tile", t);
		} else {
			json_object_set_new(mj, "mm_per_px", json_real(size_mm / albedo->w));
		}
	}
	snprintf(path, sizeof path, "%s/material.json", dir);
	int rc = sw_json_write_atomic(path, mj, err);
	json_decref(mj);
	return rc;
}
