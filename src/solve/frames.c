/* frames.c: loading a scan's light frames into the solver's planar linear layout. */
#include "solve/frames.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

#include "util/alloc.h"

/* Decoding tables: code -> linear value, for 8- and 16-bit sources. */
static void fill_lut(float *lut, int codes, int srgb)
{
	for (int i = 0; i < codes; i++) {
		float v = (float)i / (float)(codes - 1);
		lut[i] = srgb ? srgb_to_linear(v) : v;
	}
}

/* Converts an interleaved image into three planes (linear), marking saturation. */
static void to_planes(const struct img *im, int srgb, double saturation, int check_sat,
		      const float *lut8, const float *lut16, float *planes[3])
{
	size_t n = (size_t)im->w * (size_t)im->h;
	int c = im->c;
	for (size_t i = 0; i < n; i++) {
		float v[3];
		int sat = 0;
		for (int ch = 0; ch < 3; ch++) {
			int sc = c >= 3 ? ch : 0;
			size_t at = i * (size_t)c + (size_t)sc;
			if (im->type == IMG_U8) {
				uint8_t q = ((const uint8_t *)im->data)[at];
				v[ch] = lut8[q];
				sat |= check_sat && q >= saturation * 255.0;
			} else if (im->type == IMG_U16) {
				uint16_t q = ((const uint16_t *)im->data)[at];
				v[ch] = lut16[q];
				sat |= check_sat && q >= saturation * 65535.0;
			} else {
				float x = ((const float *)im->data)[at];
				v[ch] = srgb ? srgb_to_linear(x) : x;
				if (!isfinite(v[ch]))
					v[ch] = 0.0f;
			}
		}
		for (int ch = 0; ch < 3; ch++)
			planes[ch][i] = sat ? PS_SAT : v[ch];
	}
}

static int load_one(const struct scan *s, const struct scan_frame *fr, struct img *im,
		    struct img_meta *meta, int *w, int *h, const char **first, struct sw_err *err)
{
	char path[PATH_MAX];
	if (scan_path(s, fr->file, path, sizeof path))
		return sw_err_set(err, "%s: path too long", fr->file);
	if (img_load(path, im, meta, err))
		return -1;
	if (!*first) {
		*w = im->w;
		*h = im->h;
		*first = fr->file;
	} else if (im->w != *w || im->h != *h) {
		sw_err_set(err, "%s is %dx%d but %s is %dx%d: all frames of a scan must have one size",
			   fr->file, im->w, im->h, *first, *w, *h);
		img_free(im);
		return -1;
	}
	return 0;
}

void *frames_big_alloc(size_t n)
{
	const size_t huge = (size_t)2 << 20;
	void *p = NULL;
	if (n == 0 || posix_memalign(&p, huge, (n + huge - 1) / huge * huge))
		return NULL;
#ifdef MADV_HUGEPAGE
	madvise(p, (n + huge - 1) / huge * huge, MADV_HUGEPAGE);
#endif
	return p;
}

int frames_img_alloc(struct img *im, int w, int h, int c, struct sw_err *err)
{
	memset(im, 0, sizeof *im);
	if (w <= 0 || h <= 0 || c < 1 || c > 4 || (size_t)w * (size_t)h > IMG_MAX_PIXELS)
		return sw_err_set(err, "bad image dimensions %dx%dx%d", w, h, c);
	im->data = frames_big_alloc((size_t)w * (size_t)h * (size_t)c * sizeof(float));
	if (!im->data)
		return sw_err_set(err, "out of memory for a %dx%d image", w, h);
	im->w = w;
	im->h = h;
	im->c = c;
	im->type = IMG_F32;
	return 0;
}

void frames_free(struct ps_frames *f)
{
	for (int k = 0; k < SCAN_MAX_LIGHTS; k++)
		SW_FREE(f->rgb[k][0]);
	memset(f, 0, sizeof *f);
}

