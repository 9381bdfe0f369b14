/* control.c: the rig, the scan jobs and their events, the button, shutdown and reload. */
#include "control.h"
#include "resolve.h"
#include "capture/live.h"
#include "capture/testshot.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/log.h"

/* ---- the rig --------------------------------------------------------------------------- */

/* Opening a device and switching lights can block for a transport timeout (libgphoto2's
 * camera init, a USB relay's transfers, the rigfw board's reply), and setting a scan up
 * writes its folder and first scan.json with fsync (long on a busy disk): that runs as a
 * rig task on a worker, never on the loop. At most one task or one scan owns the rig at a
 * time; the loop reads only the rig_part states, which it alone writes (in the task's done). */

static void on_button(struct loop *l, int fd, uint32_t events, void *user);
static void seq_on_state(void *user, enum seq_state st, const char *scan, const char *prompt);
static void seq_on_progress(void *user, const char *scan, const char *stage, int step, int steps);

enum rig_task_kind { RT_OPEN, RT_LIGHTS, RT_BEGIN, RT_TESTSHOT, RT_LIVE };

struct rig_task {
	struct swatchd *d;
	enum rig_task_kind kind;
	int reopen;                   /* RT_OPEN: close what is open first (reload) */
	int close_lights, close_camera;
	int open_lights, open_camera;
	int light;                    /* RT_LIGHTS: the light, -1 all off; RT_TESTSHOT: the light */
	struct testshot shot;         /* RT_TESTSHOT: what it measured */
	struct live_frame live;       /* RT_LIVE: the frame */
	struct seq *seq;              /* RT_BEGIN: the job being set up (seq_begin), and its */
	struct seq_opts opts;         /* options */
	int rc;                       /* RT_LIGHTS, RT_BEGIN */
	struct sw_err err;
	int lights_rc, camera_rc;
	struct sw_err lights_err, camera_err;
	struct pending *req;          /* the request it runs for, or NULL */
};

/* A request waiting for the rig. client is the requester's serial (0: the scan button). */
struct pending {
	unsigned long client;
	json_t *id, *root;
	enum proto_cmd cmd;
	int opened;                   /* an open task already ran for it */
	struct pending *next;
};

#define PENDING_MAX 16

/* Base64 of a live frame's JPEG, as a JSON string. */
static json_t *live_base64(const unsigned char *p, size_t n)
{
	static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
	char *s = malloc((n + 2) / 3 * 4 + 1);
	if (!s)
		return json_null();
	size_t o = 0;
	for (size_t i = 0; i < n; i += 3) {
		unsigned v = (unsigned)p[i] << 16 | (i + 1 < n ? (unsigned)p[i + 1] << 8 : 0) | (i + 2 < n ? p[i + 2] : 0);
		s[o++] = tab[v >> 18 & 63];
		s[o++] = tab[v >> 12 & 63];
		s[o++] = i + 1 < n ? tab[v >> 6 & 63] : '=';
		s[o++] = i + 2 < n ? tab[v & 63] : '=';
	}
	json_t *j = json_stringn(s, o);
	free(s);
	return j;
}

