/* swarm.c: many clients at once against swatchd, for the integration tests.
 *   swarm SOCKET N           N connections open together, each asks `status`; prints
 *                            "ok K refused R failed F" and exits 0 when K + R == N and F == 0
 *   swarm SOCKET N --noread  one client sends N `config` requests and never reads; prints
 *                            "dropped" when the daemon closed it (exit 0), else exit 1 */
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

int main(int argc, char **argv)
{
	if (argc < 3) {
		fprintf(stderr, "usage: swarm SOCKET N [--noread]\n");
		return 2;
	}
	int n = atoi(argv[2]);
	if (argc > 3 && !strcmp(argv[3], "--noread"))
		return noread(argv[1], n);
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
