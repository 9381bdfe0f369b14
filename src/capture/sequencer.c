/* sequencer.c: the scan state machine: plan, shoot (lights, settle, capture, download, write;
 * then decode and check on a thread while the next frame is shot, and record), wait for the
 * operator, solve, and record how it ended. */
#include "capture/sequencer.h"

#include <errno.h>
#include <ftw.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>
#include <time.h>

#include "base/alloc.h"
#include "base/flow.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"
#include "capture/camfile.h"
#include "capture/frame.h"
#include "capture/preflight.h"
#include "solve/calib.h"

static const char *const state_names[] = { "idle", "capturing", "waiting", "solving" };

const char *seq_state_name(enum seq_state s)
{
	return state_names[s];
}

void seq_opts_from_config(struct seq_opts *o, const struct sw_config *cfg)
{
	memset(o, 0, sizeof *o);
	o->kind = SEQ_SCAN;
	snprintf(o->scan_root, sizeof o->scan_root, "%s", cfg_str(cfg, "scan.dir"));
	o->perforated = cfg_bool(cfg, "scan.perforated");
	o->dark_frame = cfg_bool(cfg, "scan.dark_frame");
	o->clean_frames = cfg_bool(cfg, "scan.clean_frames");
	o->backlight = strcmp(cfg_str(cfg, "scan.backdrop"), "backlight") == 0;
	o->settle_ms = (int)cfg_int(cfg, "scan.settle_ms");
	o->heartbeat_ms = (int)cfg_int(cfg, "lights.heartbeat_ms");
	o->check = cfg_bool(cfg, "scan.check_frames");
	o->preflight_shot = cfg_bool(cfg, "scan.preflight");
	o->preflight_max_clipped = cfg_dbl(cfg, "scan.preflight_max_clipped");
	o->check_space = cfg_bool(cfg, "scan.check_space");
	o->fc.min_gain = cfg_dbl(cfg, "scan.check_min_gain");
	o->fc.max_saturated = cfg_dbl(cfg, "scan.check_max_saturated");
	o->fc.max_shift_px = cfg_dbl(cfg, "scan.check_max_shift_px");
	o->fc.saturation = cfg_dbl(cfg, "solve.saturation");
	o->solve = cfg_bool(cfg, "scan.solve");
	solve_opts_from_config(&o->solve_opts, cfg);
	const char *cal = cfg_str(cfg, "calibration.file");
	if (*cal)
		snprintf(o->calibration, sizeof o->calibration, "%s", cal);
	else
		snprintf(o->calibration, sizeof o->calibration, "%s/calib.json",
			 cfg_str(cfg, "daemon.state_dir"));
	o->use_sphere = cfg_bool(cfg, "scan.sphere");
	o->white_card = cfg_bool(cfg, "calibration.white_card");
	snprintf(o->rig_name, sizeof o->rig_name, "%s", cfg_str(cfg, "rig.name"));
	o->focal_px = cfg_dbl(cfg, "camera.focal_px");
}

/* ---- helpers --------------------------------------------------------------------------- */

void seq_iso_time(char *out, size_t size)
{
	time_t t = time(NULL);
	struct tm tm;
	gmtime_r(&t, &tm);
	strftime(out, size, "%Y-%m-%dT%H:%M:%SZ", &tm);
}

static void set_state(struct seq *q, enum seq_state st, const char *prompt)
{
	if (q->ev.state)
		q->ev.state(q->ev.user, st, q->res.id, prompt);
}

void seq_progress(struct seq *q, const char *stage, int step, int steps)
{
	if (q->ev.progress)
		q->ev.progress(q->ev.user, q->res.id, stage, step, steps);
}

static void solver_progress(void *user, const char *stage, int step, int steps)
{
	seq_progress(user, stage, step, steps);
}

int seq_stopped(struct seq *q)
{
	pthread_mutex_lock(&q->lock);
	int s = q->stop;
	pthread_mutex_unlock(&q->lock);
	return s;
}