int frames_load(const struct scan *s, double saturation, struct ps_frames *f, struct sw_err *err)
{
	memset(f, 0, sizeof *f);
	if (s->nlights < 3)
		return sw_err_set(err, "%s: %d light frame%s: photometric stereo needs at least 3 lights",
				  s->dir, s->nlights, s->nlights == 1 ? "" : "s");
	float *lut8 = sw_xmalloc(256 * sizeof(float));
	float *lut16 = sw_xmalloc(65536 * sizeof(float));
	fill_lut(lut8, 256, s->srgb);
	fill_lut(lut16, 65536, s->srgb);
	float *lut16_lin = sw_xmalloc(65536 * sizeof(float));
	fill_lut(lut16_lin, 65536, 0);
	int w = 0, h = 0;
	const char *first = NULL;
	f->n = s->nlights;
	f->saturation = saturation;
	float *dark[3] = { NULL, NULL, NULL };
	int rc = -1;
	const struct scan_frame *df = scan_role_frame(s, ROLE_DARK, BACKDROP_NONE);
	for (int k = 0; k < s->nlights; k++) {
		const struct scan_frame *fr = scan_light_frame(s, k);
		struct img im;
		struct img_meta meta;
		if (load_one(s, fr, &im, &meta, &w, &h, &first, err))
			goto out;
		if (k == 0) {
			f->focal_mm = meta.focal_mm;
			f->saturation_checked = im.type != IMG_F32;
		}
		size_t np = (size_t)w * (size_t)h;
		float *buf = frames_big_alloc(np * 3 * sizeof(float));
		if (!buf) {
			img_free(&im);
			sw_err_set(err, "%s: out of memory for a %dx%d frame", fr->file, w, h);
			goto out;
		}
		f->rgb[k][0] = buf;
		f->rgb[k][1] = buf + np;
		f->rgb[k][2] = buf + 2 * np;
		/* RAW is linear whatever the manifest says */
		to_planes(&im, s->srgb && !meta.raw, saturation, im.type != IMG_F32, lut8,
			  meta.raw ? lut16_lin : lut16, f->rgb[k]);
		img_free(&im);
	}
	f->w = w;
	f->h = h;
	size_t np = (size_t)w * (size_t)h;
	if (df) {
		struct img im;
		if (load_one(s, df, &im, NULL, &w, &h, &first, err))
			goto out;
		float *buf = frames_big_alloc(np * 3 * sizeof(float));
		if (!buf) {
			img_free(&im);
			sw_err_set(err, "%s: out of memory", df->file);
			goto out;
		}
		dark[0] = buf;
		dark[1] = buf + np;
		dark[2] = buf + 2 * np;
		to_planes(&im, s->srgb, 2.0, 0, lut8, lut16, dark);
		img_free(&im);
		for (int k = 0; k < f->n; k++)
			for (int ch = 0; ch < 3; ch++) {
				float *p = f->rgb[k][ch];
				const float *d = dark[ch];
				for (size_t i = 0; i < np; i++)
					if (!ps_is_sat(p[i]))
						p[i] -= d[i];
			}
		f->dark = 1;
	}
	/* A light frame with nothing in it: the light did not fire, or the lens was capped. */
	for (int k = 0; k < f->n; k++) {
		float mx = 0.0f;
		for (size_t i = 0; i < np; i++) {
			float v = ps_lum(f, k, i);
			mx = v > mx ? v : mx;
		}
		if (!(mx > 1e-3f)) {
			sw_err_set(err, "light %d (%s): the frame is black%s: no light reached the camera",
				   k, scan_light_frame(s, k)->file, f->dark ? " after the dark frame" : "");
			goto out;
		}
	}
	rc = 0;
out:
	free(dark[0]);
	free(lut8);
	free(lut16);
	free(lut16_lin);
	if (rc)
		frames_free(f);
	return rc;
}

void frames_apply_gain(struct ps_frames *f, float *const *gain)
{
	size_t np = (size_t)f->w * (size_t)f->h;
	for (int k = 0; k < f->n; k++)
		for (int ch = 0; ch < 3; ch++) {
			float *p = f->rgb[k][ch];
			const float *g = gain[k];
			for (size_t i = 0; i < np; i++)
				if (!ps_is_sat(p[i]))
					p[i] *= g[i];
		}
	f->flatfield = 1;
}

int frames_load_mask(const struct scan *s, const char *file, int w, int h, float **out,
		     struct sw_err *err)
{
	*out = NULL;
	char path[PATH_MAX];
	if (scan_path(s, file, path, sizeof path))
		return sw_err_set(err, "%s: path too long", file);
	struct img im, fl;
	if (img_load(path, &im, NULL, err))
		return sw_err_prefix(err, "mask");
	if (im.w != w || im.h != h) {
		sw_err_set(err, "mask %s is %dx%d but the frames are %dx%d", file, im.w, im.h, w, h);
		img_free(&im);
		return -1;
	}
	int rc = img_to_float(&im, &fl, err);
	img_free(&im);
	if (rc)
		return -1;
	size_t np = (size_t)w * (size_t)h;
	float *m = sw_try_malloc_array(np, sizeof(float));
	if (!m) {
		img_free(&fl);
		return sw_err_set(err, "mask %s: out of memory", file);
	}
	const float *d = fl.data;
	for (size_t i = 0; i < np; i++) {
		float v = 0;
		for (int c = 0; c < (fl.c >= 3 ? 3 : 1); c++)
			v = d[i * (size_t)fl.c + (size_t)c] > v ? d[i * (size_t)fl.c + (size_t)c] : v;
		m[i] = v > 0.5f ? 1.0f : 0.0f;
	}
	img_free(&fl);
	*out = m;
	return 0;
}
