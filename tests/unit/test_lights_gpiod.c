/* test_lights_gpiod.c: the gpiod lights backend against wrapped libgpiod calls (every call and
 * value is logged and compared), and against the kernel's gpio-sim when it is there. */
#include <errno.h>
#include <fcntl.h>
#include <gpiod.h>
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <cmocka.h>

#include "base/config.h"
#include "rig/rig.h"

#include "gpiod_fake.h"

/* ---- helpers -------------------------------------------------------------------------- */

static int setup(void **state)
{
	(void)state;
	fake_gpiod_reset();
	return 0;
}

/* A config with lights.backend=gpiod and the given NULL-terminated key, value pairs. */
static struct sw_config *mkcfg(const char *key, ...)
{
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	assert_int_equal(cfg_set(cfg, "lights.backend", "gpiod", &err), 0);
	va_list ap;
	va_start(ap, key);
	for (const char *k = key; k; k = va_arg(ap, const char *)) {
		const char *v = va_arg(ap, const char *);
		if (cfg_set(cfg, k, v, &err))
			fail_msg("cfg_set %s=%s: %s", k, v, err.msg);
	}
	va_end(ap);
	return cfg;
}

#define SIX "17,27,22,23,24,25"

static void expect_err(const char *msg, const char *want)
{
	if (!strstr(msg, want))
		fail_msg("error '%s' does not contain '%s'", msg, want);
}

/* ---- tests ---------------------------------------------------------------------------- */

static void test_open_set_close(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", SIX, NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	expect_log("chip_open_by_name gpiochip0\n"
		   "get_line 17\nget_line 27\nget_line 22\nget_line 23\nget_line 24\nget_line 25\n"
		   "request_bulk lines=17,27,22,23,24,25 consumer=swatchd type=3 flags=0\n"
		   "  defaults 0,0,0,0,0,0\n");
	for (int i = 0; i < 54; i++)
		if (i == 17 || i == 27 || (i >= 22 && i <= 25))
			assert_int_equal(F.level[i], 0);

	assert_int_equal(lights_only(&l, 2, &err), 0);
	assert_int_equal(lights_only(&l, 5, &err), 0);
	assert_int_equal(lights_only(&l, 0, &err), 0);
	expect_log("set 0,0,1,0,0,0\nset 0,0,0,0,0,1\nset 1,0,0,0,0,0\n");
	assert_int_equal(F.level[17], 1);
	assert_int_equal(F.level[25], 0);
	assert_int_equal(l.state, 1u);

	lights_close(&l);
	expect_log("set 0,0,0,0,0,0\nrelease_bulk n=6\nchip_close\n");
	assert_int_equal(F.level[17], 0);
	assert_false(F.requested);
	assert_false(F.chip_open);
	cfg_free(cfg);
}

static void test_active_low(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", "5,6,13", "lights.count", "3",
				      "lights.active_low", "true", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	expect_log("chip_open_by_name gpiochip0\nget_line 5\nget_line 6\nget_line 13\n"
		   "request_bulk lines=5,6,13 consumer=swatchd type=3 flags=4\n"
		   "  defaults 0,0,0\n");
	/* logical off is a high level on an active-low relay input */
	assert_int_equal(F.level[5], 1);
	assert_int_equal(F.level[6], 1);
	assert_int_equal(F.level[13], 1);
	assert_int_equal(lights_only(&l, 1, &err), 0);
	expect_log("set 0,1,0\n");
	assert_int_equal(F.level[5], 1);
	assert_int_equal(F.level[6], 0);
	assert_int_equal(F.level[13], 1);
	lights_close(&l);
	expect_log("set 0,0,0\nrelease_bulk n=3\nchip_close\n");
	assert_int_equal(F.level[6], 1);
	cfg_free(cfg);
}

