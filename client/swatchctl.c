/* swatchctl.c: the command-line client of swatchd: one command per run over the Unix socket
 * (protocol/proto.h), human output or the daemon's replies as they are (--json), a progress bar
 * for `scan --wait` and `watch` on a terminal, `watch` for the event stream, `raw` for scripts.
 * Every command takes -h/--help (its usage, without asking the daemon). Ctrl-C during
 * `scan --wait` cancels the scan and waits for the daemon to confirm; a second one detaches.
 * Exit status: 0 success, 1 the daemon refused or the scan failed, 2 usage, 3 cannot
 * connect, 4 connection lost or a reply that is not the protocol, 5 the scan was cancelled
 * or interrupted, 130 a second Ctrl-C detached from a scan that had not yet stopped. */
#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <sys/un.h>
#include <unistd.h>

#include "base/version.h"
#include "protocol/proto.h"

enum { EX_OK = 0, EX_FAIL = 1, EX_USAGE = 2, EX_CONNECT = 3, EX_PROTO = 4, EX_STOPPED = 5, EX_DETACHED = 130 };
/* Internal: a reply arrived (not an exit status). */
#define GOT_REPLY 100
/* Internal (read_msg): a Ctrl-C arrived while waiting. */
#define INTERRUPTED (-2)

#define REPLY_MAX (64u << 20)

struct conn {
	int fd;
	char *buf;
	size_t len, cap;
	char *line;               /* the last line read (raw text of the last message) */
	int json;                 /* --json */
	int tty;
	long next_id;
	int peer_closed;          /* a send found the daemon gone: what it said is still readable */
	int interruptible;        /* SIGINT is caught: it is let in only while waiting (waitmask) */
	sigset_t waitmask;
	struct sigaction old_int; /* SIGINT's action before catch_interrupts */
	int interrupts_seen;
};

/* SIGINT's count: a signal handler has nowhere else to say it. */
static volatile sig_atomic_t interrupts;

/* One option of a command: "--name" (a flag) or "--name VALUE" / "--name=VALUE". */
struct ctl_opt {
	const char *name;
	const char *value;        /* the value's name in the usage, or NULL for a flag */
	const char *help;
};

/* One command: its usage, its options and its positional arguments. */
struct ctl_cmd {
	const char *name;
	const char *args;         /* the synopsis after the name */
	const char *summary;      /* one line, for the list of commands */
	const char *more;         /* further lines of `COMMAND --help`, or NULL */
	const struct ctl_opt *opts; /* ended by a NULL name */
	int nargs;                /* positional arguments: exactly this many */
	const char *argname;      /* their name, for errors */
};

static const struct ctl_opt scan_opts[] = {
	{ "--label", "L", "name the scan: the label ends its id (1 to 64 letters, digits,\n"
			  "- _ and ., not starting with .)" },
	{ "--perforated", NULL, "also shoot the swatch over the black and the white backdrop, for\n"
				"an alpha map (the scan waits for the operator at each swap)" },
	{ "--wait", NULL, "follow the scan to its end: progress, prompts, then the scan,\n"
			  "material, map and preview paths and the solve's warnings" },
	{ NULL, NULL, NULL },
};
static const struct ctl_opt calibrate_opts[] = {
	{ "--wait", NULL, "follow the calibration to its end" },
	{ NULL, NULL, NULL },
};
static const struct ctl_opt scans_opts[] = {
	{ "--label", "PATTERN", "only scans whose label matches PATTERN (shell wildcards: 'lin*')" },
	{ "--since", "WHEN", "only scans started at or after WHEN: a UTC time YYYY-MM-DD[THH:MM:SS]\n"
			     "(or a prefix: 2026-12), or Nd / Nh: N days / hours ago" },
	{ "--status", "S", "only scans of status S: done, failed, cancelled, interrupted,\n"
			   "capturing, solving" },
	{ "--tag", "TAG", "only scans tagged TAG" },
	{ NULL, NULL, NULL },
};
static const struct ctl_opt tag_opts[] = {
	{ "--remove", NULL, "take the tag off instead" },
	{ NULL, NULL, NULL },
};
static const struct ctl_opt resolve_opts[] = {
	{ "--wait", NULL, "follow the solve to its end: progress, then the material's path" },
	{ "--shadow", "F", "reject samples below F * the pixel's brightest (solve.shadow)" },
	{ "--saturation", "F", "reject samples at or above F of full scale (solve.saturation)" },
	{ "--sigma", "PX", "flattening Gaussian sigma in pixels (solve.flatten_sigma)" },
	{ "--tile-mm", "MM", "the tile's size in mm instead of the repeat found (solve.tile_mm)" },
	{ "--no-flatten", NULL, "keep the normals' low frequencies" },
	{ "--no-flatten-albedo", NULL, "keep the albedo's low frequencies" },
	{ "--no-tile", NULL, "no seamless tile" },
	{ "--no-preview", NULL, "no preview.png" },
	{ NULL, NULL, NULL },
};
static const struct ctl_opt testshot_opts[] = {
	{ "--light", "N", "the light to shoot under (default 0)" },
	{ NULL, NULL, NULL },
};
static const struct ctl_opt live_opts[] = {
	{ "-o", "FILE", "write one frame (JPEG) to FILE and exit" },
	{ "--file", "FILE", "on a terminal, the image file refreshed (default\n"
			    "$TMPDIR/swatchctl-live-UID.jpg)" },
	{ "--frames", "N", "on a terminal, stop after N frames (default: until Ctrl-C)" },
	{ NULL, NULL, NULL },
};
static const struct ctl_opt no_opts[] = { { NULL, NULL, NULL } };

#define WAIT_MORE "with --wait, Ctrl-C cancels the scan and waits until swatchd confirms it has\n" \
		  "stopped with every light off (exit 5); a second Ctrl-C detaches at once (exit 130)\n"

