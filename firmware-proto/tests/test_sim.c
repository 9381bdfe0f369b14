/* test_sim.c: the rigfw-sim binary over its Unix socket, in real time: a session, lights,
 * a timed sequence checked against the simulator's trace, the watchdog, reconnecting, a
 * simulator that falls silent, and a clean exit on SIGTERM. */
#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "fwtest.h"
#include "rigfw_proto.h"

static const char *sim_bin;
static char dir[256], sock_path[300], trace_path[300];

static void msleep(int ms)
{
	struct timespec ts = { ms / 1000, (long)(ms % 1000) * 1000000L };
	while (nanosleep(&ts, &ts) < 0 && errno == EINTR)
		;
}

static pid_t sim_start(const char *extra)
{
	unlink(sock_path);
	unlink(trace_path);
	pid_t pid = fork();
	if (pid == 0) {
		const char *argv[8] = { sim_bin, "--socket", sock_path, "--trace", trace_path };
		int n = 5;
		if (extra) {
			argv[n++] = "--mute-after";
			argv[n++] = extra;
		}
		argv[n] = NULL;
		execv(sim_bin, (char *const *)argv);
		_exit(127);
	}
	return pid;
}

static int sim_connect(void)
{
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	strcpy(sa.sun_path, sock_path);
	for (int i = 0; i < 200; i++) {
		int fd = socket(AF_UNIX, SOCK_STREAM, 0);
		if (connect(fd, (struct sockaddr *)&sa, sizeof sa) == 0)
			return fd;
		close(fd);
		msleep(10);
	}
	return -1;
}

