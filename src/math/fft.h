/* fft.h: complex FFTs of any length, FFT_LANES sequences at once (rows or columns of an image,
 * interleaved lane by lane so that every butterfly is one vector operation over the lanes),
 * and the 2-D transform of an image built on them, over threads. Mixed radix: Stockham passes
 * of radix 4, 2, 3, 5 and any other prime up to 61 (self-sorting, no bit reversal); a length
 * with a larger prime factor goes through Bluestein's chirp z-transform. Single precision,
 * twiddles computed in double. */
#ifndef SW_FFT_H
#define SW_FFT_H

#include <stddef.h>

#include "base/err.h"

#define FFT_LANES 8

struct fft_plan;

/* A plan for length n >= 1 (its tables: about 4 n floats; Bluestein lengths more). Returns 0,
 * or -1 with err. */
/* Smallest 2^a 3^b 5^c >= n: the lengths the transforms are fastest at. */
int fft_good_size(int n);
int fft_plan_new(int n, struct fft_plan **out, struct sw_err *err);
void fft_plan_free(struct fft_plan *p);
int fft_plan_len(const struct fft_plan *p);
/* Floats of scratch that one fft_lanes call needs. */
size_t fft_work_floats(const struct fft_plan *p);

/* In place: the forward DFT X_k = sum_j x_j e^{-2 pi i jk/n}, unscaled, of the FFT_LANES
 * sequences held as re[j * FFT_LANES + lane] and im[j * FFT_LANES + lane]. Passing im for re
 * and re for im computes the inverse (e^{+2 pi i jk/n}, unscaled). work: fft_work_floats(p)
 * floats. */
void fft_lanes(const struct fft_plan *p, float *re, float *im, float *work);

/* Between rows of a complex image (re, im interleaved, rows of w numbers) and the lanes of
 * fft_lanes: rows 0 .. rows - 1 (rows <= FFT_LANES) of z into lanes 0 .. rows - 1 of re, im
 * (the other lanes zero), and back. */
void fft_rows_to_lanes(const float *z, int w, int rows, float *re, float *im);
void fft_lanes_to_rows(const float *re, const float *im, int w, int rows, float *z);

/* The 2-D DFT in place of a w x h complex image z (re, im interleaved, rows packed): forward,
 * or inverse (unscaled) when inverse is 1; over `threads` threads (0: every core). Returns 0,
 * or -1 with err (out of memory). */
int fft_2d(float *z, int w, int h, int inverse, int threads, struct sw_err *err);
/* The same when only rows [0, rows) may be nonzero: the others are zero and the row pass
 * leaves them out (a zero-padded image). */
int fft_2d_part(float *z, int w, int h, int rows, int inverse, int threads, struct sw_err *err);

/* Per-thread scratch for transforms along rows of length w and columns of length h: lanes in
 * and out, and the plans' work. Allocated for par_threads(threads) workers. */
struct fft_2d_ctx {
	struct fft_plan *pw, *ph;
	int workers;
	size_t per_worker;  /* floats */
	float *scratch;
};
int fft_2d_ctx_new(struct fft_2d_ctx *c, int w, int h, int threads, struct sw_err *err);
void fft_2d_ctx_free(struct fft_2d_ctx *c);
/* Worker k's lane buffers (re, im: n * FFT_LANES floats each, n = max(w, h)) and plan work. */
void fft_2d_ctx_lanes(const struct fft_2d_ctx *c, int worker, float **re, float **im, float **work);

#endif