static void test_backlight(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", SIX, "lights.backlight", "6",
				      "lights.backlight_line", "5", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	expect_log("chip_open_by_name gpiochip0\n"
		   "get_line 17\nget_line 27\nget_line 22\nget_line 23\nget_line 24\nget_line 25\n"
		   "get_line 5\n"
		   "request_bulk lines=17,27,22,23,24,25,5 consumer=swatchd type=3 flags=0\n"
		   "  defaults 0,0,0,0,0,0,0\n");
	assert_int_equal(lights_set(&l, 1u << 6, &err), 0);
	assert_int_equal(lights_set(&l, (1u << 6) | (1u << 3), &err), 0);
	assert_int_equal(lights_set(&l, 1u << 4, &err), 0);
	expect_log("set 0,0,0,0,0,0,1\nset 0,0,0,1,0,0,1\nset 0,0,0,0,1,0,0\n");
	lights_close(&l);
	cfg_free(cfg);
}

static void test_backlight_gap_channel(void **state)
{
	(void)state;
	/* backlight on channel 7 leaves channel 6 without a line */
	struct sw_config *cfg = mkcfg("lights.lines", SIX, "lights.backlight", "7",
				      "lights.backlight_line", "5", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	F.log[0] = '\0';
	assert_int_equal(lights_set(&l, 1u << 6, &err), -1);
	expect_err(err.msg, "channel 6 has no GPIO line");
	expect_log(""); /* nothing was written */
	assert_int_equal(lights_set(&l, 1u << 7, &err), 0);
	expect_log("set 0,0,0,0,0,0,1\n");
	lights_close(&l);
	cfg_free(cfg);
}

static void test_chip_by_label_and_path(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", SIX, "lights.chip", "pinctrl-bcm2711", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	F.name_errno = ENOENT;
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	assert_non_null(strstr(F.log, "chip_open_by_name pinctrl-bcm2711\n"
				      "chip_open_by_label pinctrl-bcm2711\nget_line 17\n"));
	lights_close(&l);
	cfg_free(cfg);

	F.log[0] = '\0';
	cfg = mkcfg("lights.lines", SIX, "lights.chip", "/dev/gpiochip4", NULL);
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	assert_int_equal(strncmp(F.log, "chip_open /dev/gpiochip4\nget_line 17\n", 37), 0);
	lights_close(&l);
	cfg_free(cfg);
}

static void test_chip_missing(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", SIX, "lights.chip", "nochip", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	F.name_errno = ENOENT;
	F.label_errno = ENOENT;
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (gpiod): GPIO chip 'nochip' not found (no /dev/nochip, "
				     "and no chip has that label; gpiodetect lists the chips)");
	expect_log("chip_open_by_name nochip\nchip_open_by_label nochip\n");
	lights_close(&l); /* safe on a lights that failed to open */
	expect_log("");
	cfg_free(cfg);

	cfg = mkcfg("lights.lines", SIX, "lights.chip", "/dev/gpiochip9", NULL);
	F.path_errno = ENOENT;
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (gpiod): GPIO chip /dev/gpiochip9: No such file or directory");
	cfg_free(cfg);
}

static void test_chip_permission(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", SIX, NULL);
	struct lights l;
	struct sw_err err = { 0 };
	F.name_errno = EACCES;
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	expect_err(err.msg, "GPIO chip /dev/gpiochip0 (is this user in group swatch?");
	expect_err(err.msg, "Permission denied");
	expect_log("chip_open_by_name gpiochip0\n"); /* no label lookup after EACCES */
	cfg_free(cfg);
}

static void test_line_out_of_range(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", "17,27,40,23,24,25", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	F.num_lines = 28;
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (gpiod): lights.lines: gpiochip0 has no line 40: "
				     "Invalid argument");
	expect_log("chip_open_by_name gpiochip0\nget_line 17\nget_line 27\nget_line 40\nchip_close\n");
	cfg_free(cfg);
}

