/* lights_rigfw.c: the rigfw lights backend: the USB light-controller board of
 * firmware-proto/ (PROTOCOL.md there). One transport interface with two implementations,
 * libusb bulk transfers (lights.device=usb:VID:PID[:SERIAL]) and a Unix socket to rigfw-sim
 * (lights.device=unix:PATH), and one protocol layer above them built on the codec the
 * firmware uses.
 *
 * Channels: light k of the rig is the board's light channel k; channel lights.backlight of
 * the rig (when >= 0) is the board's backlight. The board allows at most one light, with or
 * without the backlight; the daemon only ever asks for one light, none, or the backlight
 * alone.
 *
 * A lost link (no reply within lights.timeout_ms, connection closed, device gone) fails the
 * call that saw it. The backend then reconnects, and says HELLO again, only from a state
 * where the host has every light off: on set(0), or on a set when the last successful mask
 * was 0. A heartbeat, or a set in the middle of a scan, never silently resumes a scan
 * across a board that went away or restarted. */
#include "rig/rig.h"

#include <errno.h>
#include <libusb.h>
#include <poll.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include "../../firmware-proto/include/rigfw_proto.h"
#include "base/log.h"

/* ---- transport ------------------------------------------------------------------------ */

struct rigfw_transport;

struct rigfw_transport_ops {
	const char *name;
	/* Writes all of buf within timeout_ms. Returns 0, or -1 with err. */
	int (*write)(struct rigfw_transport *t, const uint8_t *buf, size_t n, int timeout_ms,
		     struct sw_err *err);
	/* Reads what arrives within timeout_ms. Returns the byte count (> 0), 0 on timeout, or
	 * -1 with err when the link is gone. */
	int (*read)(struct rigfw_transport *t, uint8_t *buf, size_t cap, int timeout_ms,
		    struct sw_err *err);
	/* Releases the link and frees t. */
	void (*close)(struct rigfw_transport *t);
};

struct rigfw_transport {
	const struct rigfw_transport_ops *ops;
};

/* ---- transport: Unix socket (the simulator) ------------------------------------------- */

struct unix_transport {
	struct rigfw_transport base;
	int fd;
};

static int unix_write(struct rigfw_transport *t, const uint8_t *buf, size_t n, int timeout_ms,
		      struct sw_err *err)
{
	struct unix_transport *u = (struct unix_transport *)t;
	while (n > 0) {
		struct pollfd pf = { .fd = u->fd, .events = POLLOUT };
		int r = poll(&pf, 1, timeout_ms);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return sw_err_errno(err, "poll");
		if (r == 0)
			return sw_err_set(err, "write timed out after %d ms", timeout_ms);
		ssize_t k = send(u->fd, buf, n, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (k < 0 && (errno == EINTR || errno == EAGAIN))
			continue;
		if (k < 0)
			return sw_err_errno(err, "sending to the board");
		buf += k;
		n -= (size_t)k;
	}
	return 0;
}

static int unix_read(struct rigfw_transport *t, uint8_t *buf, size_t cap, int timeout_ms,
		     struct sw_err *err)
{
	struct unix_transport *u = (struct unix_transport *)t;
	for (;;) {
		struct pollfd pf = { .fd = u->fd, .events = POLLIN };
		int r = poll(&pf, 1, timeout_ms);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return sw_err_errno(err, "poll");
		if (r == 0)
			return 0;
		ssize_t k = recv(u->fd, buf, cap, MSG_DONTWAIT);
		if (k < 0 && (errno == EINTR || errno == EAGAIN))
			continue;
		if (k < 0)
			return sw_err_errno(err, "reading from the board");
		if (k == 0)
			return sw_err_set(err, "the board closed the connection");
		return (int)k;
	}
}

static void unix_close(struct rigfw_transport *t)
{
	struct unix_transport *u = (struct unix_transport *)t;
	close(u->fd);
	free(u);
}

static const struct rigfw_transport_ops unix_transport_ops = {
	.name = "unix", .write = unix_write, .read = unix_read, .close = unix_close,
};

static int unix_open(const char *path, struct rigfw_transport **out, struct sw_err *err)
{
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	if (!*path)
		return sw_err_set(err, "unix: no socket path");
	if (strlen(path) >= sizeof sa.sun_path)
		return sw_err_set(err, "unix:%s: path too long", path);
	memcpy(sa.sun_path, path, strlen(path) + 1);
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd < 0)
		return sw_err_errno(err, "socket");
	if (connect(fd, (struct sockaddr *)&sa, sizeof sa) < 0) {
		sw_err_errno(err, "connecting to unix:%s", path);
		close(fd);
		return -1;
	}
	struct unix_transport *u = calloc(1, sizeof *u);
	if (!u) {
		close(fd);
		return sw_err_set(err, "out of memory");
	}
	u->base.ops = &unix_transport_ops;
	u->fd = fd;
	*out = &u->base;
	return 0;
}

