/* dngwrite.h: tiny DNG files for tests and fuzz seeds: one uncompressed Bayer CFA image in
 * IFD 0 (TIFF/EP with the DNG tags LibRaw needs: DNGVersion, CFA pattern, black and white
 * levels, ColorMatrix1, AsShotNeutral), 8, 12 or 16 bits a sample, either byte order. The
 * colour matrix makes the camera's RGB linear sRGB, so a grey scene develops grey. */
#ifndef SW_TEST_DNGWRITE_H
#define SW_TEST_DNGWRITE_H

#include <stddef.h>

#include "base/err.h"

struct dng_opts {
	int w, h;              /* sensor size (default 64 x 48; even) */
	int bits;              /* 8, 12 or 16 (default) */
	int big_endian;        /* "MM" instead of "II" */
	char cfa[5];           /* the 2x2 pattern, row by row: "RGGB" (default), "BGGR", ... */
	unsigned black;        /* BlackLevel (default 0), in stored units */
	unsigned white;        /* WhiteLevel (default 2^bits - 1) */
	double level;          /* >= 0: a flat grey scene, every site at black + level *
	                        * (white - black); < 0 (default): a textured test pattern */
	double focal_mm;       /* FocalLength (default 50) */
	/* when not NULL: the scene, channel c (0 R, 1 G, 2 B) at (x, y) in [0, 1], instead of
	 * level's (the benchmark's lit weave) */
	double (*scene)(void *ctx, int x, int y, int c);
	void *scene_ctx;
};

void dng_opts_default(struct dng_opts *o);
/* The file's bytes in a new buffer (*out, to free). Returns 0, or -1 with err. */
int dng_encode(const struct dng_opts *o, unsigned char **out, size_t *len, struct sw_err *err);
/* Writes the file at path. Returns 0, or -1 with err. */
int dng_write(const char *path, const struct dng_opts *o, struct sw_err *err);

#endif
