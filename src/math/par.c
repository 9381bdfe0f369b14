/* par.c: par_for (par.h): the calling thread and up to 63 more take blocks off one atomic
 * counter; par_alloc_big. */
#include "math/par.h"

#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#define PAR_MAX 64

struct par_job {
	int blocks, next;
	void *ctx;
	void (*fn)(void *ctx, int block, int worker);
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
		int b = __atomic_fetch_add(&j->next, 1, __ATOMIC_RELAXED);
		if (b >= j->blocks)
			break;
		j->fn(j->ctx, b, w->id);
	}
	return NULL;
}

int par_threads(int threads)
{
	long n = threads > 0 ? threads : sysconf(_SC_NPROCESSORS_ONLN);
	return n < 1 ? 1 : n > PAR_MAX ? PAR_MAX : (int)n;
}

void par_for(int threads, int blocks, void *ctx, void (*fn)(void *ctx, int block, int worker))
{
	if (blocks <= 0)
		return;
	int nt = par_threads(threads);
	nt = nt > blocks ? blocks : nt;
	struct par_job j = { blocks, 0, ctx, fn };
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