/* ---- transport: USB bulk (libusb) ----------------------------------------------------- */

struct usb_transport {
	struct rigfw_transport base;
	libusb_context *ctx;
	libusb_device_handle *h;
	int iface;
	int claimed;
	uint8_t ep_in, ep_out;
};

static int usb_fail(struct sw_err *err, const char *what, int r)
{
	return sw_err_set(err, "%s: %s", what, libusb_strerror((enum libusb_error)r));
}

static int usb_write(struct rigfw_transport *t, const uint8_t *buf, size_t n, int timeout_ms,
		     struct sw_err *err)
{
	struct usb_transport *u = (struct usb_transport *)t;
	int done = 0;
	/* Frames are a byte stream on the pipe: no zero-length packet is needed. */
	int r = libusb_bulk_transfer(u->h, u->ep_out, (unsigned char *)buf, (int)n, &done,
				     (unsigned)(timeout_ms > 0 ? timeout_ms : 1));
	if (r == LIBUSB_ERROR_TIMEOUT)
		return sw_err_set(err, "USB write timed out after %d ms (%d of %zu bytes)", timeout_ms,
				  done, n);
	if (r)
		return usb_fail(err, "USB write", r);
	if ((size_t)done != n)
		return sw_err_set(err, "USB write: %d of %zu bytes", done, n);
	return 0;
}

static int usb_read(struct rigfw_transport *t, uint8_t *buf, size_t cap, int timeout_ms,
		    struct sw_err *err)
{
	struct usb_transport *u = (struct usb_transport *)t;
	int got = 0;
	/* cap is a multiple of every full- and high-speed bulk packet size: no overflow. */
	int r = libusb_bulk_transfer(u->h, u->ep_in, buf, (int)cap, &got,
				     (unsigned)(timeout_ms > 0 ? timeout_ms : 1));
	if (r == 0 || (r == LIBUSB_ERROR_TIMEOUT && got > 0))
		return got;
	if (r == LIBUSB_ERROR_TIMEOUT)
		return 0;
	return usb_fail(err, "USB read", r);
}

static void usb_close(struct rigfw_transport *t)
{
	struct usb_transport *u = (struct usb_transport *)t;
	if (u->claimed)
		libusb_release_interface(u->h, u->iface);
	if (u->h)
		libusb_close(u->h);
	if (u->ctx)
		libusb_exit(u->ctx);
	free(u);
}

static const struct rigfw_transport_ops usb_transport_ops = {
	.name = "usb", .write = usb_write, .read = usb_read, .close = usb_close,
};

