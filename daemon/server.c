/* server.c: listening socket, clients, line framing, output queues, limits, peer checks.
 * One client gets a bounded turn per loop round (a few reads, a few requests served, a few
 * connections accepted): the rest of a pipelined burst waits in its buffer for the backlog
 * timer, so a client that floods requests or never reads its replies cannot hold the loop
 * while others wait for a reply. */
#include "server.h"

#include <errno.h>
#include <fcntl.h>
#include <grp.h>
#include <limits.h>
#include <pwd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/log.h"
#include "protocol/proto.h"

#define ALLOW_MAX 64
#define LINES_PER_TURN 16     /* requests served from one client before the others' turn */
#define READS_PER_TURN 4      /* recv calls per client per round */
/* Connections accepted per round. Not "until EAGAIN": a client connecting in a loop would
 * hold the loop there. A burst waits in the listen backlog (SOMAXCONN) meanwhile. */
#define ACCEPTS_PER_TURN 16

struct server {
	struct loop *loop;
	int fd;
	char path[sizeof(((struct sockaddr_un *)0)->sun_path)];
	int bound;                /* we created path */
	server_line_fn on_line;
	void *user;
	struct client *clients;
	int nclients;
	unsigned long serial;
	size_t max_line, max_queue;
	int max_clients;
	uid_t allow_uid[ALLOW_MAX];
	int nallow_uid;
	gid_t allow_gid[ALLOW_MAX];
	int nallow_gid;
	int hooked;
	int backlog_timer;        /* armed while a client has lines waiting (0: none) */
};

/* ---- allow-lists ----------------------------------------------------------------------- */

static int parse_ids(const char *list, int users, unsigned *out, int *n, struct sw_err *err)
{
	*n = 0;
	char buf[1024];
	snprintf(buf, sizeof buf, "%s", list);
	char *save;
	for (char *tok = strtok_r(buf, ", \t", &save); tok; tok = strtok_r(NULL, ", \t", &save)) {
		if (*n == ALLOW_MAX)
			return sw_err_set(err, "socket.allow_%s: more than %d entries", users ? "users" : "groups", ALLOW_MAX);
		char *end;
		unsigned long v = strtoul(tok, &end, 10);
		if (*end == '\0') {
			out[(*n)++] = (unsigned)v;
			continue;
		}
		if (users) {
			struct passwd *pw = getpwnam(tok);
			if (!pw)
				return sw_err_set(err, "socket.allow_users: no user '%s'", tok);
			out[(*n)++] = pw->pw_uid;
		} else {
			struct group *gr = getgrnam(tok);
			if (!gr)
				return sw_err_set(err, "socket.allow_groups: no group '%s'", tok);
			out[(*n)++] = gr->gr_gid;
		}
	}
	return 0;
}

int server_configure(struct server *s, const struct sw_config *cfg, struct sw_err *err)
{
	unsigned uids[ALLOW_MAX], gids[ALLOW_MAX];
	int nu, ng;
	if (parse_ids(cfg_str(cfg, "socket.allow_users"), 1, uids, &nu, err) ||
	    parse_ids(cfg_str(cfg, "socket.allow_groups"), 0, gids, &ng, err))
		return -1;
	for (int i = 0; i < nu; i++)
		s->allow_uid[i] = uids[i];
	for (int i = 0; i < ng; i++)
		s->allow_gid[i] = gids[i];
	s->nallow_uid = nu;
	s->nallow_gid = ng;
	s->max_line = (size_t)cfg_int(cfg, "socket.max_line");
	s->max_queue = (size_t)cfg_int(cfg, "socket.max_queue");
	s->max_clients = (int)cfg_int(cfg, "socket.max_clients");
	return 0;
}

/* 1 when the peer may talk to us: no lists, or its uid, primary gid or one of its user's
 * groups is listed. */
