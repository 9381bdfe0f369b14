/* rigfw_sim.c: rigfw-sim, the firmware core built for the host. It listens on a Unix stream
 * socket and speaks the board's protocol there, byte for byte what the board speaks over
 * USB bulk; its HAL drives no pins but can trace every output change with a timestamp.
 * One client at a time: a new connection replaces the old one, as a re-opened USB device
 * would. */
#include <errno.h>
#include <getopt.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include "rigfw_core.h"

struct sim {
	int client;
	FILE *trace;
	uint64_t t0;
	long mute_after;         /* replies to send before falling silent; -1 never */
	long replies;
	struct rigfw_core core;
};

static volatile sig_atomic_t quit;

static void on_signal(int sig)
{
	(void)sig;
	quit = 1;
}

static uint64_t mono_us(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

static uint32_t sim_now(const struct sim *s)
{
	return (uint32_t)(mono_us() - s->t0);
}

static void sim_outputs(void *ctx, uint32_t lights, uint8_t flags)
{
	struct sim *s = ctx;
	if (lights & (lights - 1)) {
		fprintf(stderr, "rigfw-sim: interlock violated: lights 0x%x\n", lights);
		abort();
	}
	if (s->trace) {
		uint64_t t = mono_us() - s->t0;
		fprintf(s->trace, "%llu.%03llu lights=0x%x backlight=%d shutter=%d\n",
			(unsigned long long)(t / 1000), (unsigned long long)(t % 1000), lights,
			!!(flags & RIGFW_OUT_BACKLIGHT), !!(flags & RIGFW_OUT_SHUTTER));
		fflush(s->trace);
	}
}

static void drop_client(struct sim *s)
{
	if (s->client >= 0)
		close(s->client);
	s->client = -1;
}

static int sim_tx(void *ctx, const uint8_t *frame, size_t len)
{
	struct sim *s = ctx;
	if (s->client < 0)
		return -1;
	if (s->mute_after >= 0 && s->replies >= s->mute_after)
		return 0; /* a board that stopped answering */
	s->replies++;
	while (len > 0) {
		ssize_t k = send(s->client, frame, len, MSG_NOSIGNAL);
		if (k < 0 && errno == EINTR)
			continue;
		if (k <= 0) {
			drop_client(s);
			return -1;
		}
		frame += k;
		len -= (size_t)k;
	}
	return 0;
}

static int listen_on(const char *path)
{
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	if (strlen(path) >= sizeof sa.sun_path) {
		fprintf(stderr, "rigfw-sim: socket path too long: %s\n", path);
		return -1;
	}
	strcpy(sa.sun_path, path);
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd < 0) {
		perror("rigfw-sim: socket");
		return -1;
	}
	unlink(path);
	if (bind(fd, (struct sockaddr *)&sa, sizeof sa) < 0 || listen(fd, 4) < 0) {
		fprintf(stderr, "rigfw-sim: %s: %s\n", path, strerror(errno));
		close(fd);
		return -1;
	}
	return fd;
}

static void usage(FILE *f)
{
	fprintf(f,
		"usage: rigfw-sim --socket PATH [--lights N] [--no-backlight] [--trace FILE]\n"
		"                 [--mute-after N]\n"
		"  --socket PATH    Unix socket to listen on (replaced if it exists)\n"
		"  --lights N       light channels, 1..32 (default 6)\n"
		"  --no-backlight   a board without the backlight channel\n"
		"  --trace FILE     append one line per output change: MS lights=0xM backlight=B shutter=S\n"
		"  --mute-after N   answer N frames, then fall silent (a board that hangs)\n");
}

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "socket", required_argument, NULL, 's' },
		{ "lights", required_argument, NULL, 'n' },
		{ "no-backlight", no_argument, NULL, 'B' },
		{ "trace", required_argument, NULL, 't' },
		{ "mute-after", required_argument, NULL, 'm' },
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	const char *path = NULL, *trace = NULL;
	struct rigfw_board board = { .nlights = 6, .backlight = 1 };
	struct sim s = { .client = -1, .mute_after = -1 };
	int o;
	char *end;
	long v;

	while ((o = getopt_long(argc, argv, "", opts, NULL)) != -1) {
		switch (o) {
		case 's': path = optarg; break;
		case 't': trace = optarg; break;
		case 'B': board.backlight = 0; break;
		case 'n':
			v = strtol(optarg, &end, 10);
			if (*end || v < 1 || v > 32) {
				fprintf(stderr, "rigfw-sim: --lights: want 1..32, not '%s'\n", optarg);
				return 2;
			}
			board.nlights = (uint8_t)v;
			break;
		case 'm':
			v = strtol(optarg, &end, 10);
			if (*end || v < 0) {
				fprintf(stderr, "rigfw-sim: --mute-after: want a count, not '%s'\n", optarg);
				return 2;
			}
			s.mute_after = v;
			break;
		case 'h': usage(stdout); return 0;
		default: usage(stderr); return 2;
		}
	}
	if (!path || optind != argc) {
		usage(stderr);
		return 2;
	}
	if (trace && !(s.trace = fopen(trace, "ae"))) {
		fprintf(stderr, "rigfw-sim: %s: %s\n", trace, strerror(errno));
		return 1;
	}

	struct sigaction sa = { .sa_handler = on_signal };
	sigaction(SIGTERM, &sa, NULL);
	sigaction(SIGINT, &sa, NULL);
	signal(SIGPIPE, SIG_IGN);

	int lfd = listen_on(path);
	if (lfd < 0)
		return 1;
	s.t0 = mono_us();
	struct rigfw_hal hal = { .ctx = &s, .outputs = sim_outputs, .tx = sim_tx };
	rigfw_core_init(&s.core, &hal, &board, sim_now(&s));
	fprintf(stderr, "rigfw-sim: listening on %s (%d lights%s)\n", path, board.nlights,
		board.backlight ? ", backlight" : "");

	while (!quit) {
		struct pollfd pf[2] = { { .fd = lfd, .events = POLLIN },
					{ .fd = s.client, .events = POLLIN } };
		int timeout = -1;
		uint32_t when;
		if (rigfw_core_next(&s.core, &when)) {
			int32_t d = (int32_t)(when - sim_now(&s));
			timeout = d <= 0 ? 0 : (d + 999) / 1000;
		}
		int r = poll(pf, s.client >= 0 ? 2 : 1, timeout);
		if (r < 0 && errno != EINTR) {
			perror("rigfw-sim: poll");
			break;
		}
		if (r > 0 && (pf[0].revents & POLLIN)) {
			int fd = accept4(lfd, NULL, NULL, SOCK_CLOEXEC);
			if (fd >= 0) {
				drop_client(&s);
				s.client = fd;
				rigfw_framer_init(&s.core.framer);
				continue;
			}
		}
		if (r > 0 && s.client >= 0 && (pf[1].revents & (POLLIN | POLLHUP | POLLERR))) {
			uint8_t buf[512];
			ssize_t k = read(s.client, buf, sizeof buf);
			if (k > 0)
				rigfw_core_rx(&s.core, buf, (size_t)k, sim_now(&s));
			else if (k == 0 || errno != EINTR)
				drop_client(&s); /* host gone: the watchdog will switch off */
		}
		rigfw_core_tick(&s.core, sim_now(&s));
	}

	drop_client(&s);
	close(lfd);
	unlink(path);
	if (s.trace)
		fclose(s.trace);
	return 0;
}
