/* test_config.c: configuration loading: every malformed line gets its own message with the
 * file, line and key; overrides; typed getters. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "base/config.h"

static void load_bad(const char *text, const char *expect)
{
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	assert_int_equal(cfg_load_string(cfg, text, "test.conf", &err), -1);
	char shown[64];
	snprintf(shown, sizeof shown, "%s", text);
	for (char *p = shown; *p; p++)
		if (*p == '\n')
			*p = '|';
	printf("  %-36s -> %s\n", shown, err.msg);
	if (!strstr(err.msg, expect))
		fail_msg("message '%s' lacks '%s'", err.msg, expect);
	cfg_free(cfg);
}

static void test_defaults(void **state)
{
	(void)state;
	struct sw_config *cfg = cfg_new();
	assert_string_equal(cfg_str(cfg, "lights.backend"), "mock");
	assert_int_equal(cfg_int(cfg, "lights.count"), 6);
	assert_int_equal(cfg_int(cfg, "socket.mode"), 0660);
	assert_true(cfg_bool(cfg, "scan.dark_frame"));
	assert_string_equal(cfg_origin(cfg, "lights.count"), "default");
	cfg_free(cfg);
}

static void test_good_file(void **state)
{
	(void)state;
	const char *text = "; comment\n[lights]\nbackend = gpiod\ncount = 8\nactive_low = yes\n\n"
			   "[scan]\nsettle_ms = 250 ; inline comment\ncheck_min_gain = 1.5\n";
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	assert_int_equal(cfg_load_string(cfg, text, "good.conf", &err), 0);
	assert_string_equal(cfg_str(cfg, "lights.backend"), "gpiod");
	assert_int_equal(cfg_int(cfg, "lights.count"), 8);
	assert_true(cfg_bool(cfg, "lights.active_low"));
	assert_int_equal(cfg_int(cfg, "scan.settle_ms"), 250);
	assert_true(cfg_dbl(cfg, "scan.check_min_gain") == 1.5);
	assert_string_equal(cfg_origin(cfg, "lights.count"), "good.conf:4");
	cfg_free(cfg);
}

static void test_each_error(void **state)
{
	(void)state;
	load_bad("[lights]\ncount = 6\nbogus = 1\n", "test.conf:3: unknown key 'bogus' in [lights]");
	load_bad("[nosuch]\nkey = 1\n", "test.conf:2: unknown section [nosuch]");
	load_bad("count = 6\n", "test.conf:1: key 'count' is outside a [section]");
	load_bad("[lights]\ncount = six\n", "test.conf:2: lights.count: 'six' is not an integer");
	load_bad("[lights]\n\ncount = 99\n", "test.conf:3: lights.count: 99 is out of range");
	load_bad("[lights]\nactive_low = maybe\n", "test.conf:2: lights.active_low: 'maybe' is not a boolean");
	load_bad("[lights]\nbackend = laser\n", "test.conf:2: lights.backend: 'laser' is not one of mock|gpiod|hidrelay|rigfw");
	load_bad("[scan]\ncheck_min_gain = 1.5x\n", "test.conf:2: scan.check_min_gain: '1.5x' is not a number");
	load_bad("[socket]\nmode = 0999\n", "test.conf:2: socket.mode: '0999' is not an octal file mode");
	load_bad("[lights]\nthis line has no equals sign\n", "test.conf:2: syntax error");
	load_bad("[lights\ncount = 6\n", "test.conf:1: syntax error");
}

static void test_overrides(void **state)
{
	(void)state;
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	assert_int_equal(cfg_override(cfg, "scan.dir=/tmp/x", &err), 0);
	assert_string_equal(cfg_str(cfg, "scan.dir"), "/tmp/x");
	assert_string_equal(cfg_origin(cfg, "scan.dir"), "-o");
	assert_int_equal(cfg_override(cfg, "camera.fail_at = 3", &err), 0);
	assert_int_equal(cfg_int(cfg, "camera.fail_at"), 3);
	assert_int_equal(cfg_override(cfg, "nodot", &err), -1);
	assert_non_null(strstr(err.msg, "expected section.key=value"));
	assert_int_equal(cfg_override(cfg, "camera.nope=1", &err), -1);
	assert_non_null(strstr(err.msg, "unknown key 'camera.nope'"));
	assert_int_equal(cfg_override(cfg, "lights.count=1", &err), -1);
	assert_non_null(strstr(err.msg, "out of range"));
	/* A failed override leaves the old value. */
	assert_int_equal(cfg_int(cfg, "lights.count"), 6);
	cfg_free(cfg);
}