static int peer_allowed(const struct server *s, uid_t uid, gid_t gid)
{
	if (!s->nallow_uid && !s->nallow_gid)
		return 1;
	if (uid == 0 || uid == geteuid())
		return 1;
	for (int i = 0; i < s->nallow_uid; i++)
		if (s->allow_uid[i] == uid)
			return 1;
	for (int i = 0; i < s->nallow_gid; i++)
		if (s->allow_gid[i] == gid)
			return 1;
	if (s->nallow_gid) {
		struct passwd *pw = getpwuid(uid);
		if (pw) {
			gid_t groups[256];
			int n = 256;
			if (getgrouplist(pw->pw_name, gid, groups, &n) >= 0)
				for (int k = 0; k < n; k++)
					for (int i = 0; i < s->nallow_gid; i++)
						if (s->allow_gid[i] == groups[k])
							return 1;
		}
	}
	return 0;
}

/* ---- clients --------------------------------------------------------------------------- */

static void client_free(struct client *c)
{
	free(c->in);
	free(c->out);
	free(c);
}

static void reap(struct loop *l, void *user)
{
	(void)l;
	struct server *s = user;
	for (struct client *c = s->clients, *next; c; c = next) {
		next = c->next;
		if (!c->dead)
			continue;
		if (c->prev)
			c->prev->next = c->next;
		else
			s->clients = c->next;
		if (c->next)
			c->next->prev = c->prev;
		client_free(c);
	}
}

/* Closes the connection now; the struct goes after the dispatch round (callbacks up the stack
 * may still hold it). */
static void client_drop(struct client *c, const char *why)
{
	if (c->dead)
		return;
	LOG_D("client #%lu: closed (%s)", c->serial, why);
	loop_del(c->srv->loop, c->fd);
	close(c->fd);
	c->fd = -1;
	c->dead = 1;
	c->srv->nclients--;
}

/* Reads wait while the client's own lines wait: the kernel's buffer holds the rest. */
static void update_events(struct client *c)
{
	uint32_t ev = (c->eof || c->backlog ? 0 : EPOLLIN) | (c->outlen > c->outoff ? EPOLLOUT : 0);
	loop_mod(c->srv->loop, c->fd, ev);
}

