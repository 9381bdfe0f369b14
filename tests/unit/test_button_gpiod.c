/* test_button_gpiod.c: the gpiod scan button against wrapped libgpiod calls: the exact request,
 * and the debounce fed with fake event timestamps (bounce bursts give one press). */
#include <errno.h>
#include <fcntl.h>
#include <gpiod.h>
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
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
	assert_int_equal(pipe(F.pipefd), 0);
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	close(F.pipefd[0]);
	close(F.pipefd[1]);
	return 0;
}

static struct sw_config *mkcfg(const char *key, ...)
{
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	assert_int_equal(cfg_set(cfg, "button.backend", "gpiod", &err), 0);
	assert_int_equal(cfg_set(cfg, "button.line", "4", &err), 0);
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

static void open_ok(struct button *b, struct sw_config *cfg)
{
	struct sw_err err = { 0 };
	if (button_open(b, cfg, &err))
		fail_msg("button_open: %s", err.msg);
	F.log[0] = '\0';
}

/* ---- tests ---------------------------------------------------------------------------- */

static void test_open_close(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg(NULL);
	struct button b;
	struct sw_err err = { 0 };
	assert_int_equal(button_open(&b, cfg, &err), 0);
	/* type 6 = both edges; flags 4 = active low (the default: the button pulls low) */
	expect_log("chip_open_by_name gpiochip0\nget_line 4\n"
		   "request line=4 consumer=swatchd type=6 flags=4 default=0\nevent_get_fd 4\n");
	assert_int_equal(button_fd(&b), F.pipefd[0]);
	assert_true(fcntl(F.pipefd[0], F_GETFL) & O_NONBLOCK);
	button_close(&b);
	expect_log("release 4\nchip_close\n");
	assert_int_equal(button_fd(&b), -1);
	cfg_free(cfg);
}

static void test_flags(void **state)
{
	(void)state;
	static const struct {
		const char *active_low, *bias;
		int flags;
	} cases[] = {
		{ "false", "as-is", 0 },
		{ "true", "pull-up", 4 | 32 },
		{ "false", "pull-down", 16 },
		{ "true", "disable", 4 | 8 },
	};
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		F.log[0] = '\0';
		struct sw_config *cfg = mkcfg("button.active_low", cases[i].active_low,
					      "button.bias", cases[i].bias, "button.chip", "/dev/gpiochip1",
					      NULL);
		struct button b;
		struct sw_err err = { 0 };
		assert_int_equal(button_open(&b, cfg, &err), 0);
		char want[256];
		snprintf(want, sizeof want, "chip_open /dev/gpiochip1\nget_line 4\n"
			 "request line=4 consumer=swatchd type=6 flags=%d default=0\nevent_get_fd 4\n",
			 cases[i].flags);
		expect_log(want);
		button_close(&b);
		cfg_free(cfg);
	}
}

static void test_bounce_burst_is_one_press(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg(NULL); /* debounce 50 ms */
	struct button b;
	struct sw_err err = { 0 };
	open_ok(&b, cfg);
	assert_int_equal(button_read(&b, &err), 0); /* nothing queued */

	/* the press: contacts bounce for 12 ms */
	fake_gpiod_edge('R', 1000.0);
	fake_gpiod_edge('F', 1000.4);
	fake_gpiod_edge('R', 1001.1);
	fake_gpiod_edge('F', 1003.0);
	fake_gpiod_edge('R', 1004.2);
	fake_gpiod_edge('F', 1008.0);
	fake_gpiod_edge('R', 1012.0);
	assert_int_equal(button_read(&b, &err), 1);
	/* held for 300 ms, then let go: that burst holds rising edges too, and is no press */
	fake_gpiod_edge('F', 1300.0);
	fake_gpiod_edge('R', 1301.0);
	fake_gpiod_edge('F', 1302.5);
	fake_gpiod_edge('R', 1340.0);
	fake_gpiod_edge('F', 1341.0);
	assert_int_equal(button_read(&b, &err), 0);
	/* a burst longer than the debounce time is still one press: each edge is < 50 ms apart */
	fake_gpiod_edge('R', 2000.0);
	for (int i = 1; i <= 10; i++)
		fake_gpiod_edge(i % 2 ? 'F' : 'R', 2000.0 + 40.0 * i);
	assert_int_equal(button_read(&b, &err), 1);
	assert_int_equal(button_read(&b, &err), 0);
	button_close(&b);
	cfg_free(cfg);
}

static void test_burst_split_across_reads(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg(NULL);
	struct button b;
	struct sw_err err = { 0 };
	open_ok(&b, cfg);
	fake_gpiod_edge('R', 500.0);
	assert_int_equal(button_read(&b, &err), 1);
	fake_gpiod_edge('F', 501.0);
	fake_gpiod_edge('R', 502.0);
	assert_int_equal(button_read(&b, &err), 0);
	fake_gpiod_edge('F', 530.0);
	assert_int_equal(button_read(&b, &err), 0);
	/* 50 ms of quiet exactly: a new press */
	fake_gpiod_edge('R', 580.0);
	assert_int_equal(button_read(&b, &err), 1);
	/* 49.9 ms after the last edge: bounce */
	fake_gpiod_edge('F', 700.0);
	fake_gpiod_edge('R', 749.9);
	assert_int_equal(button_read(&b, &err), 0);
	button_close(&b);
	cfg_free(cfg);
}