static const struct ctl_cmd commands[] = {
	{ "status", "", "state, current scan and step, rig health", NULL, no_opts, 0, NULL },
	{ "scan", "[--label L] [--perforated] [--wait]",
	  "start a scan; --wait shows progress and the material paths", WAIT_MORE, scan_opts, 0, NULL },
	{ "calibrate", "[--wait]", "shoot the sphere and keep it as the rig's calibration", WAIT_MORE,
	  calibrate_opts, 0, NULL },
	{ "cancel", "", "stop the running scan (frames taken are kept)", NULL, no_opts, 0, NULL },
	{ "continue", "", "resume a scan waiting for the operator", NULL, no_opts, 0, NULL },
	{ "lights", "K|off", "light K alone on, or every light off (not while scanning)",
	  "K counts from 0\n", no_opts, 1, "a light number or off" },
	{ "live", "[-o FILE] [--file FILE] [--frames N]", "what the camera sees, swatch and bead outlined",
	  "the camera's live view (libgphoto2's capture preview; the mock camera replays its\n"
	  "frames) at most 640 px a side, the swatch outlined in green, the chrome bead in red\n"
	  "when found, under whatever lights are on ('swatchctl lights K' first); -o writes one\n"
	  "frame; on a terminal an image file is refreshed about 3 times a second (it says where:\n"
	  "open it in a viewer that reloads) until Ctrl-C. A camera libgphoto2 has no live view\n"
	  "for (a Nikon without StartLiveView, a generic PTP camera) is an error naming it\n", live_opts, 0, NULL },
	{ "test-shot", "[--light N]", "one full frame under one light: exposure, black level, focus, bead",
	  "per channel: the fraction of the swatch's pixels clipped (at solve.saturation), the\n"
	  "headroom from its 99.9th percentile to full scale in stops, the black level (the\n"
	  "frame's 0.1st percentile); a focus measure on the weave (the Laplacian's variance over\n"
	  "the mean squared: compare shots of one swatch, higher is sharper); whether the chrome\n"
	  "bead is found (the swatch is the frame but the bead). Nothing is kept; exit 1 when the\n"
	  "exposure would clip the swatch (scan.preflight_max_clipped), as the pre-flight refuses\n",
	  testshot_opts, 0, NULL },
	{ "scans", "[--label PATTERN] [--since WHEN] [--status S] [--tag TAG]",
	  "the scans as a table: id, label, date, tile size, status, frames",
	  "the date is the scan's start (UTC); the tile is material.json's tile size in mm\n"
	  "(- without a material, a tile or mm_per_px); --json gives the daemon's reply\n",
	  scans_opts, 0, NULL },
	{ "note", "SCAN TEXT", "keep TEXT as the scan's note in its scan.json (\"\" removes it)",
	  NULL, no_opts, 2, "a scan id and the note's text" },
	{ "tag", "SCAN TAG [--remove]", "tag a scan (kept in its scan.json), or take a tag off",
	  "a tag is 1 to 64 letters, digits, - _ and ., not starting with .; `scans --tag TAG`\n"
	  "finds the scans tagged TAG\n", tag_opts, 2, "a scan id and a tag" },
	{ "resolve", "SCAN [--wait] [solve options]", "solve a kept scan again in the daemon",
	  "the daemon's solve.* settings, changed by the options given; the new material replaces\n"
	  "the old one in one rename once it is whole (a failed solve keeps the old one); one\n"
	  "re-solve at a time, not of a scan being captured; with --wait, Ctrl-C stops following\n"
	  "(the solve goes on)\n", resolve_opts, 1, "a scan id" },
	{ "rm", "SCAN", "move a scan to the trash folder (scan.dir/.trash): nothing is deleted",
	  "refused while the scan is being captured or re-solved; the reply names where it went\n",
	  no_opts, 1, "a scan id" },
	{ "show", "SCAN", "one scan's manifest and material paths", NULL, no_opts, 1, "a scan id" },
	{ "watch", "", "print events until interrupted",
	  "on a terminal the progress of a scan is one line, redrawn; exits 4 when swatchd closes\n"
	  "the connection (it stopped)\n", no_opts, 0, NULL },
	{ "config", "", "the daemon's configuration (read-only)", NULL, no_opts, 0, NULL },
	{ "version", "", "swatchctl's version, the daemon's and the protocol's",
	  "swatchctl's own version is printed even when the daemon cannot be reached (exit 3)\n",
	  no_opts, 0, NULL },
	{ "raw", "", "send stdin's lines as they are, print every reply", NULL, no_opts, 0, NULL },
};
#define NCOMMANDS (sizeof commands / sizeof *commands)

static const char exit_text[] =
	"exit status: 0 success, 1 refused or failed, 2 usage, 3 cannot connect, 4 connection\n"
	"lost or bad reply, 5 scan cancelled or interrupted, 130 detached by a second Ctrl-C\n";

static void usage(FILE *f)
{
	fprintf(f, "usage: swatchctl [-s SOCKET] [--json] COMMAND [ARGS]\n"
		   "       swatchctl COMMAND --help\n"
		   "commands:\n");
	for (size_t i = 0; i < NCOMMANDS; i++) {
		char syn[80];
		snprintf(syn, sizeof syn, "%s%s%s", commands[i].name, *commands[i].args ? " " : "",
			 commands[i].args);
		if (strlen(syn) > 27)
			fprintf(f, "  %s\n  %-27s %s\n", syn, "", commands[i].summary);
		else
			fprintf(f, "  %-27s %s\n", syn, commands[i].summary);
	}
	fprintf(f, "options:\n"
		   "  -s, --socket PATH           default $SWATCHD_SOCKET or " PROTO_DEFAULT_SOCKET "\n"
		   "  -j, --json                  print the daemon's replies (and events) as they are\n"
		   "  -h, --help                  this help\n"
		   "%s", exit_text);
}

static void cmd_usage_line(FILE *f, const struct ctl_cmd *k)
{
	fprintf(f, "usage: swatchctl [-s SOCKET] [--json] %s%s%s\n", k->name, *k->args ? " " : "", k->args);
}

/* COMMAND --help: its usage, what it does, its options. */
static void cmd_help(const struct ctl_cmd *k)
{
	cmd_usage_line(stdout, k);
	printf("%s\n", k->summary);
	if (k->more)
		printf("%s", k->more);
	printf("options:\n");
	for (const struct ctl_opt *o = k->opts; o->name; o++) {
		char left[40];
		snprintf(left, sizeof left, "%s%s%s", o->name, o->value ? " " : "", o->value ? o->value : "");
		printf("  %-16s ", left);
		for (const char *h = o->help; *h; h++) {
			putchar(*h);
			if (*h == '\n')
				printf("  %-16s ", "");
		}
		putchar('\n');
	}
	printf("  %-16s %s\n", "-h, --help", "print this help and exit");
	printf("%s", exit_text);
}

static const struct ctl_cmd *cmd_find(const char *name)
{
	for (size_t i = 0; i < NCOMMANDS; i++)
		if (!strcmp(commands[i].name, name))
			return &commands[i];
	return NULL;
}

