/* main.c: swatchd's entry point: arguments, configuration, the modules' init in order
 * (log, loop, jobs, server, rig, signals) and their fini in reverse. Without --foreground it
 * detaches and the parent exits once the socket listens (or with the reason it could not).
 * Socket activation and sd_notify (READY, STATUS, STOPPING, watchdog) are in sdnotify.c. */
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/signalfd.h>
#include <sys/stat.h>
#include <unistd.h>

#include "control.h"
#include "protocol.h"
#include "sdnotify.h"
#include "swatchd.h"
#include "base/log.h"

static void usage(FILE *f)
{
	fprintf(f, "usage: swatchd [-c FILE] [-o section.key=value]... [--foreground]\n"
		   "  -c, --config FILE     configuration (default: built-in defaults)\n"
		   "  -o, --set KEY=VALUE   override a key after loading (repeatable)\n"
		   "  -f, --foreground      stay in the foreground, log to stderr\n"
		   "  -h, --help            this text\n");
}

static void on_signal(struct loop *l, int fd, uint32_t events, void *user)
{
	(void)l;
	(void)events;
	struct swatchd *d = user;
	struct signalfd_siginfo si;
	while (read(fd, &si, sizeof si) == (ssize_t)sizeof si) {
		switch (si.ssi_signo) {
		case SIGTERM:
		case SIGINT:
			LOG_I("signal %s from pid %u: stopping", strsignal((int)si.ssi_signo), si.ssi_pid);
			control_shutdown(d);
			break;
		case SIGHUP:
			LOG_I("SIGHUP: reloading the configuration");
			control_reload(d);
			break;
		}
	}
}

/* The socket passed by socket activation (listen_fd >= 0), else socket.path. */
static struct server *start_server(struct swatchd *d, int listen_fd, struct sw_err *err)
{
	if (listen_fd >= 0)
		return server_adopt(d->loop, listen_fd, d->cfg, protocol_line, d, err);
	return server_open(d->loop, d->cfg, protocol_line, d, err);
}

/* Detaches; the parent waits on a pipe for "ok" or the error text. Returns the fd the child
 * reports readiness on (-1 in the foreground). */
static int daemonize(void)
{
	int p[2];
	if (pipe2(p, O_CLOEXEC) < 0) {
		perror("swatchd: pipe");
		exit(1);
	}
	pid_t pid = fork();
	if (pid < 0) {
		perror("swatchd: fork");
		exit(1);
	}
	if (pid > 0) {
		close(p[1]);
		char buf[600];
		ssize_t n = read(p[0], buf, sizeof buf - 1);
		if (n > 2 && !strncmp(buf, "ok", 2))
			exit(0);
		buf[n > 0 ? n : 0] = '\0';
		fprintf(stderr, "swatchd: %s\n", n > 0 ? buf : "failed to start");
		exit(1);
	}
	close(p[0]);
	setsid();
	int null = open("/dev/null", O_RDWR);
	if (null >= 0) {
		dup2(null, 0);
		dup2(null, 1);
		dup2(null, 2);
		if (null > 2)
			close(null);
	}
	return p[1];
}