static void flush(struct client *c)
{
	while (c->outoff < c->outlen) {
		ssize_t n = send(c->fd, c->out + c->outoff, c->outlen - c->outoff, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
			break;
		if (n <= 0) {
			client_drop(c, n < 0 ? strerror(errno) : "peer gone");
			return;
		}
		c->outoff += (size_t)n;
	}
	if (c->outoff == c->outlen)
		c->outoff = c->outlen = 0;
	if (c->eof && c->outlen == 0) {
		client_drop(c, "end of input, replies sent");
		return;
	}
	update_events(c);
}

static void queue_bytes(struct client *c, const char *data, size_t len)
{
	if (c->dead)
		return;
	size_t pending = c->outlen - c->outoff;
	if (pending + len > c->srv->max_queue) {
		LOG_W("client #%lu (pid %d): %zu bytes unread, more than socket.max_queue: dropped",
		      c->serial, (int)c->pid, pending);
		client_drop(c, "output queue full");
		return;
	}
	if (c->outoff && c->outlen + len > c->outcap) {
		memmove(c->out, c->out + c->outoff, pending);
		c->outlen = pending;
		c->outoff = 0;
	}
	if (c->outlen + len > c->outcap) {
		size_t cap = c->outcap ? c->outcap : 4096;
		while (cap < c->outlen + len)
			cap *= 2;
		c->out = sw_xrealloc_array(c->out, cap, 1);
		c->outcap = cap;
	}
	memcpy(c->out + c->outlen, data, len);
	c->outlen += len;
	flush(c);
}

void server_send(struct client *c, const json_t *j)
{
	size_t len;
	char *s = proto_encode(j, &len);
	if (!s) {
		LOG_E("client #%lu: cannot encode a reply", c->serial);
		return;
	}
	queue_bytes(c, s, len);
	free(s);
}

void server_broadcast(struct server *s, const json_t *j)
{
	size_t len;
	char *text = proto_encode(j, &len);
	if (!text)
		return;
	for (struct client *c = s->clients; c; c = c->next)
		if (c->subscribed && !c->dead)
			queue_bytes(c, text, len);
	free(text);
}

/* Hands up to LINES_PER_TURN complete lines in c->in to the callback; handles over-long
 * lines. Returns 1 when complete lines are left for a later turn, else 0. */
static int process_input(struct client *c)
{
	struct server *s = c->srv;
	size_t start = 0;
	int served = 0, more = 0;
	for (;;) {
		if (c->dead)
			return 0;
		char *nl = memchr(c->in + start, '\n', c->inlen - start);
		if (!nl)
			break;
		if (served++ == LINES_PER_TURN) {
			more = 1;
			break;
		}
		size_t len = (size_t)(nl - (c->in + start));
		if (c->discarding) {
			c->discarding = 0; /* the end of the line we refused */
		} else if (len > s->max_line) {
			json_t *r = proto_reply_error(NULL, PE_LINE_TOO_LONG, "line longer than %zu bytes: refused",
						      s->max_line);
			server_send(c, r);
			json_decref(r);
		} else {
			char *line = c->in + start;
			line[len] = '\0';
			if (len && line[len - 1] == '\r')
				line[--len] = '\0';
			if (len)
				s->on_line(s->user, c, line, len);
		}
		start += len + 1;
	}
	memmove(c->in, c->in + start, c->inlen - start);
	c->inlen -= start;
	if (more)
		return 1;
	if (!c->discarding && c->inlen > s->max_line) {
		json_t *r = proto_reply_error(NULL, PE_LINE_TOO_LONG,
					      "line longer than %zu bytes: refused and skipped", s->max_line);
		server_send(c, r);
		json_decref(r);
		LOG_W("client #%lu: line longer than %zu bytes refused", c->serial, s->max_line);
		c->discarding = 1;
		c->inlen = 0;
	} else if (c->discarding) {
		c->inlen = 0;
	}
	return 0;
}

static void serve_backlog(struct loop *l, void *user);

/* c has lines waiting: no reads until they are served, from the backlog timer. */
static void set_backlog(struct client *c)
{
	struct server *s = c->srv;
	c->backlog = 1;
	update_events(c);
	if (!s->backlog_timer)
		s->backlog_timer = loop_timer(s->loop, 0, serve_backlog, s);
}

/* The peer shut down its side and every complete line was served: a last line without a
 * newline still counts; the connection closes once the replies are sent. */
static void finish_input(struct client *c)
{
	if (c->inlen && !c->discarding) {
		c->in[c->inlen++] = '\n';
		if (process_input(c)) {
			set_backlog(c);
			return;
		}
	}
	if (!c->dead)
		flush(c);
}

/* One more turn for every client with lines waiting. */
static void serve_backlog(struct loop *l, void *user)
{
	(void)l;
	struct server *s = user;
	s->backlog_timer = 0;
	for (struct client *c = s->clients; c; c = c->next) {
		if (c->dead || !c->backlog)
			continue;
		c->backlog = 0;
		if (process_input(c))
			set_backlog(c);
		else if (!c->dead && c->eof)
			finish_input(c);
		else if (!c->dead)
			update_events(c);
	}
}

static void on_client(struct loop *l, int fd, uint32_t events, void *user)
{
	(void)l;
	(void)fd;
	struct client *c = user;
	if (events & EPOLLOUT)
		flush(c);
	if (c->dead || c->backlog)
		return; /* its lines waiting are served first, from the backlog timer */
	if (events & (EPOLLIN | EPOLLHUP | EPOLLERR)) {
		size_t room = c->srv->max_line + 2;
		if (c->incap < room) {
			c->in = sw_xrealloc_array(c->in, room, 1);
			c->incap = room;
		}
		/* Read what fits; a line longer than the limit is detected as the buffer fills. */
		for (int rounds = 0; rounds < READS_PER_TURN && !c->dead && !c->eof; rounds++) {
			ssize_t n = recv(c->fd, c->in + c->inlen, c->incap - c->inlen - 1, MSG_DONTWAIT);
			if (n < 0 && errno == EINTR)
				continue;
			if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
				break;
			if (n < 0) {
				client_drop(c, strerror(errno));
				return;
			}
			if (n == 0) {
				c->eof = 1;
				break;
			}
			c->inlen += (size_t)n;
			if (process_input(c)) {
				set_backlog(c);
				return;
			}
		}
		if (!c->dead && c->eof)
			finish_input(c);
	}
}

static void refuse(int fd, enum proto_errc code, const char *msg)
{
	json_t *r = proto_reply_error(NULL, code, "%s", msg);
	size_t len;
	char *s = proto_encode(r, &len);
	if (s) {
		ssize_t n = send(fd, s, len, MSG_NOSIGNAL | MSG_DONTWAIT);
		(void)n;
	}
	free(s);
	json_decref(r);
	close(fd);
}

static void on_accept(struct loop *l, int lfd, uint32_t events, void *user)
{
	(void)events;
	struct server *s = user;
	for (int i = 0; i < ACCEPTS_PER_TURN; i++) {
		int fd = accept4(lfd, NULL, NULL, SOCK_CLOEXEC | SOCK_NONBLOCK);
		if (fd < 0) {
			if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
				LOG_W("accept: %s", strerror(errno));
			return;
		}
		struct ucred cr = { 0, (uid_t)-1, (gid_t)-1 };
		socklen_t crlen = sizeof cr;
		if (getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cr, &crlen) < 0) {
			LOG_W("SO_PEERCRED: %s", strerror(errno));
			close(fd);
			continue;
		}
		unsigned long serial = ++s->serial;
		if (!peer_allowed(s, cr.uid, cr.gid)) {
			LOG_W("client #%lu: pid %d uid %d gid %d is not allowed (socket.allow_users, socket.allow_groups)",
			      serial, (int)cr.pid, (int)cr.uid, (int)cr.gid);
			refuse(fd, PE_DENIED, "this user may not use swatchd (socket.allow_users, socket.allow_groups)");
			continue;
		}
		if (s->nclients >= s->max_clients) {
			LOG_W("client #%lu: pid %d refused: %d clients connected (socket.max_clients)",
			      serial, (int)cr.pid, s->nclients);
			refuse(fd, PE_TOO_MANY_CLIENTS, "too many clients connected (socket.max_clients)");
			continue;
		}
		struct client *c = SW_NEW(struct client);
		c->srv = s;
		c->fd = fd;
		c->serial = serial;
		c->pid = cr.pid;
		c->uid = cr.uid;
		c->gid = cr.gid;
		struct sw_err err;
		if (loop_add(l, fd, EPOLLIN, on_client, c, &err)) {
			LOG_E("client #%lu: %s", serial, err.msg);
			close(fd);
			free(c);
			continue;
		}
		c->next = s->clients;
		if (s->clients)
			s->clients->prev = c;
		s->clients = c;
		s->nclients++;
		LOG_D("client #%lu: connected: pid %d uid %d gid %d", serial, (int)cr.pid, (int)cr.uid, (int)cr.gid);
	}
}