static void task_run(void *arg)
{
	struct rig_task *t = arg;
	struct swatchd *d = t->d;
	if (t->kind == RT_LIGHTS) {
		t->rc = t->light < 0 ? lights_all_off(&d->lights, &t->err)
				     : lights_only(&d->lights, t->light, &t->err);
		return;
	}
	if (t->kind == RT_LIVE) {
		t->rc = live_frame_take(&d->camera, cfg_dbl(d->cfg, "camera.focal_px"), &t->live, &t->err);
		return;
	}
	if (t->kind == RT_TESTSHOT) {
		t->rc = testshot_take(&d->lights, &d->camera, t->light, cfg_dbl(d->cfg, "solve.saturation"),
				      cfg_dbl(d->cfg, "camera.focal_px"), &t->shot, &t->err);
		return;
	}
	if (t->kind == RT_BEGIN) {
		struct seq_events ev = { seq_on_state, seq_on_progress, d };
		t->rc = seq_begin(t->seq, &t->opts, &d->lights, &d->camera, &ev, &t->err);
		return;
	}
	if (t->close_lights)
		lights_close(&d->lights); /* all off first */
	if (t->close_camera)
		camera_close(&d->camera);
	if (t->reopen) {
		rig_trace_close(d->trace);
		d->trace = NULL;
	}
	struct sw_err e = { 0 };
	if (!d->trace && *cfg_str(d->cfg, "rig.trace")) {
		d->trace = rig_trace_open(cfg_str(d->cfg, "rig.trace"), &e);
		if (!d->trace)
			LOG_W("%s", e.msg);
		rig_trace_times(d->trace, cfg_bool(d->cfg, "rig.trace_times"));
	}
	if (t->open_lights) {
		t->lights_rc = lights_open(&d->lights, d->cfg, d->trace, &t->lights_err);
		if (t->lights_rc == 0 && lights_all_off(&d->lights, &e))
			LOG_W("switching the lights off: %s", e.msg);
	}
	if (t->open_camera) {
		t->camera_rc = camera_open(&d->camera, d->cfg, d->trace, &t->camera_err);
		if (t->camera_rc)
			camera_close(&d->camera);
	}
}

static void pending_free(struct pending *p)
{
	if (!p)
		return;
	json_decref(p->id);
	json_decref(p->root);
	free(p);
}

static void respond(struct swatchd *d, struct pending *p, json_t *reply);
static void pump(struct swatchd *d);
static json_t *job_begun(struct swatchd *d, struct rig_task *t);

static void task_done(void *arg)
{
	struct rig_task *t = arg;
	struct swatchd *d = t->d;
	d->task = NULL;
	if (t->open_lights) {
		struct rig_part *st = &d->lights_st;
		st->ok = t->lights_rc == 0;
		st->failed = 0;
		snprintf(st->error, sizeof st->error, "%s", st->ok ? "" : t->lights_err.msg);
		if (!st->ok)
			LOG_E("%s", st->error);
	}
	if (t->open_camera) {
		struct rig_part *st = &d->camera_st;
		st->ok = t->camera_rc == 0;
		st->failed = 0;
		snprintf(st->error, sizeof st->error, "%s", st->ok ? "" : t->camera_err.msg);
		if (st->ok)
			LOG_I("camera: %s", d->camera.model);
		else
			LOG_E("%s", st->error);
	}
	/* Requests that waited for this open have had their try. */
	if (t->kind == RT_OPEN)
		for (struct pending *q = d->pending; q; q = q->next)
			q->opened = 1;
	struct pending *p = t->req;
	enum rig_task_kind kind = t->kind;
	if (kind == RT_BEGIN) {
		json_t *reply = job_begun(d, t);
		respond(d, p, reply);
		json_decref(reply);
		pending_free(p);
	} else if (p && kind == RT_LIVE) {
		json_t *reply;
		if (t->rc) {
			reply = proto_reply_error(p->id, PE_RIG, "live view: %s", t->err.msg);
		} else {
			const struct live_frame *f = &t->live;
			reply = proto_reply_ok(p->id);
			json_object_set_new(reply, "size", json_pack("[i, i]", f->w, f->h));
			json_object_set_new(reply, "camera_size", json_pack("[i, i]", f->src_w, f->src_h));
			json_object_set_new(reply, "jpeg", live_base64(f->jpeg, f->len));
			json_object_set_new(reply, "swatch", f->swatch ? json_pack("{s:b, s:[i, i, i, i]}", "found", 1, "box",
										  f->box[0], f->box[1], f->box[2], f->box[3])
								       : json_pack("{s:b}", "found", 0));
			json_object_set_new(reply, "bead", f->bead ? json_pack("{s:b, s:[f, f], s:f}", "found", 1, "center",
									       f->bead_center[0], f->bead_center[1], "radius",
									       f->bead_radius)
								   : json_pack("{s:b, s:s}", "found", 0, "error", f->bead_error));
		}
		live_frame_free(&t->live);
		respond(d, p, reply);
		json_decref(reply);
		pending_free(p);
	} else if (p && kind == RT_TESTSHOT) {
		json_t *reply;
		if (t->rc) {
			reply = proto_reply_error(p->id, PE_RIG, "test shot: %s", t->err.msg);
		} else {
			char msg[512];
			reply = proto_reply_ok(p->id);
			json_t *sh = testshot_json(&t->shot, t->light);
			json_object_update(reply, sh);
			json_decref(sh);
			if (testshot_clips(&t->shot, t->light, cfg_dbl(d->cfg, "scan.preflight_max_clipped"), msg, sizeof msg))
				json_object_set_new(reply, "clips", json_string(msg));
			else
				json_object_set_new(reply, "clips", json_null());
		}
		respond(d, p, reply);
		json_decref(reply);
		pending_free(p);
	} else if (p && kind == RT_LIGHTS) {
		json_t *reply;
		if (t->rc) {
			d->lights_st.failed = 1;
			snprintf(d->lights_st.error, sizeof d->lights_st.error, "%s", t->err.msg);
			reply = proto_reply_error(p->id, PE_RIG, "%s", t->err.msg);
		} else {
			d->lights_st.failed = 0;
			d->lights_st.error[0] = '\0';
			reply = proto_reply_ok(p->id);
			json_object_set_new(reply, "mask", json_integer(d->lights.state));
		}
		respond(d, p, reply);
		json_decref(reply);
		pending_free(p);
	} else if (p) {
		/* The request it opened the rig for goes first. */
		p->opened = 1;
		p->next = d->pending;
		d->pending = p;
		if (!d->pending_tail)
			d->pending_tail = p;
		d->npending++;
	}
	free(t);
	if (kind == RT_BEGIN && d->stopping && !d->seq) {
		loop_stop(d->loop); /* the shutdown waited for this setup, which failed */
		return;
	}
	pump(d);
	if (!d->task && !d->seq && d->reload_pending && !d->stopping)
		control_reload(d);
}

