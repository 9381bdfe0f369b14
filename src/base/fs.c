/* fs.c: atomic file writes and path helpers. */
#include "base/fs.h"

#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/flow.h"

int sw_pwrite_all(int fd, const void *buf, size_t len, off_t at)
{
	const char *p = buf;
	while (len) {
		ssize_t n = pwrite(fd, p, len, at);
		if (n < 0 && errno == EINTR)
			continue;
		if (n <= 0) {
			if (n == 0)
				errno = ENOSPC;
			return -1;
		}
		p += n;
		len -= (size_t)n;
		at += n;
	}
	return 0;
}

/* src's bytes to path through PATH.tmp.PID, fsync and rename(2), written as they arrive.
 * uncached: the pages leave the page cache once on disk; while the file arrives, each step
 * is sent to the disk at once and dropped a step later, so that the fsync at the end finds
 * little left and the pages are reused rather than fresh ones taken. */
static int write_atomic(const char *path, struct sw_flow *src, int uncached, struct sw_err *err)
{
	char tmp[4096];
	if (snprintf(tmp, sizeof tmp, "%s.tmp.%d", path, (int)getpid()) >= (int)sizeof tmp)
		return sw_err_set(err, "%s: path too long", path);
	int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
	if (fd < 0)
		return sw_err_errno(err, "writing %s", path);
	size_t done = 0, sent = 0; /* written; sent to the disk and dropped up to */
	int slot = sw_flow_claim(src); /* written bytes go back (a reader of the flow) */
	for (;;) {
		enum sw_flow_state st;
		size_t n = sw_flow_wait(src, done + 1, &st);
		if (n <= done) {
			if (st == SW_FLOW_FAILED) {
				sw_err_set(err, "writing %s: the download failed", path);
				goto fail;
			}
			break;
		}
		if (sw_pwrite_all(fd, src->data + done, n - done, (off_t)done) < 0) {
			sw_err_errno(err, "writing %s", path);
			goto fail;
		}
		sw_flow_done(src, slot, n);
		if (uncached && st == SW_FLOW_ARRIVING) {
			/* the step before: on disk by now, or soon; this one: on its way */
			if (done > sent && sync_file_range(fd, (off_t)sent, (off_t)(done - sent),
							   SYNC_FILE_RANGE_WAIT_BEFORE | SYNC_FILE_RANGE_WRITE |
								   SYNC_FILE_RANGE_WAIT_AFTER) == 0) {
				(void)posix_fadvise(fd, (off_t)sent, (off_t)(done - sent), POSIX_FADV_DONTNEED);
				sent = done;
			}
			(void)sync_file_range(fd, (off_t)done, (off_t)(n - done), SYNC_FILE_RANGE_WRITE);
		}
		done = n;
	}
	if (fsync(fd) < 0 && errno != EINVAL) {
		sw_err_errno(err, "writing %s", path);
		goto fail;
	}
	if (uncached) /* on disk now: its pages are clean and can go (advice; failure is harmless) */
		(void)posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED);
	if (close(fd) < 0) {
		sw_err_errno(err, "writing %s", path);
		unlink(tmp);
		return -1;
	}
	if (rename(tmp, path) < 0) {
		sw_err_errno(err, "renaming %s into place", path);
		unlink(tmp);
		return -1;
	}
	return 0;
fail:
	sw_flow_done(src, slot, SIZE_MAX);
	close(fd);
	unlink(tmp);
	return -1;
}

static int write_whole(const char *path, const void *data, size_t len, int uncached, struct sw_err *err)
{
	struct sw_flow whole;
	sw_flow_wrap(&whole, data, len);
	int rc = write_atomic(path, &whole, uncached, err);
	sw_flow_destroy(&whole);
	return rc;
}

int sw_write_file_atomic(const char *path, const void *data, size_t len, struct sw_err *err)
{
	return write_whole(path, data, len, 0, err);
}

int sw_write_file_atomic_uncached(const char *path, const void *data, size_t len, struct sw_err *err)
{
	return write_whole(path, data, len, 1, err);
}

int sw_write_flow_atomic_uncached(const char *path, struct sw_flow *src, struct sw_err *err)
{
	return write_atomic(path, src, 1, err);
}

/* path opened for reading, a regular file (its size in *size): the fd, or -1 with err. */
static int open_regular(const char *path, off_t *size, struct sw_err *err)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return sw_err_errno(err, "%s", path);
	struct stat st;
	if (fstat(fd, &st) < 0) {
		close(fd);
		return sw_err_errno(err, "%s", path);
	}
	if (!S_ISREG(st.st_mode)) {
		close(fd);
		return sw_err_set(err, "%s: not a regular file", path);
	}
	*size = st.st_size;
	return fd;
}