static void deadline_after(struct timespec *ts, long ms)
{
	clock_gettime(CLOCK_MONOTONIC, ts);
	ts->tv_sec += ms / 1000;
	ts->tv_nsec += (ms % 1000) * 1000000L;
	if (ts->tv_nsec >= 1000000000L) {
		ts->tv_sec++;
		ts->tv_nsec -= 1000000000L;
	}
}

/* Sleeps ms unless stopped. Returns the stop reason (0 when the time passed). */
int seq_settle(struct seq *q, long ms)
{
	struct timespec end;
	deadline_after(&end, ms);
	pthread_mutex_lock(&q->lock);
	while (!q->stop && pthread_cond_timedwait(&q->cond, &q->lock, &end) != ETIMEDOUT)
		;
	int s = q->stop;
	pthread_mutex_unlock(&q->lock);
	return s;
}

/* Waits for seq_continue (or a stop). Returns the stop reason, 0 when resumed. */
static int wait_operator(struct seq *q, const char *prompt)
{
	pthread_mutex_lock(&q->lock);
	q->waiting = 1;
	q->resume = 0;
	pthread_mutex_unlock(&q->lock);
	set_state(q, SEQ_WAITING, prompt);
	pthread_mutex_lock(&q->lock);
	while (!q->stop && !q->resume)
		pthread_cond_wait(&q->cond, &q->lock);
	q->waiting = 0;
	int s = q->stop;
	pthread_mutex_unlock(&q->lock);
	if (!s)
		set_state(q, SEQ_CAPTURING, NULL);
	return s;
}

/* ---- the lights heartbeat --------------------------------------------------------------- */

/* A light controller with a watchdog (rigfw) switches off when the host falls silent, and a
 * capture blocks the sequencer for as long as the camera takes. So while the scan has lights
 * to switch, a thread of the scan sends a heartbeat every lights.heartbeat_ms, whatever the
 * sequencer is blocked in; the backend serialises it with the sequencer's own calls. */
static void *heartbeat_main(void *arg)
{
	struct seq *q = arg;
	long ms = q->o.heartbeat_ms > 0 ? q->o.heartbeat_ms : 500;
	int failing = 0;
	pthread_mutex_lock(&q->lock);
	while (!q->hb_stop) {
		struct timespec until;
		deadline_after(&until, ms);
		while (!q->hb_stop && pthread_cond_timedwait(&q->hb_cond, &q->lock, &until) != ETIMEDOUT)
			;
		if (q->hb_stop)
			break;
		pthread_mutex_unlock(&q->lock);
		struct sw_err e;
		int rc = lights_heartbeat(q->lights, &e);
		if (rc && !failing++)
			LOG_W("scan %s: lights heartbeat: %s", q->res.id, e.msg);
		else if (!rc)
			failing = 0;
		pthread_mutex_lock(&q->lock);
		if (rc && !q->hb_failed) {
			q->hb_failed = 1;
			q->hb_err = e;
		}
	}
	pthread_mutex_unlock(&q->lock);
	return NULL;
}

static void heartbeat_start(struct seq *q)
{
	if (!q->lights->ops || !q->lights->ops->heartbeat || q->hb_running)
		return;
	q->hb_stop = 0;
	if (pthread_create(&q->hb, NULL, heartbeat_main, q) == 0)
		q->hb_running = 1;
	else
		LOG_W("scan %s: no heartbeat thread: the light controller may time out", q->res.id);
}

static void heartbeat_stop(struct seq *q)
{
	if (!q->hb_running)
		return;
	pthread_mutex_lock(&q->lock);
	q->hb_stop = 1;
	pthread_cond_broadcast(&q->hb_cond);
	pthread_mutex_unlock(&q->lock);
	pthread_join(q->hb, NULL);
	q->hb_running = 0;
}

int seq_fail(struct seq *q, const char *code, const struct sw_err *e)
{
	snprintf(q->res.code, sizeof q->res.code, "%s", code);
	snprintf(q->res.err.msg, sizeof q->res.err.msg, "%s", e->msg);
	return -1;
}