/* Starts a task (t is taken). Returns 0, or -1 with err (t freed). */
static int task_start(struct swatchd *d, struct rig_task *t, struct sw_err *err)
{
	t->d = d;
	d->task = t;
	if (jobs_start(d->jobs, task_run, task_done, t, err)) {
		d->task = NULL;
		free(t);
		return -1;
	}
	return 0;
}

/* An open task for the parts not open (and their request p, may be NULL). */
static int open_missing(struct swatchd *d, struct pending *p, struct sw_err *err)
{
	struct rig_task *t = SW_NEW(struct rig_task);
	t->kind = RT_OPEN;
	t->open_lights = !d->lights_st.ok;
	t->open_camera = !d->camera_st.ok;
	t->req = p;
	return task_start(d, t, err);
}

static void open_button(struct swatchd *d)
{
	struct sw_err err = { 0 };
	if (button_open(&d->button, d->cfg, &err)) {
		snprintf(d->button_st.error, sizeof d->button_st.error, "%s", err.msg);
		LOG_E("%s", err.msg);
		return;
	}
	d->button_st.ok = 1;
	d->button_st.error[0] = '\0';
	int fd = button_fd(&d->button);
	if (fd >= 0 && loop_add(d->loop, fd, EPOLLIN, on_button, d, &err))
		LOG_E("button: %s", err.msg);
}

static void close_button(struct swatchd *d)
{
	if (!d->button_st.ok)
		return;
	loop_del(d->loop, button_fd(&d->button));
	button_close(&d->button);
	d->button_st.ok = 0;
}

void control_rig_open(struct swatchd *d)
{
	struct sw_err err = { 0 };
	open_button(d);
	snprintf(d->lights_st.error, sizeof d->lights_st.error, "opening");
	snprintf(d->camera_st.error, sizeof d->camera_st.error, "opening");
	if (open_missing(d, NULL, &err)) {
		LOG_E("opening the rig: %s", err.msg);
		snprintf(d->lights_st.error, sizeof d->lights_st.error, "%s", err.msg);
		snprintf(d->camera_st.error, sizeof d->camera_st.error, "%s", err.msg);
	}
}

