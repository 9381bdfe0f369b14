/* loop.h: swatchd's one event loop (epoll): file descriptors, timers and after-dispatch
 * hooks. Everything runs on the loop's thread; workers talk to it through jobs.h. */
#ifndef SWD_LOOP_H
#define SWD_LOOP_H

#include <stdint.h>
#include <sys/epoll.h>

#include "base/err.h"

struct loop;

typedef void (*loop_fd_fn)(struct loop *l, int fd, uint32_t events, void *user);
typedef void (*loop_fn)(struct loop *l, void *user);

/* Returns NULL with err set when epoll is unavailable. */
struct loop *loop_new(struct sw_err *err);
/* Frees the loop; the fds stay open (their owners close them). */
void loop_free(struct loop *l);

/* Watches fd for events (EPOLLIN, EPOLLOUT...). One watcher per fd. Returns 0 or -1. */
int loop_add(struct loop *l, int fd, uint32_t events, loop_fd_fn fn, void *user, struct sw_err *err);
int loop_mod(struct loop *l, int fd, uint32_t events);
/* Stops watching fd; safe from inside a callback (pending events for it are dropped). */
void loop_del(struct loop *l, int fd);

/* Calls fn once after delay seconds; armed from a callback, in a later round than this one
 * even with delay 0 (the fds are polled first). Returns a timer id (> 0). */
int loop_timer(struct loop *l, double delay, loop_fn fn, void *user);
void loop_timer_cancel(struct loop *l, int id);
/* Calls fn after every dispatch round (deferred frees, flushing). Returns 0 or -1. */
int loop_after(struct loop *l, loop_fn fn, void *user);

/* Runs until loop_stop. Returns 0, or -1 with err when epoll fails. */
int loop_run(struct loop *l, struct sw_err *err);
void loop_stop(struct loop *l);

#endif
