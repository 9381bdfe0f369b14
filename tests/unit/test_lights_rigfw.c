/* test_lights_rigfw.c: the rigfw lights backend against rigfw-sim over its Unix socket:
 * exact masks, the interlock, the backlight, heartbeats, the board's watchdog, a simulator
 * killed mid-scan or fallen silent (clear errors within lights.timeout_ms, no silent resume),
 * reconnecting from lights-off, and close switching all off. Needs $SWATCH_BUILD/rigfw-sim;
 * skips, saying why, when it is not there. */
#include <errno.h>
#include <pthread.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "base/config.h"
#include "rig/rig.h"

#define TIMEOUT_MS 300
#define HEARTBEAT_MS 50

static char sim_bin[4096];
static int have_sim;
static char dir[256], sock_path[320], trace_path[320], device[400];
static pid_t sim_pid = -1;

static void msleep(int ms)
{
	struct timespec ts = { ms / 1000, (long)(ms % 1000) * 1000000L };
	while (nanosleep(&ts, &ts) < 0 && errno == EINTR)
		;
}

static long long now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

/* Starts rigfw-sim with extra arguments (NULL-terminated) and waits for its socket. */
static void sim_start(const char *arg, ...)
{
	const char *argv[16] = { sim_bin, "--socket", sock_path, "--trace", trace_path };
	int n = 5;
	va_list ap;
	va_start(ap, arg);
	for (const char *a = arg; a && n < 15; a = va_arg(ap, const char *))
		argv[n++] = a;
	va_end(ap);
	argv[n] = NULL;
	unlink(sock_path);
	sim_pid = fork();
	assert_true(sim_pid >= 0);
	if (sim_pid == 0) {
		execv(sim_bin, (char *const *)argv);
		_exit(127);
	}
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	strcpy(sa.sun_path, sock_path);
	for (int i = 0; i < 300; i++) {
		int fd = socket(AF_UNIX, SOCK_STREAM, 0);
		int ok = connect(fd, (struct sockaddr *)&sa, sizeof sa) == 0;
		close(fd);
		if (ok)
			return;
		msleep(10);
	}
	fail_msg("rigfw-sim did not start listening on %s", sock_path);
}

static void sim_kill(int sig)
{
	if (sim_pid > 0) {
		kill(sim_pid, sig);
		waitpid(sim_pid, NULL, 0);
	}
	sim_pid = -1;
}

static struct sw_config *make_cfg(const char *count, const char *backlight)
{
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { .msg = "" };
	char hb[16], to[16];
	snprintf(hb, sizeof hb, "%d", HEARTBEAT_MS);
	snprintf(to, sizeof to, "%d", TIMEOUT_MS);
	if (cfg_set(cfg, "lights.backend", "rigfw", &err) || cfg_set(cfg, "lights.device", device, &err) ||
	    cfg_set(cfg, "lights.heartbeat_ms", hb, &err) || cfg_set(cfg, "lights.timeout_ms", to, &err) ||
	    cfg_set(cfg, "lights.count", count, &err) || cfg_set(cfg, "lights.backlight", backlight, &err))
		fail_msg("config: %s", err.msg);
	return cfg;
}

static void open_lights(struct lights *l, const char *count, const char *backlight)
{
	struct sw_config *cfg = make_cfg(count, backlight);
	struct sw_err err = { .msg = "" };
	int rc = lights_open(l, cfg, NULL, &err);
	cfg_free(cfg);
	if (rc)
		fail_msg("lights_open: %s", err.msg);
}

/* The simulator's outputs as its trace last shows them: lights mask, backlight. */
static void sim_outputs(unsigned *lights, int *backlight)
{
	FILE *f = fopen(trace_path, "r");
	assert_non_null(f);
	double ms;
	unsigned li = 0;
	int bl = 0, sh = 0;
	unsigned a;
	int b, c;
	while (fscanf(f, "%lf lights=0x%x backlight=%d shutter=%d\n", &ms, &a, &b, &c) == 4) {
		/* every state the board ever drove: never two lights */
		assert_true((a & (a - 1)) == 0);
		li = a;
		bl = b;
		sh = c;
	}
	(void)sh;
	fclose(f);
	*lights = li;
	*backlight = bl;
}