/* Reads fd into buf until room bytes are in or the file ends: the bytes read (*n), 0, or -1
 * with err naming path. */
static int read_upto(int fd, char *buf, size_t room, size_t *n, const char *path, struct sw_err *err)
{
	*n = 0;
	while (*n < room) {
		ssize_t r = read(fd, buf + *n, room - *n);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return sw_err_errno(err, "reading %s", path);
		if (r == 0)
			break;
		*n += (size_t)r;
	}
	return 0;
}

int sw_read_file_fixed(const char *path, char *buf, size_t cap, size_t *len, struct sw_err *err)
{
	off_t size;
	int fd = open_regular(path, &size, err);
	if (fd < 0)
		return -1;
	if ((size_t)size + 1 > cap) { /* (and below: one that grew while being read) */
		close(fd);
		return 1;
	}
	size_t n;
	if (read_upto(fd, buf, cap - 1, &n, path, err)) {
		close(fd);
		return -1;
	}
	/* full: is there more? */
	char more;
	ssize_t r = n + 1 >= cap ? read(fd, &more, 1) : 0;
	close(fd);
	if (r != 0)
		return r < 0 ? sw_err_errno(err, "reading %s", path) : 1;
	buf[n] = '\0';
	*len = n;
	return 0;
}

int sw_read_file_into(const char *path, size_t max, char **buf, size_t *cap, size_t *len,
		      struct sw_err *err)
{
	off_t size;
	int fd = open_regular(path, &size, err);
	if (fd < 0)
		return -1;
	if ((size_t)size > max) {
		close(fd);
		return sw_err_set(err, "%s: file too large (%lld bytes, at most %zu)", path,
				  (long long)size, max);
	}
	if (!*buf || *cap < (size_t)size + 1) {
		free(*buf);
		*cap = (size_t)size + 1;
		*buf = sw_xmalloc(*cap);
	}
	size_t n = 0;
	for (;;) {
		size_t got;
		if (read_upto(fd, *buf + n, *cap - 1 - n, &got, path, err)) {
			close(fd);
			return -1;
		}
		n += got;
		if (n + 1 < *cap)
			break; /* the end */
		/* full: the end, or a file that grew while being read */
		char more;
		if (read_upto(fd, &more, 1, &got, path, err)) {
			close(fd);
			return -1;
		}
		if (!got)
			break;
		if (*cap > max + 1) {
			close(fd);
			return sw_err_set(err, "%s: file too large (at most %zu bytes)", path, max);
		}
		*cap *= 2;
		*buf = sw_xrealloc_array(*buf, *cap, 1);
		(*buf)[n++] = more;
	}
	close(fd);
	(*buf)[n] = '\0';
	if (len)
		*len = n;
	return 0;
}

int sw_read_file(const char *path, size_t max, char **out, size_t *len, struct sw_err *err)
{
	char *buf = NULL;
	size_t cap = 0;
	if (sw_read_file_into(path, max, &buf, &cap, len, err)) {
		free(buf);
		return -1;
	}
	*out = buf;
	return 0;
}

int sw_mkdir_p(const char *path, unsigned mode, struct sw_err *err)
{
	char buf[4096];
	if (snprintf(buf, sizeof buf, "%s", path) >= (int)sizeof buf)
		return sw_err_set(err, "%s: path too long", path);
	for (char *p = buf + 1; *p; p++) {
		if (*p != '/')
			continue;
		*p = '\0';
		if (mkdir(buf, mode) < 0 && errno != EEXIST)
			return sw_err_errno(err, "creating directory %s", buf);
		*p = '/';
	}
	if (mkdir(buf, mode) < 0 && errno != EEXIST)
		return sw_err_errno(err, "creating directory %s", buf);
	struct stat st;
	if (stat(buf, &st) < 0 || !S_ISDIR(st.st_mode))
		return sw_err_set(err, "%s: exists and is not a directory", buf);
	return 0;
}

int sw_path_join(char *out, size_t size, const char *dir, const char *name)
{
	int n;
	if (!dir || !*dir || name[0] == '/')
		n = snprintf(out, size, "%s", name);
	else
		n = snprintf(out, size, "%s/%s", dir, name);
	return (n < 0 || (size_t)n >= size) ? -1 : 0;
}

int sw_exists(const char *path)
{
	struct stat st;
	return stat(path, &st) == 0;
}

int sw_path_is_contained(const char *rel)
{
	if (!rel || !*rel || rel[0] == '/')
		return 0;
	const char *p = rel;
	while (*p) {
		const char *slash = strchr(p, '/');
		size_t n = slash ? (size_t)(slash - p) : strlen(p);
		if (n == 0 || (n == 2 && p[0] == '.' && p[1] == '.'))
			return 0;
		if (!slash)
			break;
		p = slash + 1;
	}
	return 1;
}

double sw_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

double sw_cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}
