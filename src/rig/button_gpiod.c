/* button_gpiod.c: the scan button on a GPIO line through libgpiod 1.6 (the v1 API). Owns the
 * chip and an edge-event request of the line; the event loop polls the line's event fd and
 * read() turns the kernel's timestamped edges into debounced presses. What a press does
 * (start a scan, or continue one waiting for a backdrop swap) is the daemon's business. */
#include <errno.h>
#include <fcntl.h>
#include <gpiod.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/log.h"
#include "rig/gpiod_chip.h"
#include "rig/rig.h"

#define BG_CONSUMER "swatchd"
#define BG_EVENTS 16

struct button_gpiod {
	struct gpiod_chip *chip;
	struct gpiod_line *line;
	char chip_desc[128];
	unsigned int offset;
	int requested;
	int fd;
	int64_t debounce_ns;
	int have_edge;
	int64_t last_edge_ns;    /* timestamp of the last edge of either kind */
};

static int bg_bias_flag(const char *bias)
{
	if (strcmp(bias, "pull-up") == 0)
		return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP;
	if (strcmp(bias, "pull-down") == 0)
		return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_DOWN;
	if (strcmp(bias, "disable") == 0)
		return GPIOD_LINE_REQUEST_FLAG_BIAS_DISABLE;
	return 0; /* as-is */
}

static void bg_free(struct button_gpiod *p)
{
	if (p->requested)
		gpiod_line_release(p->line);
	if (p->chip)
		gpiod_chip_close(p->chip);
	free(p);
}

static int button_gpiod_open(struct button *b, const struct sw_config *cfg, struct sw_err *err)
{
	long offset = cfg_int(cfg, "button.line");
	if (offset < 0)
		return sw_err_set(err, "button.line is not set: give the line offset of the button");
	struct button_gpiod *p = calloc(1, sizeof *p);
	if (!p)
		return sw_err_set(err, "out of memory");
	p->fd = -1;
	p->offset = (unsigned int)offset;
	p->debounce_ns = (int64_t)cfg_int(cfg, "button.debounce_ms") * 1000000;
	snprintf(p->chip_desc, sizeof p->chip_desc, "%s", cfg_str(cfg, "button.chip"));
	p->chip = rig_gpiod_chip_open(p->chip_desc, "button.chip", err);
	if (!p->chip)
		goto fail;
	p->line = gpiod_chip_get_line(p->chip, p->offset);
	if (!p->line) {
		sw_err_errno(err, "button.line: %s has no line %u", p->chip_desc, p->offset);
		goto fail;
	}
	/* Both edges: the debounce needs the release's edges too, or a bounce on release
	 * would look like a new press. With the active-low flag the kernel reports edges of
	 * the logical value, so a rising edge is always "pressed". */
	struct gpiod_line_request_config rc = {
		.consumer = BG_CONSUMER,
		.request_type = GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES,
		.flags = (cfg_bool(cfg, "button.active_low") ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0) |
			 bg_bias_flag(cfg_str(cfg, "button.bias")),
	};
	if (gpiod_line_request(p->line, &rc, 0)) {
		int e = errno;
		if (e == EBUSY && gpiod_line_is_used(p->line)) {
			const char *who = gpiod_line_consumer(p->line);
			sw_err_set(err, "%s line %u is busy: used by '%s'", p->chip_desc, p->offset,
				   who && *who ? who : "another program");
		} else {
			errno = e;
			sw_err_errno(err, "%s line %u: requesting edge events", p->chip_desc, p->offset);
		}
		goto fail;
	}
	p->requested = 1;
	p->fd = gpiod_line_event_get_fd(p->line);
	if (p->fd < 0) {
		sw_err_set(err, "%s line %u: no event file descriptor", p->chip_desc, p->offset);
		goto fail;
	}
	/* read() must never block the event loop, even when called without input */
	int fl = fcntl(p->fd, F_GETFL);
	if (fl < 0 || fcntl(p->fd, F_SETFL, fl | O_NONBLOCK) < 0) {
		sw_err_errno(err, "%s line %u: making the event fd non-blocking", p->chip_desc, p->offset);
		goto fail;
	}
	b->priv = p;
	return 0;
fail:
	bg_free(p);
	return -1;
}

static int button_gpiod_fd(struct button *b)
{
	struct button_gpiod *p = b->priv;
	return p ? p->fd : -1;
}

static int64_t ts_ns(const struct timespec *ts)
{
	return (int64_t)ts->tv_sec * 1000000000 + ts->tv_nsec;
}

/* The debounce: a rising (pressed) edge is a press when the line was quiet, with no edge of
 * either kind, for button.debounce_ms before it. A bounce burst of any length thus gives one
 * press at its first edge, and the burst when the button is let go gives none. */
static int button_gpiod_read(struct button *b, struct sw_err *err)
{
	struct button_gpiod *p = b->priv;
	struct gpiod_line_event ev[BG_EVENTS];
	int press = 0;
	for (;;) {
		int n = gpiod_line_event_read_multiple(p->line, ev, BG_EVENTS);
		if (n < 0) {
			if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)
				return press;
			return sw_err_errno(err, "button: %s line %u: reading events", p->chip_desc,
					    p->offset);
		}
		for (int i = 0; i < n; i++) {
			int64_t t = ts_ns(&ev[i].ts);
			int64_t quiet = t - p->last_edge_ns;
			/* a clock step backwards (old kernels stamp events with CLOCK_REALTIME)
			 * counts as quiet rather than swallowing presses until it catches up */
			if (ev[i].event_type == GPIOD_LINE_EVENT_RISING_EDGE &&
			    (!p->have_edge || quiet >= p->debounce_ns || quiet < 0))
				press = 1;
			p->have_edge = 1;
			p->last_edge_ns = t;
		}
		if (n < BG_EVENTS)
			return press;
	}
}

static void button_gpiod_close(struct button *b)
{
	struct button_gpiod *p = b->priv;
	if (!p)
		return;
	bg_free(p);
	b->priv = NULL;
}

const struct button_ops button_gpiod_ops = {
	.name = "gpiod",
	.open = button_gpiod_open,
	.fd = button_gpiod_fd,
	.read = button_gpiod_read,
	.close = button_gpiod_close,
};
