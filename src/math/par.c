/* par.c: par_for and par_for_err (par.h): the calling thread and up to 63 more take blocks
 * off one atomic counter, and stop taking them after a block fails; par_alloc_big. */
#include "math/par.h"

#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#define PAR_MAX 64

struct par_job {
	int blocks, next, failed;
	void *ctx;
	int (*fn)(void *ctx, int block, int worker, struct sw_err *err);
	pthread_mutex_t lock; /* guards err */
	struct sw_err err;    /* the first failure's */
};

struct par_worker {
	struct par_job *job;
	int id;
};

static void *par_run(void *arg)
{
	struct par_worker *w = arg;
	struct par_job *j = w->job;
	for (;;) {
		if (__atomic_load_n(&j->failed, __ATOMIC_RELAXED))
			break;
		int b = __atomic_fetch_add(&j->next, 1, __ATOMIC_RELAXED);
		if (b >= j->blocks)
			break;
		struct sw_err e = { { 0 }, 0 };
		if (j->fn(j->ctx, b, w->id, &e)) {
			pthread_mutex_lock(&j->lock);
			if (!j->failed)
				j->err = e;
			__atomic_store_n(&j->failed, 1, __ATOMIC_RELAXED);
			pthread_mutex_unlock(&j->lock);
			break;
		}
	}
	return NULL;
}

int par_threads(int threads)
{
	long n = threads > 0 ? threads : sysconf(_SC_NPROCESSORS_ONLN);
	return n < 1 ? 1 : n > PAR_MAX ? PAR_MAX : (int)n;
}

int par_for_err(int threads, int blocks, void *ctx,
		int (*fn)(void *ctx, int block, int worker, struct sw_err *err), struct sw_err *err)
{
	if (blocks <= 0)
		return 0;
	int nt = par_threads(threads);
	nt = nt > blocks ? blocks : nt;
	struct par_job j = { .blocks = blocks, .ctx = ctx, .fn = fn };
	pthread_mutex_init(&j.lock, NULL);
	struct par_worker w[PAR_MAX];
	pthread_t th[PAR_MAX];
	int started = 0;
	for (int t = 1; t < nt; t++) {
		w[t] = (struct par_worker){ &j, t };
		if (pthread_create(&th[t], NULL, par_run, &w[t]) != 0)
			break;
		started = t;
	}
	w[0] = (struct par_worker){ &j, 0 };
	par_run(&w[0]);
	for (int t = 1; t <= started; t++)
		pthread_join(th[t], NULL);
	pthread_mutex_destroy(&j.lock);
	if (j.failed) {
		if (err)
			*err = j.err;
		return -1;
	}
	return 0;
}

/* par_for's blocks cannot fail: its function rides on par_for_err's. */
struct par_void {
	void *ctx;
	void (*fn)(void *ctx, int block, int worker);
};

static int par_void_block(void *ctx, int block, int worker, struct sw_err *err)
{
	(void)err;
	struct par_void *v = ctx;
	v->fn(v->ctx, block, worker);
	return 0;
}

void par_for(int threads, int blocks, void *ctx, void (*fn)(void *ctx, int block, int worker))
{
	struct par_void v = { ctx, fn };
	par_for_err(threads, blocks, &v, par_void_block, NULL);
}

void *par_alloc_big(size_t n)
{
	const size_t huge = (size_t)2 << 20;
	void *p = NULL;
	if (n > 0 && n < 2 * huge)
		return malloc(n);
	if (n == 0 || n > SIZE_MAX - huge || posix_memalign(&p, huge, (n + huge - 1) / huge * huge))
		return NULL;
#ifdef MADV_HUGEPAGE
	madvise(p, (n + huge - 1) / huge * huge, MADV_HUGEPAGE);
#endif
	return p;
}

#define PREFAULT_BLOCK ((size_t)32 << 20)

struct prefault_job {
	volatile char *p;
	size_t n;
};

static void prefault_block(void *ctx, int block, int worker)
{
	(void)worker;
	const struct prefault_job *j = ctx;
	size_t a = (size_t)block * PREFAULT_BLOCK, b = a + PREFAULT_BLOCK < j->n ? a + PREFAULT_BLOCK : j->n;
	for (size_t i = a; i < b; i += 4096)
		j->p[i] = 0;
}

void par_prefault(void *p, size_t n, int threads)
{
	if (!p || !n)
		return;
	struct prefault_job j = { p, n };
	size_t blocks = (n + PREFAULT_BLOCK - 1) / PREFAULT_BLOCK;
	par_for(threads, blocks > INT32_MAX ? INT32_MAX : (int)blocks, &j, prefault_block);
}

int par_img_alloc(struct img *im, int w, int h, int c, struct sw_err *err)
{
	memset(im, 0, sizeof *im);
	if (w <= 0 || h <= 0 || c < 1 || c > 4 || (size_t)w * (size_t)h > IMG_MAX_PIXELS)
		return sw_err_set(err, "bad image dimensions %dx%dx%d", w, h, c);
	im->data = par_alloc_big((size_t)w * (size_t)h * (size_t)c * sizeof(float));
	if (!im->data)
		return sw_err_set(err, "out of memory for a %dx%d image", w, h);
	im->w = w;
	im->h = h;
	im->c = c;
	im->type = IMG_F32;
	return 0;
}
