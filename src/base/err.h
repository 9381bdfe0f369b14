/* err.h: the error struct a caller owns. Functions return 0 on success or -1 with err set;
 * the message names the file, line, key or value that was wrong. */
#ifndef SW_ERR_H
#define SW_ERR_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

struct sw_err {
	char msg[512];
	int code; /* optional errno-like or module code; 0 when unset */
};

/* Sets err->msg from the format (err may be NULL). Always returns -1. */
int sw_err_set(struct sw_err *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Prefixes the existing message with a context ("loading scan.json: <old msg>"). Returns -1. */
int sw_err_prefix(struct sw_err *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Sets the message from errno: "<formatted>: strerror(errno)". Returns -1. */
int sw_err_errno(struct sw_err *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void sw_err_clear(struct sw_err *err);

#ifdef __cplusplus
}
#endif

#endif
