/* daemon_load_bench.c: swatchd on the mock rig under the load of issue 10: 200 clients
 * subscribed to events, a client that never reads, a 4 MiB line with no newline, connect/close
 * in a row and scan/cancel pairs, all at once. Prints the latency of `status` (p50, p99, max)
 * idle and under that load, the daemon's peak RSS (VmHWM), its fd count before and after, and
 * its overhead per shot on the mock rig (rig.trace_times: from a capture returning to the
 * next light switched). Timings only: nothing here fails on a slow machine. */
#include <dirent.h>
#include <errno.h>
#include <ftw.h>
#include <limits.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "synth/synth.h"

#define SUBSCRIBERS 200
#define LOAD_SECONDS 6.0
#define LONG_LINE (4L << 20)

static char tmp[] = "/tmp/swatch-bench.XXXXXX";
static char sock[sizeof(((struct sockaddr_un *)0)->sun_path)];
static pid_t daemon_pid;
static volatile int stop;

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int dial(void)
{
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	snprintf(a.sun_path, sizeof a.sun_path, "%s", sock);
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd >= 0 && connect(fd, (struct sockaddr *)&a, sizeof a) == 0)
		return fd;
	if (fd >= 0)
		close(fd);
	return -1;
}

/* A connection that reads whole lines. */
struct conn {
	int fd;
	char buf[1 << 17];
	size_t len;
};

static int conn_line(struct conn *c, char *out, size_t size, int ms)
{
	for (;;) {
		char *nl = memchr(c->buf, '\n', c->len);
		if (nl) {
			size_t n = (size_t)(nl - c->buf);
			snprintf(out, size, "%.*s", (int)(n < size ? n : size - 1), c->buf);
			memmove(c->buf, nl + 1, c->len - n - 1);
			c->len -= n + 1;
			return 1;
		}
		if (c->len == sizeof c->buf)
			c->len = 0; /* a line longer than we keep: drop it */
		struct pollfd p = { c->fd, POLLIN, 0 };
		if (poll(&p, 1, ms) <= 0)
			return -1;
		ssize_t r = recv(c->fd, c->buf + c->len, sizeof c->buf - c->len, 0);
		if (r <= 0)
			return -1;
		c->len += (size_t)r;
	}
}

/* Sends one request and waits for its reply (events skipped). Returns the seconds taken,
 * or -1; the reply goes into out. */
static double ask(struct conn *c, int id, const char *cmd, char *out, size_t size)
{
	char req[128], want[32];
	snprintf(req, sizeof req, "{\"id\":%d,\"cmd\":\"%s\"}\n", id, cmd);
	snprintf(want, sizeof want, "{\"id\":%d,", id);
	double t0 = now();
	if (send(c->fd, req, strlen(req), MSG_NOSIGNAL) < 0)
		return -1;
	while (conn_line(c, out, size, 10000) > 0)
		if (!strncmp(out, want, strlen(want)))
			return now() - t0;
	return -1;
}

static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static void print_lat(const char *what, double *v, int n)
{
	if (n == 0) {
		printf("%-34s no samples\n", what);
		return;
	}
	qsort(v, (size_t)n, sizeof *v, cmp_dbl);
	printf("%-34s %6d samples  p50 %8.3f ms  p99 %8.3f ms  max %8.3f ms\n", what, n,
	       v[n / 2] * 1e3, v[(int)(n * 0.99)] * 1e3, v[n - 1] * 1e3);
}

static int count_fds(pid_t pid)
{
	char path[64];
	snprintf(path, sizeof path, "/proc/%d/fd", (int)pid);
	DIR *d = opendir(path);
	int n = 0;
	if (!d)
		return -1;
	struct dirent *e;
	while ((e = readdir(d)))
		n += e->d_name[0] != '.';
	closedir(d);
	return n;
}

static long status_kib(pid_t pid, const char *key)
{
	char path[64], line[256];
	snprintf(path, sizeof path, "/proc/%d/status", (int)pid);
	FILE *f = fopen(path, "r");
	long v = -1;
	size_t n = strlen(key);
	while (f && fgets(line, sizeof line, f))
		if (!strncmp(line, key, n) && line[n] == ':')
			v = strtol(line + n + 1, NULL, 10);
	if (f)
		fclose(f);
	return v;
}

/* ---- the load ------------------------------------------------------------------------- */

static long events_read, noread_sent, connects, pairs, pair_refusals;