void control_rig_close(struct swatchd *d)
{
	/* At exit, after every worker was joined: nothing else uses the rig. */
	close_button(d);
	if (d->camera_st.ok)
		camera_close(&d->camera);
	d->camera_st.ok = 0;
	if (d->lights_st.ok)
		lights_close(&d->lights); /* all off first */
	d->lights_st.ok = 0;
	rig_trace_close(d->trace);
	d->trace = NULL;
	while (d->pending) {
		struct pending *p = d->pending;
		d->pending = p->next;
		pending_free(p);
	}
	d->pending_tail = NULL;
	d->npending = 0;
}

static const char *cam_state_name(const struct swatchd *d)
{
	if (!d->camera_st.ok)
		return d->task && d->task->open_camera ? "opening" : "absent";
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
	json_object_set_new(l, "ok", json_boolean(d->lights_st.ok && !d->lights_st.failed));
	json_object_set_new(l, "count", json_integer(cfg_int(d->cfg, "lights.count")));
	if (!d->lights_st.ok)
		json_object_set_new(l, "state", json_string(d->task && d->task->open_lights ? "opening" : "absent"));
	else if (d->lights_st.failed)
		json_object_set_new(l, "state", json_string("failed"));
	if (d->lights_st.ok)
		json_object_set_new(l, "mask", json_integer(d->lights.state));
	if (!d->lights_st.ok || d->lights_st.failed)
		json_object_set_new(l, "error", json_string(d->lights_st.error));
	json_object_set_new(c, "backend", json_string(cfg_str(d->cfg, "camera.backend")));
	json_object_set_new(c, "ok", json_boolean(d->camera_st.ok && d->camera.state != CAM_ABSENT));
	json_object_set_new(c, "state", json_string(cam_state_name(d)));
	if (d->camera_st.ok)
		json_object_set_new(c, "model", json_string(d->camera.model));
	if (!d->camera_st.ok || (d->camera.state == CAM_ABSENT && d->camera_st.error[0]))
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
		enum seq_state was = d->state;
		for (int s = SEQ_IDLE; s <= SEQ_SOLVING; s++)
			if (!strcmp(st, seq_state_name((enum seq_state)s)))
				d->state = (enum seq_state)s;
		const char *p = json_string_value(json_object_get(msg, "prompt"));
		if (d->state == was && !strcmp(d->prompt, p ? p : "")) {
			/* no change (the scan's first "capturing" was sent when it started): a state
			 * event only says what changed */
			json_decref(msg);
			return;
		}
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
		json_object_set_new(e, "warnings", q->warnings ? json_deep_copy(q->warnings) : json_array());
		if (q->o.kind == SEQ_CALIBRATE)
			LOG_I("calibration %s: done (%d frame%s), the rig's calibration is now %s", r->id, r->frames,
			      r->frames == 1 ? "" : "s", r->material);
		else
			LOG_I("scan %s: done (%d frame%s)%s%s", r->id, r->frames, r->frames == 1 ? "" : "s",
			      r->material[0] ? ", material in " : "", r->material);
		for (size_t i = 0; i < json_array_size(q->warnings); i++)
			LOG_W("scan %s: warning: %s", r->id, json_string_value(json_array_get(q->warnings, i)));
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
		/* "scan ID cancelled: cancel requested by ...", "scan ID failed (camera): ..." */
		int plain = !strcmp(r->status, r->code);
		LOG_W("%s %s %s%s%s%s: %s; %d frame%s kept in %s", q->o.kind == SEQ_CALIBRATE ? "calibration" : "scan",
		      r->id, r->status, plain ? "" : " (", plain ? "" : r->code, plain ? "" : ")", r->err.msg,
		      r->frames, r->frames == 1 ? "" : "s", r->dir);
	}
	server_broadcast(d->srv, e);
	json_decref(e);
	d->last = *r;
	d->have_last = 1;
	/* What the scan learnt about the rig, for status. */
	if (!strcmp(r->code, "lights")) {
		d->lights_st.failed = 1;
		snprintf(d->lights_st.error, sizeof d->lights_st.error, "%s", r->err.msg);
	} else if (!strcmp(r->status, "done")) {
		d->lights_st.failed = 0;
	}
	if (!strcmp(r->code, "camera"))
		snprintf(d->camera_st.error, sizeof d->camera_st.error, "%s", r->err.msg);
	else if (!strcmp(r->status, "done"))
		d->camera_st.error[0] = '\0';
	seq_end(q);
	free(q);
	d->seq = NULL;
	d->state = SEQ_IDLE;
	d->stage[0] = d->prompt[0] = '\0';
	d->step = d->steps = 0;
	control_state_event(d);
	if (d->stopping) {
		loop_stop(d->loop);
		return;
	}
	pump(d);
	if (!d->task && !d->seq && d->reload_pending)
		control_reload(d);
}