/* Keys naming files or folders hold absolute paths, whether set in a file or with -o: a
 * relative value is resolved against the working directory; other strings stay as given. */
static void test_paths_absolute(void **state)
{
	(void)state;
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	char cwd[4096], want[8192];
	assert_non_null(getcwd(cwd, sizeof cwd));
	const char *text = "[scan]\ndir = scans\n[daemon]\nstate_dir = ./state\n[camera]\nreplay = /abs/replay\n"
			   "[calibration]\nfile = \n[rig]\nname = bench\n";
	assert_int_equal(cfg_load_string(cfg, text, "paths.conf", &err), 0);
	snprintf(want, sizeof want, "%s/scans", cwd);
	assert_string_equal(cfg_str(cfg, "scan.dir"), want);
	snprintf(want, sizeof want, "%s/state", cwd);
	assert_string_equal(cfg_str(cfg, "daemon.state_dir"), want);
	assert_string_equal(cfg_str(cfg, "camera.replay"), "/abs/replay");
	assert_string_equal(cfg_str(cfg, "calibration.file"), ""); /* empty stays empty */
	assert_string_equal(cfg_str(cfg, "rig.name"), "bench");
	assert_int_equal(cfg_override(cfg, "rig.trace=build/mock/trace", &err), 0);
	snprintf(want, sizeof want, "%s/build/mock/trace", cwd);
	assert_string_equal(cfg_str(cfg, "rig.trace"), want);
	assert_int_equal(cfg_override(cfg, "calibration.file=build/mock/calib.json", &err), 0);
	snprintf(want, sizeof want, "%s/build/mock/calib.json", cwd);
	assert_string_equal(cfg_str(cfg, "calibration.file"), want);
	assert_int_equal(cfg_override(cfg, "lights.device=unix:rel/sock", &err), 0);
	assert_string_equal(cfg_str(cfg, "lights.device"), "unix:rel/sock");
	cfg_free(cfg);
}

static void test_missing_file(void **state)
{
	(void)state;
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	assert_int_equal(cfg_load_file(cfg, "/nonexistent/swatchd.conf", &err), -1);
	assert_non_null(strstr(err.msg, "/nonexistent/swatchd.conf"));
	cfg_free(cfg);
}

static void test_int_list(void **state)
{
	(void)state;
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	long v[8];
	assert_int_equal(cfg_set(cfg, "lights.lines", "17, 27,22 5", &err), 0);
	assert_int_equal(cfg_int_list(cfg, "lights.lines", v, 8, &err), 4);
	assert_int_equal(v[0], 17);
	assert_int_equal(v[3], 5);
	assert_int_equal(cfg_set(cfg, "lights.lines", "17,x", &err), 0);
	assert_int_equal(cfg_int_list(cfg, "lights.lines", v, 8, &err), -1);
	assert_non_null(strstr(err.msg, "lights.lines"));
	cfg_free(cfg);
}

static void test_json_view(void **state)
{
	(void)state;
	struct sw_config *cfg = cfg_new();
	json_t *j = cfg_to_json(cfg);
	assert_int_equal(json_integer_value(json_object_get(json_object_get(j, "lights"), "count")), 6);
	assert_true(json_is_boolean(json_object_get(json_object_get(j, "scan"), "dark_frame")));
	json_decref(j);
	cfg_free(cfg);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_defaults),
		cmocka_unit_test(test_good_file),
		cmocka_unit_test(test_each_error),
		cmocka_unit_test(test_overrides),
		cmocka_unit_test(test_paths_absolute),
		cmocka_unit_test(test_missing_file),
		cmocka_unit_test(test_int_list),
		cmocka_unit_test(test_json_view),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
