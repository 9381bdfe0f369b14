/* photometric.h: per-pixel photometric stereo: least squares for x = E rho N over every light
 * a pixel can use (shadowed and saturated samples rejected, thresholds relative to the
 * pixel's own values), normals from luminance, per-channel albedo against the shading, and a
 * confidence map. Pseudo-inverses for every light subset are computed once, not per pixel. */
#ifndef SW_PHOTOMETRIC_H
#define SW_PHOTOMETRIC_H

#include <stdint.h>

#include "base/err.h"
#include "img/img.h"
#include "solve/frames.h"

/* Up to this many lights, the pseudo-inverses of all 2^n subsets are tabulated up front;
 * beyond it they are computed per distinct subset on first use (a per-thread cache). */
#define PS_TABLE_MAX_LIGHTS 12

struct ps_lights {
	int n;
	double dir[SCAN_MAX_LIGHTS][3];   /* unit directions toward the lights */
	double intensity[SCAN_MAX_LIGHTS];/* relative E_k (1 when equal) */
};

struct ps_opts {
	double shadow;      /* reject samples below shadow * the pixel's brightest */
	double saturation;  /* (recorded only: frames_load marks saturated samples) */
	int threads;        /* 0: every core */
	int kernel;         /* enum ps_kernel: PS_KERNEL_AUTO, or one to run (tests, benchmarks) */
};

/* The solve's kernels, slowest first: the same arithmetic in portable vector code, AVX2 and
 * AVX-512. AUTO runs the fastest this CPU has; one it lacks falls back to the next slower. */
enum ps_kernel { PS_KERNEL_AUTO, PS_KERNEL_PORTABLE, PS_KERNEL_AVX2, PS_KERNEL_AVX512 };
/* The kernel that runs for `want` on this CPU (never AUTO), and its name. */
int ps_kernel_pick(int want);
const char *ps_kernel_name(int kernel);

struct ps_stats {
	long pixels;            /* solved inside the mask */
	long fallback;          /* fewer than three usable lights: normal (0,0,1), confidence 0 */
	double mean_lights;     /* lights used per solved pixel */
	double resid_mean, resid_median, resid_p90; /* relative RMS residual per pixel (the median
						     * and p90 of every fourth pixel's) */
	double seconds;
	int threads;
	int kernel;             /* enum ps_kernel: the one that ran */
};

/* The pseudo-inverse table for a light set. */
struct ps_pinv;

/* Builds the table (or the lazy cache's parameters) for L. Fails when fewer than three lights
 * are given or when the full set is coplanar (normals undetermined). */
int ps_pinv_new(const struct ps_lights *L, struct ps_pinv **out, struct sw_err *err);
void ps_pinv_free(struct ps_pinv *p);

/* Solves every pixel of f (inside mask when not NULL: > 0.5) into normal (F32 x3, unit),
 * albedo (F32 x3, linear) and confidence (F32 x1, [0, 1]); all are allocated here. Never
 * writes NaN: a pixel that cannot be solved gets (0,0,1), albedo 0 and confidence 0. */
int ps_solve(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
	     const struct ps_opts *o, struct img *normal, struct img *albedo, struct img *conf,
	     struct ps_stats *st, struct sw_err *err);

/* Allocates the three outputs for a w x h solve (huge-page backed); fault_in touches every
 * page now, so that the solve later pays no page faults (swatchd does it while capturing). */
int ps_outputs_alloc(int w, int h, struct img *normal, struct img *albedo, struct img *conf,
		     int fault_in, struct sw_err *err);
/* As ps_solve into outputs from ps_outputs_alloc (of f's size); they are not freed on errors. */
int ps_solve_into(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
		  const struct ps_opts *o, struct img *normal, struct img *albedo, struct img *conf,
		  struct ps_stats *st, struct sw_err *err);

#endif