/* Copies the scene keys the camera knows (the mock's replay) into a new scan. */
static void apply_scene(struct seq *q)
{
	json_t *scene = q->camera->scene;
	if (!json_is_object(scene))
		return;
	const char *key;
	json_t *v;
	json_object_foreach(scene, key, v) {
		if (q->o.kind == SEQ_CALIBRATE && !strcmp(key, "lights"))
			continue; /* a calibration finds the lights itself */
		json_object_set_new(q->scan.root, key, json_deep_copy(v));
	}
	/* Re-read what the scan struct mirrors so scan_save keeps it. */
	const char *color = json_string_value(json_object_get(q->scan.root, "color"));
	q->scan.srgb = color && !strcmp(color, "srgb");
	json_t *mm = json_object_get(q->scan.root, "mm_per_px");
	if (json_is_number(mm))
		q->scan.mm_per_px = json_number_value(mm);
	json_t *fp = json_object_get(json_object_get(q->scan.root, "camera"), "focal_px");
	if (json_is_number(fp))
		q->scan.focal_px = json_number_value(fp);
	json_t *sp = json_object_get(q->scan.root, "sphere");
	if (json_is_object(sp) && sw_json_numbers(json_object_get(sp, "center"), q->scan.sphere_center, 2) == 0 &&
	    json_is_number(json_object_get(sp, "radius"))) {
		q->scan.sphere_radius = json_number_value(json_object_get(sp, "radius"));
		q->scan.has_sphere = 1;
	}
	json_t *lights = json_object_get(q->scan.root, "lights");
	if (json_is_array(lights) && json_array_size(lights) == (size_t)q->lights->count) {
		int ok = 1;
		for (int k = 0; k < q->lights->count && ok; k++)
			ok = sw_json_numbers(json_array_get(lights, (size_t)k), q->scan.lights[k], 3) == 0;
		q->scan.has_lights = ok;
		q->scan.nlights = q->lights->count;
	}
	if (!q->scan.has_lights)
		json_object_del(q->scan.root, "lights");
}

/* Scans use the rig's stored calibration unless they carry their lights or the sphere is
 * declared to be in every scan. The calibration is copied into the scan so the scan stays
 * solvable after the next calibration. */
static int apply_calibration(struct seq *q, struct sw_err *err)
{
	if (q->o.kind != SEQ_SCAN || q->o.use_sphere || q->scan.has_lights || !sw_exists(q->o.calibration))
		return 0;
	json_t *cal;
	if (sw_json_load(q->o.calibration, &cal, err))
		return sw_err_prefix(err, "calibration.file");
	char path[PATH_MAX];
	if (sw_path_join(path, sizeof path, q->scan.dir, "calib.json")) {
		json_decref(cal);
		return sw_err_set(err, "path too long");
	}
	int rc = sw_json_write_atomic(path, cal, err);
	if (rc == 0) {
		snprintf(q->scan.calibration, sizeof q->scan.calibration, "calib.json");
		json_t *from = json_object();
		json_object_set_new(from, "file", json_string(q->o.calibration));
		json_t *id = json_object_get(cal, "scan");
		if (json_is_string(id))
			json_object_set_new(from, "scan", json_deep_copy(id));
		scan_set(&q->scan, "calibration_from", from);
		const char *ff = json_string_value(json_object_get(cal, "flatfield"));
		if (ff && !q->scan.flatfield[0])
			snprintf(q->scan.flatfield, sizeof q->scan.flatfield, "%s", ff);
	}
	json_decref(cal);
	return rc;
}

/* ---- begin / run / end ----------------------------------------------------------------- */