static void assert_outputs(unsigned lights, int backlight)
{
	unsigned li;
	int bl;
	sim_outputs(&li, &bl);
	assert_int_equal(li, lights);
	assert_int_equal(bl, backlight);
}

#define NEED_SIM()                                                       \
	do {                                                             \
		if (!have_sim)                                           \
			skip();                                          \
	} while (0)

static int teardown(void **state)
{
	(void)state;
	sim_kill(SIGTERM);
	unlink(trace_path);
	return 0;
}

static void test_set_exact_masks(void **state)
{
	(void)state;
	NEED_SIM();
	sim_start(NULL);
	struct lights l;
	struct sw_err err = { .msg = "" };
	open_lights(&l, "6", "6");
	assert_outputs(0, 0);
	for (int k = 0; k < 6; k++) {
		assert_int_equal(lights_only(&l, k, &err), 0);
		assert_outputs(1u << k, 0);
		assert_int_equal(l.state, 1u << k);
	}
	/* the backlight alone, and beside one light */
	assert_int_equal(lights_set(&l, 1u << 6, &err), 0);
	assert_outputs(0, 1);
	assert_int_equal(lights_set(&l, (1u << 6) | (1u << 2), &err), 0);
	assert_outputs(1u << 2, 1);
	assert_int_equal(lights_heartbeat(&l, &err), 0);
	/* two lights: the board refuses, nothing changes */
	assert_int_equal(lights_set(&l, 0x3, &err), -1);
	assert_non_null(strstr(err.msg, "interlock"));
	assert_outputs(1u << 2, 1);
	assert_int_equal(l.state, (1u << 6) | (1u << 2));
	assert_int_equal(lights_all_off(&l, &err), 0);
	assert_outputs(0, 0);
	assert_int_equal(lights_only(&l, 4, &err), 0);
	lights_close(&l);
	assert_outputs(0, 0);
}

static void test_open_checks_board(void **state)
{
	(void)state;
	NEED_SIM();
	sim_start("--no-backlight", NULL);
	struct lights l;
	struct sw_err err = { .msg = "" };
	struct sw_config *cfg = make_cfg("8", "-1");
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_non_null(strstr(err.msg, "has 6 light channels"));
	cfg_free(cfg);
	cfg = make_cfg("6", "6");
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_non_null(strstr(err.msg, "no backlight"));
	cfg_free(cfg);
	/* a 3-light rig on the 6-light board; the backlight bit is not a channel here */
	open_lights(&l, "3", "-1");
	assert_int_equal(lights_only(&l, 2, &err), 0);
	assert_int_equal(lights_only(&l, 3, &err), -1);
	lights_close(&l);
	assert_outputs(0, 0);
}

static void test_bad_device(void **state)
{
	(void)state;
	const char *bad[] = { "", "serial:/dev/ttyACM0", "usb:xyz:1", "usb:1209", "usb:12345:1",
			      "usb:1209:0001:", "unix:" };
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
		struct sw_config *cfg = cfg_new();
		struct sw_err err = { .msg = "" };
		struct lights l;
		assert_int_equal(cfg_set(cfg, "lights.backend", "rigfw", &err), 0);
		assert_int_equal(cfg_set(cfg, "lights.device", bad[i], &err), 0);
		assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
		assert_non_null(strstr(err.msg, "lights.device"));
		cfg_free(cfg);
	}
	/* a socket nobody listens on, and a USB board that is not plugged in: clean errors */
	const char *absent[] = { "unix:/nonexistent/rigfw.sock", "usb:1209:0001:NO-SUCH-BOARD" };
	for (size_t i = 0; i < sizeof absent / sizeof *absent; i++) {
		struct sw_config *cfg = cfg_new();
		struct sw_err err = { .msg = "" };
		struct lights l;
		assert_int_equal(cfg_set(cfg, "lights.backend", "rigfw", &err), 0);
		assert_int_equal(cfg_set(cfg, "lights.device", absent[i], &err), 0);
		long long t0 = now_ms();
		assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
		assert_true(now_ms() - t0 < 2000);
		assert_non_null(strstr(err.msg, "rigfw board at "));
		print_message("  %s -> %s\n", absent[i], err.msg);
		lights_close(&l); /* safe on lights that failed to open */
		cfg_free(cfg);
	}
}