/* A usage error in command k: the message (printf-style), the command's usage line, exit 2. */
static int cmd_bad(const struct ctl_cmd *k, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int cmd_bad(const struct ctl_cmd *k, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fprintf(stderr, "swatchctl: %s: ", k->name);
	vfprintf(stderr, fmt, ap);
	va_end(ap);
	fputc('\n', stderr);
	cmd_usage_line(stderr, k);
	fprintf(stderr, "('swatchctl %s --help' for more)\n", k->name);
	return EX_USAGE;
}

/* 1 when a word is an option (not a value such as "-1" for lights). */
static int is_option(const char *a)
{
	return a[0] == '-' && a[1] && !(a[1] >= '0' && a[1] <= '9');
}

/* Parses a command's words: options into vals[] (index of the option; "" for a flag), the
 * rest into pos[]. Returns 0, 1 for --help/-h (anywhere before "--"), or EX_USAGE (said). */
static int cmd_parse(const struct ctl_cmd *k, int n, char **v, const char **vals, const char **pos)
{
	for (int i = 0; i < n && strcmp(v[i], "--"); i++)
		if (!strcmp(v[i], "-h") || !strcmp(v[i], "--help"))
			return 1;
	int npos = 0, opts_done = 0;
	for (int i = 0; i < n; i++) {
		const char *a = v[i];
		if (!opts_done && !strcmp(a, "--")) {
			opts_done = 1;
			continue;
		}
		if (!opts_done && is_option(a)) {
			size_t len = strcspn(a, "=");
			int j = 0;
			while (k->opts[j].name && !(strlen(k->opts[j].name) == len && !strncmp(k->opts[j].name, a, len)))
				j++;
			const struct ctl_opt *o = &k->opts[j];
			if (!o->name)
				return cmd_bad(k, "unknown option '%.*s'", (int)len, a);
			if (!o->value && a[len])
				return cmd_bad(k, "option '%s' takes no value", o->name);
			if (o->value && a[len])
				vals[j] = a + len + 1;
			else if (o->value && i + 1 < n)
				vals[j] = v[++i];
			else if (o->value)
				return cmd_bad(k, "option '%s' needs a value (%s)", o->name, o->value);
			else
				vals[j] = "";
			continue;
		}
		if (npos >= k->nargs)
			return k->nargs == 1 ? cmd_bad(k, "one argument expected (%s), got another: '%s'", k->argname, a)
			       : k->nargs ? cmd_bad(k, "%d arguments expected (%s), got another: '%s'", k->nargs,
						    k->argname, a)
					  : cmd_bad(k, "takes no argument, got '%s'", a);
		pos[npos++] = a;
	}
	if (npos < k->nargs)
		return cmd_bad(k, "missing argument: %s", k->argname);
	return 0;
}

/* The value of k's option name after cmd_parse, or NULL when not given. */
static const char *opt_val(const struct ctl_cmd *k, const char **vals, const char *name)
{
	for (int j = 0; k->opts[j].name; j++)
		if (!strcmp(k->opts[j].name, name))
			return vals[j];
	return NULL;
}

static double sw_clock(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec / 1e9;
}

static void on_interrupt(int sig)
{
	(void)sig;
	interrupts++;
}

/* Catches SIGINT, let in only while read_msg waits (so none is lost between a check and a
 * wait). One that was ignored when we started (a script's background job) stays ignored.
 * SIGPIPE is ignored too: a Ctrl-C also ends the rest of a pipeline (`| tee log`), and the
 * cancel must be seen through rather than die at the next line printed (stdout_check). */
static void catch_interrupts(struct conn *c)
{
	struct sigaction old;
	if (sigaction(SIGINT, NULL, &old) || old.sa_handler == SIG_IGN)
		return;
	sigset_t block;
	sigemptyset(&block);
	sigaddset(&block, SIGINT);
	if (sigprocmask(SIG_BLOCK, &block, &c->waitmask))
		return;
	sigdelset(&c->waitmask, SIGINT);
	struct sigaction sa = { .sa_handler = on_interrupt }, ign = { .sa_handler = SIG_IGN };
	sigemptyset(&sa.sa_mask);
	sigemptyset(&ign.sa_mask);
	if (sigaction(SIGINT, &sa, NULL) == 0 && sigaction(SIGPIPE, &ign, NULL) == 0)
		c->interruptible = 1;
	c->old_int = old;
}

/* The scan has ended: a Ctrl-C from now on just ends swatchctl, as before catch_interrupts. */
static void release_interrupts(struct conn *c)
{
	if (!c->interruptible)
		return;
	c->interruptible = 0;
	sigaction(SIGINT, &c->old_int, NULL);
	sigprocmask(SIG_SETMASK, &c->waitmask, NULL);
}

/* After printing, with SIGPIPE ignored: when the reader of stdout went away by itself (not
 * through a Ctrl-C, seen or still pending), end as SIGPIPE would have ended us. */
static void stdout_check(const struct conn *c)
{
	if (!c->interruptible || !ferror(stdout))
		return;
	clearerr(stdout);
	sigset_t p;
	if (interrupts || (sigpending(&p) == 0 && sigismember(&p, SIGINT)))
		return;
	struct sigaction dfl = { .sa_handler = SIG_DFL };
	sigemptyset(&dfl.sa_mask);
	sigaction(SIGPIPE, &dfl, NULL);
	raise(SIGPIPE);
}

static int connect_to(struct conn *c, const char *path)
{
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	if (strlen(path) >= sizeof a.sun_path) {
		fprintf(stderr, "swatchctl: socket path too long: %s\n", path);
		return -1;
	}
	snprintf(a.sun_path, sizeof a.sun_path, "%s", path);
	c->fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (c->fd < 0 || connect(c->fd, (struct sockaddr *)&a, sizeof a) < 0) {
		fprintf(stderr, "swatchctl: cannot connect to swatchd at %s: %s\n", path, strerror(errno));
		return -1;
	}
	return 0;
}

static int send_all(struct conn *c, const char *s, size_t n)
{
	while (n) {
		ssize_t w = send(c->fd, s, n, MSG_NOSIGNAL);
		if (w < 0 && errno == EINTR)
			continue;
		if (w < 0 && (errno == EPIPE || errno == ECONNRESET)) {
			/* The daemon refused us (denied, too many clients) and closed before our
			 * request went out: its one error line waits to be read. */
			c->peer_closed = 1;
			return -1;
		}
		if (w <= 0) {
			fprintf(stderr, "swatchctl: sending to swatchd: %s\n", strerror(errno));
			return -1;
		}
		s += w;
		n -= (size_t)w;
	}
	return 0;
}

/* Reads one line into a new JSON value. Returns 1 with *out, 0 at end of stream, -1 on a
 * read error or a line that is not JSON, INTERRUPTED when a Ctrl-C came while waiting (only
 * after catch_interrupts). *raw (if given) points at the line until the next call. */
static int read_msg(struct conn *c, json_t **out, char **raw)
{
	free(c->line);
	c->line = NULL;
	char *line;
	for (;;) {
		char *nl = c->len ? memchr(c->buf, '\n', c->len) : NULL;
		if (nl) {
			size_t n = (size_t)(nl - c->buf);
			line = c->line = malloc(n + 1);
			if (!line)
				return -1;
			memcpy(line, c->buf, n);
			line[n] = '\0';
			memmove(c->buf, nl + 1, c->len - n - 1);
			c->len -= n + 1;
			json_error_t je;
			*out = json_loads(line, 0, &je);
			if (raw)
				*raw = line;
			if (!*out) {
				fprintf(stderr, "swatchctl: a reply that is not JSON: %s\n", je.text);
				return -1;
			}
			return 1;
		}
		if (c->len + 65536 > c->cap) {
			if (c->cap >= REPLY_MAX) {
				fprintf(stderr, "swatchctl: reply longer than %u bytes\n", REPLY_MAX);
				return -1;
			}
			c->cap = c->cap ? 2 * c->cap : 131072;
			c->buf = realloc(c->buf, c->cap);
			if (!c->buf)
				return -1;
		}
		if (c->interruptible) {
			struct pollfd p = { .fd = c->fd, .events = POLLIN };
			if (ppoll(&p, 1, NULL, &c->waitmask) < 0) {
				if (errno != EINTR) {
					fprintf(stderr, "swatchctl: waiting for swatchd: %s\n", strerror(errno));
					return -1;
				}
				if (interrupts != c->interrupts_seen) {
					c->interrupts_seen = interrupts;
					return INTERRUPTED;
				}
				continue;
			}
		}
		ssize_t r = recv(c->fd, c->buf + c->len, c->cap - c->len, 0);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			fprintf(stderr, "swatchctl: reading from swatchd: %s\n", strerror(errno));
			return -1;
		}
		if (r == 0)
			return 0;
		c->len += (size_t)r;
	}
}

/* Sends {"id": N, "cmd": cmd, ...args} (args stolen). Returns the id, or -1. */
static long request(struct conn *c, const char *cmd, json_t *args)
{
	json_t *r = json_object();
	long id = ++c->next_id;
	json_object_set_new(r, "id", json_integer(id));
	json_object_set_new(r, "v", json_integer(PROTO_VERSION));
	json_object_set_new(r, "cmd", json_string(cmd));
	if (args)
		json_object_update(r, args);
	json_decref(args);
	size_t len;
	char *s = proto_encode(r, &len);
	json_decref(r);
	if (!s)
		return -1;
	int rc = send_all(c, s, len);
	free(s);
	return rc && !c->peer_closed ? -1 : id;
}

static void print_event(const struct conn *c, const json_t *e);

/* Reads until the reply to id (events before it are shown when show_events). Returns
 * GOT_REPLY with *reply, or an exit code. */
static int wait_reply(struct conn *c, long id, json_t **reply, int show_events)
{
	for (;;) {
		json_t *m;
		char *raw;
		int rc = read_msg(c, &m, &raw);
		if (rc == INTERRUPTED && interrupts < 2)
			continue; /* the first Ctrl-C: run_wait cancels once it knows the scan */
		if (rc == INTERRUPTED) {
			fprintf(stderr, "\nswatchctl: detached before swatchd answered: 'swatchctl status' shows "
					"whether the scan started\n");
			return EX_DETACHED;
		}
		if (rc == 0) {
			fprintf(stderr, "swatchctl: swatchd closed the connection\n");
			return EX_PROTO;
		}
		if (rc < 0)
			return EX_PROTO;
		if (json_object_get(m, "event")) {
			if (show_events) {
				if (c->json)
					printf("%s\n", raw);
				else
					print_event(c, m);
			}
			json_decref(m);
			continue;
		}
		json_t *rid = json_object_get(m, "id");
		if (json_is_integer(rid) && json_integer_value(rid) == id) {
			if (c->json)
				printf("%s\n", raw);
			*reply = m;
			return GOT_REPLY;
		}
		if (json_is_null(rid) && json_is_false(json_object_get(m, "ok"))) {
			/* The daemon refused the connection itself (too many clients, denied). */
			if (c->json)
				printf("%s\n", raw);
			*reply = m;
			return GOT_REPLY;
		}
		json_decref(m);
	}
}

