/* test_preflight_space.c: the scan's pre-flight refuses a scan.dir without room for the
 * scan's frames and maps, naming the numbers, before anything is shot or switched; with room
 * it passes. The file system's free space is statvfs's, wrapped here (the rest is real: the
 * mock camera replaying a synthetic scan tells its frames' size, the plan is the rig's). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/statvfs.h>

#include <cmocka.h>

#include "base/config.h"
#include "base/fs.h"
#include "capture/preflight.h"
#include "rig/rig.h"
#include "synthscan.h"
#include "testutil.h"

static unsigned long long g_free = 0; /* bytes statvfs reports; 0: the real figure */

int __real_statvfs(const char *path, struct statvfs *buf);
int __wrap_statvfs(const char *path, struct statvfs *buf)
{
	int rc = __real_statvfs(path, buf);
	if (rc == 0 && g_free) {
		buf->f_frsize = 4096;
		buf->f_bavail = (fsblkcnt_t)(g_free / 4096);
	}
	return rc;
}

static void test_space(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("preflight-space");
	char replay[1024], scans[1024];
	snprintf(replay, sizeof replay, "%s/replay", dir);
	snprintf(scans, sizeof scans, "%s/scans", dir);
	struct tscan_opts to;
	tscan_opts_default(&to);
	to.w = 320;
	to.h = 240;
	to.dark = 1;
	struct sw_err err;
	assert_int_equal(tscan_write(replay, &to, &err), 0);
	struct sw_config *cfg = cfg_new();
	assert_int_equal(cfg_set(cfg, "camera.replay", replay, &err), 0);
	assert_int_equal(cfg_set(cfg, "scan.dir", scans, &err), 0);
	assert_int_equal(cfg_set(cfg, "daemon.state_dir", dir, &err), 0);
	struct lights l;
	struct camera c;
	memset(&l, 0, sizeof l);
	memset(&c, 0, sizeof c);
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	assert_int_equal(camera_open(&c, cfg, NULL, &err), 0);
	struct cam_frame_info fi;
	assert_int_equal(camera_frame_info(&c, &fi, &err), 0);
	assert_int_equal(fi.w, 320);
	assert_int_equal(fi.h, 240);
	assert_true(fi.file_bytes > 1000);
	struct seq_opts o;
	seq_opts_from_config(&o, cfg);
	o.kind = SEQ_SCAN;
	struct seq_shot shots[SEQ_SHOTS_MAX];
	const char *code = NULL;

	/* plenty of room: the plan's length */
	g_free = 1ull << 40;
	int n = seq_preflight(&o, &l, &c, shots, &code, &err);
	if (n < 0)
		fail_msg("%s", err.msg);
	assert_true(n >= 7); /* six lights and the dark frame */
	double frames, maps;
	seq_space_needed(&fi, n, 0, &frames, &maps);
	assert_true(frames >= n * fi.file_bytes);
	assert_true(maps >= 320.0 * 240 * 15);

	/* a disk with less than the scan needs: refused, the numbers named, nothing written */
	g_free = (unsigned long long)((frames + maps) * 0.9);
	assert_int_equal(seq_preflight(&o, &l, &c, shots, &code, &err), -1);
	printf("  %s\n", err.msg);
	assert_string_equal(code, "io");
	assert_non_null(strstr(err.msg, scans));
	assert_non_null(strstr(err.msg, "320x240"));
	assert_non_null(strstr(err.msg, "MB free"));
	char frames_txt[32];
	snprintf(frames_txt, sizeof frames_txt, "%d frames", n);
	assert_non_null(strstr(err.msg, frames_txt));

	/* just enough (what is needed and a tenth more): passes */
	g_free = (unsigned long long)((frames + maps) * 1.1) + 8192;
	assert_int_equal(seq_preflight(&o, &l, &c, shots, &code, &err), n);

	/* a 24 MP camera: 1.4 GB for seven 16-bit frames and their maps is refused on 1 GB */
	struct cam_frame_info big = { 6000, 4000, 0 };
	g_free = 1000000000ull;
	assert_int_equal(seq_check_space(scans, &big, 7, 0, &err), -1);
	printf("  24 MP: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "6000x4000"));
	camera_close(&c);
	lights_close(&l);
	cfg_free(cfg);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_space),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
