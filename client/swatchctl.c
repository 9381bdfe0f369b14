/* swatchctl.c: the command-line client of swatchd: one command per run over the Unix socket
 * (protocol/proto.h), human output or the daemon's replies as they are (--json), a progress bar
 * for `scan --wait` on a terminal, `watch` for the event stream, `raw` for scripts.
 * Exit status: 0 success, 1 the daemon refused or the scan failed, 2 usage, 3 cannot
 * connect, 4 connection lost or a reply that is not the protocol, 5 the scan was cancelled
 * or interrupted. */
#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include "protocol/proto.h"

enum { EX_OK = 0, EX_FAIL = 1, EX_USAGE = 2, EX_CONNECT = 3, EX_PROTO = 4, EX_STOPPED = 5 };
/* Internal: a reply arrived (not an exit status). */
#define GOT_REPLY 100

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
};

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatchctl [-s SOCKET] [--json] COMMAND [ARGS]\n"
		"commands:\n"
		"  status                      state, current scan and step, rig health\n"
		"  scan [--label L] [--perforated] [--wait]\n"
		"                              start a scan; --wait shows progress and the material paths\n"
		"  calibrate [--wait]          shoot the sphere and keep it as the rig's calibration\n"
		"  cancel                      stop the running scan (frames taken are kept)\n"
		"  continue                    resume a scan waiting for the operator\n"
		"  lights K | lights off       light K alone on, or every light off (not while scanning)\n"
		"  scans                       every scan with its status\n"
		"  show SCAN                   one scan's manifest and material paths\n"
		"  watch                       print events until interrupted\n"
		"  config                      the daemon's configuration (read-only)\n"
		"  version                     protocol and daemon versions\n"
		"  raw                         send stdin's lines as they are, print every reply\n"
		"options:\n"
		"  -s, --socket PATH           default $SWATCHD_SOCKET or " PROTO_DEFAULT_SOCKET "\n"
		"  -j, --json                  print the daemon's replies (and events) as they are\n"
		"exit status: 0 success, 1 refused or failed, 2 usage, 3 cannot connect, 4 connection\n"
		"lost or bad reply, 5 scan cancelled or interrupted\n");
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
 * read error or a line that is not JSON. *raw (if given) points at the line until the next
 * call. */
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