int seq_begin(struct seq *q, const struct seq_opts *o, struct lights *l, struct camera *c,
	      const struct seq_events *ev, struct sw_err *err)
{
	memset(q, 0, sizeof *q);
	q->o = *o;
	q->lights = l;
	q->camera = c;
	if (ev)
		q->ev = *ev;
	fc_init(&q->fc);
	pthread_condattr_t ca;
	pthread_condattr_init(&ca);
	pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
	pthread_cond_init(&q->cond, &ca);
	pthread_cond_init(&q->hb_cond, &ca);
	pthread_condattr_destroy(&ca);
	pthread_mutex_init(&q->lock, NULL);
	q->begun = 1;

	const char *label = o->label[0] ? o->label : o->kind == SEQ_CALIBRATE ? "calibration" : "";
	snprintf(q->res.code, sizeof q->res.code, "label");
	if (*label && !scan_label_ok(label))
		return sw_err_set(err, "label '%s': only letters, digits, '-', '_' and '.' (not first), "
				  "at most %d characters", label, SCAN_LABEL_MAX);
	struct seq_shot shots[SEQ_SHOTS_MAX];
	const char *code;
	int n = seq_preflight(o, l, c, shots, &code, err);
	snprintf(q->res.code, sizeof q->res.code, "%s", code);
	if (n < 0)
		return -1;
	snprintf(q->res.code, sizeof q->res.code, "io");
	char root[PATH_MAX];
	if (!realpath(o->scan_root, root))
		return sw_err_errno(err, "scan.dir %s", o->scan_root);

	char stamp[32];
	time_t t = time(NULL);
	struct tm tm;
	gmtime_r(&t, &tm);
	strftime(stamp, sizeof stamp, "%Y-%m-%dT%H-%M-%S", &tm);
	for (int n = 1; n < 1000; n++) {
		char id[128], dir[PATH_MAX];
		char suffix[16] = "";
		if (n > 1)
			snprintf(suffix, sizeof suffix, "-%d", n);
		snprintf(id, sizeof id, "%s%s%s%s", stamp, *label ? "-" : "", label, suffix);
		if (!sw_path_is_contained(id) || sw_path_join(dir, sizeof dir, root, id))
			return sw_err_set(err, "scan id '%s' is not a plain name", id);
		if (mkdir(dir, 0755) < 0) {
			if (errno == EEXIST)
				continue;
			return sw_err_errno(err, "creating scan folder %s", dir);
		}
		struct stat st;
		if (stat(dir, &st) < 0)
			return sw_err_errno(err, "scan folder %s", dir);
		q->dir_dev = st.st_dev;
		q->dir_ino = st.st_ino;
		snprintf(q->res.id, sizeof q->res.id, "%s", id);
		snprintf(q->res.dir, sizeof q->res.dir, "%s", dir);
		break;
	}
	if (!q->res.id[0])
		return sw_err_set(err, "no free scan id for %s", stamp);

	q->res.steps = n;

	scan_init(&q->scan, q->res.dir, q->res.id);
	char now[32];
	seq_iso_time(now, sizeof now);
	scan_set(&q->scan, "kind", json_string(o->kind == SEQ_CALIBRATE ? "calibration" : "scan"));
	if (o->label[0])
		scan_set(&q->scan, "label", json_string(o->label));
	scan_set(&q->scan, "perforated", json_boolean(o->perforated && o->kind == SEQ_SCAN));
	if (o->perforated && o->kind == SEQ_SCAN)
		scan_set(&q->scan, "backdrop", json_string(o->backlight ? "backlight" : "operator"));
	scan_set(&q->scan, "rig", json_string(o->rig_name));
	scan_set(&q->scan, "started", json_string(now));
	if (o->focal_px > 0)
		q->scan.focal_px = o->focal_px;
	snprintf(q->res.status, sizeof q->res.status, "capturing");
	if (scan_save(&q->scan, err))
		return -1;
	q->res.code[0] = '\0';
	return 0;
}

/* 0 while the scan folder seq_begin made is still in place; -1 with err when it was removed
 * or replaced (writing on would re-create it with frames missing). */
int seq_folder_intact(const struct seq *q, struct sw_err *err)
{
	struct stat st;
	if (stat(q->res.dir, &st) < 0)
		return sw_err_errno(err, "the scan folder %s was removed during the scan", q->res.dir);
	if (st.st_dev != q->dir_dev || st.st_ino != q->dir_ino)
		return sw_err_set(err, "the scan folder %s was replaced during the scan", q->res.dir);
	return 0;
}

/* Frames of s recorded in scan.json and present on disk; the first missing one's name goes
 * into err. */
static int frames_present(const struct scan *s, struct sw_err *err)
{
	int n = 0;
	for (int i = 0; i < s->nframes; i++) {
		char path[PATH_MAX];
		if (scan_path(s, s->frames[i].file, path, sizeof path) == 0 && sw_exists(path))
			n++;
		else if (n == i)
			sw_err_set(err, "frame %s was removed from %s during the scan", s->frames[i].file, s->dir);
	}
	return n;
}

