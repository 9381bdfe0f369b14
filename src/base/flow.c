/* flow.c: a buffer filled by one thread, read by others as it fills. */
#include "base/flow.h"

#include <stdint.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <unistd.h>

#include "base/alloc.h"

static void flow_base(struct sw_flow *f)
{
	pthread_mutex_init(&f->lock, NULL);
	pthread_cond_init(&f->cond, NULL);
	f->nreaders = 0;
	atomic_init(&f->claimed, 0);
	for (int i = 0; i < SW_FLOW_READERS_MAX; i++)
		atomic_init(&f->mark[i], 0);
	f->released = 0;
}

int sw_flow_init(struct sw_flow *f, size_t size, struct sw_err *err)
{
	f->data = sw_try_malloc_array(size ? size : 1, 1);
	if (!f->data)
		return sw_err_set(err, "out of memory for a download of %zu bytes", size);
	f->cap = size;
	atomic_init(&f->avail, 0);
	atomic_init(&f->state, SW_FLOW_ARRIVING);
	f->owned = 1;
	flow_base(f);
	return 0;
}

void sw_flow_wrap(struct sw_flow *f, const void *data, size_t len)
{
	f->data = (unsigned char *)data;
	f->cap = len;
	atomic_init(&f->avail, len);
	atomic_init(&f->state, SW_FLOW_COMPLETE);
	f->owned = 0;
	flow_base(f);
}

/* Under the lock, so that a reader between its check and its wait cannot miss the signal. */
static void wake(struct sw_flow *f)
{
	pthread_mutex_lock(&f->lock);
	pthread_cond_broadcast(&f->cond);
	pthread_mutex_unlock(&f->lock);
}

void sw_flow_arrived(struct sw_flow *f, size_t avail)
{
	if (avail > f->cap)
		avail = f->cap;
	atomic_store_explicit(&f->avail, avail, memory_order_release);
	wake(f);
}

void sw_flow_end(struct sw_flow *f, int ok)
{
	atomic_store_explicit(&f->state, ok ? SW_FLOW_COMPLETE : SW_FLOW_FAILED, memory_order_release);
	wake(f);
}

size_t sw_flow_wait(struct sw_flow *f, size_t need, enum sw_flow_state *state)
{
	/* state before avail: an ended flow's avail is final */
	int st = atomic_load_explicit(&f->state, memory_order_acquire);
	size_t n = atomic_load_explicit(&f->avail, memory_order_acquire);
	if (n < need && st == SW_FLOW_ARRIVING) {
		pthread_mutex_lock(&f->lock);
		for (;;) {
			st = atomic_load_explicit(&f->state, memory_order_acquire);
			n = atomic_load_explicit(&f->avail, memory_order_acquire);
			if (n >= need || st != SW_FLOW_ARRIVING)
				break;
			pthread_cond_wait(&f->cond, &f->lock);
		}
		pthread_mutex_unlock(&f->lock);
	}
	if (state)
		*state = (enum sw_flow_state)st;
	return n;
}

void sw_flow_readers(struct sw_flow *f, int n)
{
	f->nreaders = n < 0 ? 0 : n > SW_FLOW_READERS_MAX ? SW_FLOW_READERS_MAX : n;
}

int sw_flow_claim(struct sw_flow *f)
{
	int slot = atomic_fetch_add(&f->claimed, 1);
	return slot < f->nreaders ? slot : -1;
}

/* The page size (what madvise gives back whole). */
static size_t page_size(void)
{
	long p = sysconf(_SC_PAGESIZE);
	return p > 0 ? (size_t)p : 4096;
}

void sw_flow_done(struct sw_flow *f, int slot, size_t upto)
{
	if (slot < 0 || slot >= f->nreaders)
		return;
	atomic_store(&f->mark[slot], upto);
	size_t low = SIZE_MAX;
	for (int i = 0; i < f->nreaders; i++) {
		size_t m = atomic_load(&f->mark[i]);
		low = m < low ? m : low;
	}
	low = low < f->cap ? low : f->cap;
	size_t ps = page_size();
	uintptr_t base = (uintptr_t)f->data;
	uintptr_t first = (base + 4096 + ps - 1) / ps * ps; /* the first 4 KiB stay */
	uintptr_t end = (base + low) / ps * ps;             /* whole pages inside [data, data+low) */
	pthread_mutex_lock(&f->lock);
	uintptr_t from = base + f->released > first ? base + f->released : first;
	if (end > from && madvise((void *)from, end - from, MADV_DONTNEED) == 0)
		f->released = end - base;
	pthread_mutex_unlock(&f->lock);
}

int sw_flow_released(struct sw_flow *f)
{
	pthread_mutex_lock(&f->lock);
	int r = f->released > 0;
	pthread_mutex_unlock(&f->lock);
	return r;
}

unsigned char *sw_flow_take(struct sw_flow *f)
{
	f->owned = 0;
	return f->data;
}

void sw_flow_destroy(struct sw_flow *f)
{
	if (f->owned)
		free(f->data);
	f->data = NULL;
	f->owned = 0;
	pthread_cond_destroy(&f->cond);
	pthread_mutex_destroy(&f->lock);
}
