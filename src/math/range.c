/* range.c: the lowest and highest sample of a float array, on every core (range.h). */
#include "math/range.h"

#include <stdlib.h>

#include "base/alloc.h"
#include "math/par.h"
#include "math/vec8.h"

#define RANGE_BLOCK ((size_t)1 << 18)

struct range_job {
	const float *d;
	size_t n;
	float *lo, *hi; /* per block */
};

PAR_CLONES
static void range_block(void *ctx, int b, int worker)
{
	(void)worker;
	const struct range_job *J = ctx;
	const size_t i0 = (size_t)b * RANGE_BLOCK, i1 = i0 + RANGE_BLOCK < J->n ? i0 + RANGE_BLOCK : J->n;
	const float *d = J->d;
	const float first = d[0];
	v8f a = { first, first, first, first, first, first, first, first }, z = a;
	size_t i = i0;
	for (; i + 8 <= i1; i += 8) {
		v8f v = V8_LD(d + i);
		a = V8_SEL(v < a, v, a);
		z = V8_SEL(v > z, v, z);
	}
	float lo = first, hi = first;
	for (int l = 0; l < 8; l++) {
		lo = a[l] < lo ? a[l] : lo;
		hi = z[l] > hi ? z[l] : hi;
	}
	for (; i < i1; i++) {
		lo = d[i] < lo ? d[i] : lo;
		hi = d[i] > hi ? d[i] : hi;
	}
	J->lo[b] = lo;
	J->hi[b] = hi;
}

void range_f32(const float *d, size_t n, int threads, float *lo, float *hi)
{
	*lo = *hi = n ? d[0] : 0.0f;
	if (!n)
		return;
	int blocks = (int)((n + RANGE_BLOCK - 1) / RANGE_BLOCK);
	float *bl = sw_xcalloc((size_t)blocks, 2 * sizeof(float));
	struct range_job J = { d, n, bl, bl + blocks };
	par_for(n < 4 * RANGE_BLOCK ? 1 : threads, blocks, &J, range_block);
	for (int k = 0; k < blocks; k++) {
		*lo = J.lo[k] < *lo ? J.lo[k] : *lo;
		*hi = J.hi[k] > *hi ? J.hi[k] : *hi;
	}
	free(bl);
}
