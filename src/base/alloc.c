/* alloc.c: checked allocation wrappers. */
#include "base/alloc.h"

#include <stdio.h>
#include <string.h>

static void oom(size_t n)
{
	fprintf(stderr, "swatch: out of memory allocating %zu bytes\n", n);
	abort();
}

int sw_mul_overflows(size_t a, size_t b, size_t c)
{
	size_t r;
	if (__builtin_mul_overflow(a, b, &r))
		return 1;
	return __builtin_mul_overflow(r, c, &r);
}

void *sw_xmalloc(size_t n)
{
	void *p = malloc(n ? n : 1);
	if (!p)
		oom(n);
	return p;
}

void *sw_xcalloc(size_t n, size_t size)
{
	if (sw_mul_overflows(n, size, 1))
		oom(SIZE_MAX);
	void *p = calloc(n ? n : 1, size ? size : 1);
	if (!p)
		oom(n * size);
	return p;
}

void *sw_xrealloc_array(void *p, size_t n, size_t size)
{
	if (sw_mul_overflows(n, size, 1))
		oom(SIZE_MAX);
	void *q = realloc(p, (n && size) ? n * size : 1);
	if (!q)
		oom(n * size);
	return q;
}

char *sw_xstrdup(const char *s)
{
	size_t n = strlen(s) + 1;
	char *p = sw_xmalloc(n);
	memcpy(p, s, n);
	return p;
}

void *sw_try_malloc_array(size_t n, size_t size)
{
	if (sw_mul_overflows(n, size, 1))
		return NULL;
	return malloc((n && size) ? n * size : 1);
}

void *sw_try_calloc(size_t n, size_t size)
{
	if (sw_mul_overflows(n, size, 1))
		return NULL;
	return calloc(n ? n : 1, size ? size : 1);
}