/* Finds the vendor-class interface with one bulk IN and one bulk OUT endpoint. */
static int usb_find_interface(libusb_device *dev, struct usb_transport *u, struct sw_err *err)
{
	struct libusb_config_descriptor *cfg;
	int r = libusb_get_active_config_descriptor(dev, &cfg);
	if (r)
		return usb_fail(err, "reading the configuration descriptor", r);
	int found = 0;
	for (int i = 0; i < cfg->bNumInterfaces && !found; i++) {
		if (cfg->interface[i].num_altsetting < 1)
			continue;
		const struct libusb_interface_descriptor *id = &cfg->interface[i].altsetting[0];
		if (id->bInterfaceClass != LIBUSB_CLASS_VENDOR_SPEC)
			continue;
		uint8_t in = 0, out = 0;
		for (int e = 0; e < id->bNumEndpoints; e++) {
			const struct libusb_endpoint_descriptor *ep = &id->endpoint[e];
			if ((ep->bmAttributes & 0x03) != LIBUSB_TRANSFER_TYPE_BULK)
				continue;
			if (ep->bEndpointAddress & LIBUSB_ENDPOINT_IN)
				in = in ? in : ep->bEndpointAddress;
			else
				out = out ? out : ep->bEndpointAddress;
		}
		if (in && out) {
			u->iface = id->bInterfaceNumber;
			u->ep_in = in;
			u->ep_out = out;
			found = 1;
		}
	}
	libusb_free_config_descriptor(cfg);
	if (!found)
		return sw_err_set(err, "no vendor-class interface with bulk IN and OUT endpoints");
	return 0;
}

static int usb_open(unsigned vid, unsigned pid, const char *serial, struct rigfw_transport **out,
		    struct sw_err *err)
{
	struct usb_transport *u = calloc(1, sizeof *u);
	if (!u)
		return sw_err_set(err, "out of memory");
	u->base.ops = &usb_transport_ops;
	int r = libusb_init(&u->ctx);
	if (r) {
		u->ctx = NULL;
		usb_close(&u->base);
		return usb_fail(err, "libusb", r);
	}
	libusb_device **list;
	ssize_t n = libusb_get_device_list(u->ctx, &list);
	if (n < 0) {
		usb_close(&u->base);
		return usb_fail(err, "listing USB devices", (int)n);
	}
	int matches = 0, rc = -1;
	libusb_device *dev = NULL;
	sw_err_set(err, "no USB device %04x:%04x%s%s", vid, pid, *serial ? " with serial " : "",
		   serial);
	for (ssize_t i = 0; i < n; i++) {
		struct libusb_device_descriptor dd;
		if (libusb_get_device_descriptor(list[i], &dd) || dd.idVendor != vid ||
		    dd.idProduct != pid)
			continue;
		libusb_device_handle *h;
		r = libusb_open(list[i], &h);
		if (r) {
			usb_fail(err, "opening the USB device (permissions? see the udev rule)", r);
			continue;
		}
		if (*serial) {
			unsigned char s[128] = "";
			if (dd.iSerialNumber == 0 ||
			    libusb_get_string_descriptor_ascii(h, dd.iSerialNumber, s, sizeof s) < 0 ||
			    strcmp((const char *)s, serial) != 0) {
				libusb_close(h);
				continue;
			}
		}
		if (++matches > 1) {
			libusb_close(h);
			sw_err_set(err, "more than one USB device %04x:%04x: add :SERIAL to lights.device",
				   vid, pid);
			break;
		}
		u->h = h;
		dev = list[i];
	}
	if (matches == 1) {
		if (usb_find_interface(dev, u, err) == 0) {
			libusb_set_auto_detach_kernel_driver(u->h, 1);
			r = libusb_claim_interface(u->h, u->iface);
			if (r) {
				usb_fail(err, "claiming the USB interface", r);
			} else {
				u->claimed = 1;
				rc = 0;
			}
		}
	}
	libusb_free_device_list(list, 1);
	if (rc) {
		usb_close(&u->base);
		return -1;
	}
	*out = &u->base;
	return 0;
}

/* ---- device strings ------------------------------------------------------------------- */

struct rigfw_device {
	enum { DEV_UNIX, DEV_USB } kind;
	char path[108];
	unsigned vid, pid;
	char serial[128];
};

static int parse_hex16(const char *s, size_t len, unsigned *out)
{
	if (len < 1 || len > 4)
		return -1;
	unsigned v = 0;
	for (size_t i = 0; i < len; i++) {
		char c = s[i];
		int d = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 :
			c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
		if (d < 0)
			return -1;
		v = v * 16 + (unsigned)d;
	}
	*out = v;
	return 0;
}