/* Prints an error reply; returns EX_FAIL. */
static int refused(const struct conn *c, const json_t *reply)
{
	const json_t *e = json_object_get(reply, "error");
	if (!c->json)
		fprintf(stderr, "swatchctl: %s: %s\n", json_string_value(json_object_get(e, "code")),
			json_string_value(json_object_get(e, "message")));
	return EX_FAIL;
}

static const char *str(const json_t *o, const char *k)
{
	const char *s = json_string_value(json_object_get(o, k));
	return s ? s : "";
}

/* One command, one reply. Returns GOT_REPLY with *reply (ok), or an exit code. */
static int simple(struct conn *c, const char *cmd, json_t *args, json_t **reply)
{
	long id = request(c, cmd, args);
	if (id < 0)
		return EX_PROTO;
	int rc = wait_reply(c, id, reply, 0);
	if (rc != GOT_REPLY)
		return rc;
	if (!json_is_true(json_object_get(*reply, "ok"))) {
		rc = refused(c, *reply);
		json_decref(*reply);
		*reply = NULL;
		return rc;
	}
	return GOT_REPLY;
}

static const char *plural(long long n, const char *one, const char *many)
{
	return n == 1 ? one : many;
}

/* The lights a mask holds, in the operator's words: "all lights off", "light 2 on (others
 * off)", "lights 0, 3 on (others off)". */
static void lights_words(char *buf, size_t n, long long mask)
{
	if (mask == 0) {
		snprintf(buf, n, "all lights off");
		return;
	}
	size_t len = (size_t)snprintf(buf, n, "light%s", (mask & (mask - 1)) ? "s" : "");
	const char *sep = " ";
	for (int k = 0; k < 63 && len < n; k++)
		if (mask & (1ll << k)) {
			len += (size_t)snprintf(buf + len, n - len, "%s%d", sep, k);
			sep = ", ";
		}
	if (len < n)
		snprintf(buf + len, n - len, " on (others off)");
}

/* What ended a scan beyond its status, said once: "" when the error only repeats the status
 * (code and message "cancelled"), else "message", "code" or "code: message". */
static void end_detail(char *buf, size_t n, const char *status, const json_t *err)
{
	const char *code = str(err, "code"), *msg = str(err, "message");
	int code_new = *code && strcmp(code, status) != 0;
	int msg_new = *msg && strcmp(msg, status) != 0 && strcmp(msg, code) != 0;
	snprintf(buf, n, "%s%s%s", code_new ? code : "", code_new && msg_new ? ": " : "", msg_new ? msg : "");
}

static void print_rig(const json_t *rig)
{
	printf("rig: %s\n", str(rig, "name"));
	static const char *const parts[] = { "lights", "camera", "button" };
	for (int i = 0; i < 3; i++) {
		const json_t *p = json_object_get(rig, parts[i]);
		printf("  %-7s %-8s %s", parts[i], str(p, "backend"), json_is_true(json_object_get(p, "ok")) ? "ok" : "NOT OK");
		if (json_object_get(p, "state"))
			printf(" (%s)", str(p, "state"));
		if (json_object_get(p, "mask")) {
			char w[256];
			lights_words(w, sizeof w, (long long)json_integer_value(json_object_get(p, "mask")));
			printf(": %s", w);
		}
		if (*str(p, "model"))
			printf(": %s", str(p, "model"));
		if (*str(p, "error"))
			printf(": %s", str(p, "error"));
		printf("\n");
	}
}

static void print_status(const json_t *r)
{
	printf("state: %s\n", str(r, "state"));
	const json_t *cur = json_object_get(r, "current");
	if (json_is_object(cur)) {
		printf("%s: %s (%s %lld/%lld)\n", str(cur, "kind"), str(cur, "scan"), str(cur, "stage"),
		       (long long)json_integer_value(json_object_get(cur, "step")),
		       (long long)json_integer_value(json_object_get(cur, "steps")));
		if (*str(cur, "prompt"))
			printf("waiting: %s\n", str(cur, "prompt"));
	}
	const json_t *rs = json_object_get(r, "resolving");
	if (rs)
		printf("re-solving: %s (%s %lld/%lld)\n", str(rs, "scan"), str(rs, "stage"),
		       (long long)json_integer_value(json_object_get(rs, "step")),
		       (long long)json_integer_value(json_object_get(rs, "steps")));
	const json_t *last = json_object_get(r, "last");
	if (last) {
		char d[1024];
		end_detail(d, sizeof d, str(last, "status"), json_object_get(last, "error"));
		printf("last: %s %s%s%s%s\n", str(last, "scan"), str(last, "status"), *d ? " (" : "", d, *d ? ")" : "");
	}
	print_rig(json_object_get(r, "rig"));
}

/* "2026-12-13T19:40:00Z" as "2026-12-13 19:40" (UTC), or "-". */
static void short_date(char *buf, size_t n, const char *t)
{
	if (strlen(t) >= 16)
		snprintf(buf, n, "%.10s %.5s", t, t + 11);
	else
		snprintf(buf, n, "%s", *t ? t : "-");
}

/* The tile's size, "24.1 x 24.3", or "-". */
static void tile_words(char *buf, size_t n, const json_t *t)
{
	if (json_array_size(t) == 2)
		snprintf(buf, n, "%.1f x %.1f", json_number_value(json_array_get(t, 0)),
			 json_number_value(json_array_get(t, 1)));
	else
		snprintf(buf, n, "-");
}

/* The scans as a table under a header, columns as wide as their widest entry. */
static void print_scans(const json_t *r)
{
	const json_t *list = json_object_get(r, "scans");
	size_t i;
	const json_t *s;
	int wid = 4, wlab = 5, wtile = 7;
	json_array_foreach(list, i, s) {
		char t[64];
		tile_words(t, sizeof t, json_object_get(s, "tile_mm"));
		int a = (int)strlen(str(s, "scan")), b = (int)strlen(str(s, "label")), c = (int)strlen(t);
		wid = a > wid ? a : wid;
		wlab = b > wlab ? b : wlab;
		wtile = c > wtile ? c : wtile;
	}
	if (json_array_size(list) == 0) {
		printf("no scans in %s\n", str(r, "dir"));
		return;
	}
	printf("%-*s  %-*s  %-16s  %-*s  %-11s %s\n", wid, "ID", wlab, "LABEL", "DATE (UTC)", wtile, "TILE MM",
	       "STATUS", "FRAMES");
	json_array_foreach(list, i, s) {
		long long n = (long long)json_integer_value(json_object_get(s, "frames"));
		char d[1024], date[32], tile[64];
		end_detail(d, sizeof d, str(s, "status"), json_object_get(s, "error"));
		short_date(date, sizeof date, str(s, "started"));
		tile_words(tile, sizeof tile, json_object_get(s, "tile_mm"));
		printf("%-*s  %-*s  %-16s  %-*s  %-11s %3lld %s%s%s\n", wid, str(s, "scan"), wlab,
		       *str(s, "label") ? str(s, "label") : "-", date, wtile, tile, str(s, "status"), n,
		       *d ? plural(n, "frame ", "frames") : plural(n, "frame", "frames"), *d ? "  " : "", d);
	}
}

