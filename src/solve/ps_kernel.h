/* ps_kernel.h: what the photometric solve (photometric.c) shares with its kernels, the
 * portable one there, the AVX2 one (ps_kernel_avx2.c) and the AVX-512 one (ps_kernel_avx512.c): the subset pseudo-inverses, a
 * task's inputs and outputs, and the per-thread statistics. Internal to the solver. */
#ifndef SW_PS_KERNEL_H
#define SW_PS_KERNEL_H

#include <stddef.h>
#include <stdint.h>

#include "solve/frames.h"

#define PS_HIST_BINS 2000  /* relative residual histogram over [0, 1), and one bin for >= 1 */
#define PS_HIST_ROWS (PS_HIST_BINS + 2) /* ... and a last row for unsolved pixels, not read */
/* The histogram (median, 90th percentile) counts every fourth pixel, i % 4 == 0, the same
 * in every kernel; it cost a sixth of the kernel's time counting all. */
#define PS_HIST_STEP 4

/* The lights' pseudo-inverses: every subset tabulated up to PS_TABLE_MAX_LIGHTS lights,
 * cached per thread beyond. */
struct ps_pinv {
	int n;
	float a[SCAN_MAX_LIGHTS][3];  /* E_k L_k */
	int table;                    /* 1: tab holds every subset */
	float *tab;                   /* [1 << n][3][n] */
	unsigned char *ok;            /* [1 << n]: subset determines a normal */
};

#define PS_CACHE_SLOTS 4096
struct ps_pcache {
	uint64_t key[PS_CACHE_SLOTS];
	unsigned char ok[PS_CACHE_SLOTS];
	float *mat;      /* [PS_CACHE_SLOTS][3][n] */
	float *scratch;  /* [3][n], for a subset that finds no free slot */
};

/* The cache's answer for subset m (photometric.c). */
const float *ps_pinv_cached(const struct ps_pinv *p, struct ps_pcache *c, uint64_t m);

/* P for subset m (bit k: light k), as [3][n] with zeros outside m; NULL when m does not
 * determine a normal. */
static inline const float *ps_pinv_for(const struct ps_pinv *p, struct ps_pcache *c, uint64_t m)
{
	if (p->table)
		return p->ok[m] ? p->tab + m * 3 * (size_t)p->n : NULL;
	return ps_pinv_cached(p, c, m);
}

/* One solve: what every task reads and where it writes. */
struct ps_task {
	const struct ps_frames *f;
	const struct ps_pinv *p;
	const float *mask;        /* NULL: every pixel */
	float shadow;
	float *normal, *albedo, *conf;  /* w*h*3, w*h*3, w*h */
};

/* What the vector kernels take per task from it. */
struct ps_kconst {
	size_t off[SCAN_MAX_LIGHTS];  /* light k's codes within a block, in samples */
	size_t dark_off;              /* the dark frame's (when dark) */
	int dark;
	float full, sat_y, unit, cnorm; /* full scale in codes, 4x it, one code's value, 1/(n-2) */
};

static inline void ps_kconst_init(struct ps_kconst *K, const struct ps_frames *f)
{
	for (int k = 0; k < f->n; k++)
		K->off[k] = (size_t)f->slot[k] * 3 * PS_LANES;
	K->dark = f->dark;
	K->dark_off = f->dark ? (size_t)f->dark_slot * 3 * PS_LANES : 0;
	K->full = 1.0f / f->unit;
	K->sat_y = 4.0f * K->full;
	K->unit = f->unit;
	K->cnorm = f->n > 2 ? 1.0f / (float)(f->n - 2) : 1.0f;
}

/* A thread's statistics over its blocks. */
struct ps_tally {
	long pix, fb;      /* pixels inside the mask; of them, not solved */
	double used, rsum; /* over solved pixels: lights used, relative residual */
	uint32_t *hist;    /* [PS_HIST_ROWS][PS_LANES]: a histogram per lane, interleaved */
};

/* Blocks [b0, b1) of t: the kernels. ps_blocks_avx2 needs ps_have_avx2(), ps_blocks_avx512
 * ps_have_avx512() (AVX-512 F, BW and VL, which imply AVX2). */
void ps_blocks_portable(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1,
			struct ps_tally *st);
int ps_have_avx2(void);
void ps_blocks_avx2(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1,
		    struct ps_tally *st);
int ps_have_avx512(void);
void ps_blocks_avx512(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1,
		      struct ps_tally *st);

#endif
