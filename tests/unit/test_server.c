/* test_server.c: swatchd's socket server on its event loop, round by round: one client's
 * pipelined burst is served a bounded number of lines per round (LINES_PER_TURN) while another
 * client's single request is answered in the first round; a burst ended by the peer's shutdown
 * (last line without newline) is served to its end and then closed; a connect storm is
 * accepted ACCEPTS_PER_TURN a round. The daemon's sources are included to reach the limits. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <poll.h>

#include "../../daemon/loop.c"
#include "../../daemon/server.c"

#include "testutil.h"
#include "base/config.h"

#define MAX_SEEN 512

/* What the line callback saw: the client's serial and the request's id, in order. */
struct seen {
	unsigned long serial[MAX_SEEN];
	long id[MAX_SEEN];
	int n;
};

static void on_line(void *user, struct client *c, const char *line, size_t len)
{
	struct seen *s = user;
	(void)len;
	json_t *j = json_loads(line, 0, NULL);
	assert_non_null(j);
	assert_true(s->n < MAX_SEEN);
	s->serial[s->n] = c->serial;
	s->id[s->n] = (long)json_integer_value(json_object_get(j, "id"));
	s->n++;
	json_t *r = json_pack("{s:O,s:b}", "id", json_object_get(j, "id"), "ok", 1);
	server_send(c, r);
	json_decref(r);
	json_decref(j);
}

static void stop_now(struct loop *l, void *user)
{
	(void)user;
	loop_stop(l);
}

/* Runs exactly one dispatch round (a timer armed before the run goes off in the first). */
static void one_round(struct loop *l)
{
	struct sw_err err;
	loop_timer(l, 0, stop_now, NULL);
	assert_int_equal(loop_run(l, &err), 0);
}

struct fixture {
	struct sw_config *cfg;
	struct loop *loop;
	struct server *srv;
	struct seen seen;
	char path[256];
};

static void setup(struct fixture *f, const char *tag)
{
	struct sw_err err;
	memset(f, 0, sizeof *f);
	snprintf(f->path, sizeof f->path, "%s/s.sock", tu_tmpdir(tag));
	f->cfg = cfg_new();
	assert_int_equal(cfg_set(f->cfg, "socket.path", f->path, &err), 0);
	assert_int_equal(cfg_set(f->cfg, "socket.max_clients", "100", &err), 0);
	f->loop = loop_new(&err);
	assert_non_null(f->loop);
	f->srv = server_open(f->loop, f->cfg, on_line, &f->seen, &err);
	if (!f->srv)
		fail_msg("server_open: %s", err.msg);
}

static void teardown(struct fixture *f)
{
	server_close(f->srv);
	loop_free(f->loop);
	cfg_free(f->cfg);
}

static int dial(const char *path)
{
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	snprintf(a.sun_path, sizeof a.sun_path, "%s", path);
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	assert_true(fd >= 0);
	assert_int_equal(connect(fd, (struct sockaddr *)&a, sizeof a), 0);
	return fd;
}

static void send_all(int fd, const char *text)
{
	size_t len = strlen(text);
	assert_int_equal(send(fd, text, len, MSG_NOSIGNAL), (ssize_t)len);
}

/* The requests {"id": from}..{"id": to - 1}, one a line. */
static char *burst(int from, int to)
{
	size_t cap = (size_t)(to - from) * 16 + 1, len = 0;
	char *b = malloc(cap);
	assert_non_null(b);
	for (int i = from; i < to; i++)
		len += (size_t)snprintf(b + len, cap - len, "{\"id\":%d}\n", i);
	return b;
}

static int count_for(const struct seen *s, unsigned long serial)
{
	int n = 0;
	for (int i = 0; i < s->n; i++)
		n += s->serial[i] == serial;
	return n;
}

/* Replies read back from fd until EOF or none for a while; returns how many lines. */
static int read_replies(int fd, int want_eof, int *eof)
{
	char buf[65536];
	int lines = 0;
	*eof = 0;
	for (;;) {
		struct pollfd p = { fd, POLLIN, 0 };
		if (poll(&p, 1, want_eof ? 2000 : 50) <= 0)
			return lines;
		ssize_t r = recv(fd, buf, sizeof buf, 0);
		if (r <= 0) {
			*eof = r == 0;
			return lines;
		}
		for (ssize_t i = 0; i < r; i++)
			lines += buf[i] == '\n';
	}
}

