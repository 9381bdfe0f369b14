/* test_fs_faults.c: writes that fail part-way (ENOSPC, EIO from pwrite(2), wrapped) leave the
 * old file intact and no temporary behind, and the error names the file and the cause; so
 * does a file written as it downloads when the download fails. */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <dirent.h>
#include <pthread.h>
#include <unistd.h>
#include <cmocka.h>

#include "maps/material.h"
#include "testutil.h"
#include "base/flow.h"
#include "base/fs.h"

/* pwrite(2) fails with fail_errno once fail_after bytes have gone through; -1 never. */
static long fail_after = -1;
static int fail_errno = ENOSPC;
static long written;

/* every atomic writer (src/base/fs.c, src/maps/mapio.c) writes through pwrite(2) */
ssize_t __real_pwrite(int fd, const void *buf, size_t n, off_t at);
ssize_t __wrap_pwrite(int fd, const void *buf, size_t n, off_t at)
{
	if (fd > 2 && fail_after >= 0) {
		if (written >= fail_after) {
			errno = fail_errno;
			return -1;
		}
		if ((long)n > fail_after - written)
			n = (size_t)(fail_after - written);
	}
	ssize_t r = __real_pwrite(fd, buf, n, at);
	if (r > 0 && fd > 2)
		written += r;
	return r;
}

static void arm(long after, int e)
{
	fail_after = after;
	fail_errno = e;
	written = 0;
}

static int count_tmp(const char *dir)
{
	DIR *d = opendir(dir);
	int n = 0;
	struct dirent *e;
	while ((e = readdir(d)))
		if (strstr(e->d_name, ".tmp."))
			n++;
	closedir(d);
	return n;
}

/* Both atomic writes (the page-cache-dropping one too): a full disk or an I/O error at any
 * point leaves the old file whole and no temporary behind; with room, the new file is whole. */
static void test_atomic_write_enospc(void **state)
{
	(void)state;
	for (int uncached = 0; uncached <= 1; uncached++) {
		int (*write_fn)(const char *, const void *, size_t, struct sw_err *) =
			uncached ? sw_write_file_atomic_uncached : sw_write_file_atomic;
		const char *dir = tu_tmpdir("enospc");
		char path[4096];
		snprintf(path, sizeof path, "%s/scan.json", dir);
		struct sw_err err = { 0 };
		assert_int_equal(write_fn(path, "old contents\n", 13, &err), 0);
		static char big[1 << 16];
		memset(big, 'x', sizeof big);
		long points[] = { 0, 1, 4096, 30000 };
		for (size_t i = 0; i < sizeof points / sizeof *points; i++) {
			arm(points[i], ENOSPC);
			assert_int_equal(write_fn(path, big, sizeof big, &err), -1);
			arm(-1, 0);
			printf("  after %ld bytes: %s\n", points[i], err.msg);
			assert_non_null(strstr(err.msg, path));
			assert_non_null(strstr(err.msg, "No space left on device"));
			char *back;
			size_t len;
			assert_int_equal(sw_read_file(path, 1 << 20, &back, &len, &err), 0);
			assert_int_equal(len, 13);
			assert_memory_equal(back, "old contents\n", 13);
			free(back);
			assert_int_equal(count_tmp(dir), 0);
		}
		arm(100, EIO);
		assert_int_equal(write_fn(path, big, sizeof big, &err), -1);
		arm(-1, 0);
		assert_non_null(strstr(err.msg, "Input/output error"));
		assert_int_equal(write_fn(path, big, sizeof big, &err), 0);
		char *back;
		size_t len;
		assert_int_equal(sw_read_file(path, 1 << 20, &back, &len, &err), 0);
		assert_int_equal(len, sizeof big);
		assert_memory_equal(back, big, sizeof big);
		free(back);
		assert_int_equal(count_tmp(dir), 0);
	}
}

/* A frame written as it downloads (sw_write_flow_atomic_uncached): whole once the download
 * ends, what it wrote given back; a failed download or a full disk part-way leaves no file and
 * no temporary, and the error names the file. */
