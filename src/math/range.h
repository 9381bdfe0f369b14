/* range.h: the lowest and highest sample of a float array, on every core. */
#ifndef SW_RANGE_H
#define SW_RANGE_H

#include <stddef.h>

/* *lo and *hi: the least and greatest of d[0 .. n), in blocks on `threads` threads (0: every
 * core; one for small arrays), eight lanes at a time, each lane keeping the first sample until
 * a smaller (larger) one comes: what a serial scan from d[0] gives (a NaN is never taken
 * unless d[0] is one). n = 0: both 0. */
void range_f32(const float *d, size_t n, int threads, float *lo, float *hi);

#endif
