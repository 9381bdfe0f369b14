/* test_control.c: swatchd's control on its real loop, server, jobs and protocol over the mock
 * rig, with fsync(2) wrapped: setting a scan up (its folder and first scan.json, written with
 * fsync) runs on a worker, so while that fsync is held other clients' requests are answered;
 * the scan's reply comes once it is done, before the state event, and no fsync of the whole
 * scan runs on the loop thread. A shutdown during the setup waits for it and records the scan
 * interrupted, lights off. The daemon's sources are included (static functions, context). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <poll.h>
#include <pthread.h>
#include <time.h>

#include "../../daemon/control.c"
#include "../../daemon/jobs.c"
#include "../../daemon/loop.c"
#include "../../daemon/protocol.c"
#include "../../daemon/server.c"
#include "../../daemon/library.c"
#include "../../daemon/resolve.c"

#include "synthscan.h"
#include "testutil.h"
#include "base/json.h"

/* ---- fsync, wrapped --------------------------------------------------------------------- */

static pthread_t loop_thread;
static pthread_mutex_t fs_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t fs_cond = PTHREAD_COND_INITIALIZER;
static int hold;          /* a worker's fsync of a scan.json waits while set */
static int held;          /* fsyncs waiting (or that waited) */
static int loop_fsyncs;   /* fsyncs called on the loop thread */

int __real_fsync(int fd);
int __wrap_fsync(int fd)
{
	char link[64], path[4096];
	snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
	ssize_t n = readlink(link, path, sizeof path - 1);
	path[n > 0 ? n : 0] = '\0';
	pthread_mutex_lock(&fs_lock);
	if (pthread_equal(pthread_self(), loop_thread)) {
		loop_fsyncs++;
	} else if (hold && strstr(path, "/scan.json.tmp.")) {
		held++;
		pthread_cond_broadcast(&fs_cond);
		struct timespec until;
		clock_gettime(CLOCK_REALTIME, &until);
		until.tv_sec += 20; /* never forever, whatever the test does */
		while (hold && pthread_cond_timedwait(&fs_cond, &fs_lock, &until) == 0)
			;
	}
	pthread_mutex_unlock(&fs_lock);
	return __real_fsync(fd);
}

static void set_hold(int on)
{
	pthread_mutex_lock(&fs_lock);
	hold = on;
	if (on)
		held = 0;
	pthread_cond_broadcast(&fs_cond);
	pthread_mutex_unlock(&fs_lock);
}

static int held_now(void)
{
	pthread_mutex_lock(&fs_lock);
	int h = held;
	pthread_mutex_unlock(&fs_lock);
	return h;
}

/* ---- the daemon ------------------------------------------------------------------------- */

static struct swatchd D;
static char sock_path[4096], scans[4096];

static void stop_now(struct loop *l, void *user)
{
	(void)user;
	loop_stop(l);
}

/* One dispatch round, waiting up to 1 ms for something to happen. */
static void round_1ms(void)
{
	struct sw_err err;
	loop_timer(D.loop, 0.001, stop_now, NULL);
	assert_int_equal(loop_run(D.loop, &err), 0);
}

static void set(const char *key, const char *value)
{
	struct sw_err err;
	if (cfg_set(D.cfg, key, value, &err))
		fail_msg("%s", err.msg);
}

static void daemon_up(const char *tag)
{
	struct sw_err err = { 0 };
	char dir[4096], replay[4096], state[4096];
	snprintf(dir, sizeof dir, "%s", tu_tmpdir(tag));
	snprintf(replay, sizeof replay, "%s/replay", dir);
	snprintf(scans, sizeof scans, "%s/scans", dir);
	snprintf(state, sizeof state, "%s/state", dir);
	snprintf(sock_path, sizeof sock_path, "%s/s.sock", dir);
	struct tscan_opts so;
	tscan_opts_default(&so);
	if (tscan_write(replay, &so, &err))
		fail_msg("%s", err.msg);
	memset(&D, 0, sizeof D);
	D.cfg = cfg_new();
	set("socket.path", sock_path);
	set("scan.dir", scans);
	set("camera.replay", replay);
	set("daemon.state_dir", state);
	set("scan.settle_ms", "0");
	set("scan.solve", "false");
	D.loop = loop_new(&err);
	assert_non_null(D.loop);
	D.jobs = jobs_new(D.loop, &err);
	assert_non_null(D.jobs);
	D.srv = server_open(D.loop, D.cfg, protocol_line, &D, &err);
	if (!D.srv)
		fail_msg("%s", err.msg);
	D.started = time(NULL);
	control_rig_open(&D);
	for (int i = 0; i < 5000 && D.task; i++)
		round_1ms();
	assert_null(D.task);
	assert_true(D.lights_st.ok && D.camera_st.ok);
}