/* ---- open / close ---------------------------------------------------------------------- */

static struct server *server_new(struct loop *l, const struct sw_config *cfg, server_line_fn fn,
				 void *user, struct sw_err *err)
{
	struct server *s = SW_NEW(struct server);
	s->loop = l;
	s->fd = -1;
	s->on_line = fn;
	s->user = user;
	if (server_configure(s, cfg, err)) {
		free(s);
		return NULL;
	}
	return s;
}

static int start_listening(struct server *s, struct sw_err *err)
{
	if (loop_add(s->loop, s->fd, EPOLLIN, on_accept, s, err))
		return -1;
	if (loop_after(s->loop, reap, s))
		return sw_err_set(err, "loop: too many hooks");
	s->hooked = 1;
	return 0;
}

struct server *server_adopt(struct loop *l, int fd, const struct sw_config *cfg,
			    server_line_fn fn, void *user, struct sw_err *err)
{
	struct server *s = server_new(l, cfg, fn, user, err);
	if (!s)
		return NULL;
	s->fd = fd;
	fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
	struct sockaddr_un a;
	socklen_t alen = sizeof a;
	if (getsockname(fd, (struct sockaddr *)&a, &alen) == 0 && a.sun_family == AF_UNIX)
		snprintf(s->path, sizeof s->path, "%s", a.sun_path);
	if (start_listening(s, err)) {
		free(s);
		return NULL;
	}
	return s;
}