static void record_end(struct seq *q, const char *status)
{
	struct sw_err e;
	char now[32];
	seq_iso_time(now, sizeof now);
	snprintf(q->res.status, sizeof q->res.status, "%s", status);
	snprintf(q->scan.status, sizeof q->scan.status, "%s", status);
	scan_set(&q->scan, "finished", json_string(now));
	if (q->res.code[0]) {
		json_t *eo = json_object();
		json_object_set_new(eo, "code", json_string(q->res.code));
		json_object_set_new(eo, "message", json_string(q->res.err.msg));
		json_object_set_new(eo, "frames_kept", json_integer(q->scan.nframes));
		scan_set(&q->scan, "error", eo);
	} else {
		json_object_del(q->scan.root, "error");
	}
	if (scan_save(&q->scan, &e))
		LOG_E("scan %s: recording status %s: %s", q->res.id, status, e.msg);
}

static int stop_code(struct seq *q, int why)
{
	struct sw_err e;
	if (why == SEQ_STOP_SHUTDOWN) {
		sw_err_set(&e, "the daemon stopped while the scan ran");
		seq_fail(q, "interrupted", &e);
		return 1;
	}
	pthread_mutex_lock(&q->lock);
	if (q->stop_by[0])
		sw_err_set(&e, "cancel requested by %s", q->stop_by);
	else
		sw_err_set(&e, "cancelled");
	pthread_mutex_unlock(&q->lock);
	seq_fail(q, "cancelled", &e);
	return 0;
}

static int remove_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	return remove(path) < 0 && errno != ENOENT ? -1 : 0;
}

/* A solve that failed leaves no half-written material behind: `show` would list its maps,
 * and on a full disk it holds the space scan.json needs to record how the scan ended. */
static void remove_partial_material(struct seq *q)
{
	char mat[PATH_MAX];
	if (sw_path_join(mat, sizeof mat, q->res.dir, "material") || !sw_exists(mat))
		return;
	if (nftw(mat, remove_one, 16, FTW_DEPTH | FTW_PHYS) < 0)
		LOG_W("scan %s: removing the failed solve's output %s: %s", q->res.id, mat, strerror(errno));
	else
		LOG_I("scan %s: the failed solve's partial output removed", q->res.id);
}