static void daemon_down(void)
{
	jobs_free(D.jobs);
	control_rig_close(&D);
	server_close(D.srv);
	loop_free(D.loop);
	cfg_free(D.cfg);
}

/* ---- clients ---------------------------------------------------------------------------- */

struct peer {
	int fd;
	char buf[1 << 16];
	size_t len;
};

static void peer_dial(struct peer *p)
{
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	snprintf(a.sun_path, sizeof a.sun_path, "%s", sock_path);
	p->len = 0;
	p->fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
	assert_true(p->fd >= 0);
	assert_int_equal(connect(p->fd, (struct sockaddr *)&a, sizeof a), 0);
}

static void peer_send(struct peer *p, const char *text)
{
	assert_int_equal(send(p->fd, text, strlen(text), MSG_NOSIGNAL), (ssize_t)strlen(text));
}

/* The next complete line from p as JSON, or NULL when none has arrived yet. */
static json_t *peer_line(struct peer *p)
{
	ssize_t r;
	while (p->len < sizeof p->buf && (r = recv(p->fd, p->buf + p->len, sizeof p->buf - p->len, 0)) > 0)
		p->len += (size_t)r;
	char *nl = memchr(p->buf, '\n', p->len);
	if (!nl)
		return NULL;
	json_t *j = json_loadb(p->buf, (size_t)(nl - p->buf), 0, NULL);
	assert_non_null(j);
	size_t used = (size_t)(nl - p->buf) + 1;
	memmove(p->buf, nl + 1, p->len - used);
	p->len -= used;
	return j;
}

/* Runs rounds until p has a line; fails after about 10 s. */
static json_t *await_line(struct peer *p)
{
	for (int i = 0; i < 10000; i++) {
		json_t *j = peer_line(p);
		if (j)
			return j;
		round_1ms();
	}
	fail_msg("no line from the daemon within 10 s");
	return NULL;
}

/* Lines from p until one has member key equal to value; the others are dropped. */
static json_t *await_member(struct peer *p, const char *key, const char *value)
{
	for (int i = 0; i < 200; i++) {
		json_t *j = await_line(p);
		const char *v = json_string_value(json_object_get(j, key));
		if (v && !strcmp(v, value))
			return j;
		json_decref(j);
	}
	fail_msg("no line with %s = %s", key, value);
	return NULL;
}

static int is_reply(const json_t *j, int id)
{
	return json_integer_value(json_object_get(j, "id")) == id && json_object_get(j, "ok");
}

