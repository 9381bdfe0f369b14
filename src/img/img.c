/* img.c: the image type, file loading and writing (through pngdec.h, jpegdec.h, cv.h and rawdev.cpp),
 * conversions. */
#include "img/img.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "img/cv.h"
#include "img/jpegdec.h"
#include "img/pngdec.h"

size_t img_type_size(enum img_type t)
{
	return t == IMG_U8 ? 1 : t == IMG_U16 ? 2 : 4;
}

size_t img_bytes(const struct img *im)
{
	return (size_t)im->w * (size_t)im->h * (size_t)im->c * img_type_size(im->type);
}

int img_alloc(struct img *im, int w, int h, int c, enum img_type type, struct sw_err *err)
{
	memset(im, 0, sizeof *im);
	if (w <= 0 || h <= 0 || c < 1 || c > 4 || (size_t)w * (size_t)h > IMG_MAX_PIXELS)
		return sw_err_set(err, "bad image dimensions %dx%dx%d", w, h, c);
	im->data = sw_try_calloc((size_t)w * (size_t)h * (size_t)c, img_type_size(type));
	if (!im->data)
		return sw_err_set(err, "out of memory for a %dx%d image", w, h);
	im->w = w;
	im->h = h;
	im->c = c;
	im->type = type;
	return 0;
}

void img_free(struct img *im)
{
	if (!im)
		return;
	free(im->data);
	memset(im, 0, sizeof *im);
}

int img_copy(const struct img *src, struct img *dst, struct sw_err *err)
{
	if (img_alloc(dst, src->w, src->h, src->c, src->type, err))
		return -1;
	memcpy(dst->data, src->data, img_bytes(src));
	return 0;
}

static const char *ext_of(const char *path)
{
	const char *slash = strrchr(path, '/');
	const char *dot = strrchr(path, '.');
	return (dot && (!slash || dot > slash)) ? dot : "";
}

static int is_raw_ext(const char *ext)
{
	static const char *const raw[] = { ".cr2", ".cr3", ".nef", ".arw", ".dng", ".raf",
					   ".orf", ".rw2", ".pef", ".srw", ".nrw", ".crw" };
	for (size_t i = 0; i < sizeof raw / sizeof *raw; i++)
		if (strcasecmp(ext, raw[i]) == 0)
			return 1;
	return 0;
}

int img_is_raw_name(const char *path)
{
	return is_raw_ext(ext_of(path));
}

/* A fresh RGB image from a file's bytes: our PNG decoder and libjpeg-turbo first, OpenCV for
 * what they decline. */
static int decode_rgb(const void *buf, size_t len, const char *name, struct img *out, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	int rc = pngdec_decode_into(buf, len, name, out, 0, 0, err);
	if (rc == PNGDEC_DECLINED)
		rc = jpegdec_decode_into(buf, len, name, out, 0, err);
	if (rc != JPEGDEC_DECLINED)
		return rc;
	return cvw_decode(buf, len, name, out, err);
}

int img_decode(const void *buf, size_t len, const char *name, struct img *out, struct sw_err *err)
{
	return decode_rgb(buf, len, name, out, err);
}

int img_load(const char *path, struct img *out, struct img_meta *meta, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	if (meta)
		memset(meta, 0, sizeof *meta);
	if (is_raw_ext(ext_of(path)))
		return img_load_raw(path, out, meta, err);
	char *buf;
	size_t len;
	if (sw_read_file(path, (size_t)1 << 31, &buf, &len, err))
		return -1;
	int rc = decode_rgb(buf, len, path, out, err);
	free(buf);
	if (rc == 0 && meta)
		meta->bits = (int)img_type_size(out->type) * 8;
	return rc;
}

int img_reader_read(struct img_reader *r, const char *path, struct sw_err *err)
{
	r->len = 0;
	if (is_raw_ext(ext_of(path)))
		return 1;
	if (r->lent) {
		int rc = sw_read_file_fixed(path, r->file, r->cap, &r->len, err);
		if (rc <= 0)
			return rc;
		r->file = NULL, r->cap = 0, r->lent = 0;
	}
	return sw_read_file_into(path, (size_t)1 << 31, &r->file, &r->cap, &r->len, err) ? -1 : 0;
}