/* The solve (or calibration) after capture. Returns 0, or -1 with q->res set. */
static int solve_stage(struct seq *q)
{
	struct sw_err e = { 0 };
	snprintf(q->scan.status, sizeof q->scan.status, "solving");
	if (scan_save(&q->scan, &e))
		return seq_fail(q, "io", &e);
	set_state(q, SEQ_SOLVING, NULL);
	if (q->o.kind == SEQ_CALIBRATE) {
		char out[PATH_MAX];
		json_t *doc = NULL;
		seq_progress(q, "calibrate", 0, 1);
		if (sw_path_join(out, sizeof out, q->res.dir, "calib.json"))
			return sw_err_set(&e, "path too long"), seq_fail(q, "io", &e);
		/* the config's bead diameter and lamp distance; no progress or cancel here */
		struct solve_opts co = q->o.solve_opts;
		co.progress = NULL;
		co.user = NULL;
		co.cancel = NULL;
		co.prepared = NULL;
		if (calibrate_scan_opts(q->res.dir, out, &co, &doc, &e))
			return seq_fail(q, "solve", &e);
		if (!doc && sw_json_load(out, &doc, &e))
			return seq_fail(q, "solve", &e);
		json_object_set_new(doc, "scan", json_string(q->res.id));
		if (json_array_size(json_object_get(doc, "warnings")))
			q->warnings = json_deep_copy(json_object_get(doc, "warnings"));
		if (q->white.root) {
			json_object_set_new(doc, "flatfield", json_string(q->white.dir));
			json_object_set_new(q->scan.root, "flatfield", json_string("white-card"));
		}
		char caldir[PATH_MAX];
		snprintf(caldir, sizeof caldir, "%s", q->o.calibration);
		char *slash = strrchr(caldir, '/');
		if (slash && slash != caldir) {
			*slash = '\0';
			if (sw_mkdir_p(caldir, 0755, &e)) {
				json_decref(doc);
				return seq_fail(q, "io", &e);
			}
		}
		int rc = sw_json_write_atomic(q->o.calibration, doc, &e);
		json_decref(doc);
		if (rc)
			return seq_fail(q, "io", &e);
		snprintf(q->res.material, sizeof q->res.material, "%s", q->o.calibration);
		seq_progress(q, "calibrate", 1, 1);
		return 0;
	}
	struct solve_opts so = q->o.solve_opts;
	struct solve_result sr;
	so.progress = solver_progress;
	so.user = q;
	so.cancel = &q->stop;
	so.outdir = NULL;
	struct solve_prepared prep;
	memset(&prep, 0, sizeof prep);
	if (q->stream) {
		struct sw_err se = { { 0 }, 0 };
		if (ps_stream_finish(q->stream, &prep, &se) == 0) {
			so.prepared = &prep;
			q->res.streamed = 1;
		}
		else
			LOG_W("scan %s: %s: the solve reads the frames from disk", q->res.id, se.msg);
		ps_stream_free(q->stream);
		q->stream = NULL;
	}
	int src = solve_scan(q->res.dir, &so, &sr, &e);
	solve_prepared_free(&prep);
	if (src) {
		remove_partial_material(q);
		int why = seq_stopped(q);
		if (why)
			return stop_code(q, why), -1;
		return seq_fail(q, "solve", &e);
	}
	snprintf(q->res.material, sizeof q->res.material, "%s", sr.material_dir);
	if (json_array_size(json_object_get(sr.material, "warnings")))
		q->warnings = json_deep_copy(json_object_get(sr.material, "warnings"));
	solve_result_free(&sr);
	json_object_set_new(q->scan.root, "material", json_string("material"));
	return 0;
}