static void test_sim_killed_mid_scan(void **state)
{
	(void)state;
	NEED_SIM();
	sim_start(NULL);
	struct lights l;
	struct sw_err err = { .msg = "" };
	open_lights(&l, "6", "-1");
	assert_int_equal(lights_only(&l, 0, &err), 0);
	assert_int_equal(lights_heartbeat(&l, &err), 0);
	sim_kill(SIGKILL);

	long long t0 = now_ms();
	assert_int_equal(lights_heartbeat(&l, &err), -1);
	assert_true(now_ms() - t0 <= TIMEOUT_MS + 100);
	assert_non_null(strstr(err.msg, "rigfw board at unix:"));
	print_message("  heartbeat after kill -> %s\n", err.msg);
	/* the next light of the scan does not reconnect behind the daemon's back */
	t0 = now_ms();
	assert_int_equal(lights_only(&l, 1, &err), -1);
	assert_true(now_ms() - t0 <= TIMEOUT_MS + 100);
	assert_non_null(strstr(err.msg, "not connected"));
	/* lights off tries to reconnect: the simulator is still gone */
	assert_int_equal(lights_all_off(&l, &err), -1);
	assert_non_null(strstr(err.msg, "connecting"));
	/* the board comes back: lights off reconnects, the next scan works */
	sim_start(NULL);
	assert_int_equal(lights_all_off(&l, &err), 0);
	assert_int_equal(lights_only(&l, 1, &err), 0);
	assert_outputs(1u << 1, 0);
	lights_close(&l);
	assert_outputs(0, 0);
}

static void test_sim_silent(void **state)
{
	(void)state;
	NEED_SIM();
	sim_start("--mute-after", "3", NULL); /* HELLO, SET, HEARTBEAT, then nothing */
	struct lights l;
	struct sw_err err = { .msg = "" };
	open_lights(&l, "6", "-1");
	assert_int_equal(lights_only(&l, 5, &err), 0);
	assert_int_equal(lights_heartbeat(&l, &err), 0);
	long long t0 = now_ms();
	assert_int_equal(lights_heartbeat(&l, &err), -1);
	long long dt = now_ms() - t0;
	print_message("  silent board -> %s (after %lld ms)\n", err.msg, dt);
	assert_true(dt >= TIMEOUT_MS - 5 && dt <= TIMEOUT_MS + 100);
	assert_non_null(strstr(err.msg, "no reply to HEARTBEAT within 300 ms"));
	/* the board's own watchdog has switched the light off meanwhile, or soon will */
	msleep(400);
	assert_outputs(0, 0);
	t0 = now_ms();
	lights_close(&l);
	assert_true(now_ms() - t0 <= 2 * TIMEOUT_MS + 200);
}

static void test_watchdog(void **state)
{
	(void)state;
	NEED_SIM();
	sim_start(NULL);
	struct lights l;
	struct sw_err err = { .msg = "" };
	open_lights(&l, "6", "6");
	/* heartbeats keep a light on for as long as the scan runs */
	assert_int_equal(lights_only(&l, 3, &err), 0);
	for (int i = 0; i < 20; i++) {
		msleep(HEARTBEAT_MS);
		assert_int_equal(lights_heartbeat(&l, &err), 0);
	}
	assert_outputs(1u << 3, 0);
	/* a host that goes quiet: the board switches off (watchdog 4 x 50 or 50 + 300 ms) */
	msleep(500);
	assert_outputs(0, 0);
	assert_int_equal(lights_heartbeat(&l, &err), -1);
	assert_non_null(strstr(err.msg, "watchdog"));
	print_message("  quiet host -> %s\n", err.msg);
	assert_int_equal(lights_only(&l, 2, &err), -1);
	assert_non_null(strstr(err.msg, "watchdog"));
	/* lights off acknowledges it */
	assert_int_equal(lights_all_off(&l, &err), 0);
	assert_int_equal(lights_only(&l, 2, &err), 0);
	assert_outputs(1u << 2, 0);
	/* quiet while everything is off trips nothing */
	assert_int_equal(lights_all_off(&l, &err), 0);
	msleep(500);
	assert_int_equal(lights_only(&l, 0, &err), 0);
	lights_close(&l);
	assert_outputs(0, 0);
}

