/* par.h: the solver stages' threads: a block loop over every core (or a given count) with
 * dynamic scheduling, for work split into row or column blocks. Threads are started per call
 * and joined before it returns; nothing outlives a call. */
#ifndef SW_PAR_H
#define SW_PAR_H

#include <stddef.h>

#include "base/err.h"
#include "img/img.h"

/* Run-time choice of vector code on x86-64 (one binary for every x86-64): the function is
 * built for AVX2 and for the baseline, and the loader picks one. Elsewhere: nothing. Only on
 * static functions: clang before 16 names the dispatcher NAME.ifunc, leaving no symbol NAME, so
 * a call from another file does not link (make fuzz, which builds with clang, would fail); a
 * function other files call is a plain one that calls a static clone. */
#if defined(__x86_64__) && (defined(__clang__) ? __clang_major__ >= 14 : __GNUC__ >= 6)
#define PAR_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define PAR_CLONES
#endif

/* GCC's -O2 (the default build) vectorises only loops its "very cheap" cost model takes,
 * which leaves out most loops over a row of runtime length; on a function whose loops must
 * be vectorised in every build, this asks for the cost model -O3 uses. Clang vectorises at
 * -O2 already. */
#if defined(__GNUC__) && !defined(__clang__)
#define PAR_VECTORISE __attribute__((optimize("tree-loop-vectorize", "vect-cost-model=dynamic")))
#else
#define PAR_VECTORISE
#endif

/* The thread count par_for uses for threads (0: every online core), at least 1, at most 64. */
int par_threads(int threads);

/* Calls fn(ctx, block, worker) for every block in [0, blocks), over par_threads(threads)
 * threads (never more than blocks); worker in [0, that count) names the calling thread, for
 * per-thread scratch. Blocks are handed out in order as threads come free. When a thread
 * cannot be started the others (and the caller) do its share. */
void par_for(int threads, int blocks, void *ctx, void (*fn)(void *ctx, int block, int worker));

/* par_for for blocks that can fail: fn returns 0, or -1 with its err set. After the first
 * failure no block starts (those running finish); the call returns -1 with err (may be
 * NULL) holding that block's error, else 0 once every block ran. */
int par_for_err(int threads, int blocks, void *ctx,
		int (*fn)(void *ctx, int block, int worker, struct sw_err *err), struct sw_err *err);

/* A buffer for an image-sized temporary of n bytes, not zeroed: from 4 MiB up, 2 MiB aligned
 * with huge pages advised, so that filling it costs few page faults. NULL when memory is
 * short or n is 0. Release with free(). */
void *par_alloc_big(size_t n);
/* Writes a byte of every page of [p, p + n) over par_threads(threads) threads, so that the
 * kernel maps and zeroes them there, not in whichever loop touches them first. First touch
 * is what a fresh buffer costs: on a 2-core VM 2.7 s a GiB from one thread, 1.6 s from two. */
void par_prefault(void *p, size_t n, int threads);
/* An F32 image of w x h x c from par_alloc_big (not zeroed; img_free releases it). Returns 0,
 * or -1 with err (dimensions, out of memory). */
int par_img_alloc(struct img *im, int w, int h, int c, struct sw_err *err);

#endif
