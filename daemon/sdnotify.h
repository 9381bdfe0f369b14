/* sdnotify.h: swatchd's systemd glue: the listening socket passed by socket activation
 * (sd_listen_fds), readiness, status and stopping notifications and the watchdog (sd_notify).
 * Outside systemd (no LISTEN_FDS, no NOTIFY_SOCKET) every call does nothing and succeeds. */
#ifndef SW_SDNOTIFY_H
#define SW_SDNOTIFY_H

#include <stddef.h>
#include <stdint.h>

#include "loop.h"
#include "base/err.h"

struct swatchd;

struct sdn {
	uint64_t watchdog_usec; /* WATCHDOG_USEC for this process; 0 when there is no watchdog */
	char status[256];       /* the last STATUS= sent, so that each change is sent once */
	int stopping;           /* STOPPING=1 sent */
	const struct swatchd *d; /* the daemon described by STATUS= (sdn_attach) */
};

/* Reads WATCHDOG_USEC (and WATCHDOG_PID) and removes them from the environment. Call once
 * at start-up, before any thread starts. */
void sdn_init(struct sdn *n);

/* The socket the service manager passed (LISTEN_FDS), made non-blocking and close-on-exec;
 * LISTEN_* leave the environment. Returns 0 with *fd that socket, or with *fd = -1 when none
 * was passed; -1 with err when what was passed is not exactly one listening Unix stream
 * socket. */
int sdn_listen_fd(int *fd, struct sw_err *err);

/* The notifications. Each returns sd_notify's result: > 0 sent, 0 no NOTIFY_SOCKET, < 0 a
 * negative errno (callers may ignore it: a lost notification does not stop the daemon). */
/* READY=1 with the first STATUS=. */
int sdn_ready(struct sdn *n, const char *status);
/* STATUS=, e.g. "idle, camera absent" or "capturing light 3/6"; sent only when it changed. */
int sdn_status(struct sdn *n, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* STOPPING=1 with a last STATUS=; once (later calls return 0). */
int sdn_stopping(struct sdn *n, const char *status);
/* WATCHDOG=1; the event loop calls it from a timer every sdn_watchdog_ms(). */
int sdn_watchdog(struct sdn *n);

/* The event loop's watchdog timer interval: half of WATCHDOG_USEC, in milliseconds (at
 * least 1); 0 when the watchdog is off. */
long sdn_watchdog_ms(const struct sdn *n);

/* The daemon's state in one line, as STATUS= tells it: "idle, camera ready",
 * "idle, camera absent", "capturing frame 3/8 of scan ID", "waiting for the operator: ...",
 * "solving (normals 2/5) scan ID", "stopping". */
void sdn_describe(const struct swatchd *d, char *buf, size_t size);

/* After READY=1: arms the watchdog timer on the loop (when the watchdog is on) and an
 * after-dispatch hook that sends STATUS= whenever sdn_describe() changes, and STOPPING=1 as
 * soon as the daemon starts stopping. n and d must outlive the loop. Returns 0, or -1 with
 * err (the loop has no room for the hook). */
int sdn_attach(struct sdn *n, struct loop *l, const struct swatchd *d, struct sw_err *err);

#endif
