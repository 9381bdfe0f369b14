/* jpegdec.h: JPEG straight through libjpeg-turbo (jpeglib.h), for the JPEGs a camera delivers:
 * baseline or progressive, 8-bit, gray or YCbCr/RGB. It gives what OpenCV's imdecode
 * (IMREAD_UNCHANGED) gives for the same file, sample for sample (both are Debian's
 * libjpeg-turbo with its default IDCT): gray as 1 channel, colour as 3, no EXIF rotation.
 * CMYK/YCCK files it declines and the caller decodes them through OpenCV (cv.h). A file that
 * ends short, or whose entropy-coded data libjpeg finds corrupt (what libjpeg only warns
 * about), is an error naming it: a frame with made-up rows is no frame. */
#ifndef SW_JPEGDEC_H
#define SW_JPEGDEC_H

#include <stddef.h>

#include "base/err.h"
#include "img/img.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Not a JPEG (no SOI marker), or a kind left to OpenCV (CMYK, YCCK). */
#define JPEGDEC_DECLINED 1

/* Decodes a JPEG's bytes into out, IMG_U8, 1 or 3 channels, B, G, R when bgr is 1, else R, G,
 * B. out's buffer is reused when it holds the image (its samples are then overwritten, even on
 * failure), else replaced; out's shape changes only on success. Returns 0; -1 with err naming
 * `name` (corrupt, truncated, too large, out of memory); or JPEGDEC_DECLINED with the reason
 * in err and out untouched. */
int jpegdec_decode_into(const void *buf, size_t len, const char *name, struct img *out, int bgr,
			struct sw_err *err);

/* The same, but the image goes to sink a band of rows at a time (the rows from y0 down,
 * band->h of them, of an image h rows high; valid during the call, top to bottom, from the
 * calling thread) instead of into one buffer. A sink returns 0 to go on, or -1 with err set,
 * which fails the decode. What a sink made of the rows is good only when this returns 0. */
typedef int (*jpegdec_sink)(void *ctx, const struct img *band, int y0, int h, struct sw_err *err);
int jpegdec_decode_rows(const void *buf, size_t len, const char *name, int bgr, jpegdec_sink sink, void *ctx,
			struct sw_err *err);
struct sw_flow;
/* jpegdec_decode_rows of a file still arriving (flow.h): libjpeg's source waits for the
 * bytes as it comes to them, so the decode runs while the file downloads and ends soon after
 * its last byte; once the image has begun, the bytes it has read are given back
 * (sw_flow_claim, sw_flow_done). It declines only before that. A file that ends short, or a
 * download that fails, is a truncated JPEG. */
int jpegdec_decode_arriving(struct sw_flow *flow, const char *name, int bgr, jpegdec_sink sink, void *ctx,
			    struct sw_err *err);

#ifdef __cplusplus
}
#endif

#endif
