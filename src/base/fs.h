/* fs.h: file helpers: atomic writes (temporary file + fsync + rename), mkdir -p, paths. */
#ifndef SW_FS_H
#define SW_FS_H

#include <stddef.h>
#include <sys/types.h>

#include "base/err.h"

/* Writes data to path through PATH.tmp.PID and rename(2), so readers see the old file or the
 * whole new one. Returns 0, or -1 with err naming path (ENOSPC included). */
int sw_write_file_atomic(const char *path, const void *data, size_t len, struct sw_err *err);
/* The same, and once on disk the file's pages leave the page cache: for big files not read
 * back soon (a scan's frames, 100 MB or more each at 24 MP), whose cached copies would crowd
 * out memory, and whose pages the next such write then reuses instead of taking fresh ones
 * (slow in a VM). */
int sw_write_file_atomic_uncached(const char *path, const void *data, size_t len, struct sw_err *err);
/* The same for a file still arriving (flow.h: a frame downloading from the camera), written
 * as its bytes come: once the download ends only the last step and the fsync are left. A
 * failed download leaves no file and is an error naming path. */
struct sw_flow;
int sw_write_flow_atomic_uncached(const char *path, struct sw_flow *src, struct sw_err *err);
/* pwrite(2) of all len bytes at offset at, through short writes and EINTR: 0, or -1 with errno
 * (ENOSPC for a write that wrote nothing). */
int sw_pwrite_all(int fd, const void *buf, size_t len, off_t at);
/* Reads a whole file into a malloc'd buffer (NUL-terminated past len). Refuses files over
 * max bytes. Returns 0, or -1 with err naming path. The caller frees *out. */
int sw_read_file(const char *path, size_t max, char **out, size_t *len, struct sw_err *err);
/* Reads a regular file into buf (cap bytes, one kept for a final NUL): 0 with *len, 1 when it
 * does not fit (nothing else wrong), -1 with err. */
int sw_read_file_fixed(const char *path, char *buf, size_t cap, size_t *len, struct sw_err *err);
/* As sw_read_file into a buffer kept across calls: *buf (of *cap bytes, or NULL) is reused
 * when the file fits and replaced by one of its size (and a NUL) when not; it grows only for
 * a file that grows while being read. The caller frees *buf, on errors too. */
int sw_read_file_into(const char *path, size_t max, char **buf, size_t *cap, size_t *len,
		      struct sw_err *err);
/* mkdir -p with mode. Returns 0, or -1 with err naming the directory that failed. */
int sw_mkdir_p(const char *path, unsigned mode, struct sw_err *err);
/* dir + "/" + name into out (size). Returns 0, or -1 when it does not fit. */
int sw_path_join(char *out, size_t size, const char *dir, const char *name);
/* 1 when path exists (any type). */
int sw_exists(const char *path);
/* 1 when a relative path stays inside its base: no "..", no leading '/', no empty parts. */
int sw_path_is_contained(const char *rel);
/* Seconds since an arbitrary start (CLOCK_MONOTONIC). */
double sw_now(void);
/* CPU seconds this process has used, every thread's user and system time (CLOCK_PROCESS_CPUTIME_ID):
 * a stage's cost on a machine that others load, where wall-clock time is theirs too. */
double sw_cpu_now(void);

#endif