static int parse_device(const char *s, struct rigfw_device *d, struct sw_err *err)
{
	memset(d, 0, sizeof *d);
	if (!*s)
		return sw_err_set(err, "lights.device is empty: set usb:VID:PID[:SERIAL] or unix:PATH");
	if (!strncmp(s, "unix:", 5)) {
		d->kind = DEV_UNIX;
		if (!s[5] || strlen(s + 5) >= sizeof d->path)
			return sw_err_set(err, "lights.device '%s': the socket path is empty or too long", s);
		memcpy(d->path, s + 5, strlen(s + 5) + 1);
		return 0;
	}
	if (!strncmp(s, "usb:", 4)) {
		const char *v = s + 4, *p = strchr(v, ':');
		const char *q = p ? strchr(p + 1, ':') : NULL;
		size_t plen = p ? (q ? (size_t)(q - p - 1) : strlen(p + 1)) : 0;
		d->kind = DEV_USB;
		if (!p || parse_hex16(v, (size_t)(p - v), &d->vid) || parse_hex16(p + 1, plen, &d->pid) ||
		    (q && (!q[1] || strlen(q + 1) >= sizeof d->serial)))
			return sw_err_set(err, "lights.device '%s': want usb:VID:PID[:SERIAL] with VID and "
					  "PID in hex (usb:1209:0001)", s);
		if (q)
			memcpy(d->serial, q + 1, strlen(q + 1) + 1);
		return 0;
	}
	return sw_err_set(err, "lights.device '%s': want usb:VID:PID[:SERIAL] or unix:PATH", s);
}

/* ---- protocol ------------------------------------------------------------------------- */

struct rigfw {
	struct lights *l;
	char device[256];        /* lights.device, as given: for messages */
	struct rigfw_device dev;
	struct rigfw_transport *t; /* NULL while the link is down */
	pthread_mutex_t lock;    /* one transaction at a time (sequencer and event loop) */
	struct rigfw_framer fr;
	uint8_t rx[512];         /* bytes read, not yet through the framer: rx[rxoff..rxlen) */
	size_t rxoff, rxlen;
	uint8_t seq;
	int timeout_ms;
	int watchdog_ms;
	struct rigfw_hello_reply info;
};

static long long mono_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

static void link_down(struct rigfw *r)
{
	if (r->t) {
		r->t->ops->close(r->t);
		r->t = NULL;
	}
	rigfw_framer_init(&r->fr);
	r->rxoff = r->rxlen = 0;
}

/* Sends m and waits for its reply: the whole exchange within timeout_ms. Replies to
 * earlier commands (late ones) are skipped. Returns 0 with *rep filled (its status may be
 * an error), or -1 with err: the link is then down. */
static int exchange(struct rigfw *r, struct rigfw_msg *m, struct rigfw_msg *rep, struct sw_err *err)
{
	uint8_t buf[RIGFW_MAX_FRAME];
	const char *name = rigfw_cmd_name(m->cmd);
	long long deadline = mono_ms() + r->timeout_ms;

	m->seq = ++r->seq;
	int n = rigfw_encode(m, buf, sizeof buf);
	if (n < 0)
		return sw_err_set(err, "encoding %s: %s", name, rigfw_err_name(n));
	if (r->t->ops->write(r->t, buf, (size_t)n, r->timeout_ms, err))
		goto lost;
	for (;;) {
		struct rigfw_frame f;
		int got;
		r->rxoff += rigfw_framer_feed(&r->fr, r->rx + r->rxoff, r->rxlen - r->rxoff, &f, &got);
		if (!got) { /* everything read so far is used up: read more */
			long long left = deadline - mono_ms();
			if (left <= 0) {
				sw_err_set(err, "no reply to %s within %d ms", name, r->timeout_ms);
				goto lost;
			}
			int k = r->t->ops->read(r->t, r->rx, sizeof r->rx, (int)left, err);
			if (k < 0)
				goto lost;
			r->rxoff = 0;
			r->rxlen = (size_t)k;
			continue;
		}
		if (f.seq != m->seq)
			continue; /* a late reply to an earlier command */
		if (f.version != RIGFW_PROTO_VERSION) {
			sw_err_set(err, "the board speaks protocol version %d, this host %d", f.version,
				   RIGFW_PROTO_VERSION);
			goto lost;
		}
		int e = rigfw_decode(&f, rep);
		if (e || rep->cmd != (m->cmd | RIGFW_REPLY)) {
			sw_err_set(err, "bad reply to %s: %s", name,
				   e ? rigfw_err_name(e) : "wrong reply code");
			goto lost;
		}
		return 0;
	}
lost:
	link_down(r);
	return sw_err_prefix(err, "rigfw board at %s", r->device);
}

