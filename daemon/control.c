/* control.c: the rig, the scan jobs and their events, the button, shutdown and reload. */
#include "control.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "util/alloc.h"
#include "util/log.h"

/* ---- the rig --------------------------------------------------------------------------- */

static void on_button(struct loop *l, int fd, uint32_t events, void *user);

static void open_lights(struct swatchd *d)
{
	struct sw_err err = { 0 };
	if (d->lights_st.ok)
		return;
	if (lights_open(&d->lights, d->cfg, d->trace, &err)) {
		snprintf(d->lights_st.error, sizeof d->lights_st.error, "%s", err.msg);
		LOG_E("%s", err.msg);
		return;
	}
	d->lights_st.ok = 1;
	d->lights_st.error[0] = '\0';
	if (lights_all_off(&d->lights, &err))
		LOG_W("switching the lights off: %s", err.msg);
}

static void open_camera(struct swatchd *d)
{
	struct sw_err err = { 0 };
	if (d->camera_st.ok)
		return;
	if (camera_open(&d->camera, d->cfg, d->trace, &err)) {
		snprintf(d->camera_st.error, sizeof d->camera_st.error, "%s", err.msg);
		LOG_E("%s", err.msg);
		camera_close(&d->camera);
		return;
	}
	d->camera_st.ok = 1;
	d->camera_st.error[0] = '\0';
	LOG_I("camera: %s", d->camera.model);
}

void control_rig_open(struct swatchd *d)
{
	struct sw_err err = { 0 };
	if (!d->trace && *cfg_str(d->cfg, "rig.trace")) {
		d->trace = rig_trace_open(cfg_str(d->cfg, "rig.trace"), &err);
		if (!d->trace)
			LOG_W("%s", err.msg);
		rig_trace_times(d->trace, cfg_bool(d->cfg, "rig.trace_times"));
	}
	open_lights(d);
	open_camera(d);
	if (button_open(&d->button, d->cfg, &err)) {
		snprintf(d->button_st.error, sizeof d->button_st.error, "%s", err.msg);
		LOG_E("%s", err.msg);
	} else {
		d->button_st.ok = 1;
		d->button_st.error[0] = '\0';
		int fd = button_fd(&d->button);
		if (fd >= 0 && loop_add(d->loop, fd, EPOLLIN, on_button, d, &err))
			LOG_E("button: %s", err.msg);
	}
}

void control_rig_close(struct swatchd *d)
{
	if (d->button_st.ok) {
		loop_del(d->loop, button_fd(&d->button));
		button_close(&d->button);
		d->button_st.ok = 0;
	}
	if (d->camera_st.ok)
		camera_close(&d->camera);
	d->camera_st.ok = 0;
	if (d->lights_st.ok)
		lights_close(&d->lights); /* all off first */
	d->lights_st.ok = 0;
	rig_trace_close(d->trace);
	d->trace = NULL;
}

static const char *cam_state_name(const struct swatchd *d)
{
	if (!d->camera_st.ok)
		return "error";
	switch (d->camera.state) {
	case CAM_READY: return d->seq ? "busy" : "ready";
	case CAM_BUSY: return "busy";
	default: return "absent";
	}
}

json_t *control_rig_json(struct swatchd *d)
{
	json_t *r = json_object(), *l = json_object(), *c = json_object(), *b = json_object();
	json_object_set_new(r, "name", json_string(cfg_str(d->cfg, "rig.name")));
	json_object_set_new(l, "backend", json_string(cfg_str(d->cfg, "lights.backend")));
	json_object_set_new(l, "ok", json_boolean(d->lights_st.ok));
	json_object_set_new(l, "count", json_integer(cfg_int(d->cfg, "lights.count")));
	if (d->lights_st.ok)
		json_object_set_new(l, "mask", json_integer(d->lights.state));
	else
		json_object_set_new(l, "error", json_string(d->lights_st.error));
	json_object_set_new(c, "backend", json_string(cfg_str(d->cfg, "camera.backend")));
	json_object_set_new(c, "ok", json_boolean(d->camera_st.ok && d->camera.state != CAM_ABSENT));
	json_object_set_new(c, "state", json_string(cam_state_name(d)));
	if (d->camera_st.ok)
		json_object_set_new(c, "model", json_string(d->camera.model));
	else
		json_object_set_new(c, "error", json_string(d->camera_st.error));
	json_object_set_new(b, "backend", json_string(cfg_str(d->cfg, "button.backend")));
	json_object_set_new(b, "ok", json_boolean(d->button_st.ok));
	if (!d->button_st.ok)
		json_object_set_new(b, "error", json_string(d->button_st.error));
	json_object_set_new(r, "lights", l);
	json_object_set_new(r, "camera", c);
	json_object_set_new(r, "button", b);
	return r;
}

/* ---- events ---------------------------------------------------------------------------- */

