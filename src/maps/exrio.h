/* exrio.h: scan-line EXR maps through OpenEXR's C library (OpenEXRCore): half or 32-bit float
 * channels, ZIP or PIZ compression, the chunks encoded and compressed by several threads and
 * written in order. And the reader the tests and tools use to check them. */
#ifndef SW_EXRIO_H
#define SW_EXRIO_H

#include "base/err.h"
#include "img/img.h"

enum exrio_comp { EXRIO_NONE, EXRIO_ZIP, EXRIO_PIZ };

struct exrio_opts {
	int half;               /* 1: 16-bit half floats; 0: 32-bit floats */
	enum exrio_comp comp;
	int zip_level;          /* ZIP: zlib level 1 to 9 (-1: the library's default) */
	int threads;            /* 0: every core */
};

/* Half floats, ZIP at level 1, every core. */
void exrio_opts_default(struct exrio_opts *o);

/* The name of c as material.json and the config spell it: "none", "zip", "piz". */
const char *exrio_comp_name(enum exrio_comp c);

/* Writes im (F32, 1: Y, 3: RGB, 4: RGBA) to path, atomically (the library's temporary file,
 * renamed into place). Returns 0, or -1 with err naming path and OpenEXR's message. */
int exrio_write(const char *path, const struct img *im, const struct exrio_opts *o,
		struct sw_err *err);

/* Reads a single-part scan-line EXR of Y, RGB or RGBA (half, float) into out (F32, 1, 3 or 4
 * channels, RGB order). Returns 0, or -1 with err naming path. */
int exrio_read(const char *path, struct img *out, struct sw_err *err);

#endif
