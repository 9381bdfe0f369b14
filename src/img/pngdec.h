/* pngdec.h: swatch's own PNG decoder, for the PNGs a scan is made of: non-interlaced, 8 or
 * 16 bits, gray, RGB, gray+alpha or RGBA, without a palette or tRNS. It gives what OpenCV's
 * imdecode (IMREAD_UNCHANGED) gives for the same file, sample for sample; anything else it
 * declines and the caller decodes through OpenCV (cv.h). Big images inflate on one thread
 * and unfilter on another. */
#ifndef SW_PNGDEC_H
#define SW_PNGDEC_H

#include <stddef.h>

#include "base/err.h"
#include "img/img.h"

#ifdef __cplusplus
extern "C" {
#endif

/* What pngdec_decode_into returns besides 0 and -1: not a PNG, or a kind left to OpenCV
 * (interlaced, palette, fewer than 8 bits, tRNS, a chunk libpng would only warn about). */
#define PNGDEC_DECLINED 1

/* Decodes a PNG's bytes into out, in the layout cvw_decode_into gives: gray is 1 channel,
 * RGB 3, gray+alpha and RGBA 4 (gray+alpha as G, G, G, A), 8 bits as IMG_U8, 16 bits as
 * native-endian IMG_U16. bgr 1 puts the colour channels in OpenCV's order (B, G, R), 0 in
 * R, G, B. out's buffer is reused when it holds the image (its previous samples are then
 * overwritten, even on failure), else replaced; out's shape changes only on success.
 * threads: 1 decodes on the calling thread, 2 inflates on it while a second thread unfilters
 * (through a ring of a few MB of rows), 0 picks 2 for big images. Returns 0; -1 with err
 * naming `name` (corrupt, truncated, too large, out of memory); or PNGDEC_DECLINED with the
 * reason in err and out untouched. */
int pngdec_decode_into(const void *buf, size_t len, const char *name, struct img *out, int bgr,
		       int threads, struct sw_err *err);

/* The same, but the image goes to sink a band of rows at a time instead of into one buffer:
 * sink(ctx, band, y0, h, err) with band the rows from y0 down (band->h of them; width,
 * channels and type as pngdec_decode_into gives) of an image h rows high, valid during the
 * call, from one thread, top to
 * bottom. A sink returns 0 to go on, or -1 with err set, which fails the decode. The file's
 * last checks (CRCs, Adler-32, what follows the image) come after the last band: what a sink
 * made of the rows is good only when this returns 0. Returns as pngdec_decode_into; it can
 * decline after the bands (chunks after the image that libpng would only warn about), and
 * the caller then decodes the file again through OpenCV. */
typedef int (*pngdec_sink)(void *ctx, const struct img *band, int y0, int h, struct sw_err *err);
int pngdec_decode_rows(const void *buf, size_t len, const char *name, int bgr, int threads, pngdec_sink sink,
		       void *ctx, struct sw_err *err);
struct sw_flow;
/* pngdec_decode_rows of a file still arriving (flow.h): the decode waits for each chunk's
 * bytes as it comes to them, so it runs while the file downloads and ends soon after its last
 * byte. A file that ends short, or a download that fails, is a truncated PNG. */
int pngdec_decode_arriving(struct sw_flow *flow, const char *name, int bgr, int threads, pngdec_sink sink,
			   void *ctx, struct sw_err *err);

#ifdef __cplusplus
}
#endif

#endif