/* Sets a scan or calibration up for p on a worker (seq_begin: the folder and its first
 * scan.json). Returns NULL when the task took p (job_begun answers it), or the error reply. */
static json_t *begin_job(struct swatchd *d, struct pending *p)
{
	struct rig_task *t = SW_NEW(struct rig_task);
	t->kind = RT_BEGIN;
	seq_opts_from_config(&t->opts, d->cfg);
	t->opts.kind = p->cmd == CMD_CALIBRATE ? SEQ_CALIBRATE : SEQ_SCAN;
	const char *label = json_string_value(json_object_get(p->root, "label"));
	if (label)
		snprintf(t->opts.label, sizeof t->opts.label, "%s", label);
	json_t *perf = json_object_get(p->root, "perforated");
	if (perf)
		t->opts.perforated = json_is_true(perf);
	struct seq *q = SW_NEW(struct seq);
	t->seq = q;
	t->req = p;
	struct sw_err err = { 0 };
	if (task_start(d, t, &err)) {
		free(q);
		return proto_reply_error(p->id, PE_INTERNAL, "%s", err.msg);
	}
	return NULL;
}

/* On the loop, once the setup is done: the job starts (a shutdown that came meanwhile
 * interrupts it at once: it records that and ends), or the setup's failure is the reply.
 * Returns the reply to t->req. */
static json_t *job_begun(struct swatchd *d, struct rig_task *t)
{
	struct pending *p = t->req;
	struct seq *q = t->seq;
	const struct seq_opts *o = &t->opts;
	if (t->rc) {
		/* seq_begin's code: a label, a pre-flight check of the rig (nothing shot, nothing
		 * created), or scan.dir and the scan folder */
		enum proto_errc code = !strcmp(q->res.code, "label") ? PE_BAD_LABEL :
				       !strcmp(q->res.code, "rig") ? PE_RIG : PE_IO;
		LOG_W("%s refused: %s", o->kind == SEQ_CALIBRATE ? "calibration" : "scan", t->err.msg);
		seq_end(q);
		free(q);
		return proto_reply_error(p->id, code, "%s", t->err.msg);
	}
	d->seq = q;
	d->state = SEQ_CAPTURING;
	d->step = 0;
	d->steps = q->res.steps;
	snprintf(d->stage, sizeof d->stage, "capture");
	if (d->stopping)
		seq_cancel(q, SEQ_STOP_SHUTDOWN);
	struct sw_err err = { 0 };
	if (jobs_start(d->jobs, job_run, job_done, d, &err)) {
		d->seq = NULL;
		d->state = SEQ_IDLE;
		seq_end(q);
		free(q);
		return proto_reply_error(p->id, PE_INTERNAL, "%s", err.msg);
	}
	LOG_I("%s %s: started in %s", o->kind == SEQ_CALIBRATE ? "calibration" : "scan", q->res.id, q->res.dir);
	json_t *j = proto_reply_ok(p->id);
	json_object_set_new(j, "scan", json_string(q->res.id));
	json_object_set_new(j, "dir", json_string(q->res.dir));
	json_object_set_new(j, "steps", json_integer(q->res.steps));
	return j;
}