static void print_show(const json_t *r)
{
	const json_t *m = json_object_get(r, "manifest");
	printf("scan: %s\nstatus: %s\ndir: %s\nframes: %zu\n", str(r, "scan"), str(m, "status"), str(r, "dir"),
	       json_array_size(json_object_get(m, "frames")));
	const json_t *e = json_object_get(m, "error");
	if (e) {
		char d[1024];
		end_detail(d, sizeof d, str(m, "status"), e);
		if (*d)
			printf("error: %s\n", d);
	}
	if (*str(m, "note"))
		printf("note: %s\n", str(m, "note"));
	if (json_array_size(json_object_get(m, "tags"))) {
		size_t i;
		const json_t *t;
		printf("tags:");
		json_array_foreach(json_object_get(m, "tags"), i, t)
			printf(" %s", json_string_value(t));
		printf("\n");
	}
	if (json_is_string(json_object_get(r, "material"))) {
		printf("material: %s\n", str(r, "material"));
		const char *k;
		const json_t *v;
		json_object_foreach((json_t *)json_object_get(r, "files"), k, v)
			printf("  %-15s %s\n", k, json_string_value(v));
	}
}

/* A progress event: on a terminal one line redrawn (with the scan's id when watching every
 * scan), else a line each. */
static void progress_bar(const struct conn *c, const json_t *e, int with_scan)
{
	long step = (long)json_integer_value(json_object_get(e, "step"));
	long steps = (long)json_integer_value(json_object_get(e, "steps"));
	if (!c->tty) {
		if (with_scan)
			printf("progress %s %s %ld/%ld\n", str(e, "scan"), str(e, "stage"), step, steps);
		else
			printf("%s %ld/%ld\n", str(e, "stage"), step, steps);
		fflush(stdout);
		return;
	}
	int width = 30, fill = steps > 0 ? (int)(width * step / steps) : 0;
	char bar[64];
	for (int i = 0; i < width; i++)
		bar[i] = i < fill ? '#' : '.';
	bar[width] = '\0';
	printf("\r\033[K[%s] %-10s %ld/%ld%s%s", bar, str(e, "stage"), step, steps, with_scan ? "  " : "",
	       with_scan ? str(e, "scan") : "");
	fflush(stdout);
}

static void print_event(const struct conn *c, const json_t *e)
{
	const char *ev = str(e, "event");
	const char *cr = c->tty ? "\r\033[K" : "";
	if (!strcmp(ev, "progress")) {
		progress_bar(c, e, 1);
	} else if (!strcmp(ev, "state")) {
		printf("%sstate %s%s%s%s%s\n", cr, str(e, "state"), *str(e, "scan") ? " " : "", str(e, "scan"),
		       *str(e, "prompt") ? ": " : "", str(e, "prompt"));
	} else if (!strcmp(ev, "done")) {
		printf("%sdone %s %s%s%s\n", cr, str(e, "scan"), str(e, "dir"),
		       *str(e, "material") ? " material " : "", str(e, "material"));
	} else if (!strcmp(ev, "error")) {
		char d[1024];
		end_detail(d, sizeof d, str(e, "status"), json_object_get(e, "error"));
		printf("%serror %s %s%s%s%s\n", cr, str(e, "scan"), str(e, "status"), *d ? " (" : "", d, *d ? ")" : "");
	} else {
		printf("%s%s\n", cr, ev);
	}
	fflush(stdout);
}

/* scan --wait, a second Ctrl-C: what becomes of the scan, then detach. */
static int detach(const struct conn *c, const char *scan, int cancel_accepted)
{
	if (cancel_accepted)
		fprintf(stderr, "%sswatchctl: detached; scan %s is stopping (its cancel was accepted): "
				"'swatchctl status' shows when it has\n", c->tty ? "\r\033[K" : "", scan);
	else
		fprintf(stderr, "%sswatchctl: detached; the scan goes on: swatchctl cancel to stop it\n",
			c->tty ? "\r\033[K" : "");
	return EX_DETACHED;
}

/* After a cancel we asked for: what the daemon says of the lights now. */
static void say_lights(struct conn *c)
{
	json_t *st;
	if (simple(c, "status", NULL, &st) != GOT_REPLY)
		return;
	const json_t *l = json_object_get(json_object_get(st, "rig"), "lights");
	if (json_object_get(l, "mask")) {
		char w[256];
		lights_words(w, sizeof w, (long long)json_integer_value(json_object_get(l, "mask")));
		fprintf(stderr, "  lights:   %s\n", w);
	} else {
		fprintf(stderr, "  lights:   %s%s%s\n", *str(l, "state") ? str(l, "state") : "unknown",
			*str(l, "error") ? ": " : "", str(l, "error"));
	}
	json_decref(st);
}

/* scan/calibrate --wait: subscribe, start, follow the events of that scan to its end. The
 * first Ctrl-C cancels the scan and waits for the daemon to confirm; the second detaches. */
static int run_wait(struct conn *c, const char *cmd, json_t *args)
{
	json_t *reply;
	catch_interrupts(c);
	int rc = simple(c, "subscribe", NULL, &reply);
	if (rc != GOT_REPLY) {
		json_decref(args);
		return rc;
	}
	json_decref(reply);
	if ((rc = simple(c, cmd, args, &reply)) != GOT_REPLY)
		return rc;
	char scan[160];
	snprintf(scan, sizeof scan, "%s", str(reply, "scan"));
	if (!c->json)
		printf("%s %s in %s\n", !strcmp(cmd, "scan") ? "scan" : "calibration", scan, str(reply, "dir"));
	json_decref(reply);
	fflush(stdout);
	long cancel_id = -1;
	int cancel_accepted = 0;
	for (;;) {
		if (interrupts && cancel_id < 0) {
			fprintf(stderr, "%sswatchctl: cancelling %s (Ctrl-C again to detach)\n", c->tty ? "\r\033[K" : "",
				scan);
			if ((cancel_id = request(c, "cancel", NULL)) < 0)
				return EX_PROTO;
		}
		json_t *m;
		char *raw;
		int r = read_msg(c, &m, &raw);
		if (r == INTERRUPTED) {
			if (interrupts >= 2)
				return detach(c, scan, cancel_accepted);
			continue;
		}
		if (r <= 0) {
			fprintf(stderr, "%sswatchctl: the connection to swatchd was lost during %s\n",
				c->tty && !c->json ? "\n" : "", scan);
			return EX_PROTO;
		}
		const json_t *rid = json_object_get(m, "id");
		if (cancel_id >= 0 && json_is_integer(rid) && json_integer_value(rid) == cancel_id) {
			if (c->json)
				printf("%s\n", raw);
			else if (!json_is_true(json_object_get(m, "ok")))
				refused(c, m); /* not_running: it ended meanwhile; its end event follows */
			cancel_accepted = json_is_true(json_object_get(m, "ok"));
			json_decref(m);
			continue;
		}
		if (strcmp(str(m, "scan"), scan) != 0 && json_object_get(m, "event") &&
		    strcmp(str(m, "event"), "state") != 0) {
			json_decref(m);
			continue;
		}
		const char *ev = str(m, "event");
		if (c->json) {
			if (*ev)
				printf("%s\n", raw);
		} else if (!strcmp(ev, "progress")) {
			progress_bar(c, m, 0);
		} else if (!strcmp(ev, "state") && !strcmp(str(m, "state"), "waiting")) {
			printf("%swaiting: %s\n  (press the scan button or run 'swatchctl continue')\n",
			       c->tty ? "\r\033[K" : "", str(m, "prompt"));
		} else if (!strcmp(ev, "state") && !strcmp(str(m, "state"), "solving")) {
			printf("%ssolving\n", c->tty ? "\r\033[K" : "");
		}
		fflush(stdout);
		stdout_check(c);
		if (!strcmp(ev, "done")) {
			int out = EX_OK;
			release_interrupts(c);
			if (!c->json) {
				printf("%sdone: %s\n  scan:     %s\n", c->tty ? "\r\033[K" : "", scan, str(m, "dir"));
				if (*str(m, "calibration"))
					printf("  calibration: %s\n", str(m, "calibration"));
				if (*str(m, "material")) {
					printf("  material: %s\n", str(m, "material"));
					json_t *show, *args2 = json_object();
					json_object_set_new(args2, "scan", json_string(scan));
					if (simple(c, "show", args2, &show) == GOT_REPLY) {
						const json_t *files = json_object_get(show, "files");
						static const char *const maps[] = { "albedo.png", "normal.png", "height.png",
										    "alpha.png", "confidence.png" };
						for (int i = 0; i < 5; i++)
							if (json_object_get(files, maps[i]))
								printf("  map:      %s\n", str(files, maps[i]));
						if (json_object_get(files, "preview.png"))
							printf("  preview:  %s\n", str(files, "preview.png"));
						if (json_object_get(files, "index.html"))
							printf("  page:     %s\n", str(files, "index.html"));
						json_decref(show);
					}
				}
				/* the solve's warnings (a tile that does not repeat, a key that looks like
				 * a typo), as the re-solve's --wait prints them */
				size_t wi;
				const json_t *w;
				json_array_foreach(json_object_get(m, "warnings"), wi, w)
					printf("  warning:  %s\n", json_string_value(w));
				if (cancel_id >= 0)
					fprintf(stderr, "swatchctl: %s had ended before the cancel\n", scan);
			}
			json_decref(m);
			return out;
		}
		if (!strcmp(ev, "error")) {
			const json_t *kept = json_object_get(m, "kept");
			const char *status = str(m, "status");
			int out = !strcmp(status, "failed") ? EX_FAIL : EX_STOPPED;
			release_interrupts(c);
			if (!c->json) {
				char d[1024];
				end_detail(d, sizeof d, status, json_object_get(m, "error"));
				int ours = cancel_id >= 0 && !strcmp(status, "cancelled");
				long long n = (long long)json_integer_value(json_object_get(kept, "frames"));
				fprintf(stderr, "%s%s %s%s%s%s\n  kept:     %lld %s in %s\n", c->tty ? "\r\033[K" : "", scan,
					status, *d || ours ? " (" : "", ours ? "Ctrl-C" : d, *d || ours ? ")" : "", n,
					plural(n, "frame", "frames"), str(kept, "dir"));
				if (ours)
					say_lights(c);
			}
			json_decref(m);
			return out;
		}
		json_decref(m);
	}
}

