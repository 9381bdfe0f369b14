/* swarm.c: many clients at once against swatchd, for the integration tests.
 *   swarm SOCKET N           N connections open together, each asks `status`; prints
 *                            "ok K refused R failed F" and exits 0 when K + R == N and F == 0
 *   swarm SOCKET N --noread  one client sends N `config` requests and never reads; prints
 *                            "dropped" when the daemon closed it (exit 0), else exit 1
 *   swarm SOCKET N --connect-close
 *                            N connections one after another, each closed at once (every
 *                            third after sending half a request); prints "connected N failed F"
 *   swarm SOCKET BYTES --longline
 *                            one client sends BYTES without a newline, expects line_too_long
 *                            while the line is still open, then ends it and expects its next
 *                            request answered; prints "refused answered" (exit 0)
 *   swarm SOCKET N --subscribe
 *                            N clients subscribe, then wait (up to 60 s) for the end of the
 *                            next scan (a done or error event); prints "subscribed S ended E" */
#include <errno.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

static int dial(const char *path)
{
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	snprintf(a.sun_path, sizeof a.sun_path, "%s", path);
	int fd = socket(AF_UNIX, SOCK_STREAM, 0);
	if (fd < 0 || connect(fd, (struct sockaddr *)&a, sizeof a) < 0) {
		fprintf(stderr, "swarm: connect %s: %s\n", path, strerror(errno));
		if (fd >= 0)
			close(fd);
		return -1;
	}
	return fd;
}

/* Reads one line (up to size) with a timeout in ms. Returns its length, 0 on EOF, -1. */
static int read_line(int fd, char *buf, size_t size, int ms)
{
	size_t n = 0;
	while (n + 1 < size) {
		struct pollfd p = { fd, POLLIN, 0 };
		if (poll(&p, 1, ms) <= 0)
			return -1;
		ssize_t r = recv(fd, buf + n, 1, 0);
		if (r <= 0)
			return r == 0 ? 0 : -1;
		if (buf[n] == '\n') {
			buf[n] = '\0';
			return (int)n;
		}
		n++;
	}
	return -1;
}

static int noread(const char *path, int n)
{
	int fd = dial(path);
	if (fd < 0)
		return 1;
	struct timeval tv = { 2, 0 };
	setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
	const char *req = "{\"id\":1,\"cmd\":\"config\"}\n";
	for (int i = 0; i < n; i++)
		if (send(fd, req, strlen(req), MSG_NOSIGNAL) < 0)
			break; /* the daemon already closed us */
	/* Never read replies; wait for the daemon to drop the connection (EOF after what was
	 * already in our receive buffer, or a reset). */
	for (int t = 0; t < 100; t++) {
		char buf[65536];
		struct pollfd p = { fd, POLLIN, 0 };
		usleep(50000);
		if (t < 20)
			continue; /* give the daemon time to fill its queue */
		if (poll(&p, 1, 0) > 0) {
			ssize_t r;
			while ((r = recv(fd, buf, sizeof buf, MSG_DONTWAIT)) > 0)
				;
			if (r == 0 || (r < 0 && errno == ECONNRESET)) {
				printf("dropped\n");
				close(fd);
				return 0;
			}
		}
	}
	printf("not dropped\n");
	close(fd);
	return 1;
}

static int connect_close(const char *path, int n)
{
	int failed = 0;
	for (int i = 0; i < n; i++) {
		int fd = dial(path);
		if (fd < 0) {
			failed++;
			continue;
		}
		if (i % 3 == 2 && send(fd, "{\"id\":1,\"cmd\"", 14, MSG_NOSIGNAL) < 0)
			failed++;
		close(fd);
	}
	printf("connected %d failed %d\n", n - failed, failed);
	return failed ? 1 : 0;
}

static int longline(const char *path, long bytes)
{
	int fd = dial(path);
	if (fd < 0)
		return 1;
	char chunk[65536];
	memset(chunk, 'a', sizeof chunk);
	for (long sent = 0; sent < bytes;) {
		size_t n = bytes - sent < (long)sizeof chunk ? (size_t)(bytes - sent) : sizeof chunk;
		ssize_t w = send(fd, chunk, n, MSG_NOSIGNAL);
		if (w <= 0) {
			fprintf(stderr, "swarm: sending the long line: %s\n", strerror(errno));
			return 1;
		}
		sent += w;
	}
	char line[65536];
	int len = read_line(fd, line, sizeof line, 5000);
	if (len <= 0 || !strstr(line, "\"line_too_long\"")) {
		printf("no line_too_long while the line was open: %s\n", len > 0 ? line : "no reply");
		return 1;
	}
	const char *req = "\n{\"id\":2,\"cmd\":\"status\"}\n";
	if (send(fd, req, strlen(req), MSG_NOSIGNAL) < 0)
		return 1;
	len = read_line(fd, line, sizeof line, 5000);
	if (len <= 0 || strncmp(line, "{\"id\":2,\"ok\":true", 17)) {
		printf("refused, then not answered: %s\n", len > 0 ? line : "no reply");
		return 1;
	}
	close(fd);
	printf("refused answered\n");
	return 0;
}