/* ---- requests that need the rig -------------------------------------------------------- */

static void respond(struct swatchd *d, struct pending *p, json_t *reply)
{
	int started = (p->cmd == CMD_SCAN || p->cmd == CMD_CALIBRATE) &&
		      json_is_true(json_object_get(reply, "ok"));
	if (p->client) {
		struct client *c = server_find(d->srv, p->client);
		if (c)
			server_send(c, reply);
	} else if (!started) {
		LOG_E("button: cannot start a scan: %s",
		      json_string_value(json_object_get(json_object_get(reply, "error"), "message")));
	}
	/* After the reply, so the requester reads the scan id first. */
	if (started)
		control_state_event(d);
}

/* Answers p now (a new reply), or returns NULL when a task took p to answer it later. Called
 * only while no task runs. */
static json_t *serve(struct swatchd *d, struct pending *p)
{
	struct sw_err err = { 0 };
	if (d->stopping)
		return proto_reply_error(p->id, PE_SHUTTING_DOWN, "the daemon is stopping");
	if (d->seq && p->cmd == CMD_LIGHTS)
		return proto_reply_error(p->id, PE_BUSY, "scan %s is running: manual lights are refused",
					 d->seq->res.id);
	if (d->seq)
		return proto_reply_error(p->id, PE_BUSY, "%s %s is %s",
					 d->seq->o.kind == SEQ_CALIBRATE ? "calibration" : "scan",
					 d->seq->res.id, seq_state_name(d->state));
	int need_camera = p->cmd != CMD_LIGHTS;
	if (!d->lights_st.ok || (need_camera && !d->camera_st.ok)) {
		/* A device that was missing may be back: one try per request, on a worker. */
		if (!p->opened) {
			if (open_missing(d, p, &err) == 0)
				return NULL;
			return proto_reply_error(p->id, PE_INTERNAL, "%s", err.msg);
		}
		if (!d->lights_st.ok)
			return proto_reply_error(p->id, PE_RIG, "%s%s", p->cmd == CMD_LIGHTS ? "lights: " : "",
						 d->lights_st.error);
		return proto_reply_error(p->id, PE_RIG, "%s", d->camera_st.error);
	}
	if (p->cmd == CMD_LIVE) {
		struct rig_task *t = SW_NEW(struct rig_task);
		t->kind = RT_LIVE;
		t->req = p;
		if (task_start(d, t, &err))
			return proto_reply_error(p->id, PE_INTERNAL, "%s", err.msg);
		return NULL;
	}
	if (p->cmd == CMD_TEST_SHOT) {
		json_int_t k = json_integer_value(json_object_get(p->root, "light"));
		if (k >= d->lights.count)
			return proto_reply_error(p->id, PE_BAD_ARGUMENT, "test_shot: light %lld: the rig has lights 0..%d",
						 (long long)k, d->lights.count - 1);
		struct rig_task *t = SW_NEW(struct rig_task);
		t->kind = RT_TESTSHOT;
		t->light = (int)k;
		t->req = p;
		if (task_start(d, t, &err))
			return proto_reply_error(p->id, PE_INTERNAL, "%s", err.msg);
		return NULL;
	}
	if (p->cmd == CMD_LIGHTS) {
		json_t *k = json_object_get(p->root, "light");
		struct rig_task *t = SW_NEW(struct rig_task);
		t->kind = RT_LIGHTS;
		t->light = -1;
		if (k) {
			if (json_integer_value(k) >= d->lights.count) {
				free(t);
				return proto_reply_error(p->id, PE_BAD_ARGUMENT, "lights: light %lld: the rig has lights 0..%d",
							 (long long)json_integer_value(k), d->lights.count - 1);
			}
			t->light = (int)json_integer_value(k);
		}
		t->req = p;
		if (task_start(d, t, &err))
			return proto_reply_error(p->id, PE_INTERNAL, "%s", err.msg);
		return NULL;
	}
	return begin_job(d, p);
}

