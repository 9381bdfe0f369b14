/* cv.h: the one C header in front of OpenCV (core, imgproc, imgcodecs). Every function
 * catches every C++ exception at the border and turns it into -1 with err set. Images are
 * struct img (RGB order; OpenCV's BGR is swapped inside cv.cpp). Only cv.cpp includes
 * OpenCV. */
#ifndef SW_CV_H
#define SW_CV_H

#ifdef __cplusplus
extern "C" {
#endif

#include <stddef.h>

#include "base/err.h"
#include "img/img.h"

/* Decodes a file's bytes (PNG, TIFF, JPEG, EXR, ...) keeping depth and channels. */
int cvw_decode(const void *buf, size_t len, const char *name, struct img *out, struct sw_err *err);
/* Decodes into out, reusing out's buffer (decoding in place) when the image has its size,
 * channels and depth, else replacing it. Channels stay in the file's order: *bgr is 1 when
 * the first three are B, G, R (OpenCV's order), 0 for gray. out is the caller's to free,
 * on errors too. */
int cvw_decode_into(const void *buf, size_t len, const char *name, struct img *out, int *bgr,
		    struct sw_err *err);
/* Encodes to the format of ext (".png", ".exr", ".tif", ".jpg"); *out is malloc'd.
 * png_level: zlib level for PNG (-1 default). */
int cvw_encode(const struct img *im, const char *ext, int png_level, unsigned char **out,
	       size_t *len, struct sw_err *err);

/* Gaussian blur of an F32 image (every channel), sigma in pixels; border reflects, or wraps
 * when wrap is 1 (periodic tiles). dst is allocated. */
int cvw_gaussian_blur(const struct img *src, struct img *dst, double sigma, int wrap, struct sw_err *err);
/* Resizes an F32 image to w x h (area averaging when shrinking, bilinear when growing). */
int cvw_resize(const struct img *src, struct img *dst, int w, int h, struct sw_err *err);
/* dst(x, y) = src(M * (x, y, 1)) for the 2x3 matrix m (row-major), bilinear, into a w x h
 * F32 image; out-of-range samples wrap when wrap is 1, else replicate the border. */
int cvw_warp_affine(const struct img *src, struct img *dst, const double m[6], int w, int h,
		    int wrap, struct sw_err *err);
/* As cvw_warp_affine with a chosen interpolation: CVW_LINEAR (bilinear), CVW_CUBIC (bicubic,
 * keeps more fine detail than bilinear when resampling at fractional offsets) or CVW_LANCZOS
 * (8x8 Lanczos). Cubic and Lanczos overshoot at edges: clamp afterwards where that matters. */
enum cvw_interp { CVW_LINEAR, CVW_CUBIC, CVW_LANCZOS };
int cvw_warp_affine_interp(const struct img *src, struct img *dst, const double m[6], int w, int h,
			   int wrap, enum cvw_interp interp, struct sw_err *err);
/* 2-D DFT of a 1-channel F32 image into a 2-channel (re, im) F32 image; inverse when
 * inverse is 1 (input 2-channel, output real part scaled by 1/(w*h)). libswatch's own
 * transforms use src/math/fft.h; this one is the tests' independent reference. */
int cvw_dft(const struct img *src, struct img *dst, int inverse, struct sw_err *err);
/* Normalised cross-correlation of templ over src (both 1-channel F32): result is
 * (W-w+1) x (H-h+1), values in [-1, 1]. */
int cvw_match_template(const struct img *src, const struct img *templ, struct img *dst, struct sw_err *err);
/* Text in OpenCV's Hershey simplex font, height px pixels (cap height, about), line
 * thickness 1 or more. cvw_text_size gives the box of text (w, h above the baseline, baseline
 * below it); cvw_put_text draws it into an F32 image of 3 channels in colour rgb with its
 * baseline's left end at (x, y), anti-aliased and clipped to the image. */
int cvw_text_size(const char *text, double px, int thickness, int *w, int *h, int *baseline,
		  struct sw_err *err);
int cvw_put_text(struct img *im, const char *text, int x, int y, double px, int thickness,
		 const float rgb[3], struct sw_err *err);

#ifdef __cplusplus
}
#endif

#endif