int img_reader_decode(struct img_reader *r, const char *path, struct img_meta *meta, struct sw_err *err)
{
	if (meta)
		memset(meta, 0, sizeof *meta);
	r->bgr = 0;
	if (is_raw_ext(ext_of(path))) /* into the last frame's buffer */
		return img_load_raw_opts(path, &r->im, meta, r->raw_threads, r->raw_half, err);
	/* into the last image's buffer when it fits: no fresh pages, no copy */
	int rc = pngdec_decode_into(r->file, r->len, path, &r->im, 0, 0, err);
	if (rc == PNGDEC_DECLINED)
		rc = jpegdec_decode_into(r->file, r->len, path, &r->im, 0, err);
	if (rc == JPEGDEC_DECLINED)
		rc = cvw_decode_into(r->file, r->len, path, &r->im, &r->bgr, err);
	if (rc)
		return -1;
	if (meta)
		meta->bits = (int)img_type_size(r->im.type) * 8;
	return 0;
}

int img_reader_load(struct img_reader *r, const char *path, struct img_meta *meta, struct sw_err *err)
{
	int rc = img_reader_read(r, path, err);
	if (rc < 0) {
		if (meta)
			memset(meta, 0, sizeof *meta);
		return -1;
	}
	return img_reader_decode(r, path, meta, err);
}

void img_reader_free(struct img_reader *r)
{
	if (!r->lent)
		free(r->file);
	img_free(&r->im);
	memset(r, 0, sizeof *r);
}

static int write_encoded(const char *path, const struct img *im, const char *ext, int level,
			 struct sw_err *err)
{
	unsigned char *buf;
	size_t len;
	if (cvw_encode(im, ext, level, &buf, &len, err))
		return sw_err_prefix(err, "%s", path);
	int rc = sw_write_file_atomic(path, buf, len, err);
	free(buf);
	return rc;
}

int img_write_png(const char *path, const struct img *im, int level, struct sw_err *err)
{
	if (im->type != IMG_F32)
		return write_encoded(path, im, ".png", level, err);
	struct img tmp;
	if (img_from_float(im, IMG_U16, &tmp, err))
		return -1;
	int rc = write_encoded(path, &tmp, ".png", level, err);
	img_free(&tmp);
	return rc;
}

int img_write_exr(const char *path, const struct img *im, struct sw_err *err)
{
	if (im->type == IMG_F32)
		return write_encoded(path, im, ".exr", -1, err);
	struct img tmp;
	if (img_to_float(im, &tmp, err))
		return -1;
	int rc = write_encoded(path, &tmp, ".exr", -1, err);
	img_free(&tmp);
	return rc;
}

int img_write(const char *path, const struct img *im, struct sw_err *err)
{
	const char *ext = ext_of(path);
	if (strcasecmp(ext, ".png") == 0)
		return img_write_png(path, im, -1, err);
	if (strcasecmp(ext, ".exr") == 0)
		return img_write_exr(path, im, err);
	if (strcasecmp(ext, ".tif") == 0 || strcasecmp(ext, ".tiff") == 0)
		return write_encoded(path, im, ".tif", -1, err);
	if (strcasecmp(ext, ".jpg") == 0 || strcasecmp(ext, ".jpeg") == 0) {
		if (im->type == IMG_U8)
			return write_encoded(path, im, ".jpg", -1, err);
		struct img tmp, t8;
		if (im->type == IMG_F32) {
			if (img_from_float(im, IMG_U8, &t8, err))
				return -1;
		} else {
			if (img_to_float(im, &tmp, err))
				return -1;
			int rc = img_from_float(&tmp, IMG_U8, &t8, err);
			img_free(&tmp);
			if (rc)
				return -1;
		}
		int rc = write_encoded(path, &t8, ".jpg", -1, err);
		img_free(&t8);
		return rc;
	}
	return sw_err_set(err, "%s: unsupported output format '%s'", path, ext);
}

