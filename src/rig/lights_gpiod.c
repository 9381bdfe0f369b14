/* lights_gpiod.c: lights on GPIO relays (a relay HAT) through libgpiod 1.6 (the v1 API).
 * Owns the chip and one bulk request of every light line plus the backlight line; each change
 * is a single gpiod_line_set_value_bulk call, so a light goes off in the same step as the next
 * goes on. Active-low relays are handled by the request flag: values here are logical. */
#include <errno.h>
#include <gpiod.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/log.h"
#include "rig/gpiod_chip.h"
#include "rig/rig.h"

#define LG_CONSUMER "swatchd"

struct lights_gpiod {
	struct gpiod_chip *chip;
	char chip_desc[128];                 /* lights.chip, for messages */
	struct gpiod_line_bulk bulk;         /* requested lines, in the order below */
	int nlines;
	unsigned int offset[LIGHTS_MAX + 1]; /* line offset of bulk entry i */
	int channel[LIGHTS_MAX + 1];         /* channel of bulk entry i */
	int requested;
};

/* After a failed request: names the busy line and its consumer when the kernel says. */
static int lg_request_error(struct lights_gpiod *p, int e, struct sw_err *err)
{
	if (e == EBUSY) {
		for (int i = 0; i < p->nlines; i++) {
			struct gpiod_line *line = gpiod_line_bulk_get_line(&p->bulk, i);
			if (!gpiod_line_is_used(line))
				continue;
			const char *who = gpiod_line_consumer(line);
			return sw_err_set(err, "%s line %u (channel %d) is busy: used by '%s'",
					  p->chip_desc, p->offset[i], p->channel[i],
					  who && *who ? who : "another program");
		}
		return sw_err_set(err, "%s: the light lines are busy (another program holds one; "
				  "gpioinfo shows which)", p->chip_desc);
	}
	errno = e;
	return sw_err_errno(err, "%s: requesting %d light lines as outputs", p->chip_desc, p->nlines);
}

static void lg_free(struct lights_gpiod *p)
{
	if (p->requested)
		gpiod_line_release_bulk(&p->bulk);
	if (p->chip)
		gpiod_chip_close(p->chip);
	free(p);
}

static int lg_add_line(struct lights_gpiod *p, long offset, int channel, const char *key,
		       struct sw_err *err)
{
	if (offset < 0 || offset > 4095)
		return sw_err_set(err, "%s: line offset %ld is out of range", key, offset);
	for (int i = 0; i < p->nlines; i++)
		if (p->offset[i] == (unsigned int)offset)
			return sw_err_set(err, "%s: line %ld is given twice (channels %d and %d)", key,
					  offset, p->channel[i], channel);
	struct gpiod_line *line = gpiod_chip_get_line(p->chip, (unsigned int)offset);
	if (!line)
		return sw_err_errno(err, "%s: %s has no line %ld", key, p->chip_desc, offset);
	p->offset[p->nlines] = (unsigned int)offset;
	p->channel[p->nlines] = channel;
	p->nlines++;
	gpiod_line_bulk_add(&p->bulk, line);
	return 0;
}

static int lights_gpiod_open(struct lights *l, const struct sw_config *cfg, struct sw_err *err)
{
	long lines[LIGHTS_MAX];
	int n = cfg_int_list(cfg, "lights.lines", lines, LIGHTS_MAX, err);
	if (n < 0)
		return -1;
	if (n == 0)
		return sw_err_set(err, "lights.lines is empty: give the line offset of each light");
	if (n != l->count)
		return sw_err_set(err, "lights.lines has %d offsets but lights.count is %d", n, l->count);
	long bl_line = cfg_int(cfg, "lights.backlight_line");
	if (l->backlight >= 0 && bl_line < 0)
		return sw_err_set(err, "lights.backlight is channel %d but lights.backlight_line is not set",
				  l->backlight);
	if (l->backlight < 0 && bl_line >= 0)
		return sw_err_set(err, "lights.backlight_line is %ld but lights.backlight is -1", bl_line);

	struct lights_gpiod *p = calloc(1, sizeof *p);
	if (!p)
		return sw_err_set(err, "out of memory");
	snprintf(p->chip_desc, sizeof p->chip_desc, "%s", cfg_str(cfg, "lights.chip"));
	p->chip = rig_gpiod_chip_open(p->chip_desc, "lights.chip", err);
	if (!p->chip)
		goto fail;
	gpiod_line_bulk_init(&p->bulk);
	for (int k = 0; k < n; k++)
		if (lg_add_line(p, lines[k], k, "lights.lines", err))
			goto fail;
	if (l->backlight >= 0 && lg_add_line(p, bl_line, l->backlight, "lights.backlight_line", err))
		goto fail;

	struct gpiod_line_request_config rc = {
		.consumer = LG_CONSUMER,
		.request_type = GPIOD_LINE_REQUEST_DIRECTION_OUTPUT,
		.flags = cfg_bool(cfg, "lights.active_low") ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0,
	};
	int off[LIGHTS_MAX + 1] = { 0 };  /* every light starts off */
	if (gpiod_line_request_bulk(&p->bulk, &rc, off)) {
		lg_request_error(p, errno, err);
		goto fail;
	}
	p->requested = 1;
	l->priv = p;
	LOG_D("lights: %s, %d lines requested%s", p->chip_desc, p->nlines,
	      rc.flags ? " (active low)" : "");
	return 0;
fail:
	lg_free(p);
	return -1;
}

static int lights_gpiod_set(struct lights *l, uint32_t mask, struct sw_err *err)
{
	struct lights_gpiod *p = l->priv;
	int values[LIGHTS_MAX + 1];
	uint32_t mapped = 0;
	for (int i = 0; i < p->nlines; i++) {
		values[i] = (mask >> p->channel[i]) & 1u;
		mapped |= 1u << p->channel[i];
	}
	if (mask & ~mapped) {
		for (int c = 0; c < 32; c++)
			if ((mask & ~mapped) >> c & 1u)
				return sw_err_set(err, "lights: channel %d has no GPIO line", c);
	}
	if (gpiod_line_set_value_bulk(&p->bulk, values))
		return sw_err_errno(err, "%s: setting the light lines", p->chip_desc);
	return 0;
}

static void lights_gpiod_close(struct lights *l)
{
	struct lights_gpiod *p = l->priv;
	if (!p)
		return;
	/* lights_close has normally switched everything off already (state 0). */
	int off[LIGHTS_MAX + 1] = { 0 };
	if (p->requested && l->state != 0 && gpiod_line_set_value_bulk(&p->bulk, off))
		LOG_W("lights: %s: switching the lines off at close: %s", p->chip_desc, strerror(errno));
	lg_free(p);
	l->priv = NULL;
}

const struct lights_ops lights_gpiod_ops = {
	.name = "gpiod",
	.open = lights_gpiod_open,
	.set = lights_gpiod_set,
	.heartbeat = NULL,
	.close = lights_gpiod_close,
};