static int sim_stop(pid_t pid)
{
	int st;
	kill(pid, SIGTERM);
	if (waitpid(pid, &st, 0) != pid)
		return -1;
	return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

static uint8_t next_seq;

/* One command, one reply within timeout_ms. Returns the reply's status, or -1. */
static int call(int fd, struct rigfw_msg *m, struct rigfw_msg *r, int timeout_ms)
{
	uint8_t buf[RIGFW_MAX_FRAME];
	struct rigfw_msg dummy;
	if (!r)
		r = &dummy;
	m->seq = ++next_seq;
	int n = rigfw_encode(m, buf, sizeof buf);
	if (n < 0 || send(fd, buf, (size_t)n, MSG_NOSIGNAL) != n)
		return -1;
	struct rigfw_framer fr;
	rigfw_framer_init(&fr);
	for (;;) {
		struct pollfd pf = { .fd = fd, .events = POLLIN };
		if (poll(&pf, 1, timeout_ms) <= 0)
			return -1;
		uint8_t in[256];
		ssize_t k = read(fd, in, sizeof in);
		if (k <= 0)
			return -1;
		size_t used = 0;
		for (;;) {
			struct rigfw_frame f;
			int got;
			used += rigfw_framer_feed(&fr, in + used, (size_t)k - used, &f, &got);
			if (!got)
				break;
			if (rigfw_decode(&f, r) == 0 && r->seq == m->seq)
				return r->status;
		}
	}
}

static int simple(int fd, uint8_t cmd)
{
	struct rigfw_msg m = { .cmd = cmd };
	return call(fd, &m, NULL, 1000);
}

static int hello(int fd, uint16_t wd)
{
	struct rigfw_msg m = { .cmd = RIGFW_CMD_HELLO, .u.hello.watchdog_ms = wd };
	return call(fd, &m, NULL, 1000);
}

static int set(int fd, uint32_t lights, uint8_t flags)
{
	struct rigfw_msg m = { .cmd = RIGFW_CMD_SET, .u.set = { lights, flags } };
	return call(fd, &m, NULL, 1000);
}

struct tline {
	double ms;
	unsigned lights;
	int backlight, shutter;
};

static int read_trace(struct tline *out, int max)
{
	FILE *f = fopen(trace_path, "r");
	int n = 0;
	if (!f)
		return -1;
	while (n < max && fscanf(f, "%lf lights=0x%x backlight=%d shutter=%d\n", &out[n].ms,
				 &out[n].lights, &out[n].backlight, &out[n].shutter) == 4)
		n++;
	fclose(f);
	return n;
}

static void test_sim_session(void)
{
	pid_t pid = sim_start(NULL);
	int fd = sim_connect();
	CHECK(fd >= 0);
	struct rigfw_msg m = { .cmd = RIGFW_CMD_HELLO, .u.hello.watchdog_ms = 2000 }, r;
	CHECK_EQ(call(fd, &m, &r, 1000), RIGFW_OK);
	CHECK_EQ(r.u.hello_reply.nlights, 6);
	CHECK_EQ(r.u.hello_reply.backlight, 1);
	for (int k = 0; k < 6; k++) {
		CHECK_EQ(set(fd, 1u << k, 0), RIGFW_OK);
		struct rigfw_msg s = { .cmd = RIGFW_CMD_STATUS };
		CHECK_EQ(call(fd, &s, &r, 1000), RIGFW_OK);
		CHECK_EQ(r.u.status.lights, 1u << k);
		CHECK_EQ(r.u.status.state, RIGFW_ST_ON);
	}
	CHECK_EQ(set(fd, 0x11, 0), RIGFW_E_INTERLOCK);
	CHECK_EQ(simple(fd, RIGFW_CMD_HEARTBEAT), RIGFW_OK);
	CHECK_EQ(set(fd, 0, RIGFW_OUT_BACKLIGHT), RIGFW_OK);
	CHECK_EQ(simple(fd, RIGFW_CMD_ALL_OFF), RIGFW_OK);

	/* a timed sequence: 3 lights x 40 ms, shutter at 10 ms for 10 ms */
	struct rigfw_msg q = { .cmd = RIGFW_CMD_RUN_SEQ };
	q.u.seq.shutter_pulse_ms = 10;
	q.u.seq.nsteps = 3;
	for (int i = 0; i < 3; i++)
		q.u.seq.steps[i] = (struct rigfw_seq_step){ (uint8_t)(i + 1), 40, 10 };
	CHECK_EQ(call(fd, &q, NULL, 1000), RIGFW_OK);
	int idle = 0;
	for (int i = 0; i < 100 && !idle; i++) {
		msleep(10);
		struct rigfw_msg s = { .cmd = RIGFW_CMD_STATUS };
		CHECK_EQ(call(fd, &s, &r, 1000), RIGFW_OK);
		idle = r.u.status.state == RIGFW_ST_IDLE;
	}
	CHECK(idle);
	close(fd);
	CHECK_EQ(sim_stop(pid), 0);
	struct stat sb;
	CHECK(stat(sock_path, &sb) < 0); /* removed at exit */

	struct tline tl[128];
	int n = read_trace(tl, 128);
	CHECK(n > 0);
	int first = -1;
	for (int i = 0; i < n; i++) {
		CHECK((tl[i].lights & (tl[i].lights - 1)) == 0);
		if (tl[i].lights == 2 && i > 0 && tl[i - 1].lights != 2)
			first = i; /* the last switch to light 1: the sequence's first step */
	}
	/* the sequence's 3 steps: light, shutter on, shutter off, (break, light, ...), off */
	CHECK(first >= 0);
	CHECK(n >= first + 12);
	double t0 = tl[first].ms;
	const double at[12] = { 0, 10, 20, 40, 40, 50, 60, 80, 80, 90, 100, 120 };
	const unsigned li[12] = { 2, 2, 2, 0, 4, 4, 4, 0, 8, 8, 8, 0 };
	const int sh[12] = { 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0 };
	for (int i = 0; i < 12; i++) {
		CHECK_EQ(tl[first + i].lights, li[i]);
		CHECK_EQ(tl[first + i].shutter, sh[i]);
		double err = tl[first + i].ms - t0 - at[i];
		CHECK(err > -2.0 && err < 25.0); /* real time on a shared machine: loose */
	}
}

static void test_sim_watchdog_and_reconnect(void)
{
	pid_t pid = sim_start(NULL);
	int fd = sim_connect();
	CHECK(fd >= 0);
	CHECK_EQ(hello(fd, 100), RIGFW_OK);
	CHECK_EQ(set(fd, 1, 0), RIGFW_OK);
	msleep(250);
	CHECK_EQ(simple(fd, RIGFW_CMD_HEARTBEAT), RIGFW_E_TRIPPED);
	CHECK_EQ(set(fd, 0, 0), RIGFW_OK);
	CHECK_EQ(set(fd, 1, 0), RIGFW_OK);
	/* the host goes away with a light on: the watchdog switches it off */
	close(fd);
	msleep(250);
	fd = sim_connect();
	CHECK(fd >= 0);
	struct rigfw_msg s = { .cmd = RIGFW_CMD_STATUS }, r;
	CHECK_EQ(call(fd, &s, &r, 1000), RIGFW_OK);
	CHECK_EQ(r.u.status.state, RIGFW_ST_TRIPPED);
	CHECK_EQ(r.u.status.lights, 0);
	CHECK_EQ(hello(fd, 1000), RIGFW_OK);
	CHECK_EQ(set(fd, 1u << 5, 0), RIGFW_OK);
	/* a second connection takes over from the first */
	int fd2 = sim_connect();
	CHECK(fd2 >= 0);
	CHECK_EQ(simple(fd2, RIGFW_CMD_HEARTBEAT), RIGFW_OK);
	close(fd2);
	close(fd);
	CHECK_EQ(sim_stop(pid), 0);
}

static void test_sim_mute(void)
{
	pid_t pid = sim_start("2");
	int fd = sim_connect();
	CHECK(fd >= 0);
	CHECK_EQ(hello(fd, 1000), RIGFW_OK);
	CHECK_EQ(set(fd, 1, 0), RIGFW_OK);
	struct rigfw_msg s = { .cmd = RIGFW_CMD_STATUS };
	CHECK_EQ(call(fd, &s, NULL, 200), -1);
	close(fd);
	CHECK_EQ(sim_stop(pid), 0);
}

void sim_tests(const char *path)
{
	sim_bin = path;
	if (access(sim_bin, X_OK) != 0) {
		printf("FAIL sim tests: %s is not there\n", sim_bin);
		fw_failed++;
		return;
	}
	snprintf(dir, sizeof dir, "/tmp/rigfw-test-XXXXXX");
	if (!mkdtemp(dir)) {
		printf("FAIL sim tests: mkdtemp\n");
		fw_failed++;
		return;
	}
	snprintf(sock_path, sizeof sock_path, "%s/sim.sock", dir);
	snprintf(trace_path, sizeof trace_path, "%s/trace", dir);
	RUN(test_sim_session);
	RUN(test_sim_watchdog_and_reconnect);
	RUN(test_sim_mute);
	unlink(sock_path);
	unlink(trace_path);
	rmdir(dir);
}