static void ready(int fd, const char *msg)
{
	if (fd < 0)
		return;
	ssize_t n = write(fd, msg, strlen(msg));
	(void)n;
	close(fd);
}

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "config", required_argument, NULL, 'c' }, { "set", required_argument, NULL, 'o' },
		{ "foreground", no_argument, NULL, 'f' }, { "help", no_argument, NULL, 'h' }, { 0 },
	};
	struct swatchd d = { 0 };
	int foreground = 0, ch;
	d.overrides = calloc((size_t)argc, sizeof *d.overrides);
	while ((ch = getopt_long(argc, argv, "c:o:fh", opts, NULL)) != -1) {
		switch (ch) {
		case 'c': d.cfg_path = optarg; break;
		case 'o': d.overrides[d.noverrides++] = optarg; break;
		case 'f': foreground = 1; break;
		case 'h': usage(stdout); free(d.overrides); return 0;
		default: usage(stderr); free(d.overrides); return 2;
		}
	}
	if (optind < argc) {
		usage(stderr);
		free(d.overrides);
		return 2;
	}

	struct sw_err err = { 0 };
	d.cfg = cfg_new();
	int rc = d.cfg_path ? cfg_load_file(d.cfg, d.cfg_path, &err) : 0;
	for (int i = 0; rc == 0 && i < d.noverrides; i++)
		rc = cfg_override(d.cfg, d.overrides[i], &err);
	/* A scan folder that cannot be written is found now, not at the first scan. */
	if (rc == 0)
		rc = seq_check_scan_dir(cfg_str(d.cfg, "scan.dir"), &err);
	if (rc) {
		fprintf(stderr, "swatchd: %s\n", err.msg);
		cfg_free(d.cfg);
		free(d.overrides);
		return 1;
	}
	/* Before detaching: LISTEN_PID and WATCHDOG_PID name this process. */
	struct sdn sdn;
	int listen_fd = -1;
	sdn_init(&sdn);
	if (sdn_listen_fd(&listen_fd, &err)) {
		fprintf(stderr, "swatchd: %s\n", err.msg);
		cfg_free(d.cfg);
		free(d.overrides);
		return 1;
	}
	enum sw_log_level lvl = SW_LOG_INFO;
	sw_log_level_parse(cfg_str(d.cfg, "daemon.log_level"), &lvl);
	int ready_fd = foreground ? -1 : daemonize();
	sw_log_init(foreground ? SW_LOG_AUTO : SW_LOG_JOURNAL, lvl, "swatchd");

	/* Signals go through the loop; block them before any thread starts. */
	sigset_t mask;
	sigemptyset(&mask);
	sigaddset(&mask, SIGTERM);
	sigaddset(&mask, SIGINT);
	sigaddset(&mask, SIGHUP);
	sigprocmask(SIG_BLOCK, &mask, NULL);
	signal(SIGPIPE, SIG_IGN);

	int exit_code = 1, sfd = -1;
	d.started = time(NULL);
	d.loop = loop_new(&err);
	if (!d.loop)
		goto out;
	d.jobs = jobs_new(d.loop, &err);
	if (!d.jobs)
		goto out;
	sfd = signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK);
	if (sfd < 0 || loop_add(d.loop, sfd, EPOLLIN, on_signal, &d, &err)) {
		if (sfd < 0)
			sw_err_errno(&err, "signalfd");
		goto out;
	}
	/* Scans a crash left mid-way. */
	int marked = seq_mark_interrupted(cfg_str(d.cfg, "scan.dir"), &err);
	if (marked < 0)
		LOG_W("%s", err.msg);
	else if (marked > 0)
		LOG_I("%d scan%s left by an earlier run marked interrupted", marked, marked > 1 ? "s" : "");
	d.srv = start_server(&d, listen_fd, &err);
	if (!d.srv)
		goto out;
	control_rig_open(&d);
	LOG_I("swatchd %s: rig '%s', listening on %s, scans in %s", SWATCHD_VERSION,
	      cfg_str(d.cfg, "rig.name"), server_path(d.srv), cfg_str(d.cfg, "scan.dir"));
	if (sdn_attach(&sdn, d.loop, &d, &err))
		goto out;
	ready(ready_fd, "ok");
	ready_fd = -1;
	char status[sizeof sdn.status];
	sdn_describe(&d, status, sizeof status);
	sdn_ready(&sdn, status);
	if (loop_run(d.loop, &err) == 0)
		exit_code = 0;
	else
		LOG_E("%s", err.msg);
	sdn_stopping(&sdn, "stopping");
	d.stopping = 1; /* a scan set up on a worker joined below ends at once, interrupted */
	if (d.seq) {
		/* loop_run failed mid-scan: stop the worker before closing its rig. */
		seq_cancel(d.seq, SEQ_STOP_SHUTDOWN);
	}
out:
	if (exit_code && err.msg[0]) {
		LOG_E("%s", err.msg);
		if (foreground)
			fprintf(stderr, "swatchd: %s\n", err.msg);
		ready(ready_fd, err.msg);
		sdn_stopping(&sdn, err.msg);
	}
	if (d.jobs)
		jobs_free(d.jobs); /* joins a worker still running; its done callback runs */
	control_rig_close(&d);
	server_close(d.srv);
	if (sfd >= 0)
		close(sfd);
	loop_free(d.loop);
	cfg_free(d.cfg);
	free(d.overrides);
	LOG_I("stopped");
	return exit_code;
}