static void test_many_events_in_one_read(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg(NULL);
	struct button b;
	struct sw_err err = { 0 };
	open_ok(&b, cfg);
	/* 40 bouncing edges (more than one read holds), then quiet */
	for (int i = 0; i < 40; i++)
		fake_gpiod_edge(i % 2 ? 'F' : 'R', 100.0 + i);
	F.reads = 0;
	assert_int_equal(button_read(&b, &err), 1);
	assert_int_equal(F.qhead, F.qtail); /* all consumed */
	assert_int_equal(F.reads, 3);       /* 16 + 16 + 8 */
	button_close(&b);
	cfg_free(cfg);
}

static void test_no_debounce(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg("button.debounce_ms", "0", NULL);
	struct button b;
	struct sw_err err = { 0 };
	open_ok(&b, cfg);
	fake_gpiod_edge('R', 10.0);
	assert_int_equal(button_read(&b, &err), 1);
	fake_gpiod_edge('F', 10.1);
	assert_int_equal(button_read(&b, &err), 0);
	fake_gpiod_edge('R', 10.2);
	assert_int_equal(button_read(&b, &err), 1);
	button_close(&b);
	cfg_free(cfg);
}

static void test_clock_step_back(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg(NULL);
	struct button b;
	struct sw_err err = { 0 };
	open_ok(&b, cfg);
	fake_gpiod_edge('R', 100000.0);
	fake_gpiod_edge('F', 100100.0);
	assert_int_equal(button_read(&b, &err), 1);
	fake_gpiod_edge('R', 5000.0); /* the clock went back: not swallowed */
	assert_int_equal(button_read(&b, &err), 1);
	button_close(&b);
	cfg_free(cfg);
}

static void test_read_error(void **state)
{
	(void)state;
	struct sw_config *cfg = mkcfg(NULL);
	struct button b;
	struct sw_err err = { 0 };
	open_ok(&b, cfg);
	F.read_errno = EIO;
	assert_int_equal(button_read(&b, &err), -1);
	assert_string_equal(err.msg, "button: gpiochip0 line 4: reading events: Input/output error");
	F.read_errno = EINTR;
	assert_int_equal(button_read(&b, &err), 0);
	button_close(&b);
	cfg_free(cfg);
}

static void test_open_errors(void **state)
{
	(void)state;
	struct button b;
	struct sw_err err = { 0 };
	struct sw_config *cfg = mkcfg("button.line", "-1", NULL);
	assert_int_equal(button_open(&b, cfg, &err), -1);
	assert_string_equal(err.msg, "button (gpiod): button.line is not set: give the line offset "
				     "of the button");
	expect_log("");
	cfg_free(cfg);

	cfg = mkcfg("button.chip", "nochip", NULL);
	F.name_errno = ENOENT;
	F.label_errno = ENOENT;
	assert_int_equal(button_open(&b, cfg, &err), -1);
	assert_non_null(strstr(err.msg, "GPIO chip 'nochip' not found"));
	expect_log("chip_open_by_name nochip\nchip_open_by_label nochip\n");
	cfg_free(cfg);
	F.name_errno = F.label_errno = 0;

	cfg = mkcfg("button.line", "60", NULL);
	assert_int_equal(button_open(&b, cfg, &err), -1);
	assert_string_equal(err.msg, "button (gpiod): button.line: gpiochip0 has no line 60: "
				     "Invalid argument");
	expect_log("chip_open_by_name gpiochip0\nget_line 60\nchip_close\n");
	cfg_free(cfg);

	cfg = mkcfg(NULL);
	F.request_errno = EBUSY;
	F.used_offset = 4;
	F.used_by = "swatchd";
	assert_int_equal(button_open(&b, cfg, &err), -1);
	assert_string_equal(err.msg, "button (gpiod): gpiochip0 line 4 is busy: used by 'swatchd'");
	expect_log("chip_open_by_name gpiochip0\nget_line 4\n"
		   "request line=4 consumer=swatchd type=6 flags=4 default=0\n"
		   "is_used 4\nconsumer 4\nchip_close\n");
	assert_false(F.chip_open);
	assert_false(F.requested);
	cfg_free(cfg);

	F.request_errno = EINVAL; /* e.g. a bias flag on a kernel older than 5.5 */
	F.used_offset = -1;
	cfg = mkcfg("button.bias", "pull-up", NULL);
	assert_int_equal(button_open(&b, cfg, &err), -1);
	assert_string_equal(err.msg, "button (gpiod): gpiochip0 line 4: requesting edge events: "
				     "Invalid argument");
	cfg_free(cfg);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup_teardown(test_open_close, setup, teardown),
		cmocka_unit_test_setup_teardown(test_flags, setup, teardown),
		cmocka_unit_test_setup_teardown(test_bounce_burst_is_one_press, setup, teardown),
		cmocka_unit_test_setup_teardown(test_burst_split_across_reads, setup, teardown),
		cmocka_unit_test_setup_teardown(test_many_events_in_one_read, setup, teardown),
		cmocka_unit_test_setup_teardown(test_no_debounce, setup, teardown),
		cmocka_unit_test_setup_teardown(test_clock_step_back, setup, teardown),
		cmocka_unit_test_setup_teardown(test_read_error, setup, teardown),
		cmocka_unit_test_setup_teardown(test_open_errors, setup, teardown),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