/* Serves the queued requests while the rig is free. */
static void pump(struct swatchd *d)
{
	while (!d->task && d->pending) {
		struct pending *p = d->pending;
		d->pending = p->next;
		if (!d->pending)
			d->pending_tail = NULL;
		d->npending--;
		p->next = NULL;
		json_t *reply = serve(d, p);
		if (!reply)
			return; /* a task has it */
		respond(d, p, reply);
		json_decref(reply);
		pending_free(p);
	}
}

static json_t *request(struct swatchd *d, unsigned long client, enum proto_cmd cmd, json_t *root,
		       const json_t *id)
{
	if (d->npending >= PENDING_MAX)
		return proto_reply_error(id, PE_BUSY, "%d requests already wait for the rig", d->npending);
	struct pending *p = SW_NEW(struct pending);
	p->client = client;
	p->cmd = cmd;
	p->root = json_incref(root);
	p->id = id ? json_deep_copy(id) : NULL;
	if (d->task || d->pending) {
		if (d->pending_tail)
			d->pending_tail->next = p;
		else
			d->pending = p;
		d->pending_tail = p;
		d->npending++;
		return NULL;
	}
	json_t *reply = serve(d, p);
	if (reply)
		pending_free(p);
	return reply;
}

json_t *control_request(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	return request(d, c->serial, r->cmd, r->root, r->id);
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
		json_t *root = json_pack("{s:s}", "cmd", "scan");
		json_t *reply = request(d, 0, CMD_SCAN, root, NULL);
		json_decref(root);
		if (reply) {
			struct pending p = { .cmd = CMD_SCAN };
			respond(d, &p, reply);
			json_decref(reply);
		}
	}
}

/* ---- shutdown, reload ------------------------------------------------------------------ */

void control_shutdown(struct swatchd *d)
{
	d->stopping = 1;
	resolve_shutdown(d);
	if (d->seq) {
		LOG_I("stopping: interrupting scan %s", d->seq->res.id);
		seq_cancel(d->seq, SEQ_STOP_SHUTDOWN);
	} else if (d->task && d->task->kind == RT_BEGIN) {
		LOG_I("stopping: once the scan being set up is recorded interrupted");
	} else {
		loop_stop(d->loop);
	}
}

void control_reload(struct swatchd *d)
{
	if (d->seq || d->task) {
		LOG_I("SIGHUP: reloading the configuration when %s ends",
		      d->seq ? d->seq->res.id : "the rig task");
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
	if (rc == 0)
		rc = seq_check_scan_dir(cfg_str(cfg, "scan.dir"), &err);
	if (rc) {
		LOG_E("reload: %s; keeping the old configuration", err.msg);
		cfg_free(cfg);
		return;
	}
	if (strcmp(cfg_str(cfg, "socket.path"), cfg_str(d->cfg, "socket.path")))
		LOG_W("reload: socket.path changes only at restart");
	close_button(d);
	cfg_free(d->cfg);
	d->cfg = cfg;
	enum sw_log_level lvl;
	if (sw_log_level_parse(cfg_str(cfg, "daemon.log_level"), &lvl) == 0)
		sw_log_set_level(lvl);
	open_button(d);
	/* Closing and opening lights and camera can block: a task does both. */
	struct rig_task *t = SW_NEW(struct rig_task);
	t->kind = RT_OPEN;
	t->reopen = 1;
	t->close_lights = d->lights_st.ok;
	t->close_camera = d->camera_st.ok;
	t->open_lights = t->open_camera = 1;
	d->lights_st.ok = d->camera_st.ok = 0;
	snprintf(d->lights_st.error, sizeof d->lights_st.error, "reopening");
	snprintf(d->camera_st.error, sizeof d->camera_st.error, "reopening");
	if (task_start(d, t, &err))
		LOG_E("reload: reopening the rig: %s", err.msg);
	LOG_I("configuration reloaded");
}
