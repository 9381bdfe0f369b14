/* err.c: formatting into the caller's struct sw_err. */
#include "base/err.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

int sw_err_set(struct sw_err *err, const char *fmt, ...)
{
	if (!err)
		return -1;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(err->msg, sizeof err->msg, fmt, ap);
	va_end(ap);
	return -1;
}

int sw_err_prefix(struct sw_err *err, const char *fmt, ...)
{
	if (!err)
		return -1;
	char old[sizeof err->msg];
	char pre[sizeof err->msg];
	memcpy(old, err->msg, sizeof old);
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(pre, sizeof pre, fmt, ap);
	va_end(ap);
	snprintf(err->msg, sizeof err->msg, "%s: %s", pre, old);
	return -1;
}

int sw_err_errno(struct sw_err *err, const char *fmt, ...)
{
	int e = errno;
	if (!err)
		return -1;
	char pre[sizeof err->msg];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(pre, sizeof pre, fmt, ap);
	va_end(ap);
	snprintf(err->msg, sizeof err->msg, "%s: %s", pre, strerror(e));
	err->code = e;
	errno = e;
	return -1;
}

void sw_err_clear(struct sw_err *err)
{
	if (err) {
		err->msg[0] = '\0';
		err->code = 0;
	}
}