static void test_line_busy(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", SIX, NULL);
	struct lights l;
	struct sw_err err = { 0 };
	F.request_errno = EBUSY;
	F.used_offset = 22;
	F.used_by = "gpioset";
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (gpiod): gpiochip0 line 22 (channel 2) is busy: "
				     "used by 'gpioset'");
	assert_non_null(strstr(F.log, "is_used 17\nis_used 27\nis_used 22\nconsumer 22\nchip_close\n"));
	assert_null(strstr(F.log, "release_bulk"));
	assert_false(F.chip_open);
	cfg_free(cfg);

	/* busy, but the kernel does not say which line */
	setup(NULL);
	cfg = mkcfg("lights.lines", SIX, NULL);
	F.request_errno = EBUSY;
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	expect_err(err.msg, "gpiochip0: the light lines are busy");
	cfg_free(cfg);

	setup(NULL);
	cfg = mkcfg("lights.lines", SIX, NULL);
	F.request_errno = EIO;
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (gpiod): gpiochip0: requesting 6 light lines as "
				     "outputs: Input/output error");
	cfg_free(cfg);
}

static void test_config_errors(void **state)
{
	(void)state;
	static const struct {
		const char *k1, *v1, *k2, *v2, *want;
	} cases[] = {
		{ "lights.lines", "", NULL, NULL, "lights.lines is empty" },
		{ "lights.lines", "17,27,22", NULL, NULL, "lights.lines has 3 offsets but lights.count is 6" },
		{ "lights.lines", "17,x,22", NULL, NULL, "is not a list of integers" },
		{ "lights.lines", "17,27,22,23,24,17", NULL, NULL,
		  "lights.lines: line 17 is given twice (channels 0 and 5)" },
		{ "lights.lines", SIX, "lights.backlight", "6",
		  "lights.backlight is channel 6 but lights.backlight_line is not set" },
		{ "lights.lines", SIX, "lights.backlight_line", "4",
		  "lights.backlight_line is 4 but lights.backlight is -1" },
		{ "lights.lines", SIX, "lights.chip", "", "lights.chip is empty" },
	};
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		setup(NULL);
		struct sw_config *cfg = cases[i].k2 ? mkcfg(cases[i].k1, cases[i].v1, cases[i].k2,
							     cases[i].v2, NULL)
						    : mkcfg(cases[i].k1, cases[i].v1, NULL);
		struct lights l;
		struct sw_err err = { 0 };
		assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
		expect_err(err.msg, cases[i].want);
		assert_false(F.chip_open);
		cfg_free(cfg);
	}
}

