/* sdnotify.c: the sd_listen_fds() and sd_notify() calls behind sdnotify.h, with libsystemd.
 * Owns nothing but the last status string; the event loop owns the watchdog timer. */
#include "sdnotify.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <systemd/sd-daemon.h>

#include "swatchd.h"

void sdn_init(struct sdn *n)
{
	uint64_t usec = 0;
	memset(n, 0, sizeof *n);
	/* > 0: the watchdog is on and meant for this pid */
	if (sd_watchdog_enabled(1, &usec) > 0)
		n->watchdog_usec = usec;
}

int sdn_listen_fd(int *fd, struct sw_err *err)
{
	*fd = -1;
	int count = sd_listen_fds(1);
	if (count < 0) {
		errno = -count;
		return sw_err_errno(err, "socket activation: LISTEN_FDS");
	}
	if (count == 0)
		return 0;
	if (count > 1)
		return sw_err_set(err, "socket activation: %d sockets passed, swatchd takes one "
				  "(one ListenStream= in swatchd.socket)", count);
	int s = SD_LISTEN_FDS_START;
	int r = sd_is_socket_unix(s, SOCK_STREAM, 1, NULL, 0);
	if (r < 0) {
		errno = -r;
		return sw_err_errno(err, "socket activation: fd %d", s);
	}
	if (r == 0)
		return sw_err_set(err, "socket activation: fd %d is not a listening Unix stream socket "
				  "(ListenStream=/path in swatchd.socket)", s);
	int fl = fcntl(s, F_GETFL);
	if (fl < 0 || fcntl(s, F_SETFL, fl | O_NONBLOCK) < 0 || fcntl(s, F_SETFD, FD_CLOEXEC) < 0)
		return sw_err_errno(err, "socket activation: fd %d", s);
	*fd = s;
	return 0;
}

int sdn_ready(struct sdn *n, const char *status)
{
	snprintf(n->status, sizeof n->status, "%s", status);
	return sd_notifyf(0, "READY=1\nSTATUS=%s", n->status);
}

int sdn_status(struct sdn *n, const char *fmt, ...)
{
	char s[sizeof n->status];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(s, sizeof s, fmt, ap);
	va_end(ap);
	if (strcmp(s, n->status) == 0)
		return 0;
	memcpy(n->status, s, sizeof s);
	return sd_notifyf(0, "STATUS=%s", n->status);
}

int sdn_stopping(struct sdn *n, const char *status)
{
	if (n->stopping)
		return 0;
	n->stopping = 1;
	snprintf(n->status, sizeof n->status, "%s", status);
	return sd_notifyf(0, "STOPPING=1\nSTATUS=%s", n->status);
}

int sdn_watchdog(struct sdn *n)
{
	if (!n->watchdog_usec)
		return 0;
	return sd_notify(0, "WATCHDOG=1");
}

long sdn_watchdog_ms(const struct sdn *n)
{
	if (!n->watchdog_usec)
		return 0;
	long ms = (long)(n->watchdog_usec / 2000);
	return ms > 0 ? ms : 1;
}

void sdn_describe(const struct swatchd *d, char *buf, size_t size)
{
	const char *scan = d->seq ? d->seq->res.id : "";
	if (d->stopping) {
		snprintf(buf, size, "stopping%s%s", d->seq ? ", interrupting scan " : "", scan);
		return;
	}
	switch (d->state) {
	case SEQ_CAPTURING:
		if (!strcmp(d->stage, "calibrate"))
			snprintf(buf, size, "calibrating %s", scan);
		else if (d->steps > 0)
			snprintf(buf, size, "capturing frame %d/%d of scan %s",
				 d->step < d->steps ? d->step + 1 : d->steps, d->steps, scan);
		else
			snprintf(buf, size, "capturing scan %s", scan);
		return;
	case SEQ_WAITING:
		snprintf(buf, size, "waiting for the operator: %s", d->prompt[0] ? d->prompt : "continue");
		return;
	case SEQ_SOLVING:
		if (d->stage[0] && d->steps > 0)
			snprintf(buf, size, "solving (%s %d/%d) scan %s", d->stage, d->step, d->steps, scan);
		else
			snprintf(buf, size, "solving scan %s", scan);
		return;
	case SEQ_IDLE:
		break;
	}
	const char *cam = !d->camera_st.ok ? (d->task ? "camera opening" : "camera absent")
			  : d->camera.state == CAM_ABSENT ? "camera absent" : "camera ready";
	snprintf(buf, size, "idle, %s%s", cam,
		 d->lights_st.ok && !d->lights_st.failed ? "" : ", lights unavailable");
}

static void on_watchdog(struct loop *l, void *user)
{
	struct sdn *n = user;
	sdn_watchdog(n);
	loop_timer(l, (double)sdn_watchdog_ms(n) / 1000.0, on_watchdog, n);
}

static void after_dispatch(struct loop *l, void *user)
{
	(void)l;
	struct sdn *n = user;
	char s[sizeof n->status];
	sdn_describe(n->d, s, sizeof s);
	if (n->d->stopping && !n->stopping)
		sdn_stopping(n, s);
	else
		sdn_status(n, "%s", s);
}

int sdn_attach(struct sdn *n, struct loop *l, const struct swatchd *d, struct sw_err *err)
{
	n->d = d;
	if (loop_after(l, after_dispatch, n))
		return sw_err_set(err, "sd_notify: no room for a loop hook");
	if (n->watchdog_usec)
		loop_timer(l, (double)sdn_watchdog_ms(n) / 1000.0, on_watchdog, n);
	return 0;
}
