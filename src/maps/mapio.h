/* mapio.h: fast writers for full-frame maps (a 24 MP map is 50 to 300 MB), each encoded and
 * written by several threads in row bands: compressed 8- or 16-bit PNG (what export_maps
 * writes; EXR through OpenEXR is exrio.h), and the uncompressed writers that came before it,
 * 16-bit PNG with stored deflate blocks and 32-bit float EXR without compression (kept as the
 * benchmark's reference and for test fixtures). */
#ifndef SW_MAPIO_H
#define SW_MAPIO_H

#include <stdint.h>

#include "base/err.h"
#include "img/img.h"

/* How F32 samples become PNG codes: v as it is, linear -> sRGB, (v + 1) / 2, or
 * (v - lo) * scale; all then clamped to [0, 1] and rounded to 16 bits. */
enum mapio_enc { MAPIO_PLAIN, MAPIO_SRGB, MAPIO_SIGNED, MAPIO_RANGE };

/* MAPIO_RANGE's lo and scale for im (F32): its lowest sample and 1 / (highest - lowest), 0 when
 * flat (NaN passed over unless the first sample is one), found on threads threads (0: every
 * core). */
void mapio_range(const struct img *im, int threads, float *lo, float *scale);

/* Writes im (F32, 1 to 4 channels; MAPIO_SRGB leaves a fourth channel linear) to path as a
 * 16-bit PNG, atomically (temporary file + rename; no fsync: material.json, written last, is
 * the record that the folder is complete). threads 0: every core. Returns 0, or -1 with err
 * naming path. */
int mapio_write_png16(const char *path, const struct img *im, enum mapio_enc enc, float lo,
		      float scale, int threads, struct sw_err *err);

/* Writes im (F32, 1: Y, 3: RGB, 4: RGBA) to path as a scan-line EXR of 32-bit floats without
 * compression, atomically as above. Returns 0, or -1 with err naming path. */
int mapio_write_exr(const char *path, const struct img *im, int threads, struct sw_err *err);

/* The compressed PNG writer's choices (mapio_png_default: 16 bits, our deflate coder, the Up
 * filter, every core). MAPIO_CODER_OURS is img/deflate.h: literals and runs only, one Huffman
 * code a band, several times zlib level 1's speed on 16-bit maps; MAPIO_CODER_ZLIB takes
 * level and strategy (the benchmark's reference, what export wrote before). */
enum mapio_filter { MAPIO_FILTER_NONE, MAPIO_FILTER_SUB, MAPIO_FILTER_UP, MAPIO_FILTER_PAETH };
enum mapio_coder { MAPIO_CODER_OURS, MAPIO_CODER_ZLIB };
struct mapio_png {
	int bits;                /* 8 or 16 */
	int sig;                 /* 16-bit: significant bits kept, 8 to 16 (an sBIT chunk; the low bits
	                          * a constant half their range, 0 and 1 exact); 0: all */
	enum mapio_enc enc;
	float lo, scale;         /* MAPIO_RANGE */
	enum mapio_coder coder;
	int level;               /* MAPIO_CODER_ZLIB: zlib level 0 to 9 */
	int strategy;            /* MAPIO_CODER_ZLIB: Z_DEFAULT_STRATEGY, Z_RLE, Z_HUFFMAN_ONLY, ... */
	enum mapio_filter filter;
	int threads;             /* 0: every core */
};
void mapio_png_default(struct mapio_png *o);

/* What o compresses with, for material.json's "compression" (e.g. "deflate-huffman (literals
 * and runs, Up filter)"), in buf[0..size); returns buf. */
const char *mapio_png_compression(const struct mapio_png *o, char *buf, size_t size);

/* Row y of im (F32, 1 to 4 channels) as the codes mapio_write_png with o writes it, before the
 * filter: im->w * im->c samples of o->bits bits into q, o->sig of them significant and the
 * low bits filled as in the file; a reader that ignores sBIT gets q[i] / (2^bits - 1). For
 * the results page, which shows the maps as their files hold them. */
void mapio_png_row(const struct img *im, const struct mapio_png *o, int y, uint16_t *q);

/* Writes im (F32, 1 to 4 channels; MAPIO_SRGB leaves a fourth channel linear) to path as an
 * 8- or 16-bit PNG compressed as o says, atomically as above: each row band its own deflate
 * stream (ended at a byte boundary, not final, so they join into one), compressed in parallel
 * and written in order. The file is the same at any thread count.
 * Returns 0, or -1 with err naming path. */
int mapio_write_png(const char *path, const struct img *im, const struct mapio_png *o,
		    struct sw_err *err);

#endif