struct server *server_open(struct loop *l, const struct sw_config *cfg, server_line_fn fn,
			   void *user, struct sw_err *err)
{
	const char *path = cfg_str(cfg, "socket.path");
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	if (!*path || strlen(path) >= sizeof a.sun_path) {
		sw_err_set(err, "socket.path '%s': empty or longer than %zu bytes", path, sizeof a.sun_path - 1);
		return NULL;
	}
	snprintf(a.sun_path, sizeof a.sun_path, "%s", path);
	/* The folder holding the socket. */
	char dir[PATH_MAX];
	snprintf(dir, sizeof dir, "%s", path);
	char *slash = strrchr(dir, '/');
	if (slash && slash != dir) {
		*slash = '\0';
		if (sw_mkdir_p(dir, 0755, err)) {
			sw_err_prefix(err, "socket.path");
			return NULL;
		}
	}
	struct server *s = server_new(l, cfg, fn, user, err);
	if (!s)
		return NULL;
	s->fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
	if (s->fd < 0) {
		sw_err_errno(err, "socket");
		free(s);
		return NULL;
	}
	struct stat st;
	if (lstat(path, &st) == 0) {
		if (!S_ISSOCK(st.st_mode)) {
			sw_err_set(err, "socket.path %s exists and is not a socket", path);
			goto fail;
		}
		int probe = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
		if (probe >= 0 && connect(probe, (struct sockaddr *)&a, sizeof a) == 0) {
			close(probe);
			sw_err_set(err, "socket.path %s: another swatchd is listening there", path);
			goto fail;
		}
		if (probe >= 0)
			close(probe);
		unlink(path); /* stale, from a daemon that died */
	}
	mode_t old = umask(0177);
	int rc = bind(s->fd, (struct sockaddr *)&a, sizeof a);
	umask(old);
	if (rc < 0) {
		sw_err_errno(err, "bind %s", path);
		goto fail;
	}
	snprintf(s->path, sizeof s->path, "%s", path);
	s->bound = 1;
	const char *group = cfg_str(cfg, "socket.group");
	if (*group) {
		struct group *gr = getgrnam(group);
		char *end;
		gid_t gid = gr ? gr->gr_gid : (gid_t)strtoul(group, &end, 10);
		if (!gr && *end) {
			sw_err_set(err, "socket.group: no group '%s'", group);
			goto fail;
		}
		if (chown(path, (uid_t)-1, gid) < 0) {
			sw_err_errno(err, "socket.group: chown %s to group %s", path, group);
			goto fail;
		}
	}
	if (chmod(path, (mode_t)cfg_int(cfg, "socket.mode")) < 0) {
		sw_err_errno(err, "socket.mode: chmod %s", path);
		goto fail;
	}
	/* The longest backlog the kernel allows (net.core.somaxconn caps it): a burst of connects
	 * waits there for its turn (ACCEPTS_PER_TURN a round) instead of failing. A client whose
	 * socket does not block (Python's socket.settimeout, for one) gets EAGAIN from connect
	 * once the backlog is full. systemd/swatchd.socket asks for the same (Backlog=). */
	if (listen(s->fd, SOMAXCONN) < 0) {
		sw_err_errno(err, "listen %s", path);
		goto fail;
	}
	if (start_listening(s, err))
		goto fail;
	return s;
fail:
	if (s->bound)
		unlink(path);
	close(s->fd);
	free(s);
	return NULL;
}

/* The loop must not run again after this (the reap hook stays registered): main calls it
 * once, after loop_run returned. */
void server_close(struct server *s)
{
	if (!s)
		return;
	for (struct client *c = s->clients; c; c = c->next) {
		if (!c->dead && c->outlen > c->outoff) {
			/* Best effort: the last words (shutdown events) to clients that read. */
			ssize_t n = send(c->fd, c->out + c->outoff, c->outlen - c->outoff, MSG_NOSIGNAL | MSG_DONTWAIT);
			(void)n;
		}
		client_drop(c, "daemon stopping");
	}
	reap(s->loop, s);
	if (s->backlog_timer)
		loop_timer_cancel(s->loop, s->backlog_timer);
	loop_del(s->loop, s->fd);
	close(s->fd);
	if (s->bound)
		unlink(s->path);
	free(s);
}

int server_clients(const struct server *s)
{
	return s->nclients;
}

struct client *server_find(struct server *s, unsigned long serial)
{
	for (struct client *c = s->clients; c; c = c->next)
		if (c->serial == serial && !c->dead)
			return c;
	return NULL;
}

const char *server_path(const struct server *s)
{
	return s->path;
}
