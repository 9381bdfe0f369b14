/* flatten.h: low-frequency removal (the paper's step): each normal is rotated by the rotation
 * that takes its Gaussian-blurred neighbourhood normal to (0,0,1); the albedo is divided by
 * its blurred self and multiplied by its mean. Weighted (normalised convolution) so pixels
 * outside the swatch or without a solve do not leak in. */
#ifndef SW_FLATTEN_H
#define SW_FLATTEN_H

#include "base/err.h"
#include "img/img.h"

/* The weave's dominant period in pixels from the spectrum of a map's central crop (normal x
 * and y, or albedo luminance), 0 when none stands out. */
double flatten_weave_period(const struct img *map, const float *weight);
/* Default sigma: several weave repeats and a fraction of the image (see flatten.c). */
double flatten_auto_sigma(int w, int h, double period);

/* The weight flattening uses: 1 where the solve found a normal (confidence > 0) inside the
 * mask (> 0.5; NULL: everywhere), else 0: np values in a new array (huge pages advised; the
 * caller frees it), filled over `threads` threads. NULL when memory is short. */
float *flatten_weight(const float *confidence, const float *mask, size_t np, int threads);

/* In place. weight: per pixel (NULL: all 1); pixels of weight 0 are left as they are. Both
 * maps at once (either may be NULL) over `threads` threads (0: every core): the blur is
 * evaluated on a grid reduced by about sigma / 4 (flatten.c), so the memory it needs beyond
 * the maps is that grid's (and up to 1 MiB of sums a thread), except for sigma under 8 px,
 * where it is 32 bytes a pixel. Returns 0, or -1 with err. */
int flatten_maps(struct img *normal, struct img *albedo, const float *weight, double sigma, int threads,
		 struct sw_err *err);
/* One map, over every core. */
int flatten_normals(struct img *normal, const float *weight, double sigma, struct sw_err *err);
int flatten_albedo(struct img *albedo, const float *weight, double sigma, struct sw_err *err);

#endif