int img_to_float(const struct img *src, struct img *dst, struct sw_err *err)
{
	if (img_alloc(dst, src->w, src->h, src->c, IMG_F32, err))
		return -1;
	size_t n = (size_t)src->w * (size_t)src->h * (size_t)src->c;
	float *d = dst->data;
	switch (src->type) {
	case IMG_U8: {
		const uint8_t *s = src->data;
		for (size_t i = 0; i < n; i++)
			d[i] = (float)s[i] * (1.0f / 255.0f);
		break;
	}
	case IMG_U16: {
		const uint16_t *s = src->data;
		for (size_t i = 0; i < n; i++)
			d[i] = (float)s[i] * (1.0f / 65535.0f);
		break;
	}
	case IMG_F32:
		memcpy(d, src->data, n * sizeof *d);
		break;
	}
	return 0;
}

int img_from_float(const struct img *src, enum img_type type, struct img *dst, struct sw_err *err)
{
	if (src->type != IMG_F32)
		return sw_err_set(err, "img_from_float: source is not float");
	if (img_alloc(dst, src->w, src->h, src->c, type, err))
		return -1;
	size_t n = (size_t)src->w * (size_t)src->h * (size_t)src->c;
	const float *s = src->data;
	float scale = type == IMG_U8 ? 255.0f : 65535.0f;
	if (type == IMG_F32) {
		memcpy(dst->data, s, n * sizeof *s);
		return 0;
	}
	for (size_t i = 0; i < n; i++) {
		float v = s[i];
		v = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f; /* NaN goes to 0 */
		unsigned q = (unsigned)(v * scale + 0.5f);
		if (type == IMG_U8)
			((uint8_t *)dst->data)[i] = (uint8_t)q;
		else
			((uint16_t *)dst->data)[i] = (uint16_t)q;
	}
	return 0;
}

float srgb_to_linear(float v)
{
	if (v <= 0.04045f)
		return v / 12.92f;
	return powf((v + 0.055f) / 1.055f, 2.4f);
}

float linear_to_srgb(float v)
{
	if (v <= 0.0031308f)
		return v * 12.92f;
	return 1.055f * powf(v, 1.0f / 2.4f) - 0.055f;
}

void img_srgb_to_linear(struct img *im)
{
	/* A table over 16-bit codes is exact for every integer source and fast. */
	static float lut[65536];
	static int ready;
	if (!__atomic_load_n(&ready, __ATOMIC_ACQUIRE)) {
		for (int i = 0; i < 65536; i++)
			lut[i] = srgb_to_linear((float)i / 65535.0f);
		__atomic_store_n(&ready, 1, __ATOMIC_RELEASE);
	}
	size_t n = (size_t)im->w * (size_t)im->h * (size_t)im->c;
	float *d = im->data;
	for (size_t i = 0; i < n; i++) {
		float v = d[i];
		if (v <= 0.0f)
			d[i] = v / 12.92f;
		else if (v >= 1.0f)
			d[i] = srgb_to_linear(v);
		else
			d[i] = lut[(unsigned)(v * 65535.0f + 0.5f)];
	}
}

void img_linear_to_srgb(struct img *im)
{
	size_t n = (size_t)im->w * (size_t)im->h * (size_t)im->c;
	float *d = im->data;
	for (size_t i = 0; i < n; i++)
		d[i] = d[i] > 0.0f ? linear_to_srgb(d[i]) : 0.0f;
}

int img_luminance(const struct img *src, struct img *dst, struct sw_err *err)
{
	if (src->type != IMG_F32)
		return sw_err_set(err, "luminance: needs a float image");
	if (img_alloc(dst, src->w, src->h, 1, IMG_F32, err))
		return -1;
	size_t n = (size_t)src->w * (size_t)src->h;
	const float *s = src->data;
	float *d = dst->data;
	if (src->c >= 3) {
		for (size_t i = 0; i < n; i++)
			d[i] = 0.2126f * s[i * src->c] + 0.7152f * s[i * src->c + 1] + 0.0722f * s[i * src->c + 2];
	} else {
		for (size_t i = 0; i < n; i++)
			d[i] = s[i * src->c];
	}
	return 0;
}