static int b64v(int c)
{
	return c >= 'A' && c <= 'Z' ? c - 'A' : c >= 'a' && c <= 'z' ? c - 'a' + 26 : c >= '0' && c <= '9' ? c - '0' + 52 :
	       c == '+' ? 62 : c == '/' ? 63 : -1;
}

/* Writes the reply's base64 JPEG to path through path.tmp and a rename (a viewer reloading it
 * never sees half a frame). Returns 0, or -1 (said). */
static int live_write(const json_t *reply, const char *path)
{
	const char *b = str(reply, "jpeg");
	size_t n = strlen(b), o = 0;
	unsigned char *buf = malloc(n / 4 * 3 + 3);
	if (!buf)
		return -1;
	unsigned acc = 0;
	int bits = 0;
	for (size_t i = 0; i < n && b[i] != '='; i++) {
		int v = b64v((unsigned char)b[i]);
		if (v < 0) {
			free(buf);
			fprintf(stderr, "swatchctl: live: the frame is not base64\n");
			return -1;
		}
		acc = acc << 6 | (unsigned)v;
		if ((bits += 6) >= 8)
			buf[o++] = (unsigned char)(acc >> (bits -= 8));
	}
	char tmp[4200];
	snprintf(tmp, sizeof tmp, "%s.tmp", path);
	FILE *f = fopen(tmp, "wb");
	int ok = f && fwrite(buf, 1, o, f) == o;
	ok = f && fclose(f) == 0 && ok;
	free(buf);
	if (!ok || rename(tmp, path)) {
		fprintf(stderr, "swatchctl: live: writing %s: %s\n", path, strerror(errno));
		remove(tmp);
		return -1;
	}
	return 0;
}

/* One line on a live frame: its size, the swatch's box, the bead. */
static void live_words(char *out, size_t n, const json_t *r)
{
	const json_t *sw = json_object_get(r, "swatch"), *bd = json_object_get(r, "bead");
	const json_t *box = json_object_get(sw, "box"), *sz = json_object_get(r, "size");
	char a[96], b[160];
	if (json_is_true(json_object_get(sw, "found")))
		snprintf(a, sizeof a, "swatch at %lld,%lld %lldx%lld", (long long)json_integer_value(json_array_get(box, 0)),
			 (long long)json_integer_value(json_array_get(box, 1)), (long long)json_integer_value(json_array_get(box, 2)),
			 (long long)json_integer_value(json_array_get(box, 3)));
	else
		snprintf(a, sizeof a, "no swatch found");
	if (json_is_true(json_object_get(bd, "found")))
		snprintf(b, sizeof b, "bead at %.0f,%.0f r %.0f", json_number_value(json_array_get(json_object_get(bd, "center"), 0)),
			 json_number_value(json_array_get(json_object_get(bd, "center"), 1)), json_number_value(json_object_get(bd, "radius")));
	else
		snprintf(b, sizeof b, "bead not found");
	snprintf(out, n, "%lldx%lld, %s, %s", (long long)json_integer_value(json_array_get(sz, 0)),
		 (long long)json_integer_value(json_array_get(sz, 1)), a, b);
}

/* live: one frame to -o FILE, or on a terminal a file refreshed ~3 times a second. */
static int run_live(struct conn *c, const char *out, const char *file, long frames)
{
	char def[4096];
	if (!out && !file) {
		const char *tmp = getenv("TMPDIR");
		snprintf(def, sizeof def, "%s/swatchctl-live-%u.jpg", tmp && *tmp ? tmp : "/tmp", (unsigned)getuid());
		file = def;
	}
	const char *path = out ? out : file;
	if (!out && !c->tty && !c->json)
		fprintf(stderr, "swatchctl: live: not on a terminal: writing %ld frame%s to %s\n", frames > 0 ? frames : 1,
			frames > 1 ? "s" : "", path);
	long want = out ? 1 : frames > 0 ? frames : c->tty ? -1 : 1;
	if (!out && c->tty)
		printf("live view in %s (open it in an image viewer that reloads; Ctrl-C stops)\n", path);
	for (long i = 0; want < 0 || i < want; i++) {
		double t0 = sw_clock();
		json_t *reply;
		int rc = simple(c, "live", NULL, &reply);
		if (rc != GOT_REPLY)
			return rc;
		if (live_write(reply, path)) {
			json_decref(reply);
			return EX_FAIL;
		}
		if (!c->json) {
			char w[512];
			live_words(w, sizeof w, reply);
			if (out)
				printf("%s: %s\n", path, w);
			else
				printf("%sframe %ld: %s%s", c->tty ? "\r\033[K" : "", i + 1, w, c->tty ? "" : "\n");
			fflush(stdout);
		}
		json_decref(reply);
		double left = 0.33 - (sw_clock() - t0);
		if ((want < 0 || i + 1 < want) && left > 0)
			usleep((useconds_t)(left * 1e6));
	}
	if (!out && c->tty && !c->json)
		printf("\n");
	return EX_OK;
}