static void print_rig(const json_t *rig)
{
	printf("rig: %s\n", str(rig, "name"));
	static const char *const parts[] = { "lights", "camera", "button" };
	for (int i = 0; i < 3; i++) {
		const json_t *p = json_object_get(rig, parts[i]);
		printf("  %-7s %-8s %s", parts[i], str(p, "backend"), json_is_true(json_object_get(p, "ok")) ? "ok" : "NOT OK");
		if (json_object_get(p, "state"))
			printf(" (%s)", str(p, "state"));
		if (json_object_get(p, "mask"))
			printf(" mask %lld", (long long)json_integer_value(json_object_get(p, "mask")));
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
	const json_t *last = json_object_get(r, "last");
	if (last) {
		printf("last: %s %s", str(last, "scan"), str(last, "status"));
		const json_t *e = json_object_get(last, "error");
		if (e)
			printf(" (%s: %s)", str(e, "code"), str(e, "message"));
		printf("\n");
	}
	print_rig(json_object_get(r, "rig"));
}

static void print_scans(const json_t *r)
{
	const json_t *list = json_object_get(r, "scans");
	size_t i;
	const json_t *s;
	json_array_foreach(list, i, s) {
		printf("%-40s %-11s %3lld frames", str(s, "scan"), str(s, "status"),
		       (long long)json_integer_value(json_object_get(s, "frames")));
		const json_t *e = json_object_get(s, "error");
		if (e)
			printf("  %s: %s", str(e, "code"), str(e, "message"));
		printf("\n");
	}
	if (json_array_size(list) == 0)
		printf("no scans in %s\n", str(r, "dir"));
}

static void print_show(const json_t *r)
{
	const json_t *m = json_object_get(r, "manifest");
	printf("scan: %s\nstatus: %s\ndir: %s\nframes: %zu\n", str(r, "scan"), str(m, "status"), str(r, "dir"),
	       json_array_size(json_object_get(m, "frames")));
	const json_t *e = json_object_get(m, "error");
	if (e)
		printf("error: %s: %s\n", str(e, "code"), str(e, "message"));
	if (json_is_string(json_object_get(r, "material"))) {
		printf("material: %s\n", str(r, "material"));
		const char *k;
		const json_t *v;
		json_object_foreach((json_t *)json_object_get(r, "files"), k, v)
			printf("  %-15s %s\n", k, json_string_value(v));
	}
}

static void progress_bar(const struct conn *c, const json_t *e)
{
	long step = (long)json_integer_value(json_object_get(e, "step"));
	long steps = (long)json_integer_value(json_object_get(e, "steps"));
	if (!c->tty) {
		printf("%s %ld/%ld\n", str(e, "stage"), step, steps);
		fflush(stdout);
		return;
	}
	int width = 30, fill = steps > 0 ? (int)(width * step / steps) : 0;
	char bar[64];
	for (int i = 0; i < width; i++)
		bar[i] = i < fill ? '#' : '.';
	bar[width] = '\0';
	printf("\r\033[K[%s] %-10s %ld/%ld", bar, str(e, "stage"), step, steps);
	fflush(stdout);
}

static void print_event(const struct conn *c, const json_t *e)
{
	const char *ev = str(e, "event");
	if (!strcmp(ev, "progress")) {
		if (c->tty)
			progress_bar(c, e);
		else
			printf("progress %s %s %lld/%lld\n", str(e, "scan"), str(e, "stage"),
			       (long long)json_integer_value(json_object_get(e, "step")),
			       (long long)json_integer_value(json_object_get(e, "steps")));
	} else if (!strcmp(ev, "state")) {
		printf("%sstate %s %s%s%s\n", c->tty ? "\r\033[K" : "", str(e, "state"), str(e, "scan"),
		       *str(e, "prompt") ? ": " : "", str(e, "prompt"));
	} else if (!strcmp(ev, "done")) {
		printf("%sdone %s %s%s%s\n", c->tty ? "\r\033[K" : "", str(e, "scan"), str(e, "dir"),
		       *str(e, "material") ? " material " : "", str(e, "material"));
	} else if (!strcmp(ev, "error")) {
		const json_t *er = json_object_get(e, "error");
		printf("%serror %s %s: %s: %s\n", c->tty ? "\r\033[K" : "", str(e, "scan"), str(e, "status"),
		       str(er, "code"), str(er, "message"));
	} else {
		printf("%s\n", ev);
	}
	fflush(stdout);
}

/* scan/calibrate --wait: subscribe, start, follow the events of that scan to its end. */
static int run_wait(struct conn *c, const char *cmd, json_t *args)
{
	json_t *reply;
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
	for (;;) {
		json_t *m;
		char *raw;
		int r = read_msg(c, &m, &raw);
		if (r <= 0) {
			fprintf(stderr, "%sswatchctl: the connection to swatchd was lost during %s\n",
				c->tty && !c->json ? "\n" : "", scan);
			return EX_PROTO;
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
			fflush(stdout);
		} else if (!strcmp(ev, "progress")) {
			progress_bar(c, m);
		} else if (!strcmp(ev, "state") && !strcmp(str(m, "state"), "waiting")) {
			printf("%swaiting: %s\n  (press the scan button or run 'swatchctl continue')\n",
			       c->tty ? "\r\033[K" : "", str(m, "prompt"));
		} else if (!strcmp(ev, "state") && !strcmp(str(m, "state"), "solving")) {
			printf("%ssolving\n", c->tty ? "\r\033[K" : "");
		}
		if (!strcmp(ev, "done")) {
			int out = EX_OK;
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
						json_decref(show);
					}
				}
			}
			json_decref(m);
			return out;
		}
		if (!strcmp(ev, "error")) {
			const json_t *er = json_object_get(m, "error");
			const json_t *kept = json_object_get(m, "kept");
			int out = !strcmp(str(m, "status"), "failed") ? EX_FAIL : EX_STOPPED;
			if (!c->json)
				fprintf(stderr, "%s%s %s: %s: %s\n  kept: %lld frames in %s\n", c->tty ? "\r\033[K" : "",
					scan, str(m, "status"), str(er, "code"), str(er, "message"),
					(long long)json_integer_value(json_object_get(kept, "frames")), str(kept, "dir"));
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
		printf("state %s %s\n", str(reply, "state"), str(reply, "scan"));
	json_decref(reply);
	fflush(stdout);
	for (;;) {
		json_t *m;
		char *raw;
		int r = read_msg(c, &m, &raw);
		if (r == 0)
			return EX_OK; /* the daemon stopped */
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

int main(int argc, char **argv)
{
	static const struct option opts[] = {
		{ "socket", required_argument, NULL, 's' }, { "json", no_argument, NULL, 'j' },
		{ "help", no_argument, NULL, 'h' }, { 0 },
	};
	const char *sock = getenv("SWATCHD_SOCKET");
	struct conn c = { .fd = -1 };
	int ch;
	while ((ch = getopt_long(argc, argv, "+s:jh", opts, NULL)) != -1) {
		switch (ch) {
		case 's': sock = optarg; break;
		case 'j': c.json = 1; break;
		case 'h': usage(stdout); return EX_OK;
		default: usage(stderr); return EX_USAGE;
		}
	}
	if (optind >= argc) {
		usage(stderr);
		return EX_USAGE;
	}
	if (!sock || !*sock)
		sock = PROTO_DEFAULT_SOCKET;
	const char *cmd = argv[optind];
	int nargs = argc - optind - 1;
	char **args = argv + optind + 1;
	c.tty = isatty(STDOUT_FILENO) && !c.json;

	/* Arguments first: a usage error never needs the daemon. */
	json_t *a = json_object();
	int wait = 0;
	if (!strcmp(cmd, "scan") || !strcmp(cmd, "calibrate")) {
		for (int i = 0; i < nargs; i++) {
			if (!strcmp(args[i], "--wait"))
				wait = 1;
			else if (!strcmp(cmd, "scan") && !strcmp(args[i], "--perforated"))
				json_object_set_new(a, "perforated", json_true());
			else if (!strcmp(cmd, "scan") && !strcmp(args[i], "--label") && i + 1 < nargs)
				json_object_set_new(a, "label", json_string(args[++i]));
			else if (!strcmp(cmd, "scan") && !strncmp(args[i], "--label=", 8))
				json_object_set_new(a, "label", json_string(args[i] + 8));
			else
				goto bad;
		}
	} else if (!strcmp(cmd, "lights")) {
		if (nargs != 1)
			goto bad;
		char *end;
		long k = strtol(args[0], &end, 10);
		if (!strcmp(args[0], "off"))
			json_object_set_new(a, "off", json_true());
		else if (*args[0] && !*end && k >= 0)
			json_object_set_new(a, "light", json_integer(k));
		else
			goto bad;
	} else if (!strcmp(cmd, "show")) {
		if (nargs != 1)
			goto bad;
		json_object_set_new(a, "scan", json_string(args[0]));
	} else if (proto_cmd_lookup(cmd) >= 0 || !strcmp(cmd, "watch") || !strcmp(cmd, "raw")) {
		if (nargs != 0 || !strcmp(cmd, "subscribe"))
			goto bad;
	} else {
		fprintf(stderr, "swatchctl: unknown command '%s'\n", cmd);
		json_decref(a);
		usage(stderr);
		return EX_USAGE;
	}

	if (connect_to(&c, sock)) {
		json_decref(a);
		return EX_CONNECT;
	}
	int rc;
	json_t *reply = NULL;
	if (!strcmp(cmd, "raw")) {
		json_decref(a);
		rc = run_raw(&c);
	} else if (!strcmp(cmd, "watch")) {
		json_decref(a);
		rc = run_watch(&c);
	} else if (wait) {
		rc = run_wait(&c, cmd, a);
	} else {
		rc = simple(&c, cmd, a, &reply);
		if (rc == GOT_REPLY) {
			rc = EX_OK;
			if (c.json) {
				/* printed by wait_reply */
			} else if (!strcmp(cmd, "status")) {
				print_status(reply);
			} else if (!strcmp(cmd, "scans")) {
				print_scans(reply);
			} else if (!strcmp(cmd, "show")) {
				print_show(reply);
			} else if (!strcmp(cmd, "scan") || !strcmp(cmd, "calibrate")) {
				printf("%s\n", str(reply, "scan"));
			} else if (!strcmp(cmd, "version")) {
				printf("%s, protocol %lld\n", str(reply, "daemon"),
				       (long long)json_integer_value(json_object_get(reply, "protocol")));
			} else if (!strcmp(cmd, "lights")) {
				printf("lights: mask %lld\n", (long long)json_integer_value(json_object_get(reply, "mask")));
			} else if (!strcmp(cmd, "config")) {
				char *s = json_dumps(json_object_get(reply, "config"), JSON_INDENT(2) | JSON_PRESERVE_ORDER);
				if (s)
					printf("%s\n", s);
				free(s);
			}
			json_decref(reply);
		}
	}
	free(c.buf);
	free(c.line);
	close(c.fd);
	return rc;
bad:
	fprintf(stderr, "swatchctl: bad arguments for '%s'\n", cmd);
	json_decref(a);
	usage(stderr);
	return EX_USAGE;
}