void control_state_event(struct swatchd *d)
{
	json_t *e = proto_event("state");
	json_object_set_new(e, "state", json_string(seq_state_name(d->state)));
	json_object_set_new(e, "scan", d->seq ? json_string(d->seq->res.id) : json_null());
	if (d->state == SEQ_WAITING && d->prompt[0])
		json_object_set_new(e, "prompt", json_string(d->prompt));
	server_broadcast(d->srv, e);
	json_decref(e);
}

/* Loop side of the worker's messages. */
static void on_msg(void *ctx, json_t *msg)
{
	struct swatchd *d = ctx;
	const char *ev = json_string_value(json_object_get(msg, "event"));
	if (ev && !strcmp(ev, "state")) {
		const char *st = json_string_value(json_object_get(msg, "state"));
		for (int s = SEQ_IDLE; s <= SEQ_SOLVING; s++)
			if (!strcmp(st, seq_state_name((enum seq_state)s)))
				d->state = (enum seq_state)s;
		const char *p = json_string_value(json_object_get(msg, "prompt"));
		snprintf(d->prompt, sizeof d->prompt, "%s", p ? p : "");
		if (d->state == SEQ_WAITING)
			LOG_I("scan %s: waiting: %s", d->seq ? d->seq->res.id : "?", d->prompt);
	} else if (ev && !strcmp(ev, "progress")) {
		snprintf(d->stage, sizeof d->stage, "%s", json_string_value(json_object_get(msg, "stage")));
		d->step = (int)json_integer_value(json_object_get(msg, "step"));
		d->steps = (int)json_integer_value(json_object_get(msg, "steps"));
	}
	server_broadcast(d->srv, msg);
	json_decref(msg);
}

/* Worker side: the sequencer's callbacks become messages to the loop. */
static void seq_on_state(void *user, enum seq_state st, const char *scan, const char *prompt)
{
	struct swatchd *d = user;
	json_t *e = proto_event("state");
	json_object_set_new(e, "state", json_string(seq_state_name(st)));
	json_object_set_new(e, "scan", json_string(scan));
	if (prompt)
		json_object_set_new(e, "prompt", json_string(prompt));
	jobs_post(d->jobs, on_msg, d, e);
}

static void seq_on_progress(void *user, const char *scan, const char *stage, int step, int steps)
{
	struct swatchd *d = user;
	json_t *e = proto_event("progress");
	json_object_set_new(e, "scan", json_string(scan));
	json_object_set_new(e, "stage", json_string(stage));
	json_object_set_new(e, "step", json_integer(step));
	json_object_set_new(e, "steps", json_integer(steps));
	jobs_post(d->jobs, on_msg, d, e);
}

static void job_run(void *arg)
{
	struct swatchd *d = arg;
	seq_run(d->seq);
}

static void job_done(void *arg)
{
	struct swatchd *d = arg;
	struct seq *q = d->seq;
	const struct seq_result *r = &q->res;
	json_t *e;
	if (!strcmp(r->status, "done")) {
		e = proto_event("done");
		json_object_set_new(e, "scan", json_string(r->id));
		json_object_set_new(e, "kind", json_string(q->o.kind == SEQ_CALIBRATE ? "calibration" : "scan"));
		json_object_set_new(e, "dir", json_string(r->dir));
		if (q->o.kind == SEQ_CALIBRATE) {
			json_object_set_new(e, "material", json_null());
			json_object_set_new(e, "calibration", json_string(r->material));
		} else {
			json_object_set_new(e, "material", r->material[0] ? json_string(r->material) : json_null());
		}
		json_object_set_new(e, "frames", json_integer(r->frames));
		LOG_I("scan %s: done (%d frames)%s%s", r->id, r->frames, r->material[0] ? ", material in " : "",
		      r->material);
	} else {
		e = proto_event("error");
		json_object_set_new(e, "scan", json_string(r->id));
		json_object_set_new(e, "status", json_string(r->status));
		json_t *eo = json_object();
		json_object_set_new(eo, "code", json_string(r->code));
		json_object_set_new(eo, "message", json_string(r->err.msg));
		json_object_set_new(e, "error", eo);
		json_t *kept = json_object();
		json_object_set_new(kept, "dir", json_string(r->dir));
		json_object_set_new(kept, "frames", json_integer(r->frames));
		json_object_set_new(e, "kept", kept);
		LOG_W("scan %s: %s (%s): %s; %d frames kept in %s", r->id, r->status, r->code, r->err.msg,
		      r->frames, r->dir);
	}
	server_broadcast(d->srv, e);
	json_decref(e);
	d->last = *r;
	d->have_last = 1;
	seq_end(q);
	free(q);
	d->seq = NULL;
	d->state = SEQ_IDLE;
	d->stage[0] = d->prompt[0] = '\0';
	d->step = d->steps = 0;
	control_state_event(d);
	if (d->stopping)
		loop_stop(d->loop);
	else if (d->reload_pending)
		control_reload(d);
}