static void test_set_fails(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("lights.lines", SIX, NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	assert_int_equal(lights_only(&l, 1, &err), 0);
	F.set_errno = EIO;
	F.log[0] = '\0';
	assert_int_equal(lights_only(&l, 2, &err), -1);
	assert_string_equal(err.msg, "gpiochip0: setting the light lines: Input/output error");
	assert_int_equal(l.state, 2u); /* the last mask that was set */
	/* close tries all-off twice (the wrapper, then the backend) and still releases */
	lights_close(&l);
	expect_log("set 0,0,1,0,0,0\nset 0,0,0,0,0,0\nset 0,0,0,0,0,0\nrelease_bulk n=6\nchip_close\n");
	cfg_free(cfg);
}

/* ---- against the kernel's gpio-sim, when there is one --------------------------------- */

#define SIM_ROOT "/sys/kernel/config/gpio-sim"

static int write_str(const char *path, const char *s)
{
	int fd = open(path, O_WRONLY);
	if (fd < 0)
		return -1;
	ssize_t n = write(fd, s, strlen(s));
	close(fd);
	return n == (ssize_t)strlen(s) ? 0 : -1;
}

static int read_str(const char *path, char *buf, size_t size)
{
	FILE *f = fopen(path, "re");
	if (!f)
		return -1;
	if (!fgets(buf, (int)size, f))
		buf[0] = '\0';
	fclose(f);
	buf[strcspn(buf, "\n")] = '\0';
	return 0;
}

static char sim_dir[128]; /* the gpio-sim device this test made, removed by sim_teardown */

static int sim_teardown(void **state)
{
	(void)state;
	char path[192];
	F.real = 0;
	if (!sim_dir[0])
		return 0;
	snprintf(path, sizeof path, "%s/live", sim_dir);
	write_str(path, "0");
	snprintf(path, sizeof path, "%s/bank0", sim_dir);
	rmdir(path);
	rmdir(sim_dir);
	sim_dir[0] = '\0';
	return 0;
}

static void test_gpio_sim(void **state)
{
	(void)state;
	struct stat st;
	if (stat(SIM_ROOT, &st) != 0) {
		printf("[  SKIP    ] gpio-sim: %s is missing (configfs not mounted, or the kernel has "
		       "no gpio-sim: CONFIG_GPIO_SIM); gpio-mockup is not tried (it needs modprobe)\n",
		       SIM_ROOT);
		skip();
	}
	char path[256], chip[64] = "", dev[64] = "", val[16];
	const char *dir = sim_dir;
	snprintf(sim_dir, sizeof sim_dir, SIM_ROOT "/swatch-test-%d", (int)getpid());
	if (mkdir(dir, 0755) != 0) {
		printf("[  SKIP    ] gpio-sim: cannot create %s: %s\n", dir, strerror(errno));
		sim_dir[0] = '\0';
		skip();
	}
	snprintf(path, sizeof path, "%s/bank0", dir);
	assert_int_equal(mkdir(path, 0755), 0);
	snprintf(path, sizeof path, "%s/bank0/num_lines", dir);
	assert_int_equal(write_str(path, "8"), 0);
	snprintf(path, sizeof path, "%s/live", dir);
	assert_int_equal(write_str(path, "1"), 0);
	snprintf(path, sizeof path, "%s/bank0/chip_name", dir);
	assert_int_equal(read_str(path, chip, sizeof chip), 0);
	snprintf(path, sizeof path, "%s/dev_name", dir);
	assert_int_equal(read_str(path, dev, sizeof dev), 0);

	F.real = 1;
	struct sw_config *cfg = mkcfg("lights.lines", "0,1,2,3,4,5", "lights.chip", chip,
				      "lights.active_low", "true", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	int rc = lights_open(&l, cfg, NULL, &err);
	if (rc)
		printf("gpio-sim: %s\n", err.msg);
	assert_int_equal(rc, 0);
	assert_int_equal(lights_only(&l, 3, &err), 0);
	for (int i = 0; i < 6; i++) {
		snprintf(path, sizeof path, "/sys/devices/platform/%s/%s/sim_gpio%d/value", dev, chip, i);
		assert_int_equal(read_str(path, val, sizeof val), 0);
		assert_string_equal(val, i == 3 ? "0" : "1"); /* active low */
	}
	lights_close(&l);
	for (int i = 0; i < 6; i++) {
		snprintf(path, sizeof path, "/sys/devices/platform/%s/%s/sim_gpio%d/value", dev, chip, i);
		assert_int_equal(read_str(path, val, sizeof val), 0);
		assert_string_equal(val, "1");
	}
	cfg_free(cfg);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup(test_open_set_close, setup),
		cmocka_unit_test_setup(test_active_low, setup),
		cmocka_unit_test_setup(test_backlight, setup),
		cmocka_unit_test_setup(test_backlight_gap_channel, setup),
		cmocka_unit_test_setup(test_chip_by_label_and_path, setup),
		cmocka_unit_test_setup(test_chip_missing, setup),
		cmocka_unit_test_setup(test_chip_permission, setup),
		cmocka_unit_test_setup(test_line_out_of_range, setup),
		cmocka_unit_test_setup(test_line_busy, setup),
		cmocka_unit_test_setup(test_config_errors, setup),
		cmocka_unit_test_setup(test_set_fails, setup),
		cmocka_unit_test_setup_teardown(test_gpio_sim, setup, sim_teardown),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
