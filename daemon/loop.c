/* loop.c: epoll event loop with fd watchers (indexed by fd, generation-tagged so a closed
 * and reused fd never gets a stale event), one-shot timers and after-dispatch hooks. A timer
 * armed by a callback of a round runs in a later round, so work split into zero-delay timer
 * steps lets the fds be polled between the steps. */
#include "loop.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"

struct watch {
	loop_fd_fn fn;
	void *user;
	uint32_t gen;
	int active;
};

struct timer {
	int id;
	double when;
	unsigned long round;   /* the round it was armed in */
	loop_fn fn;
	void *user;
};

struct hook {
	loop_fn fn;
	void *user;
};

struct loop {
	int ep;
	struct watch *w;
	int nw;
	uint32_t gen;
	struct timer *t;
	int nt, capt, next_timer;
	struct hook hooks[8];
	int nhooks;
	unsigned long round;   /* dispatch rounds so far */
	int stop;
};

struct loop *loop_new(struct sw_err *err)
{
	int ep = epoll_create1(EPOLL_CLOEXEC);
	if (ep < 0) {
		sw_err_errno(err, "epoll_create1");
		return NULL;
	}
	struct loop *l = SW_NEW(struct loop);
	l->ep = ep;
	return l;
}

void loop_free(struct loop *l)
{
	if (!l)
		return;
	close(l->ep);
	free(l->w);
	free(l->t);
	free(l);
}

int loop_add(struct loop *l, int fd, uint32_t events, loop_fd_fn fn, void *user, struct sw_err *err)
{
	if (fd < 0)
		return sw_err_set(err, "loop: bad fd");
	if (fd >= l->nw) {
		int n = fd + 16;
		l->w = sw_xrealloc_array(l->w, (size_t)n, sizeof *l->w);
		memset(l->w + l->nw, 0, (size_t)(n - l->nw) * sizeof *l->w);
		l->nw = n;
	}
	struct watch *w = &l->w[fd];
	w->fn = fn;
	w->user = user;
	w->gen = ++l->gen;
	w->active = 1;
	struct epoll_event ev = { .events = events, .data.u64 = ((uint64_t)w->gen << 32) | (uint32_t)fd };
	if (epoll_ctl(l->ep, EPOLL_CTL_ADD, fd, &ev) < 0) {
		w->active = 0;
		return sw_err_errno(err, "epoll_ctl add fd %d", fd);
	}
	return 0;
}

int loop_mod(struct loop *l, int fd, uint32_t events)
{
	if (fd < 0 || fd >= l->nw || !l->w[fd].active)
		return -1;
	struct epoll_event ev = { .events = events,
				  .data.u64 = ((uint64_t)l->w[fd].gen << 32) | (uint32_t)fd };
	return epoll_ctl(l->ep, EPOLL_CTL_MOD, fd, &ev);
}

void loop_del(struct loop *l, int fd)
{
	if (fd < 0 || fd >= l->nw || !l->w[fd].active)
		return;
	epoll_ctl(l->ep, EPOLL_CTL_DEL, fd, NULL);
	l->w[fd].active = 0;
	l->w[fd].gen = 0;
}

int loop_timer(struct loop *l, double delay, loop_fn fn, void *user)
{
	if (l->nt == l->capt) {
		l->capt = l->capt ? 2 * l->capt : 8;
		l->t = sw_xrealloc_array(l->t, (size_t)l->capt, sizeof *l->t);
	}
	struct timer *t = &l->t[l->nt++];
	l->next_timer = l->next_timer == INT_MAX ? 1 : l->next_timer + 1;
	t->id = l->next_timer;
	t->when = sw_now() + delay;
	t->round = l->round;
	t->fn = fn;
	t->user = user;
	return t->id;
}

void loop_timer_cancel(struct loop *l, int id)
{
	for (int i = 0; i < l->nt; i++)
		if (l->t[i].id == id) {
			l->t[i] = l->t[--l->nt];
			return;
		}
}

int loop_after(struct loop *l, loop_fn fn, void *user)
{
	if (l->nhooks == (int)(sizeof l->hooks / sizeof *l->hooks))
		return -1;
	l->hooks[l->nhooks++] = (struct hook){ fn, user };
	return 0;
}

/* Runs the timers due that were armed before this round began. */
static void run_timers(struct loop *l)
{
	double now = sw_now();
	for (int i = 0; i < l->nt;) {
		if (l->t[i].when <= now && l->t[i].round != l->round) {
			struct timer t = l->t[i];
			l->t[i] = l->t[--l->nt];
			t.fn(l, t.user);
			i = 0; /* the callback may have changed the array */
			continue;
		}
		i++;
	}
}

int loop_run(struct loop *l, struct sw_err *err)
{
	l->stop = 0;
	while (!l->stop) {
		l->round++;
		int timeout = -1;
		if (l->nt) {
			double next = l->t[0].when;
			for (int i = 1; i < l->nt; i++)
				if (l->t[i].when < next)
					next = l->t[i].when;
			double ms = ceil((next - sw_now()) * 1000.0);
			timeout = ms < 0 ? 0 : ms > 60000 ? 60000 : (int)ms;
		}
		struct epoll_event evs[64];
		int n = epoll_wait(l->ep, evs, 64, timeout);
		if (n < 0) {
			if (errno == EINTR)
				continue;
			return sw_err_errno(err, "epoll_wait");
		}
		for (int i = 0; i < n; i++) {
			int fd = (int)(uint32_t)evs[i].data.u64;
			uint32_t gen = (uint32_t)(evs[i].data.u64 >> 32);
			if (fd >= l->nw || !l->w[fd].active || l->w[fd].gen != gen)
				continue; /* removed (or replaced) by an earlier callback of this round */
			l->w[fd].fn(l, fd, evs[i].events, l->w[fd].user);
		}
		run_timers(l);
		for (int i = 0; i < l->nhooks; i++)
			l->hooks[i].fn(l, l->hooks[i].user);
	}
	return 0;
}

void loop_stop(struct loop *l)
{
	l->stop = 1;
}