static void test_scan_setup_runs_on_a_worker(void **state)
{
	(void)state;
	daemon_up("control-setup");
	struct peer a, b;
	peer_dial(&a);
	peer_dial(&b);
	peer_send(&a, "{\"id\":1,\"cmd\":\"subscribe\"}\n");
	json_t *j = await_line(&a);
	assert_true(is_reply(j, 1));
	json_decref(j);
	loop_fsyncs = 0;

	set_hold(1);
	peer_send(&a, "{\"id\":2,\"cmd\":\"scan\",\"label\":\"held\"}\n");
	for (int i = 0; i < 10000 && !held_now(); i++)
		round_1ms();
	assert_true(held_now() > 0); /* the setup waits in its fsync, on a worker */
	/* Meanwhile the loop answers others, and the scan has no reply yet. */
	peer_send(&b, "{\"id\":3,\"cmd\":\"status\"}\n");
	j = await_line(&b);
	assert_true(is_reply(j, 3));
	assert_string_equal(json_string_value(json_object_get(j, "state")), "idle");
	json_decref(j);
	assert_null(peer_line(&a));
	peer_send(&b, "{\"id\":4,\"cmd\":\"scan\"}\n"); /* waits for the rig, then refused busy */

	set_hold(0);
	j = await_line(&a);
	assert_true(is_reply(j, 2));
	assert_true(json_is_true(json_object_get(j, "ok")));
	const char *id = json_string_value(json_object_get(j, "scan"));
	assert_non_null(strstr(id, "-held"));
	char dir[4200];
	snprintf(dir, sizeof dir, "%s/%s", scans, id);
	assert_string_equal(json_string_value(json_object_get(j, "dir")), dir);
	int steps = (int)json_integer_value(json_object_get(j, "steps"));
	assert_true(steps >= 6);
	json_decref(j);
	/* The state event comes after the reply. */
	j = await_line(&a);
	assert_string_equal(json_string_value(json_object_get(j, "event")), "state");
	assert_string_equal(json_string_value(json_object_get(j, "state")), "capturing");
	json_decref(j);
	j = await_line(&b);
	assert_true(is_reply(j, 4));
	assert_string_equal(json_string_value(json_object_get(json_object_get(j, "error"), "code")), "busy");
	json_decref(j);

	j = await_member(&a, "event", "done");
	assert_int_equal(json_integer_value(json_object_get(j, "frames")), steps);
	json_decref(j);
	for (int i = 0; i < 5000 && D.seq; i++)
		round_1ms();
	assert_null(D.seq);
	/* Frames and every scan.json of the scan were synced, none on the loop. */
	assert_int_equal(loop_fsyncs, 0);
	json_t *m;
	struct sw_err err;
	char path[4300];
	snprintf(path, sizeof path, "%s/scan.json", dir);
	assert_int_equal(sw_json_load(path, &m, &err), 0);
	assert_string_equal(json_string_value(json_object_get(m, "status")), "done");
	json_decref(m);
	close(a.fd);
	close(b.fd);
	daemon_down();
}

static void fail_late(struct loop *l, void *user)
{
	(void)l;
	(void)user;
	fail_msg("the loop did not stop within 20 s of the shutdown");
}

static void test_shutdown_during_setup(void **state)
{
	(void)state;
	daemon_up("control-stop");
	struct peer a;
	peer_dial(&a);
	set_hold(1);
	peer_send(&a, "{\"id\":1,\"cmd\":\"subscribe\"}\n{\"id\":2,\"cmd\":\"scan\"}\n");
	for (int i = 0; i < 10000 && !held_now(); i++)
		round_1ms();
	assert_true(held_now() > 0);
	control_shutdown(&D); /* SIGTERM now: the loop runs on until the setup is recorded */
	set_hold(0);
	struct sw_err err;
	int guard = loop_timer(D.loop, 20, fail_late, NULL);
	assert_int_equal(loop_run(D.loop, &err), 0); /* returns once the job has ended */
	loop_timer_cancel(D.loop, guard);
	assert_null(D.seq);
	assert_int_equal(D.lights.state, 0);
	json_t *j = await_member(&a, "event", "error");
	json_t *e = json_object_get(j, "error");
	assert_string_equal(json_string_value(json_object_get(e, "code")), "interrupted");
	const char *id = json_string_value(json_object_get(j, "scan"));
	char path[4300];
	snprintf(path, sizeof path, "%s/%s/scan.json", scans, id);
	json_t *m;
	assert_int_equal(sw_json_load(path, &m, &err), 0);
	assert_string_equal(json_string_value(json_object_get(m, "status")), "interrupted");
	json_decref(m);
	json_decref(j);
	close(a.fd);
	daemon_down();
}

int main(void)
{
	loop_thread = pthread_self();
	sw_log_init(SW_LOG_STDERR, SW_LOG_WARN, "test_control");
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_scan_setup_runs_on_a_worker),
		cmocka_unit_test(test_shutdown_during_setup),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