/* resolve --wait: subscribe, ask, follow that scan's re-solve events to its done or error. */
static int run_resolve_wait(struct conn *c, json_t *args)
{
	json_t *reply;
	int rc = simple(c, "subscribe", NULL, &reply);
	if (rc != GOT_REPLY) {
		json_decref(args);
		return rc;
	}
	json_decref(reply);
	if ((rc = simple(c, "resolve", args, &reply)) != GOT_REPLY)
		return rc;
	char scan[160];
	snprintf(scan, sizeof scan, "%s", str(reply, "scan"));
	if (!c->json)
		printf("re-solving %s\n", scan);
	json_decref(reply);
	fflush(stdout);
	for (;;) {
		json_t *m;
		char *raw;
		int r = read_msg(c, &m, &raw);
		if (r <= 0) {
			fprintf(stderr, "%sswatchctl: the connection to swatchd was lost during the re-solve of %s\n",
				c->tty && !c->json ? "\n" : "", scan);
			return EX_PROTO;
		}
		if (strcmp(str(m, "scan"), scan) || strcmp(str(m, "kind"), "resolve")) {
			json_decref(m);
			continue;
		}
		const char *ev = str(m, "event");
		if (c->json)
			printf("%s\n", raw);
		else if (!strcmp(ev, "progress"))
			progress_bar(c, m, 0);
		fflush(stdout);
		if (!strcmp(ev, "done") || !strcmp(ev, "error")) {
			int ok = !strcmp(ev, "done");
			if (!c->json && ok) {
				printf("%sdone: %s\n  material: %s\n", c->tty ? "\r\033[K" : "", scan, str(m, "material"));
				size_t i;
				const json_t *w;
				json_array_foreach(json_object_get(m, "warnings"), i, w)
					printf("  warning:  %s\n", json_string_value(w));
			} else if (!c->json) {
				char d[1024];
				end_detail(d, sizeof d, str(m, "status"), json_object_get(m, "error"));
				const char *kept = str(json_object_get(m, "kept"), "material");
				fprintf(stderr, "%s%s re-solve %s%s%s%s\n  kept:     %s\n", c->tty ? "\r\033[K" : "", scan,
					str(m, "status"), *d ? " (" : "", d, *d ? ")" : "",
					*kept ? kept : "no material (there was none)");
			}
			int out = ok ? EX_OK : !strcmp(str(m, "status"), "failed") ? EX_FAIL : EX_STOPPED;
			json_decref(m);
			return out;
		}
		json_decref(m);
	}
}

static int run_watch(struct conn *c)
{
	json_t *reply;
	int rc = simple(c, "subscribe", NULL, &reply);
	if (rc != GOT_REPLY)
		return rc;
	if (!c->json)
		printf("state %s%s%s\n", str(reply, "state"), *str(reply, "scan") ? " " : "", str(reply, "scan"));
	json_decref(reply);
	fflush(stdout);
	for (;;) {
		json_t *m;
		char *raw;
		int r = read_msg(c, &m, &raw);
		if (r == 0) {
			fprintf(stderr, "%sswatchctl: swatchd closed the connection (it stopped)\n", c->tty ? "\n" : "");
			return EX_PROTO;
		}
		if (r < 0)
			return EX_PROTO;
		if (c->json) {
			printf("%s\n", raw);
			fflush(stdout);
		} else {
			print_event(c, m);
		}
		json_decref(m);
	}
}

static int run_raw(struct conn *c)
{
	char *line = NULL;
	size_t cap = 0;
	ssize_t n;
	while ((n = getline(&line, &cap, stdin)) > 0)
		if (send_all(c, line, (size_t)n)) {
			if (c->peer_closed)
				break; /* print what the daemon said before it closed */
			free(line);
			return EX_PROTO;
		}
	free(line);
	shutdown(c->fd, SHUT_WR);
	char buf[65536];
	ssize_t r;
	while ((r = recv(c->fd, buf, sizeof buf, 0)) > 0 || (r < 0 && errno == EINTR))
		if (r > 0 && fwrite(buf, 1, (size_t)r, stdout) != (size_t)r)
			return EX_FAIL;
	if (r < 0 && errno == ECONNRESET)
		r = 0; /* the daemon closed with our lines unread: it said why above */
	return r < 0 || c->peer_closed ? EX_PROTO : EX_OK;
}

/* The request of command k from its parsed words (args stolen by the caller), or EX_USAGE. */
static int build_request(const struct ctl_cmd *k, const char **vals, const char **pos, json_t *a, int *wait)
{
	if (!strcmp(k->name, "scan") || !strcmp(k->name, "calibrate")) {
		*wait = opt_val(k, vals, "--wait") != NULL;
		if (opt_val(k, vals, "--perforated"))
			json_object_set_new(a, "perforated", json_true());
		if (opt_val(k, vals, "--label"))
			json_object_set_new(a, "label", json_string(opt_val(k, vals, "--label")));
	} else if (!strcmp(k->name, "lights")) {
		char *end;
		long n = strtol(pos[0], &end, 10);
		if (!strcmp(pos[0], "off"))
			json_object_set_new(a, "off", json_true());
		else if (*pos[0] && !*end && n >= 0)
			json_object_set_new(a, "light", json_integer(n));
		else
			return cmd_bad(k, "'%s' is not a light number (0, 1, ...) nor off", pos[0]);
	} else if (!strcmp(k->name, "show") || !strcmp(k->name, "rm")) {
		json_object_set_new(a, "scan", json_string(pos[0]));
	} else if (!strcmp(k->name, "note")) {
		json_object_set_new(a, "scan", json_string(pos[0]));
		json_object_set_new(a, "text", json_string(pos[1]));
	} else if (!strcmp(k->name, "tag")) {
		json_object_set_new(a, "scan", json_string(pos[0]));
		json_object_set_new(a, opt_val(k, vals, "--remove") ? "remove" : "add", json_pack("[s]", pos[1]));
	} else if (!strcmp(k->name, "live")) {
		const char *v = opt_val(k, vals, "--frames");
		char *end;
		if (v && (strtol(v, &end, 10) < 1 || *end))
			return cmd_bad(k, "--frames: '%s' is not a number of frames (1, 2, ...)", v);
	} else if (!strcmp(k->name, "test-shot")) {
		const char *v = opt_val(k, vals, "--light");
		char *end;
		long n = v ? strtol(v, &end, 10) : 0;
		if (v && (!*v || *end || n < 0))
			return cmd_bad(k, "--light: '%s' is not a light number (0, 1, ...)", v);
		json_object_set_new(a, "light", json_integer(n));
	} else if (!strcmp(k->name, "resolve")) {
		static const char *const nums[][2] = { { "--shadow", "shadow" }, { "--saturation", "saturation" },
							{ "--sigma", "sigma" }, { "--tile-mm", "tile_mm" } };
		static const char *const offs[][2] = { { "--no-flatten", "flatten" }, { "--no-flatten-albedo", "flatten_albedo" },
							{ "--no-tile", "tile" }, { "--no-preview", "preview" } };
		json_object_set_new(a, "scan", json_string(pos[0]));
		*wait = opt_val(k, vals, "--wait") != NULL;
		for (int j = 0; j < 4; j++) {
			const char *v = opt_val(k, vals, nums[j][0]);
			if (!v)
				continue;
			char *end;
			double x = strtod(v, &end);
			if (end == v || *end || !(x >= 0))
				return cmd_bad(k, "%s: '%s' is not a number >= 0", nums[j][0], v);
			json_object_set_new(a, nums[j][1], json_real(x));
		}
		for (int j = 0; j < 4; j++)
			if (opt_val(k, vals, offs[j][0]))
				json_object_set_new(a, offs[j][1], json_false());
	} else if (!strcmp(k->name, "scans")) {
		static const char *const f[] = { "--label", "--status", "--tag" };
		for (int j = 0; j < 3; j++)
			if (opt_val(k, vals, f[j]))
				json_object_set_new(a, f[j] + 2, json_string(opt_val(k, vals, f[j])));
		const char *since = opt_val(k, vals, "--since");
		if (since) {
			char *end, t[32];
			long n = strtol(since, &end, 10);
			if (end != since && n >= 0 && (!strcmp(end, "d") || !strcmp(end, "h"))) {
				time_t when = time(NULL) - (time_t)n * (*end == 'd' ? 86400 : 3600);
				struct tm tm;
				gmtime_r(&when, &tm);
				strftime(t, sizeof t, "%Y-%m-%dT%H:%M:%SZ", &tm);
				since = t;
			}
			json_object_set_new(a, "since", json_string(since));
		}
	}
	return 0;
}