static void *subscribers(void *arg)
{
	(void)arg;
	struct pollfd p[SUBSCRIBERS];
	for (int i = 0; i < SUBSCRIBERS; i++) {
		p[i].fd = dial();
		p[i].events = POLLIN;
		const char *req = "{\"id\":1,\"cmd\":\"subscribe\"}\n";
		if (p[i].fd >= 0 && send(p[i].fd, req, strlen(req), MSG_NOSIGNAL) < 0) {
			close(p[i].fd);
			p[i].fd = -1;
		}
	}
	char buf[65536];
	while (!stop) {
		if (poll(p, SUBSCRIBERS, 100) <= 0)
			continue;
		for (int i = 0; i < SUBSCRIBERS; i++)
			if (p[i].fd >= 0 && (p[i].revents & POLLIN)) {
				ssize_t r = recv(p[i].fd, buf, sizeof buf, MSG_DONTWAIT);
				for (ssize_t k = 0; k < r; k++)
					events_read += buf[k] == '\n';
			}
	}
	for (int i = 0; i < SUBSCRIBERS; i++)
		if (p[i].fd >= 0)
			close(p[i].fd);
	return NULL;
}

static void *noread(void *arg)
{
	(void)arg;
	while (!stop) {
		int fd = dial();
		if (fd < 0)
			return NULL;
		struct timeval tv = { 0, 200000 };
		setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
		const char *sub = "{\"id\":1,\"cmd\":\"subscribe\"}\n", *req = "{\"id\":2,\"cmd\":\"config\"}\n";
		send(fd, sub, strlen(sub), MSG_NOSIGNAL);
		/* Never reads; the daemon drops it once socket.max_queue is waiting. */
		while (!stop && send(fd, req, strlen(req), MSG_NOSIGNAL) > 0)
			noread_sent++;
		close(fd);
	}
	return NULL;
}

static void *longline(void *arg)
{
	(void)arg;
	static char chunk[65536];
	memset(chunk, 'a', sizeof chunk);
	while (!stop) {
		int fd = dial();
		if (fd < 0)
			return NULL;
		for (long sent = 0; sent < LONG_LINE && !stop;) {
			ssize_t w = send(fd, chunk, sizeof chunk, MSG_NOSIGNAL);
			if (w <= 0)
				break;
			sent += w;
			char sink[4096];
			while (recv(fd, sink, sizeof sink, MSG_DONTWAIT) > 0)
				; /* the line_too_long reply */
		}
		close(fd);
	}
	return NULL;
}

static void *connect_close(void *arg)
{
	(void)arg;
	while (!stop) {
		for (int i = 0; i < 500 && !stop; i++) {
			int fd = dial();
			if (fd >= 0) {
				close(fd);
				connects++;
			}
		}
		usleep(1000);
	}
	return NULL;
}

static void *scan_cancel(void *arg)
{
	(void)arg;
	struct conn *c = calloc(1, sizeof *c);
	c->fd = dial();
	char line[65536];
	for (int id = 1; !stop && c->fd >= 0; id += 2) {
		if (ask(c, id, "scan", line, sizeof line) < 0)
			break;
		if (!strstr(line, "\"ok\":true"))
			pair_refusals++; /* busy: the last scan had not ended yet */
		usleep(20000);
		if (ask(c, id + 1, "cancel", line, sizeof line) < 0)
			break;
		pairs++;
		usleep(30000);
	}
	if (c->fd >= 0)
		close(c->fd);
	free(c);
	return NULL;
}

/* ---- the daemon ----------------------------------------------------------------------- */

static int start_daemon(const char *exe)
{
	char o[8][PATH_MAX + 32];
	snprintf(o[0], sizeof o[0], "socket.path=%s", sock);
	snprintf(o[1], sizeof o[1], "scan.dir=%s/scans", tmp);
	snprintf(o[2], sizeof o[2], "camera.replay=%s/replay", tmp);
	snprintf(o[3], sizeof o[3], "daemon.state_dir=%s/state", tmp);
	snprintf(o[4], sizeof o[4], "rig.trace=%s/trace", tmp);
	char log[PATH_MAX];
	snprintf(log, sizeof log, "%s/log", tmp);
	daemon_pid = fork();
	if (daemon_pid == 0) {
		FILE *f = freopen(log, "w", stderr);
		(void)f;
		execl(exe, exe, "--foreground", "-o", o[0], "-o", o[1], "-o", o[2], "-o", o[3], "-o", o[4],
		      "-o", "rig.trace_times=true", "-o", "scan.settle_ms=0", "-o", "scan.solve=false",
		      "-o", "socket.max_clients=400", "-o", "socket.max_queue=262144",
		      "-o", "camera.latency_ms=5", "-o", "daemon.log_level=warn", (char *)NULL);
		_exit(127);
	}
	for (int i = 0; i < 200; i++) {
		int fd = dial();
		if (fd >= 0) {
			close(fd);
			return 0;
		}
		usleep(25000);
	}
	return -1;
}

/* Waits for the daemon to be idle (no scan). */
static void wait_idle(struct conn *c, int *id)
{
	char line[65536];
	for (int i = 0; i < 500; i++) {
		if (ask(c, (*id)++, "status", line, sizeof line) > 0 && strstr(line, "\"state\":\"idle\""))
			return;
		usleep(10000);
	}
}

