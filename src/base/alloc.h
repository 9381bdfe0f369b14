/* alloc.h: allocation that checks size overflow and never returns NULL on success paths the
 * caller cannot handle: sw_xmalloc aborts on exhaustion (an allocation failure of a few
 * bytes is not a recoverable state); the sw_try_ variants return NULL for big buffers
 * (images) so the caller can report "out of memory" with a name. */
#ifndef SW_ALLOC_H
#define SW_ALLOC_H

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#ifdef __cplusplus
extern "C" {
#endif

void *sw_xmalloc(size_t n);
void *sw_xcalloc(size_t n, size_t size);
void *sw_xrealloc_array(void *p, size_t n, size_t size);
char *sw_xstrdup(const char *s);
/* n * size bytes, or NULL when that overflows or memory is short. */
void *sw_try_malloc_array(size_t n, size_t size);
void *sw_try_calloc(size_t n, size_t size);
/* 1 when a * b * c overflows size_t. */
int sw_mul_overflows(size_t a, size_t b, size_t c);

#define SW_NEW(type) ((type *)sw_xcalloc(1, sizeof(type)))
#define SW_FREE(p) do { free(p); (p) = NULL; } while (0)

#ifdef __cplusplus
}
#endif

#endif
