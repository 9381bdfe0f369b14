/* img.h: the image type (8/16-bit integer or 32-bit float, 1..4 interleaved channels, RGB
 * order, rows packed), loading (PNG through our decoder, pngdec.h, JPEG through libjpeg-turbo,
 * jpegdec.h, and what they decline, TIFF, EXR, CMYK JPEG, through OpenCV; RAW through LibRaw as linear 16-bit) and writing (PNG
 * 8/16-bit, EXR float), and sRGB <-> linear. A corrupt, truncated or unsupported file is an
 * error naming the file. */
#ifndef SW_IMG_H
#define SW_IMG_H

#include <stddef.h>
#include <stdint.h>

#include "base/err.h"

#ifdef __cplusplus
extern "C" {
#endif

enum img_type { IMG_U8, IMG_U16, IMG_F32 };

struct img {
	int w, h, c;          /* width, height, channels (1..4) */
	enum img_type type;
	void *data;           /* w*h*c samples, row-major, channels interleaved; owned */
};

/* What a file told about itself. */
struct img_meta {
	int raw;              /* 1 when decoded by LibRaw (linear, camera white balance) */
	int half;             /* 1 when LibRaw developed it at half size (one pixel a 2x2 Bayer quad) */
	int bits;             /* bits per sample in the file (8, 16, 32) */
	double focal_mm;      /* EXIF focal length, 0 when unknown */
	double exposure_s;    /* EXIF exposure time, 0 when unknown */
	double iso;           /* 0 when unknown */
	char camera[64];      /* make and model when known */
};

/* Largest accepted image: 2^28 pixels (a 256 MP frame). */
#define IMG_MAX_PIXELS (1u << 28)

size_t img_type_size(enum img_type t);
size_t img_bytes(const struct img *im);
/* Allocates a zeroed image. Returns 0, or -1 with err (dimensions, out of memory). */
int img_alloc(struct img *im, int w, int h, int c, enum img_type type, struct sw_err *err);
void img_free(struct img *im);
/* Deep copy. */
int img_copy(const struct img *src, struct img *dst, struct sw_err *err);

/* Loads any supported file; meta may be NULL. RAW files (by extension: CR2, CR3, NEF, ARW,
 * DNG, RAF, ORF, RW2, PEF, SRW) go through LibRaw. Returns 0, or -1 with err naming path. */
int img_load(const char *path, struct img *out, struct img_meta *meta, struct sw_err *err);
/* 1 when img_load takes path for a RAW file (its extension), else 0. */
int img_is_raw_name(const char *path);
/* Buffers kept across loads of many images of one size (a scan's frames): the file's bytes
 * and the decoded samples land in the same memory each time, so a frame costs no fresh pages
 * and no copies. */
struct img_reader {
	char *file;           /* the last file's bytes */
	size_t cap, len;
	int lent;             /* file (cap bytes) is the caller's: read into, never grown or freed;
			       * a file that does not fit goes to a buffer of the reader's own */
	struct img im;        /* the last image loaded: valid until the next load */
	int bgr;              /* 1: im's first three channels are B, G, R; 0: R, G, B (or gray) */
	int raw_threads;      /* a RAW develop's OpenMP threads (LibRaw's): 0 LibRaw's default (every
			       * core), 1 when frames develop side by side on every core already */
	int raw_half;         /* 1: a RAW file is developed at half size (img_load_raw_opts); other
			       * files are decoded as they are */
};
/* Loads path into r->im (as img_load does, but channel order per r->bgr). */
int img_reader_load(struct img_reader *r, const char *path, struct img_meta *meta, struct sw_err *err);
/* The two halves of img_reader_load: the file's bytes into r->file (r->len of them; 1 for a
 * RAW file, which LibRaw reads itself), then decoded into r->im. */
int img_reader_read(struct img_reader *r, const char *path, struct sw_err *err);
int img_reader_decode(struct img_reader *r, const char *path, struct img_meta *meta, struct sw_err *err);
void img_reader_free(struct img_reader *r);
/* Decodes an in-memory PNG/TIFF/JPEG/EXR; `name` is used in errors. */
int img_decode(const void *buf, size_t len, const char *name, struct img *out, struct sw_err *err);
/* Loads a RAW file with LibRaw: linear 16-bit RGB, no gamma, no auto-brightness, camera white
 * balance, bilinear demosaic (what `dcraw_emu -4 -w -o 1 -q 0 -t 0` writes). Image data that
 * ends short or is corrupt is an error naming path. */
int img_load_raw(const char *path, struct img *out, struct img_meta *meta, struct sw_err *err);
/* The same into out's buffer when it holds an image of the developed size (out is then
 * overwritten), else a fresh one replacing it; out is the caller's to free, on errors too. */
int img_load_raw_into(const char *path, struct img *out, struct img_meta *meta, struct sw_err *err);
/* img_load_raw_into with LibRaw's OpenMP parallel parts on threads threads (0: its default,
 * every core), for this call on this thread only. */
int img_load_raw_into_threads(const char *path, struct img *out, struct img_meta *meta, int threads,
			      struct sw_err *err);
/* The same, at half size when half is 1: LibRaw's half_size, one RGB pixel for each 2x2 Bayer
 * quad and no demosaic (floor(w/2) x floor(h/2) of the sensor's grid; meta->half says so). */
int img_load_raw_opts(const char *path, struct img *out, struct img_meta *meta, int threads, int half,
		      struct sw_err *err);

/* Writes PNG: U8 or U16 as they are; F32 is clamped to [0,1] and written 16-bit. level is the
 * zlib level 0..9 (-1 default). Atomic (temporary file + rename). */
int img_write_png(const char *path, const struct img *im, int level, struct sw_err *err);
/* Writes EXR (32-bit float; integer images are scaled to [0,1]). Atomic. */
int img_write_exr(const char *path, const struct img *im, struct sw_err *err);
/* Writes by extension: .png, .exr, .tif/.tiff, .jpg. Atomic. */
int img_write(const char *path, const struct img *im, struct sw_err *err);

/* Converts to F32 with integers scaled to [0,1] (U8 /255, U16 /65535). */
int img_to_float(const struct img *src, struct img *dst, struct sw_err *err);
/* Converts F32 [0,1] (clamped) to U8 or U16, rounding; or copies. */
int img_from_float(const struct img *src, enum img_type type, struct img *dst, struct sw_err *err);

/* sRGB transfer functions on [0,1]. */
float srgb_to_linear(float v);
float linear_to_srgb(float v);
/* In place over every sample of an F32 image (alpha included: call on colour only). */
void img_srgb_to_linear(struct img *im);
void img_linear_to_srgb(struct img *im);

/* Luminance (Rec. 709 weights) of an F32 image into a new 1-channel F32 image. */
int img_luminance(const struct img *src, struct img *dst, struct sw_err *err);

static inline float *img_f32(const struct img *im, int x, int y)
{
	return (float *)im->data + ((size_t)y * (size_t)im->w + (size_t)x) * (size_t)im->c;
}

/* Sample i of im (its data's i-th, channels interleaved) at full scale 1: U8 /255, U16
 * /65535, F32 as it is. */
static inline double img_unit(const struct img *im, size_t i)
{
	switch (im->type) {
	case IMG_U8: return ((const uint8_t *)im->data)[i] / 255.0;
	case IMG_U16: return ((const uint16_t *)im->data)[i] / 65535.0;
	default: return ((const float *)im->data)[i];
	}
}

/* The luminance at full scale 1 of the pixel whose first sample is i: Rec. 709 weights over
 * its RGB, or its first sample in a 1- or 2-channel image. */
static inline double img_unit_lum(const struct img *im, size_t i)
{
	if (im->c < 3)
		return img_unit(im, i);
	return 0.2126 * img_unit(im, i) + 0.7152 * img_unit(im, i + 1) + 0.0722 * img_unit(im, i + 2);
}

#ifdef __cplusplus
}
#endif

#endif