int seq_run(struct seq *q)
{
	struct sw_err e = { 0 };
	/* frame: shot, being checked, recorded before the next is stored; next: the one being
	 * shot, which the sink may start on while it downloads */
	struct seq_frame slots[2];
	memset(slots, 0, sizeof slots);
	struct seq_frame *frame = &slots[0], *next = &slots[1];
	struct seq_shot shots[SEQ_SHOTS_MAX];
	int n = seq_plan(&q->o, q->lights, shots, SEQ_SHOTS_MAX, &e);
	int why = 0;
	q->nlights = 0;
	for (int i = 0; i < n; i++)
		q->nlights += shots[i].role == ROLE_LIGHT && !shots[i].white_card;
	set_state(q, SEQ_CAPTURING, NULL);
	if (n < 0) {
		seq_fail(q, "lights", &e);
		goto end;
	}
	apply_scene(q);
	if (apply_calibration(q, &e)) {
		seq_fail(q, "io", &e);
		goto end;
	}
	if (scan_save(&q->scan, &e)) {
		seq_fail(q, "io", &e);
		goto end;
	}
	heartbeat_start(q);
	/* From lights off: a controller that went away is reconnected here, not mid-scan. */
	if (lights_all_off(q->lights, &e)) {
		sw_err_prefix(&e, "switching the lights off before the first frame");
		seq_fail(q, "lights", &e);
		goto end;
	}
	seq_progress(q, "capture", 0, n);
	for (int i = 0; i < n; i++) {
		if ((why = seq_stopped(q)))
			break;
		if (shots[i].white_card && !q->white.root) {
			char dir[PATH_MAX], id[160];
			snprintf(id, sizeof id, "%s-white-card", q->res.id);
			if (sw_path_join(dir, sizeof dir, q->res.dir, "white-card") || sw_mkdir_p(dir, 0755, &e)) {
				seq_fail(q, "io", &e);
				break;
			}
			scan_init(&q->white, dir, id);
			scan_set(&q->white, "kind", json_string("flatfield"));
		}
		if (shots[i].prompt) {
			if (seq_record_frame(frame))
				break;
			if (lights_all_off(q->lights, &e)) {
				seq_fail(q, "lights", &e);
				break;
			}
			if ((why = wait_operator(q, shots[i].prompt)))
				break;
		}
		char what[64];
		seq_shot_what(&shots[i], what, sizeof what);
		struct cam_capture cap;
		memset(&cap, 0, sizeof cap);
		struct seq_sink sk = { { seq_sink_begin }, q, &shots[i], i, n, what, next, frame };
		int rc = seq_shoot(q, &shots[i], i, what, &cap, &sk.base);
		/* The frame before was taken first: what its check found comes first. */
		if (seq_record_frame(frame) || rc != 0) {
			seq_drop_early(next, 0, NULL);
			cam_capture_free(&cap);
			if (rc > 0 && !q->res.code[0])
				why = seq_stopped(q);
			break;
		}
		if (seq_store_frame(q, &shots[i], i, n, what, &cap, next))
			break;
		struct seq_frame *t = frame;
		frame = next;
		next = t;
		if ((why = seq_stopped(q)))
			break;
	}
	seq_record_frame(frame);
end:;
	/* Every end switches every light off. */
	struct sw_err off;
	if (lights_all_off(q->lights, &off)) {
		LOG_E("scan %s: switching the lights off: %s", q->res.id, off.msg);
		if (!q->res.code[0])
			seq_fail(q, "lights", &off);
	}
	heartbeat_stop(q);
	/* What is kept is what is on disk: a folder or frames removed under the scan. */
	if (seq_folder_intact(q, &e)) {
		q->res.frames = 0;
		if (!q->res.code[0])
			seq_fail(q, "io", &e);
	} else if ((q->res.frames = frames_present(&q->scan, &e)) < q->scan.nframes && !q->res.code[0]) {
		seq_fail(q, "io", &e);
	}
	if (!q->res.code[0] && why)
		stop_code(q, why);
	if (q->res.code[0]) {
		const char *st = !strcmp(q->res.code, "cancelled") ? "cancelled" :
				 !strcmp(q->res.code, "interrupted") ? "interrupted" : "failed";
		record_end(q, st);
		return -1;
	}
	if (q->o.solve || q->o.kind == SEQ_CALIBRATE) {
		if (solve_stage(q)) {
			const char *st = !strcmp(q->res.code, "cancelled") ? "cancelled" :
					 !strcmp(q->res.code, "interrupted") ? "interrupted" : "failed";
			record_end(q, st);
			return -1;
		}
	}
	record_end(q, "done");
	return 0;
}

void seq_cancel(struct seq *q, enum seq_stop why)
{
	pthread_mutex_lock(&q->lock);
	if (!q->stop || why == SEQ_STOP_SHUTDOWN)
		q->stop = why;
	pthread_cond_broadcast(&q->cond);
	pthread_mutex_unlock(&q->lock);
}

void seq_cancel_by(struct seq *q, const char *who)
{
	pthread_mutex_lock(&q->lock);
	if (!q->stop)
		snprintf(q->stop_by, sizeof q->stop_by, "%s", who);
	pthread_mutex_unlock(&q->lock);
	seq_cancel(q, SEQ_STOP_CANCEL);
}

int seq_continue(struct seq *q)
{
	pthread_mutex_lock(&q->lock);
	int ok = q->waiting;
	if (ok) {
		q->resume = 1;
		pthread_cond_broadcast(&q->cond);
	}
	pthread_mutex_unlock(&q->lock);
	return ok ? 0 : -1;
}

int seq_is_waiting(struct seq *q)
{
	pthread_mutex_lock(&q->lock);
	int w = q->waiting;
	pthread_mutex_unlock(&q->lock);
	return w;
}

void seq_end(struct seq *q)
{
	if (!q->begun)
		return;
	scan_free(&q->scan);
	if (q->white.root)
		scan_free(&q->white);
	fc_fini(&q->fc);
	ps_stream_free(q->stream);
	q->stream = NULL;
	json_decref(q->warnings);
	q->warnings = NULL;
	pthread_mutex_destroy(&q->lock);
	pthread_cond_destroy(&q->cond);
	pthread_cond_destroy(&q->hb_cond);
	q->begun = 0;
}
