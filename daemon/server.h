/* server.h: the Unix socket server: the listening socket (bound from socket.path, mode and
 * group, or adopted from socket activation), clients with their line buffers and output
 * queues, the limits (line length, client count, bytes queued per client) and the peer
 * credential check (SO_PEERCRED against socket.allow_users / allow_groups). Complete lines go
 * to a callback, a bounded number per client per loop round; a client that does not read is
 * dropped, never waited for. */
#ifndef SWD_SERVER_H
#define SWD_SERVER_H

#include <jansson.h>
#include <stddef.h>
#include <sys/types.h>

#include "loop.h"
#include "base/config.h"
#include "base/err.h"

struct server;

struct client {
	struct server *srv;
	int fd;
	unsigned long serial;     /* for logs: client #N */
	pid_t pid;
	uid_t uid;
	gid_t gid;
	int subscribed;
	char *in;
	size_t inlen, incap;
	int discarding;           /* skipping the rest of an over-long line */
	int backlog;              /* complete lines in `in` wait for the next turn */
	char *out;
	size_t outlen, outoff, outcap;
	int eof;                  /* the peer shut down its side: close once flushed */
	int dead;                 /* closed; freed after the dispatch round */
	struct client *next, *prev;
};

/* Called for each complete line (newline stripped, NUL-terminated at len). */
typedef void (*server_line_fn)(void *user, struct client *c, const char *line, size_t len);

/* Binds socket.path (replacing a stale socket, refusing one a live daemon answers on), sets
 * its mode and group, and listens. Returns NULL with err set. */
struct server *server_open(struct loop *l, const struct sw_config *cfg, server_line_fn fn,
			   void *user, struct sw_err *err);
/* Same on an already listening fd (socket activation: sd_listen_fds). The path is then not
 * unlinked at close. */
struct server *server_adopt(struct loop *l, int fd, const struct sw_config *cfg,
			    server_line_fn fn, void *user, struct sw_err *err);
/* Re-reads the limits and allow-lists (SIGHUP). Returns 0, or -1 with err (nothing changed). */
int server_configure(struct server *s, const struct sw_config *cfg, struct sw_err *err);
/* Closes every client and the socket; unlinks a path it bound. */
void server_close(struct server *s);

/* Queues j (borrowed) as one line to c; drops c when its queue would exceed the limit. */
void server_send(struct client *c, const json_t *j);
/* Sends j to every subscribed client. */
void server_broadcast(struct server *s, const json_t *j);
int server_clients(const struct server *s);
/* The live client with this serial, or NULL (it went away): for replies sent later. */
struct client *server_find(struct server *s, unsigned long serial);
const char *server_path(const struct server *s);

#endif
