/* height.h: the height field behind a normal map, by Frankot-Chellappa integration in the
 * Fourier domain (periodic: exact for a tile, a narrow border effect on a full frame). */
#ifndef SW_HEIGHT_H
#define SW_HEIGHT_H

#include "base/err.h"
#include "img/img.h"

/* Integrates unit normals (F32, 3 channels, camera frame, +Y up) into heights in pixels (the
 * units of the pixel pitch), mean zero, into a new 1-channel F32 image. Slopes are clamped
 * at 10 (normals within 6 degrees of the surface plane). Returns 0, or -1 with err. */
int height_from_normals(const struct img *normal, struct img *height, struct sw_err *err);
/* The same over `threads` threads (0: every core); it needs 8 bytes a pixel besides the
 * result while it runs. */
int height_from_normals_threads(const struct img *normal, int threads, struct img *height, struct sw_err *err);

/* Smallest and largest height (for the 16-bit PNG's scale), over every core; the same over
 * `threads` threads (0: every core). */
void height_range(const struct img *height, double *lo, double *hi);
void height_range_threads(const struct img *height, int threads, double *lo, double *hi);

#endif