struct feed {
	struct sw_flow *f;
	size_t n;
	int ok;
};

static void *feed_main(void *arg)
{
	struct feed *d = arg;
	for (size_t got = 0; got < d->n;) {
		size_t step = d->n - got < 50000 ? d->n - got : 50000;
		for (size_t i = got; i < got + step; i++)
			d->f->data[i] = (unsigned char)(i * 13 + 1);
		got += step;
		sw_flow_arrived(d->f, got);
		usleep(300);
	}
	sw_flow_end(d->f, d->ok);
	return NULL;
}

static int write_fed(const char *path, size_t n, int ok, int *released, struct sw_err *err)
{
	struct sw_flow f;
	assert_int_equal(sw_flow_init(&f, n, err), 0);
	sw_flow_readers(&f, 1);
	struct feed d = { &f, n, ok };
	pthread_t t;
	assert_int_equal(pthread_create(&t, NULL, feed_main, &d), 0);
	int rc = sw_write_flow_atomic_uncached(path, &f, err);
	pthread_join(t, NULL);
	*released = sw_flow_released(&f);
	sw_flow_destroy(&f);
	return rc;
}

static void test_flow_write(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("flowwrite");
	char path[4096];
	snprintf(path, sizeof path, "%s/light-0.png", dir);
	struct sw_err err = { 0 };
	const size_t n = 2000000;
	int released;
	assert_int_equal(write_fed(path, n, 1, &released, &err), 0);
	assert_int_equal(released, 1);
	char *back;
	size_t len;
	assert_int_equal(sw_read_file(path, 1 << 22, &back, &len, &err), 0);
	assert_int_equal(len, n);
	for (size_t i = 0; i < n; i++)
		if ((unsigned char)back[i] != (unsigned char)(i * 13 + 1))
			fail_msg("byte %zu differs", i);
	free(back);
	/* a download that fails: no file (the earlier one stays), no temporary */
	snprintf(path, sizeof path, "%s/light-1.png", dir);
	assert_int_equal(write_fed(path, n, 0, &released, &err), -1);
	printf("  failed download: %s\n", err.msg);
	assert_non_null(strstr(err.msg, path));
	assert_non_null(strstr(err.msg, "download failed"));
	assert_false(sw_exists(path));
	/* the disk full part-way */
	arm(700000, ENOSPC);
	int rc = write_fed(path, n, 1, &released, &err);
	arm(-1, 0);
	assert_int_equal(rc, -1);
	printf("  full disk: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "No space left on device"));
	assert_false(sw_exists(path));
	assert_int_equal(count_tmp(dir), 0);
}

static void test_export_maps_enospc(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("mapsfull");
	struct material m = { 0 };
	struct sw_err err = { 0 };
	assert_int_equal(img_alloc(&m.albedo, 64, 48, 3, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&m.normal, 64, 48, 3, IMG_F32, &err), 0);
	float *n = m.normal.data, *a = m.albedo.data;
	uint32_t h = 1;
	for (int i = 0; i < 64 * 48; i++) {
		n[3 * i + 2] = 1.0f;
		for (int c = 0; c < 3; c++) { /* noise: the compressed albedo alone outgrows the room */
			h = h * 1664525u + 1013904223u;
			a[3 * i + c] = (float)(h >> 8) / 16777216.0f;
		}
	}
	/* Room for the first map or two, then the disk is full. */
	arm(1500, ENOSPC);
	int rc = export_maps(dir, &m, NULL, &err);
	arm(-1, 0);
	assert_int_equal(rc, -1);
	printf("  export_maps on a full disk: %s\n", err.msg);
	assert_non_null(strstr(err.msg, dir));
	assert_non_null(strstr(err.msg, "No space left on device"));
	assert_int_equal(count_tmp(dir), 0);
	/* With room again, the same call succeeds. */
	assert_int_equal(export_maps(dir, &m, NULL, &err), 0);
	material_free(&m);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_atomic_write_enospc),
		cmocka_unit_test(test_export_maps_enospc),
		cmocka_unit_test(test_flow_write),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