static void test_burst_is_served_in_turns(void **state)
{
	(void)state;
	struct fixture f;
	setup(&f, "server-turns");
	int a = dial(f.path);
	one_round(f.loop);
	assert_int_equal(server_clients(f.srv), 1);
	unsigned long sa = f.srv->clients->serial; /* the newest is listed first */
	int b = dial(f.path);
	one_round(f.loop);
	assert_int_equal(server_clients(f.srv), 2);
	unsigned long sb = f.srv->clients->serial;

	const int total = 100;
	char *req = burst(0, total);
	send_all(a, req);
	free(req);
	send_all(b, "{\"id\":1000}\n");
	one_round(f.loop);
	assert_int_equal(count_for(&f.seen, sb), 1);
	assert_int_equal(count_for(&f.seen, sa), LINES_PER_TURN);

	int rounds = 1;
	while (count_for(&f.seen, sa) < total && rounds < 100) {
		one_round(f.loop);
		rounds++;
		assert_true(count_for(&f.seen, sa) <= rounds * LINES_PER_TURN);
	}
	assert_int_equal(count_for(&f.seen, sa), total);
	assert_int_equal(rounds, (total + LINES_PER_TURN - 1) / LINES_PER_TURN);
	/* In order, each once. */
	for (int i = 0, k = 0; i < f.seen.n; i++)
		if (f.seen.serial[i] == sa)
			assert_int_equal(f.seen.id[i], k++);
	int eof;
	assert_int_equal(read_replies(a, 0, &eof), total);
	assert_int_equal(read_replies(b, 0, &eof), 1);
	/* Reads resume once the backlog is served: a next request is answered. */
	send_all(a, "{\"id\":500}\n");
	one_round(f.loop);
	assert_int_equal(f.seen.id[f.seen.n - 1], 500);
	close(a);
	close(b);
	teardown(&f);
}

static void test_burst_then_shutdown(void **state)
{
	(void)state;
	struct fixture f;
	setup(&f, "server-eof");
	int a = dial(f.path);
	one_round(f.loop);
	assert_int_equal(server_clients(f.srv), 1);
	const int total = 3 * LINES_PER_TURN + 5;
	char *req = burst(0, total - 1);
	send_all(a, req);
	free(req);
	send_all(a, "{\"id\":9999}"); /* the last line has no newline */
	shutdown(a, SHUT_WR);
	int rounds = 0;
	while (server_clients(f.srv) > 0 && rounds < 50) {
		one_round(f.loop);
		rounds++;
	}
	assert_int_equal(server_clients(f.srv), 0);
	assert_int_equal(f.seen.n, total);
	assert_int_equal(f.seen.id[total - 1], 9999);
	assert_true(rounds >= total / LINES_PER_TURN);
	int eof;
	assert_int_equal(read_replies(a, 1, &eof), total);
	assert_true(eof);
	close(a);
	teardown(&f);
}

static void test_connect_storm_in_turns(void **state)
{
	(void)state;
	struct fixture f;
	setup(&f, "server-accept");
	const int n = 2 * ACCEPTS_PER_TURN + 3;
	int fds[2 * ACCEPTS_PER_TURN + 3];
	for (int i = 0; i < n; i++)
		fds[i] = dial(f.path);
	one_round(f.loop);
	assert_int_equal(server_clients(f.srv), ACCEPTS_PER_TURN);
	one_round(f.loop);
	assert_int_equal(server_clients(f.srv), 2 * ACCEPTS_PER_TURN);
	one_round(f.loop);
	assert_int_equal(server_clients(f.srv), n);
	for (int i = 0; i < n; i++)
		close(fds[i]);
	for (int r = 0; r < 10 && server_clients(f.srv) > 0; r++)
		one_round(f.loop);
	assert_int_equal(server_clients(f.srv), 0);
	teardown(&f);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_burst_is_served_in_turns),
		cmocka_unit_test(test_burst_then_shutdown),
		cmocka_unit_test(test_connect_storm_in_turns),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