static void test_board_restarted(void **state)
{
	(void)state;
	NEED_SIM();
	sim_start(NULL);
	struct lights l;
	struct sw_err err = { .msg = "" };
	open_lights(&l, "6", "-1");
	assert_int_equal(lights_only(&l, 1, &err), 0);
	/* a restart between two heartbeats: a fresh board, same socket */
	sim_kill(SIGTERM);
	sim_start(NULL);
	assert_int_equal(lights_heartbeat(&l, &err), -1);
	print_message("  restarted board -> %s\n", err.msg);
	assert_int_equal(lights_all_off(&l, &err), 0);
	assert_int_equal(lights_only(&l, 4, &err), 0);
	assert_outputs(1u << 4, 0);
	lights_close(&l);
}

struct hb_thread {
	struct lights *l;
	volatile int stop;
	int ok, failed;
};

static void *heartbeats(void *arg)
{
	struct hb_thread *h = arg;
	while (!h->stop) {
		struct sw_err err;
		if (lights_heartbeat(h->l, &err))
			h->failed++;
		else
			h->ok++;
		msleep(2);
	}
	return NULL;
}

/* The event loop's heartbeats and the sequencer's sets come from two threads. */
static void test_two_threads(void **state)
{
	(void)state;
	NEED_SIM();
	sim_start(NULL);
	struct lights l;
	struct sw_err err = { .msg = "" };
	open_lights(&l, "6", "6");
	struct hb_thread h = { .l = &l };
	pthread_t th;
	assert_int_equal(pthread_create(&th, NULL, heartbeats, &h), 0);
	for (int i = 0; i < 300; i++) {
		uint32_t mask = i % 7 == 6 ? 1u << 6 : 1u << (i % 7);
		if (lights_set(&l, mask, &err))
			fail_msg("set %d: %s", i, err.msg);
		if (i % 3 == 0)
			msleep(1);
	}
	h.stop = 1;
	pthread_join(th, NULL);
	assert_int_equal(h.failed, 0);
	assert_true(h.ok > 0);
	print_message("  300 sets beside %d heartbeats\n", h.ok);
	lights_close(&l);
	assert_outputs(0, 0);
}

int main(void)
{
	const char *b = getenv("SWATCH_BUILD");
	snprintf(sim_bin, sizeof sim_bin, "%s/rigfw-sim", b && *b ? b : "build");
	have_sim = access(sim_bin, X_OK) == 0;
	if (!have_sim)
		printf("test_lights_rigfw: skipping the simulator tests: %s is not there "
		       "(build it with make firmware; set SWATCH_BUILD to the build dir)\n", sim_bin);
	signal(SIGPIPE, SIG_IGN);
	snprintf(dir, sizeof dir, "/tmp/swatch-rigfw-XXXXXX");
	if (!mkdtemp(dir)) {
		perror("mkdtemp");
		return 1;
	}
	snprintf(sock_path, sizeof sock_path, "%s/sim.sock", dir);
	snprintf(trace_path, sizeof trace_path, "%s/trace", dir);
	snprintf(device, sizeof device, "unix:%s", sock_path);

	const struct CMUnitTest tests[] = {
		cmocka_unit_test_teardown(test_set_exact_masks, teardown),
		cmocka_unit_test_teardown(test_open_checks_board, teardown),
		cmocka_unit_test_teardown(test_bad_device, teardown),
		cmocka_unit_test_teardown(test_sim_killed_mid_scan, teardown),
		cmocka_unit_test_teardown(test_sim_silent, teardown),
		cmocka_unit_test_teardown(test_watchdog, teardown),
		cmocka_unit_test_teardown(test_board_restarted, teardown),
		cmocka_unit_test_teardown(test_two_threads, teardown),
	};
	int rc = cmocka_run_group_tests(tests, NULL, NULL);
	unlink(sock_path);
	unlink(trace_path);
	rmdir(dir);
	return rc;
}
