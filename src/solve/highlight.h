/* highlight.h: highlights out of the photometric solve. After ps_solve_into, each pixel's
 * samples are tested one light at a time against the Lambertian fit of the others: a sample
 * brighter than that fit predicts, by more than HL_EXCESS of the prediction above what that
 * light's excess is around the pixel (highlight.c: the light model's own error is smooth),
 * where the rest fit well, and from a light whose mirror direction is among the nearest to
 * the fitted normal (where a specular lobe is brightest), is a glint and is dropped. When no
 * one light stands out, two are tested together (two glints hide each other). The pixel is
 * solved again without them (at most two a pixel, never below four lights: the rest's fit
 * must leave a residual to judge by; pixels with fewer than five are left alone), its confidence
 * computed again over the fewer lights, as the kernels do.
 *
 * The kernels call a sample shadowed below solve.shadow times the pixel's brightest; where
 * the brightest is a glint, that throws out lit samples too (a satin's glint is ten times
 * its diffuse), and the pixel is left with three or four lights, or a nearly coplanar three
 * (an albedo of 100 on satin-silk). Here the shadow test is taken against the pixel's
 * hl_shadow_rank-th brightest sample instead (past the glints it may drop), and a pixel
 * that loses a glint is solved again over the lights that test leaves (minus the glints).
 * Pixels with nothing rejected keep the kernel's output unchanged. */
#ifndef SW_HIGHLIGHT_H
#define SW_HIGHLIGHT_H

#include <stdint.h>

#include "base/err.h"
#include "img/img.h"
#include "solve/frames.h"
#include "solve/photometric.h"

struct hl_opts {
	double excess;   /* reject when brighter than the others' fit by this fraction of the
			  * prediction, plus noise (0: HL_EXCESS) */
	double noise;    /* the noise floor, a fraction of full scale (0: HL_NOISE) */
	double fit;      /* ... and when the others' fit leaves at most this relative RMS, a
			  * fraction of the excess (0: HL_FIT) */
	double shadow;   /* the solve's shadow rejection (as ps_opts.shadow) */
	int max_drop;    /* samples a pixel may lose, 1 or 2 (0: 2) */
	int rank;        /* a glint's light must be among the rank + 1 lights whose mirror
			  * directions (half vectors) are nearest the others' fitted normal, a
			  * pair's among rank + 2 (0: HL_RANK) */
	int threads;     /* 0: every core */
	int exhaustive;  /* 1: every pixel through every test, none passed over by the bounds
			  * that show no glint can pass (highlight.c; for tests: the results
			  * are the same either way) */
};
#define HL_EXCESS 0.3
#define HL_NOISE 0.004
#define HL_FIT 0.3
#define HL_RANK 2

struct hl_stats {
	long pixels;          /* inside the mask with five or more usable lights */
	long rejected;        /* pixels that lost a sample */
	long unshadowed;      /* of those, pixels whose shadow test the glint had fooled
			       * (solved again over lights the kernel had called shadowed) */
	long samples;         /* samples rejected */
	long per_light[SCAN_MAX_LIGHTS];
};

/* Pixel i's luminance samples into y (saturated ones 0) and the lights the solve uses there
 * as a bit mask: not saturated, above zero and above shadow x the brightest (a saturated
 * sample counting as full scale), as the kernels choose them. */
uint64_t hl_usable(const struct ps_frames *f, size_t i, double shadow, double *y);

/* As hl_usable, but shadowed below shadow x the pixel's hl_shadow_rank(n, max_drop)-th
 * brightest sample, not its brightest (a glint); *kernel (may be NULL) receives
 * hl_usable's set. */
uint64_t hl_usable_robust(const struct ps_frames *f, size_t i, double shadow, int max_drop, double *y,
			  uint64_t *kernel);
/* Which brightest sample the shadow test is taken against: 1 + the glints a pixel of n
 * lights may lose (max_drop, never below four lights left): 3 for six lights. */
int hl_shadow_rank(int n, int max_drop);

/* The side of the blocks whose median excess is a light's baseline (px; lobe_fit.h's
 * blocks too): a twelfth of the frame's shorter side, 16 to 128. */
int hl_block_size(int w, int h);

/* P = (A_U^T A_U)^-1 A_U^T for the lights in use (rows a[k] = E_k L_k; zeros outside use),
 * so that x = P y; 0 when they do not determine a normal. */
int hl_pinv(const double (*a)[3], int n, uint64_t use, double P[3][SCAN_MAX_LIGHTS]);

/* Rejects highlights in f's pixels inside mask (NULL: all) and rewrites normal, albedo and
 * conf (ps_solve_into's outputs) where it did; drop (may be NULL: w*h bytes) receives each
 * pixel's rejected lights as a bit mask (lights >= 8 not recorded). Returns 0, or -1 with
 * err (sizes that do not match). */
int hl_reject(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
	      const struct hl_opts *o, struct img *normal, struct img *albedo, struct img *conf,
	      uint8_t *drop, struct hl_stats *st, struct sw_err *err);

#endif