/* The trace's gaps from "downloaded ..." to the next "lights ...". */
static void shot_overhead(void)
{
	char path[PATH_MAX], line[256];
	snprintf(path, sizeof path, "%s/trace", tmp);
	FILE *f = fopen(path, "r");
	if (!f)
		return;
	static double gaps[100000];
	int n = 0;
	double done = -1;
	while (fgets(line, sizeof line, f) && n < 100000) {
		char *t = strstr(line, " t=");
		if (!t)
			continue;
		double ts = strtod(t + 3, NULL);
		if (!strncmp(line, "downloaded ", 11))
			done = ts;
		else if (!strncmp(line, "lights ", 7) && done >= 0) {
			gaps[n++] = ts - done;
			done = -1;
		} else if (!strncmp(line, "capture ", 8))
			done = -1;
	}
	fclose(f);
	print_lat("overhead per shot (capture->light)", gaps, n);
}

static int rm_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	return remove(path);
}

int main(int argc, char **argv)
{
	(void)argc;
	char exe[PATH_MAX + 16], self[PATH_MAX];
	ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
	if (n <= 0)
		return 1;
	self[n] = '\0';
	*strrchr(self, '/') = '\0';
	snprintf(exe, sizeof exe, "%s/../swatchd", self);
	if (access(exe, X_OK)) {
		fprintf(stderr, "%s: %s is not built\n", argv[0], exe);
		return 1;
	}
	if (!mkdtemp(tmp))
		return 1;
	snprintf(sock, sizeof sock, "%s/swatchd.sock", tmp);
	signal(SIGPIPE, SIG_IGN);
	struct synth_opts so;
	synth_opts_default(&so);
	char replay[PATH_MAX];
	snprintf(replay, sizeof replay, "%s/replay", tmp);
	struct sw_err err;
	if (synth_scan(replay, &so, &err)) {
		fprintf(stderr, "synth: %s\n", err.msg);
		return 1;
	}
	if (start_daemon(exe)) {
		fprintf(stderr, "swatchd did not start (log in %s/log)\n", tmp);
		return 1;
	}
	printf("swatchd on the mock rig: %dx%d 16-bit PNG frames, %d lights + dark, frames checked, "
	       "camera latency 5 ms, settle 0\n", so.w, so.h, so.lights);
	struct conn *probe = calloc(1, sizeof *probe);
	probe->fd = dial();
	char line[65536];
	int id = 1;
	ask(probe, id++, "status", line, sizeof line);
	int fd0 = count_fds(daemon_pid);
	long rss0 = status_kib(daemon_pid, "VmRSS");

	/* Idle: status latency, and three complete scans for the per-shot overhead. */
	static double lat[200000];
	int nl = 0;
	for (int i = 0; i < 1000; i++) {
		double t = ask(probe, id++, "status", line, sizeof line);
		if (t >= 0)
			lat[nl++] = t;
	}
	print_lat("status, idle", lat, nl);
	for (int k = 0; k < 3; k++) {
		ask(probe, id++, "scan", line, sizeof line);
		wait_idle(probe, &id);
	}
	shot_overhead();

	/* Under load. */
	pthread_t th[5];
	void *(*fn[5])(void *) = { subscribers, noread, longline, connect_close, scan_cancel };
	for (int i = 0; i < 5; i++)
		pthread_create(&th[i], NULL, fn[i], NULL);
	usleep(300000); /* the subscribers connect */
	nl = 0;
	double t0 = now();
	while (now() - t0 < LOAD_SECONDS && nl < 200000) {
		double t = ask(probe, id++, "status", line, sizeof line);
		if (t >= 0)
			lat[nl++] = t;
		usleep(1000);
	}
	long hwm = status_kib(daemon_pid, "VmHWM");
	stop = 1;
	for (int i = 0; i < 5; i++)
		pthread_join(th[i], NULL);
	print_lat("status, under load", lat, nl);
	printf("load for %.0f s: %d subscribers read %ld events; %ld connect/close; %ld scan/cancel "
	       "pairs (%ld refused busy); the non-reader queued %ld requests; 4 MiB lines\n",
	       LOAD_SECONDS, SUBSCRIBERS, events_read, connects, pairs, pair_refusals, noread_sent);
	wait_idle(probe, &id);
	usleep(200000);
	int fd1 = count_fds(daemon_pid);
	long rss1 = status_kib(daemon_pid, "VmRSS");
	printf("daemon memory: VmRSS %ld KiB at start, VmHWM %ld KiB under load, VmRSS %ld KiB after\n",
	       rss0, hwm, rss1);
	printf("daemon fds (one client connected): %d before, %d after%s\n", fd0, fd1,
	       fd0 == fd1 ? "" : "  <- LEAK");
	close(probe->fd);
	free(probe);
	kill(daemon_pid, SIGTERM);
	int st;
	waitpid(daemon_pid, &st, 0);
	if (nftw(tmp, rm_one, 16, FTW_DEPTH | FTW_PHYS))
		fprintf(stderr, "could not remove %s\n", tmp);
	return 0;
}