int control_start(struct swatchd *d, enum seq_kind kind, const char *label, int perforated,
		  json_t **scan_json, enum proto_errc *code, struct sw_err *err)
{
	if (d->stopping) {
		*code = PE_SHUTTING_DOWN;
		return sw_err_set(err, "the daemon is stopping");
	}
	if (d->seq) {
		*code = PE_BUSY;
		return sw_err_set(err, "%s %s is %s", d->seq->o.kind == SEQ_CALIBRATE ? "calibration" : "scan",
				  d->seq->res.id, seq_state_name(d->state));
	}
	/* A device that was missing may be back. */
	open_lights(d);
	open_camera(d);
	if (!d->lights_st.ok || !d->camera_st.ok) {
		*code = PE_RIG;
		return sw_err_set(err, "%s", !d->lights_st.ok ? d->lights_st.error : d->camera_st.error);
	}
	struct seq_opts o;
	seq_opts_from_config(&o, d->cfg);
	o.kind = kind;
	if (label)
		snprintf(o.label, sizeof o.label, "%s", label);
	if (perforated >= 0)
		o.perforated = perforated;
	struct seq *q = SW_NEW(struct seq);
	struct seq_events ev = { seq_on_state, seq_on_progress, d };
	if (seq_begin(q, &o, &d->lights, &d->camera, &ev, err)) {
		*code = label && !scan_label_ok(label) ? PE_BAD_LABEL : PE_IO;
		if (strstr(err->msg, "backlight"))
			*code = PE_RIG;
		seq_end(q);
		free(q);
		return -1;
	}
	d->seq = q;
	d->state = SEQ_CAPTURING;
	d->step = 0;
	d->steps = q->res.steps;
	snprintf(d->stage, sizeof d->stage, "capture");
	if (jobs_start(d->jobs, job_run, job_done, d, err)) {
		/* Nothing ran: record it as failed so the folder says why. */
		snprintf(q->res.code, sizeof q->res.code, "internal");
		d->seq = NULL;
		d->state = SEQ_IDLE;
		seq_end(q);
		free(q);
		*code = PE_INTERNAL;
		return -1;
	}
	LOG_I("%s %s: started in %s", kind == SEQ_CALIBRATE ? "calibration" : "scan", q->res.id, q->res.dir);
	json_t *j = json_object();
	json_object_set_new(j, "scan", json_string(q->res.id));
	json_object_set_new(j, "dir", json_string(q->res.dir));
	json_object_set_new(j, "steps", json_integer(q->res.steps));
	*scan_json = j;
	return 0;
}

/* ---- button ---------------------------------------------------------------------------- */

static void on_button(struct loop *l, int fd, uint32_t events, void *user)
{
	(void)l;
	(void)fd;
	(void)events;
	struct swatchd *d = user;
	struct sw_err err = { 0 };
	int r = button_read(&d->button, &err);
	if (r < 0) {
		LOG_E("button: %s", err.msg);
		return;
	}
	if (r == 0)
		return;
	if (d->seq && d->state == SEQ_WAITING) {
		LOG_I("button: continue");
		seq_continue(d->seq);
	} else if (d->seq) {
		LOG_I("button: pressed while %s: ignored", seq_state_name(d->state));
	} else {
		json_t *j = NULL;
		enum proto_errc code;
		if (control_start(d, SEQ_SCAN, NULL, -1, &j, &code, &err))
			LOG_E("button: cannot start a scan: %s", err.msg);
		else
			control_state_event(d);
		json_decref(j);
	}
}

/* ---- shutdown, reload ------------------------------------------------------------------ */

void control_shutdown(struct swatchd *d)
{
	d->stopping = 1;
	if (d->seq) {
		LOG_I("stopping: interrupting scan %s", d->seq->res.id);
		seq_cancel(d->seq, SEQ_STOP_SHUTDOWN);
	} else {
		loop_stop(d->loop);
	}
}

void control_reload(struct swatchd *d)
{
	if (d->seq) {
		LOG_I("SIGHUP: reloading the configuration when %s ends", d->seq->res.id);
		d->reload_pending = 1;
		return;
	}
	d->reload_pending = 0;
	struct sw_err err = { 0 };
	struct sw_config *cfg = cfg_new();
	int rc = d->cfg_path ? cfg_load_file(cfg, d->cfg_path, &err) : 0;
	for (int i = 0; rc == 0 && i < d->noverrides; i++)
		rc = cfg_override(cfg, d->overrides[i], &err);
	if (rc == 0)
		rc = server_configure(d->srv, cfg, &err);
	if (rc) {
		LOG_E("reload: %s; keeping the old configuration", err.msg);
		cfg_free(cfg);
		return;
	}
	if (strcmp(cfg_str(cfg, "socket.path"), cfg_str(d->cfg, "socket.path")))
		LOG_W("reload: socket.path changes only at restart");
	control_rig_close(d);
	cfg_free(d->cfg);
	d->cfg = cfg;
	enum sw_log_level lvl;
	if (sw_log_level_parse(cfg_str(cfg, "daemon.log_level"), &lvl) == 0)
		sw_log_set_level(lvl);
	control_rig_open(d);
	LOG_I("configuration reloaded");
}
