/* rig.c: choosing backends by name, the generic wrappers around them, and the rig trace. */
#include "rig/rig.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "base/log.h"

struct rig_trace {
	FILE *f;
	int times;
};

struct rig_trace *rig_trace_open(const char *path, struct sw_err *err)
{
	if (!path || !*path)
		return NULL;
	FILE *f = fopen(path, "ae");
	if (!f) {
		sw_err_errno(err, "rig.trace %s", path);
		return NULL;
	}
	struct rig_trace *t = calloc(1, sizeof *t);
	if (!t) {
		fclose(f);
		sw_err_set(err, "out of memory");
		return NULL;
	}
	t->f = f;
	return t;
}

void rig_trace_close(struct rig_trace *t)
{
	if (!t)
		return;
	fclose(t->f);
	free(t);
}

void rig_trace_times(struct rig_trace *t, int on)
{
	if (t)
		t->times = on;
}

void rig_trace(struct rig_trace *t, const char *fmt, ...)
{
	if (!t)
		return;
	va_list ap;
	va_start(ap, fmt);
	vfprintf(t->f, fmt, ap);
	va_end(ap);
	if (t->times) {
		struct timespec ts;
		clock_gettime(CLOCK_MONOTONIC, &ts);
		fprintf(t->f, " t=%lld.%06ld", (long long)ts.tv_sec, ts.tv_nsec / 1000);
	}
	fputc('\n', t->f);
	fflush(t->f);
}

/* ---- lights --------------------------------------------------------------------------- */

static const struct lights_ops *const lights_backends[] = {
	&lights_mock_ops, &lights_gpiod_ops, &lights_hidrelay_ops, &lights_rigfw_ops,
};

int lights_open(struct lights *l, const struct sw_config *cfg, struct rig_trace *trace,
		struct sw_err *err)
{
	const char *name = cfg_str(cfg, "lights.backend");
	memset(l, 0, sizeof *l);
	l->count = (int)cfg_int(cfg, "lights.count");
	l->backlight = (int)cfg_int(cfg, "lights.backlight");
	l->trace = trace;
	if (l->backlight >= 0 && l->backlight < l->count)
		return sw_err_set(err, "lights.backlight: channel %d is one of the %d lights",
				  l->backlight, l->count);
	for (size_t i = 0; i < sizeof lights_backends / sizeof *lights_backends; i++) {
		if (strcmp(lights_backends[i]->name, name) != 0)
			continue;
		l->ops = lights_backends[i];
		if (l->ops->open(l, cfg, err)) {
			l->ops = NULL;
			return sw_err_prefix(err, "lights (%s)", name);
		}
		return 0;
	}
	return sw_err_set(err, "lights backend '%s' is not compiled in", name);
}

int lights_set(struct lights *l, uint32_t mask, struct sw_err *err)
{
	if (!l->ops)
		return sw_err_set(err, "lights are not open");
	int channels = l->backlight >= 0 ? l->backlight + 1 : l->count;
	if (channels < 32 && (mask >> channels))
		return sw_err_set(err, "lights: mask 0x%x names a channel that does not exist", mask);
	if (l->ops->set(l, mask, err))
		return -1;
	l->state = mask;
	rig_trace(l->trace, "lights %u", mask);
	return 0;
}

int lights_only(struct lights *l, int k, struct sw_err *err)
{
	if (k < 0 || k >= LIGHTS_MAX)
		return sw_err_set(err, "lights: no channel %d", k);
	return lights_set(l, 1u << k, err);
}

int lights_all_off(struct lights *l, struct sw_err *err)
{
	return lights_set(l, 0, err);
}

int lights_heartbeat(struct lights *l, struct sw_err *err)
{
	if (!l->ops || !l->ops->heartbeat)
		return 0;
	return l->ops->heartbeat(l, err);
}

void lights_close(struct lights *l)
{
	if (!l->ops)
		return;
	struct sw_err err;
	if (lights_all_off(l, &err))
		LOG_W("switching lights off at close: %s", err.msg);
	l->ops->close(l);
	l->ops = NULL;
}

/* ---- camera --------------------------------------------------------------------------- */

static const struct camera_ops *const camera_backends[] = {
	&camera_mock_ops, &camera_gphoto2_ops,
};

void cam_capture_free(struct cam_capture *c)
{
	for (int i = 0; i < c->nfiles; i++)
		if (!c->files[i].flow) /* (a flow's buffer is the sink's to free) */
			free(c->files[i].data);
	memset(c, 0, sizeof *c);
}