static void print_testshot(const json_t *r)
{
	const json_t *sz = json_object_get(r, "size");
	printf("test shot under light %lld: %lldx%lld\n", (long long)json_integer_value(json_object_get(r, "light")),
	       (long long)json_integer_value(json_array_get(sz, 0)), (long long)json_integer_value(json_array_get(sz, 1)));
	printf("  %-8s %9s %10s %9s\n", "channel", "clipped", "headroom", "black");
	const char *k;
	const json_t *v;
	json_object_foreach((json_t *)json_object_get(r, "channels"), k, v)
		printf("  %-8s %8.3f%% %6.2f stops %8.4f\n", k, 100 * json_number_value(json_object_get(v, "clipped")),
		       json_number_value(json_object_get(v, "headroom_stops")), json_number_value(json_object_get(v, "black")));
	printf("  focus:   %.4g (the weave's Laplacian variance over the mean squared)\n",
	       json_number_value(json_object_get(r, "focus")));
	const json_t *b = json_object_get(r, "bead");
	if (json_is_true(json_object_get(b, "found")))
		printf("  bead:    found at (%.1f, %.1f), radius %.1f px\n", json_number_value(json_array_get(json_object_get(b, "center"), 0)),
		       json_number_value(json_array_get(json_object_get(b, "center"), 1)), json_number_value(json_object_get(b, "radius")));
	else
		printf("  bead:    NOT FOUND: %s\n", str(b, "error"));
	if (*str(r, "clips"))
		printf("  CLIPS:   %s\n", str(r, "clips"));
	else
		printf("  exposure: does not clip the swatch\n");
}

/* A command's reply, in words. */
static void print_reply(const char *cmd, const json_t *reply)
{
	if (!strcmp(cmd, "status")) {
		print_status(reply);
	} else if (!strcmp(cmd, "scans")) {
		print_scans(reply);
	} else if (!strcmp(cmd, "show")) {
		print_show(reply);
	} else if (!strcmp(cmd, "test-shot")) {
		print_testshot(reply);
	} else if (!strcmp(cmd, "note")) {
		if (json_is_string(json_object_get(reply, "note")))
			printf("%s: note kept\n", str(reply, "scan"));
		else
			printf("%s: note removed\n", str(reply, "scan"));
	} else if (!strcmp(cmd, "tag")) {
		size_t i;
		const json_t *t;
		printf("%s: tags:", str(reply, "scan"));
		json_array_foreach(json_object_get(reply, "tags"), i, t)
			printf(" %s", json_string_value(t));
		printf("%s\n", json_array_size(json_object_get(reply, "tags")) ? "" : " none");
	} else if (!strcmp(cmd, "resolve")) {
		printf("re-solving %s ('swatchctl watch' follows it)\n", str(reply, "scan"));
	} else if (!strcmp(cmd, "rm")) {
		printf("%s moved to %s\n", str(reply, "scan"), str(reply, "trash"));
	} else if (!strcmp(cmd, "scan") || !strcmp(cmd, "calibrate")) {
		printf("%s\n", str(reply, "scan"));
	} else if (!strcmp(cmd, "version")) {
		printf("%s, protocol %lld\n", str(reply, "daemon"),
		       (long long)json_integer_value(json_object_get(reply, "protocol")));
	} else if (!strcmp(cmd, "lights")) {
		char w[256];
		lights_words(w, sizeof w, (long long)json_integer_value(json_object_get(reply, "mask")));
		printf("%s\n", w);
	} else if (!strcmp(cmd, "cancel")) {
		printf("cancelling %s: it stops at its next step, every light off, the frames taken kept\n",
		       str(reply, "scan"));
	} else if (!strcmp(cmd, "continue")) {
		printf("%s goes on\n", str(reply, "scan"));
	} else if (!strcmp(cmd, "config")) {
		char *s = json_dumps(json_object_get(reply, "config"), JSON_INDENT(2) | JSON_PRESERVE_ORDER);
		if (s)
			printf("%s\n", s);
		free(s);
	}
}

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "socket", required_argument, NULL, 's' }, { "json", no_argument, NULL, 'j' },
		{ "help", no_argument, NULL, 'h' }, { 0 },
	};
	const char *sock = getenv("SWATCHD_SOCKET");
	struct conn c = { .fd = -1 };
	int ch;
	/* The options before the command ("+": the command's own are its business). */
	while ((ch = getopt_long(argc, argv, "+s:jh", opts, NULL)) != -1) {
		switch (ch) {
		case 's': sock = optarg; break;
		case 'j': c.json = 1; break;
		case 'h': usage(stdout); return EX_OK;
		default: usage(stderr); return EX_USAGE;
		}
	}
	int i = optind;
	if (i >= argc) {
		usage(stderr);
		return EX_USAGE;
	}
	if (!sock || !*sock)
		sock = PROTO_DEFAULT_SOCKET;
	const char *cmd = argv[i];
	const struct ctl_cmd *k = cmd_find(cmd);
	if (!k) {
		fprintf(stderr, "swatchctl: unknown command '%s'\n", cmd);
		usage(stderr);
		return EX_USAGE;
	}
	c.tty = isatty(STDOUT_FILENO) && !c.json;
	/* Prompts and progress reach a pipe or a file as they happen (`| tee log`). */
	if (!isatty(STDOUT_FILENO))
		setvbuf(stdout, NULL, _IOLBF, 0);

	/* Arguments first: a usage error or --help never needs the daemon. */
	const char *vals[16] = { 0 }, *pos[4] = { 0 };
	int rc = cmd_parse(k, argc - i - 1, argv + i + 1, vals, pos);
	if (rc == 1) {
		cmd_help(k);
		return EX_OK;
	}
	if (rc)
		return rc;
	json_t *a = json_object();
	int wait = 0;
	if ((rc = build_request(k, vals, pos, a, &wait))) {
		json_decref(a);
		return rc;
	}
	if (!strcmp(cmd, "version") && !c.json) {
		printf("swatchctl %s, protocol %d\n", SWATCH_VERSION, PROTO_VERSION);
		fflush(stdout);
	}

	if (connect_to(&c, sock)) {
		json_decref(a);
		return EX_CONNECT;
	}
	json_t *reply = NULL;
	if (!strcmp(cmd, "raw")) {
		json_decref(a);
		rc = run_raw(&c);
	} else if (!strcmp(cmd, "watch")) {
		json_decref(a);
		rc = run_watch(&c);
	} else if (!strcmp(cmd, "live")) {
		json_decref(a);
		const char *fr = opt_val(k, vals, "--frames");
		rc = run_live(&c, opt_val(k, vals, "-o"), opt_val(k, vals, "--file"), fr ? strtol(fr, NULL, 10) : 0);
	} else if (wait && !strcmp(cmd, "resolve")) {
		rc = run_resolve_wait(&c, a);
	} else if (wait) {
		rc = run_wait(&c, cmd, a);
	} else {
		/* the protocol's names have '_' where swatchctl's have '-' */
		rc = simple(&c, !strcmp(cmd, "test-shot") ? "test_shot" : cmd, a, &reply);
		if (rc == GOT_REPLY) {
			/* a test shot whose exposure would clip the swatch: what the pre-flight refuses */
			rc = !strcmp(cmd, "test-shot") && *str(reply, "clips") ? EX_FAIL : EX_OK;
			if (!c.json) /* else printed by wait_reply */
				print_reply(cmd, reply);
			json_decref(reply);
		}
	}
	free(c.buf);
	free(c.line);
	close(c.fd);
	return rc;
}
