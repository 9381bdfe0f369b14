/* mapio.h: fast writers for full-frame maps (a 24 MP map is 50 to 300 MB): 16-bit PNG with
 * stored deflate blocks (zlib level 0) and uncompressed float EXR, each encoded and written
 * by several threads in row bands at precomputed file offsets. Used by export_maps. */
#ifndef SW_MAPIO_H
#define SW_MAPIO_H

#include "base/err.h"
#include "img/img.h"

/* How F32 samples become PNG codes: v as it is, linear -> sRGB, (v + 1) / 2, or
 * (v - lo) * scale; all then clamped to [0, 1] and rounded to 16 bits. */
enum mapio_enc { MAPIO_PLAIN, MAPIO_SRGB, MAPIO_SIGNED, MAPIO_RANGE };

/* Writes im (F32, 1 to 4 channels; MAPIO_SRGB leaves a fourth channel linear) to path as a
 * 16-bit PNG, atomically (temporary file + rename; no fsync: material.json, written last, is
 * the record that the folder is complete). threads 0: every core. Returns 0, or -1 with err
 * naming path. */
int mapio_write_png16(const char *path, const struct img *im, enum mapio_enc enc, float lo,
		      float scale, int threads, struct sw_err *err);

/* Writes im (F32, 1: Y, 3: RGB, 4: RGBA) to path as a scan-line EXR of 32-bit floats without
 * compression, atomically as above. Returns 0, or -1 with err naming path. */
int mapio_write_exr(const char *path, const struct img *im, int threads, struct sw_err *err);

#endif