/* Turns an error status into a message. Always returns -1. */
static int status_err(struct rigfw *r, const struct rigfw_msg *m, uint8_t status, struct sw_err *err)
{
	if (status == RIGFW_E_TRIPPED)
		return sw_err_set(err, "rigfw board at %s: its watchdog switched the lights off (no "
				  "word from the host for %d ms)", r->device, r->watchdog_ms);
	if (status == RIGFW_E_HELLO) {
		link_down(r); /* it restarted: a new session on the next reconnect */
		return sw_err_set(err, "rigfw board at %s restarted and lost the session", r->device);
	}
	if (m->cmd == RIGFW_CMD_SET)
		return sw_err_set(err, "rigfw board at %s refused lights 0x%x%s: %s", r->device,
				  m->u.set.lights, m->u.set.flags ? " with the backlight" : "",
				  rigfw_status_name(status));
	return sw_err_set(err, "rigfw board at %s refused %s: %s", r->device, rigfw_cmd_name(m->cmd),
			  rigfw_status_name(status));
}

/* Opens the transport and starts a session (HELLO switches the board's outputs off). */
static int link_up(struct rigfw *r, struct sw_err *err)
{
	int rc = r->dev.kind == DEV_UNIX ? unix_open(r->dev.path, &r->t, err) :
		 usb_open(r->dev.vid, r->dev.pid, r->dev.serial, &r->t, err);
	if (rc) {
		r->t = NULL;
		return sw_err_prefix(err, "rigfw board at %s", r->device);
	}
	rigfw_framer_init(&r->fr);
	r->rxoff = r->rxlen = 0;
	struct rigfw_msg m = { .cmd = RIGFW_CMD_HELLO, .u.hello.watchdog_ms = (uint16_t)r->watchdog_ms };
	struct rigfw_msg rep;
	if (exchange(r, &m, &rep, err))
		return -1;
	if (rep.status != RIGFW_OK) {
		status_err(r, &m, rep.status, err);
		link_down(r);
		return -1;
	}
	r->info = rep.u.hello_reply;
	/* Checked at every connect: another board may have been plugged in meanwhile. */
	if (r->info.proto != RIGFW_PROTO_VERSION)
		sw_err_set(err, "rigfw board at %s speaks protocol version %d, this host %d",
			   r->device, r->info.proto, RIGFW_PROTO_VERSION);
	else if (r->info.nlights < r->l->count)
		sw_err_set(err, "rigfw board at %s has %d light channels; lights.count is %d",
			   r->device, r->info.nlights, r->l->count);
	else if (r->l->backlight >= 0 && !r->info.backlight)
		sw_err_set(err, "rigfw board at %s has no backlight channel; lights.backlight is %d",
			   r->device, r->l->backlight);
	else
		return 0;
	link_down(r);
	return -1;
}

/* One command under the lock: reconnects first when allowed. Returns 0 with *rep, or -1. */
static int call(struct rigfw *r, struct rigfw_msg *m, struct rigfw_msg *rep, int may_reconnect,
		struct sw_err *err)
{
	pthread_mutex_lock(&r->lock);
	int rc = -1;
	if (!r->t) {
		if (!may_reconnect) {
			sw_err_set(err, "rigfw board at %s is not connected (it went away during the "
				   "scan; lights off reconnects)", r->device);
			goto out;
		}
		if (link_up(r, err))
			goto out;
		LOG_I("rigfw board at %s: connected again", r->device);
	}
	if (exchange(r, m, rep, err))
		goto out;
	rc = rep->status == RIGFW_OK ? 0 : status_err(r, m, rep->status, err);
out:
	pthread_mutex_unlock(&r->lock);
	return rc;
}