int camera_open(struct camera *c, const struct sw_config *cfg, struct rig_trace *trace,
		struct sw_err *err)
{
	const char *name = cfg_str(cfg, "camera.backend");
	memset(c, 0, sizeof *c);
	c->trace = trace;
	for (size_t i = 0; i < sizeof camera_backends / sizeof *camera_backends; i++) {
		if (strcmp(camera_backends[i]->name, name) != 0)
			continue;
		c->ops = camera_backends[i];
		if (c->ops->open(c, cfg, err)) {
			c->state = CAM_ABSENT;
			return sw_err_prefix(err, "camera (%s)", name);
		}
		c->state = CAM_READY;
		return 0;
	}
	return sw_err_set(err, "camera backend '%s' is not compiled in", name);
}

int camera_prepare(struct camera *c, struct sw_err *err)
{
	if (!c->ops)
		return sw_err_set(err, "camera is not open");
	if (c->state == CAM_ABSENT && camera_reconnect(c, err))
		return -1;
	return c->ops->prepare ? c->ops->prepare(c, err) : 0;
}

int camera_preview(struct camera *c, struct cam_file *out, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	if (!c->ops)
		return sw_err_set(err, "camera is not open");
	if (!c->ops->preview)
		return sw_err_set(err, "the %s camera has no live view", c->ops->name);
	return c->ops->preview(c, out, err);
}

int camera_frame_info(struct camera *c, struct cam_frame_info *fi, struct sw_err *err)
{
	memset(fi, 0, sizeof *fi);
	if (!c->ops)
		return sw_err_set(err, "camera is not open");
	if (!c->ops->frame_info)
		return sw_err_set(err, "the %s camera does not tell its frames' size", c->ops->name);
	return c->ops->frame_info(c, fi, err);
}

int camera_can_shoot(struct camera *c, const struct cam_shot *shot, struct sw_err *err)
{
	if (!c->ops)
		return sw_err_set(err, "camera is not open");
	return c->ops->can_shoot ? c->ops->can_shoot(c, shot, err) : 0;
}

int camera_capture(struct camera *c, const struct cam_shot *shot, struct cam_capture *out,
		   struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	if (!c->ops)
		return sw_err_set(err, "camera is not open");
	if (c->state == CAM_ABSENT)
		return sw_err_set(err, "camera is absent");
	if (strcmp(shot->role, "light") == 0)
		rig_trace(c->trace, "capture light %d", shot->light);
	else if (shot->backdrop)
		rig_trace(c->trace, "capture %s %s", shot->role, shot->backdrop);
	else
		rig_trace(c->trace, "capture %s", shot->role);
	if (c->ops->capture(c, shot, out, err)) {
		cam_capture_free(out);
		return -1;
	}
	if (c->trace && c->trace->times)
		rig_trace(c->trace, "downloaded %s %d", shot->role, shot->light);
	if (out->nfiles == 0)
		return sw_err_set(err, "camera delivered no file");
	return 0;
}

int camera_reconnect(struct camera *c, struct sw_err *err)
{
	if (!c->ops)
		return sw_err_set(err, "camera is not open");
	if (c->state != CAM_ABSENT)
		return 0;
	if (!c->ops->reconnect)
		return sw_err_set(err, "camera is absent");
	if (c->ops->reconnect(c, err))
		return -1;
	c->state = CAM_READY;
	return 0;
}

void camera_close(struct camera *c)
{
	if (c->ops && c->ops->close)
		c->ops->close(c);
	c->ops = NULL;
}

/* ---- button --------------------------------------------------------------------------- */

static const struct button_ops *const button_backends[] = {
	&button_mock_ops, &button_gpiod_ops,
};

int button_open(struct button *b, const struct sw_config *cfg, struct sw_err *err)
{
	const char *name = cfg_str(cfg, "button.backend");
	memset(b, 0, sizeof *b);
	if (strcmp(name, "none") == 0)
		return 0;
	for (size_t i = 0; i < sizeof button_backends / sizeof *button_backends; i++) {
		if (strcmp(button_backends[i]->name, name) != 0)
			continue;
		b->ops = button_backends[i];
		if (b->ops->open(b, cfg, err)) {
			b->ops = NULL;
			return sw_err_prefix(err, "button (%s)", name);
		}
		return 0;
	}
	return sw_err_set(err, "button backend '%s' is not compiled in", name);
}

int button_fd(struct button *b)
{
	return b->ops ? b->ops->fd(b) : -1;
}

int button_read(struct button *b, struct sw_err *err)
{
	return b->ops ? b->ops->read(b, err) : 0;
}

void button_close(struct button *b)
{
	if (b->ops && b->ops->close)
		b->ops->close(b);
	b->ops = NULL;
}