static int subscribe(const char *path, int n)
{
	struct pollfd *p = calloc((size_t)n, sizeof *p);
	int subscribed = 0, ended = 0;
	for (int i = 0; i < n; i++) {
		p[i].fd = dial(path);
		p[i].events = POLLIN;
		const char *req = "{\"id\":1,\"cmd\":\"subscribe\"}\n";
		char line[65536];
		if (p[i].fd >= 0 && send(p[i].fd, req, strlen(req), MSG_NOSIGNAL) > 0 &&
		    read_line(p[i].fd, line, sizeof line, 5000) > 0 && strstr(line, "\"ok\":true"))
			subscribed++;
		else if (p[i].fd >= 0) {
			close(p[i].fd);
			p[i].fd = -1;
		}
	}
	printf("subscribed %d\n", subscribed);
	fflush(stdout);
	struct timespec t0, now;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	while (ended < subscribed) {
		clock_gettime(CLOCK_MONOTONIC, &now);
		if (now.tv_sec - t0.tv_sec > 60)
			break;
		if (poll(p, (nfds_t)n, 1000) <= 0)
			continue;
		for (int i = 0; i < n; i++) {
			if (p[i].fd < 0 || !(p[i].revents & (POLLIN | POLLHUP)))
				continue;
			char line[65536];
			int len = read_line(p[i].fd, line, sizeof line, 1000);
			if (len <= 0) {
				close(p[i].fd);
				p[i].fd = -1;
				continue;
			}
			if (strstr(line, "\"event\":\"done\"") || strstr(line, "\"event\":\"error\"")) {
				ended++;
				close(p[i].fd);
				p[i].fd = -1;
			}
		}
	}
	for (int i = 0; i < n; i++)
		if (p[i].fd >= 0)
			close(p[i].fd);
	free(p);
	printf("subscribed %d ended %d\n", subscribed, ended);
	return subscribed == n && ended == n ? 0 : 1;
}

int main(int argc, char **argv)
{
	if (argc < 3) {
		fprintf(stderr, "usage: swarm SOCKET N [--noread|--connect-close|--longline|--subscribe]\n");
		return 2;
	}
	int n = atoi(argv[2]);
	if (argc > 3 && !strcmp(argv[3], "--noread"))
		return noread(argv[1], n);
	if (argc > 3 && !strcmp(argv[3], "--connect-close"))
		return connect_close(argv[1], n);
	if (argc > 3 && !strcmp(argv[3], "--longline"))
		return longline(argv[1], atol(argv[2]));
	if (argc > 3 && !strcmp(argv[3], "--subscribe"))
		return subscribe(argv[1], n);
	int *fds = calloc((size_t)n, sizeof *fds);
	for (int i = 0; i < n; i++)
		fds[i] = dial(argv[1]);
	for (int i = 0; i < n; i++) {
		char req[64];
		snprintf(req, sizeof req, "{\"id\":%d,\"cmd\":\"status\"}\n", i + 1);
		if (fds[i] >= 0 && send(fds[i], req, strlen(req), MSG_NOSIGNAL) < 0) {
			/* a refused client may already be closed */
		}
	}
	int ok = 0, refused = 0, failed = 0;
	for (int i = 0; i < n; i++) {
		char line[65536], want[32];
		if (fds[i] < 0) {
			failed++;
			continue;
		}
		int len = read_line(fds[i], line, sizeof line, 5000);
		snprintf(want, sizeof want, "{\"id\":%d,\"ok\":true", i + 1);
		if (len > 0 && !strncmp(line, want, strlen(want)))
			ok++;
		else if (len > 0 && strstr(line, "\"too_many_clients\""))
			refused++;
		else {
			fprintf(stderr, "swarm: client %d: %s\n", i + 1, len > 0 ? line : "no reply");
			failed++;
		}
		close(fds[i]);
	}
	free(fds);
	printf("ok %d refused %d failed %d\n", ok, refused, failed);
	return failed == 0 && ok + refused == n ? 0 : 1;
}