/* ---- lights_ops ----------------------------------------------------------------------- */

static int lights_rigfw_open(struct lights *l, const struct sw_config *cfg, struct sw_err *err)
{
	const char *device = cfg_str(cfg, "lights.device");
	int hb = (int)cfg_int(cfg, "lights.heartbeat_ms");
	int timeout = (int)cfg_int(cfg, "lights.timeout_ms");

	/* The board's watchdog: four heartbeats, and at least one heartbeat plus a reply's
	 * time; never shorter than two heartbeats. */
	int wd = 4 * hb > hb + timeout ? 4 * hb : hb + timeout;
	if (wd > RIGFW_WATCHDOG_MAX_MS)
		wd = RIGFW_WATCHDOG_MAX_MS;
	if (wd < 2 * hb)
		return sw_err_set(err, "lights.heartbeat_ms=%d: the board's watchdog (at most %d ms) "
				  "must span two heartbeats", hb, RIGFW_WATCHDOG_MAX_MS);
	if (wd < RIGFW_WATCHDOG_MIN_MS)
		wd = RIGFW_WATCHDOG_MIN_MS;

	struct rigfw *r = calloc(1, sizeof *r);
	if (!r)
		return sw_err_set(err, "out of memory");
	if (parse_device(device, &r->dev, err)) {
		free(r);
		return -1;
	}
	snprintf(r->device, sizeof r->device, "%s", device);
	r->l = l;
	r->timeout_ms = timeout;
	r->watchdog_ms = wd;
	pthread_mutex_init(&r->lock, NULL);
	if (link_up(r, err))
		goto fail;
	LOG_I("rigfw board at %s: firmware %d.%d, protocol %d, %d lights%s, watchdog %d ms",
	      r->device, r->info.fw_major, r->info.fw_minor, r->info.proto, r->info.nlights,
	      r->info.backlight ? " and a backlight" : "", r->watchdog_ms);
	l->priv = r;
	return 0;
fail:
	link_down(r);
	pthread_mutex_destroy(&r->lock);
	free(r);
	return -1;
}

static int lights_rigfw_set(struct lights *l, uint32_t mask, struct sw_err *err)
{
	struct rigfw *r = l->priv;
	uint32_t lights_mask = l->count >= 32 ? 0xFFFFFFFFu : (1u << l->count) - 1;
	uint32_t bl = l->backlight >= 0 ? 1u << l->backlight : 0;
	if (mask & ~(lights_mask | bl))
		return sw_err_set(err, "lights: mask 0x%x names a channel that is neither a light nor "
				  "the backlight", mask);
	struct rigfw_msg m = { .cmd = RIGFW_CMD_SET };
	m.u.set.lights = mask & lights_mask;
	m.u.set.flags = (mask & bl) ? RIGFW_OUT_BACKLIGHT : 0;
	struct rigfw_msg rep;
	/* Reconnect only from lights-off: never resume a scan across a lost board. */
	return call(r, &m, &rep, mask == 0 || l->state == 0, err);
}

static int lights_rigfw_heartbeat(struct lights *l, struct sw_err *err)
{
	struct rigfw *r = l->priv;
	struct rigfw_msg m = { .cmd = RIGFW_CMD_HEARTBEAT }, rep;
	return call(r, &m, &rep, 0, err);
}

static void lights_rigfw_close(struct lights *l)
{
	struct rigfw *r = l->priv;
	if (!r)
		return;
	struct rigfw_msg m = { .cmd = RIGFW_CMD_ALL_OFF }, rep;
	struct sw_err err;
	if (r->t && call(r, &m, &rep, 0, &err))
		LOG_W("%s", err.msg);
	link_down(r);
	pthread_mutex_destroy(&r->lock);
	free(r);
	l->priv = NULL;
}

const struct lights_ops lights_rigfw_ops = {
	.name = "rigfw",
	.open = lights_rigfw_open,
	.set = lights_rigfw_set,
	.heartbeat = lights_rigfw_heartbeat,
	.close = lights_rigfw_close,
};
