/* sequencer.c: the scan state machine: plan, shoot (lights, settle, capture, download, write;
 * then decode and check on a thread while the next frame is shot, and record), wait for the
 * operator, solve, and record how it ended. */
#include "capture/sequencer.h"

#include <dirent.h>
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

static void progress(struct seq *q, const char *stage, int step, int steps)
{
	if (q->ev.progress)
		q->ev.progress(q->ev.user, q->res.id, stage, step, steps);
}

static void solver_progress(void *user, const char *stage, int step, int steps)
{
	progress(user, stage, step, steps);
}

static int stopped(struct seq *q)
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
static int settle(struct seq *q, long ms)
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

static int fail(struct seq *q, const char *code, const struct sw_err *e)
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
static int folder_intact(const struct seq *q, struct sw_err *err)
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

/* ---- one frame: shot, stored, checked, recorded -------------------------------------- */

/* A frame between its download and its entry in scan.json. Decoding and checking it (tens of
 * ms for a PNG, up to seconds for a large RAW) runs on a thread of its own while the next
 * frame is shot; the frame is recorded, or fails the scan, before the next one is stored, the
 * scan waits for the operator, or it ends. So a frame that fails its check is found one shot
 * later than it was taken, and nothing after it is kept. A PNG light or dark frame the solve
 * streams starts earlier, with its download (sink_begin): decoded and written as its bytes
 * come, it is checked by the time its last byte is in. */
struct seq_frame {
	struct seq *q;
	const struct seq_shot *shot;
	int index, steps;
	struct scan *target;
	struct cam_capture cap;       /* owned */
	char rel[PATH_MAX];           /* the primary file, relative to target->dir */
	json_t *also;                 /* the other files' paths, owned; NULL when none */
	char what[64];                /* "light 3", for messages */
	int active;                   /* holds a frame not yet recorded */
	pthread_t th;
	int threaded;                 /* the check runs on th */
	/* what the check found */
	int rc;                       /* 0, or -1 with code and err */
	char code[16];
	struct sw_err err;
	int decoded, u8;              /* the frame was decoded; to 8-bit samples */
	struct img im;                /* the frame decoded, for the solve's stream; owned */
	struct ps_stream *stream;     /* the check decodes the frame into it (NULL: whole) */
	int streamed;                 /* ... and did: the stream has it */
	atomic_int holders;           /* of the downloaded bytes: the writer and the check; the
	                               * last to finish frees them (0: record_frame does) */
	/* a frame read while it downloads (sink_begin): its primary file arrives in flow, a
	 * thread writes it (wth) and the check decodes it into the stream as it comes */
	int early, arrived;           /* early: flow and wth live; arrived: it was read so */
	int redo;                     /* the check needs the file from disk (FRAMES_GONE) */
	struct sw_flow flow;
	pthread_t wth;
	int wrc;                      /* the writer's result, err in werr */
	struct sw_err werr;
	char path[PATH_MAX];          /* where the writer puts it */
};

static void shot_what(const struct seq_shot *shot, char *what, size_t size)
{
	if (shot->role == ROLE_LIGHT)
		snprintf(what, size, "light %d%s", shot->light, shot->white_card ? " (white card)" : "");
	else if (shot->role == ROLE_DARK)
		snprintf(what, size, "dark frame");
	else
		snprintf(what, size, "%s %s", scan_role_name(shot->role), scan_backdrop_name(shot->bd));
}

/* Switches the shot's lights, waits for them to settle, fires and downloads into cap, through
 * sink (may be NULL). Returns 0 (cap filled), 1 when the scan was stopped meanwhile, or -1
 * with q->res set (cap may be filled: the caller frees it). */
static int shoot(struct seq *q, const struct seq_shot *shot, int index, const char *what,
		 struct cam_capture *cap, struct cam_sink *sink)
{
	struct sw_err e = { 0 };
	if (lights_set(q->lights, shot->mask, &e)) {
		sw_err_prefix(&e, "%s: switching lights", what);
		return fail(q, "lights", &e);
	}
	if (settle(q, q->o.settle_ms))
		return 1;
	struct cam_shot cs = {
		.role = scan_role_name(shot->role),
		.light = shot->light,
		.backdrop = shot->bd ? scan_backdrop_name(shot->bd) : NULL,
		.index = index,
		.sink = sink,
	};
	if (camera_capture(q->camera, &cs, cap, &e)) {
		sw_err_prefix(&e, "%s (capture %d)", what, index);
		return fail(q, "camera", &e);
	}
	/* A controller that missed a heartbeat may have switched the light off mid-exposure:
	 * the frame cannot be trusted. */
	pthread_mutex_lock(&q->lock);
	int hb_failed = q->hb_failed;
	if (hb_failed)
		e = q->hb_err;
	pthread_mutex_unlock(&q->lock);
	if (hb_failed) { /* cap is the caller's to free: a frame read while downloading needs it */
		sw_err_prefix(&e, "%s (capture %d): the light controller failed during the exposure", what, index);
		return fail(q, "lights", &e);
	}
	return 0;
}

/* Hands a light or dark frame, just saved, to the solve's stream (started at the first): it
 * is decoded into the stack while the next is shot, so the solve starts from memory. The
 * image the frame check decoded is passed on, not decoded again. A stream that cannot start
 * is no error: the solve then reads the frames from disk. */
/* The solve's stream for frames of colour srgb, started at the first: NULL when the scan is
 * not solved, the stream could not start, or it holds frames of the other colour. */
static struct ps_stream *stream_for(struct seq *q, int srgb)
{
	if (q->o.kind != SEQ_SCAN || !q->o.solve || q->stream_off)
		return NULL;
	if (!q->stream) {
		struct sw_err e = { { 0 }, 0 };
		q->stream = ps_stream_new(q->nlights, q->o.dark_frame, srgb, q->o.solve_opts.saturation, &e);
		if (!q->stream) {
			LOG_W("scan %s: %s: the solve will read the frames from disk", q->res.id, e.msg);
			q->stream_off = 1;
			return NULL;
		}
		q->stream_srgb = srgb;
	}
	return q->stream_srgb == srgb ? q->stream : NULL;
}

/* The colour record_frame will give the scan for this capture, told before decoding it: what
 * the camera says, else the scene's colour, else sRGB for 8-bit files (JPEG, 8-bit PNG) and
 * linear for the rest. A wrong guess (an 8-bit TIFF) costs only the stream: record_frame
 * finds the colour changed and the solve reads the frames from disk. */
static int frame_srgb(const struct seq *q, const struct cam_capture *cap)
{
	if (cap->color[0])
		return !strcmp(cap->color, "srgb");
	if (json_object_get(q->camera->scene, "color"))
		return q->scan.srgb;
	return camfile_rank(&cap->files[camfile_primary(cap)]) == 1;
}

static void stream_frame(struct seq *q, const struct seq_shot *shot, const char *rel, struct img *im, int streamed)
{
	if (!stream_for(q, q->scan.srgb)) {
		if (q->stream) {
			/* the camera changed its mind about the colour: start over from disk */
			ps_stream_free(q->stream);
			q->stream = NULL;
			q->stream_off = 1;
		}
		return;
	}
	if (streamed) /* the check put it in */
		return;
	char path[PATH_MAX];
	if (scan_path(&q->scan, rel, path, sizeof path))
		return;
	/* the check's image is the file decoded, but for RAW the stream develops the file itself
	 * (it needs to know the samples are linear) */
	const char *dot = strrchr(rel, '.');
	int raw = dot && camfile_is_raw(dot);
	ps_stream_add(q->stream, shot->role == ROLE_DARK ? FRAMES_DARK : shot->light, path, rel,
		      im->data && !raw ? im : NULL);
}

/* The frame check's measurements taken from the bands the stream's decode gives (o NULL:
 * checks off, only the frame's size and depth are kept). */
struct measure_bands {
	const struct fc_opts *o;
	struct fc_meas m;
	int begun, u8;
	int w, h;          /* the frame's size, from its first band */
	struct sw_err err; /* when the measurement could not begin */
};

static void measure_band(void *ctx, const struct img *band, int y0, int h)
{
	struct measure_bands *mb = ctx;
	mb->u8 = band->type == IMG_U8;
	mb->w = band->w;
	mb->h = h;
	if (!mb->o)
		return;
	if (!mb->begun && !mb->err.msg[0] && fc_meas_begin(&mb->m, mb->o, band->w, h, &mb->err) == 0)
		mb->begun = 1;
	if (mb->begun)
		fc_meas_rows(&mb->m, band, y0);
}

/* check_frame for a light or dark frame the solve streams: decoded once, band by band, into
 * the stream's stack and through the check's measurements, without an image of the whole
 * frame. */
static void check_streamed(struct seq_frame *f)
{
	struct seq *q = f->q;
	const struct seq_shot *shot = f->shot;
	struct measure_bands mb;
	memset(&mb, 0, sizeof mb);
	mb.o = q->o.check ? &q->o.fc : NULL;
	int k = shot->role == ROLE_DARK ? FRAMES_DARK : shot->light;
	/* the bytes: arriving (f->cap is not filled before the download ends), or downloaded */
	struct sw_flow whole, *bytes = &f->flow;
	if (!f->early) {
		const struct cam_file *cf = &f->cap.files[camfile_primary(&f->cap)];
		sw_flow_wrap(&whole, cf->data, cf->size);
		bytes = &whole;
	}
	int rc = ps_stream_decode(f->stream, k, bytes, f->rel, measure_band, &mb, &f->err);
	if (bytes == &whole)
		sw_flow_destroy(&whole);
	if (rc == FRAMES_GONE) { /* checked from its file once written (join_check) */
		fc_meas_free(&mb.m);
		f->redo = 1;
		return;
	}
	if (rc && !q->o.check && shot->role != ROLE_DARK && f->index != 0) {
		/* decoded for the stream only (with checks off, only the first frame and the dark
		 * one are judged): the stream has failed, the solve reads the frames from disk and
		 * says what is wrong with this one */
		fc_meas_free(&mb.m);
		return;
	}
	if (rc) {
		fc_meas_free(&mb.m);
		if (q->o.check && q->fc.w && mb.w && (mb.w != q->fc.w || mb.h != q->fc.h)) {
			/* it decodes, but not to the scan's size (the stack refused it): the check's
			 * failure, as for a frame decoded whole */
			sw_err_set(&f->err, "%s: frame is %dx%d but the first frame was %dx%d", f->what, mb.w, mb.h,
				   q->fc.w, q->fc.h);
			snprintf(f->code, sizeof f->code, "check");
		} else {
			sw_err_prefix(&f->err, "%s: the downloaded file is not a usable image", f->what);
			snprintf(f->code, sizeof f->code, "frame");
		}
		f->rc = -1;
		return;
	}
	f->decoded = f->streamed = 1;
	f->u8 = mb.u8;
	if (q->o.check) {
		int rc = mb.begun ? fc_check_measured(&q->fc, &q->o.fc, &mb.m, shot->role, shot->light, shot->bd, NULL,
						      &f->err)
				  : sw_err_set(&f->err, "%s: %s", f->what, mb.err.msg);
		if (rc) {
			snprintf(f->code, sizeof f->code, "check");
			f->rc = -1;
		}
	}
	fc_meas_free(&mb.m);
}

/* Decodes and checks f (on its thread, or here when none could start). Only this, one frame
 * at a time, touches q->fc. */
static void check_frame(struct seq_frame *f)
{
	struct seq *q = f->q;
	const struct seq_shot *shot = f->shot;
	if (f->stream) {
		check_streamed(f);
		return;
	}
	struct img im = { 0 };
	if (camfile_decode(f->target->dir, f->rel, &f->cap.files[camfile_primary(&f->cap)], &im, &f->err)) {
		sw_err_prefix(&f->err, "%s: the downloaded file is not a usable image", f->what);
		snprintf(f->code, sizeof f->code, "frame");
		f->rc = -1;
		return;
	}
	f->decoded = 1;
	f->u8 = im.type == IMG_U8;
	if (q->o.check && !shot->white_card &&
	    fc_check(&q->fc, &q->o.fc, &im, shot->role, shot->light, shot->bd, NULL, &f->err)) {
		snprintf(f->code, sizeof f->code, "check");
		f->rc = -1;
	}
	if (f->rc == 0 && (shot->role == ROLE_LIGHT || shot->role == ROLE_DARK) && !shot->white_card)
		f->im = im; /* the stream takes it when the frame is recorded */
	else
		img_free(&im);
}

/* Frees the bytes of f's files, keeping their names (a buffer a flow lent goes with the flow). */
static void free_bytes(struct seq_frame *f)
{
	for (int i = 0; i < f->cap.nfiles; i++) {
		if (!f->cap.files[i].flow)
			free(f->cap.files[i].data);
		f->cap.files[i].data = NULL;
		f->cap.files[i].size = 0;
		f->cap.files[i].flow = NULL;
	}
}

/* One holder of f's downloaded bytes is done with them: the last frees them, so that a frame
 * written and decoded does not keep 100 MB or more while the next is downloaded. */
static void release_bytes(struct seq_frame *f)
{
	if (atomic_fetch_sub(&f->holders, 1) == 1)
		free_bytes(f);
}

static void *check_main(void *arg)
{
	struct seq_frame *f = arg;
	check_frame(f);
	if (!f->early)
		release_bytes(f);
	return NULL;
}

/* ---- a frame read while it downloads ------------------------------------------------- */

/* What sink_begin needs to start on a frame: the shot, and the frames before and being shot. */
struct seq_sink {
	struct cam_sink base;
	struct seq *q;
	const struct seq_shot *shot;
	int index, steps;
	const char *what;
	struct seq_frame *f, *prev;
};

static void *write_main(void *arg)
{
	struct seq_frame *f = arg;
	f->wrc = sw_write_flow_atomic_uncached(f->path, &f->flow, &f->werr);
	return NULL;
}

/* The check's thread joined and, for a frame read while downloading, its flow gone and its
 * bytes freed (its writer was joined when it was stored, or is by drop_early). */
static void join_check(struct seq_frame *f)
{
	if (f->threaded)
		pthread_join(f->th, NULL);
	f->threaded = 0;
	if (!f->early)
		return;
	free_bytes(f);
	sw_flow_destroy(&f->flow);
	f->early = 0;
}

/* f's check over, for a frame to be recorded: join_check, and a PNG the decode as it came gave
 * up on after its bytes went back checked whole from the file written (the stream has failed,
 * the solve reads from disk). */
static void finish_check(struct seq_frame *f)
{
	join_check(f);
	if (!f->redo)
		return;
	LOG_W("scan %s: %s: %s; checked from its file", f->q->res.id, f->what, f->err.msg);
	memset(&f->err, 0, sizeof f->err);
	f->redo = 0;
	f->stream = NULL;
	check_frame(f);
	img_free(&f->im);
}

/* A frame read while downloading that will not be recorded as it is (its capture failed, the
 * frame before failed the scan, or another file of the capture is the frame): both threads
 * joined, the file written removed (unless keep), the flow and its buffer freed: a cam_file
 * lent it must not be read after. Returns the writer's result (werr, may be NULL, its err). */
static int drop_early(struct seq_frame *f, int keep, struct sw_err *werr)
{
	if (!f->early)
		return 0;
	pthread_join(f->wth, NULL);
	int wrc = f->wrc;
	if (wrc && werr)
		*werr = f->werr;
	if (wrc == 0 && !keep)
		unlink(f->path);
	join_check(f);
	memset(f, 0, sizeof *f);
	return wrc;
}

/* The camera's sink. A light or dark PNG frame of the scan that the solve streams is decoded
 * into the stack and written while it downloads, so that both end soon after its last byte;
 * a RAW file is written as it downloads (LibRaw develops it from the file afterwards, as
 * before), which takes the write off the time between shots. Anything else (a JPEG, a scene
 * of unknown colour) is downloaded whole and taken from there, as before. */
static struct sw_flow *sink_begin(struct cam_sink *base, int file, const char *name, const char *mime,
				  size_t size)
{
	struct seq_sink *sk = (struct seq_sink *)base;
	struct seq *q = sk->q;
	const struct seq_shot *shot = sk->shot;
	struct seq_frame *f = sk->f;
	if (file != 0)
		return NULL;
	struct cam_capture one;
	memset(&one, 0, sizeof one);
	snprintf(one.files[0].name, sizeof one.files[0].name, "%s", name);
	snprintf(one.files[0].mime, sizeof one.files[0].mime, "%s", mime);
	one.nfiles = 1;
	char ext[8];
	camfile_ext(&one.files[0], ext, sizeof ext);
	struct ps_stream *stream = NULL;
	if (!strcmp(ext, ".png") && !shot->white_card && (shot->role == ROLE_LIGHT || shot->role == ROLE_DARK) &&
	    json_object_get(q->camera->scene, "color"))
		stream = stream_for(q, q->scan.srgb);
	struct sw_err e = { { 0 }, 0 };
	/* (a folder removed is not made again: store_frame says so) */
	if ((!stream && !camfile_is_raw(ext)) || folder_intact(q, &e))
		return NULL;
	/* Only one frame's check at a time touches q->fc: the one before is over by now (it
	 * ended with its download), and its bytes can go before these come. */
	if (stream)
		finish_check(sk->prev);
	char frames[PATH_MAX];
	memset(f, 0, sizeof *f);
	f->q = q;
	f->shot = shot;
	f->index = sk->index;
	f->steps = sk->steps;
	f->target = shot->white_card ? &q->white : &q->scan;
	f->stream = stream;
	snprintf(f->what, sizeof f->what, "%s", sk->what);
	camfile_name(shot, &one, 0, f->rel, sizeof f->rel);
	if (sw_path_join(frames, sizeof frames, f->target->dir, "frames") || sw_mkdir_p(frames, 0755, &e) ||
	    sw_path_join(f->path, sizeof f->path, f->target->dir, f->rel) || sw_flow_init(&f->flow, size, &e)) {
		LOG_W("scan %s: %s: %s; it is taken whole", q->res.id, f->what, e.msg[0] ? e.msg : "path too long");
		memset(f, 0, sizeof *f);
		return NULL;
	}
	f->early = f->arrived = 1;
	/* decoding: what both the writer and the decode are past goes back; a RAW file is
	 * developed from disk, and its bytes kept whole until then */
	if (stream)
		sw_flow_readers(&f->flow, 2);
	if (pthread_create(&f->wth, NULL, write_main, f) != 0) {
		sw_flow_destroy(&f->flow);
		memset(f, 0, sizeof *f);
		return NULL;
	}
	if (!stream)
		return &f->flow;
	if (pthread_create(&f->th, NULL, check_main, f) == 0) {
		f->threaded = 1;
	} else { /* the writer has begun: end the flow for it, and take the frame whole */
		sw_flow_end(&f->flow, 0);
		drop_early(f, 0, NULL);
		return NULL;
	}
	return &f->flow;
}

/* Writes the shot's files into its scan folder and starts their check; f takes cap. Returns
 * 0, or -1 with q->res set (cap freed). */
static int store_frame(struct seq *q, const struct seq_shot *shot, int index, int steps,
		       const char *what, struct cam_capture *cap, struct seq_frame *f)
{
	struct sw_err e = { 0 };
	int from = 0, arrived = 0; /* files already written, as they downloaded; the frame one */
	if (f->early && camfile_primary(cap) == 0 && cap->files[0].data == f->flow.data) {
		f->cap = *cap;
		pthread_join(f->wth, NULL);
		int decoding = f->stream != NULL, rc = f->wrc;
		if (rc)
			e = f->werr;
		else if (decoding)
			rc = folder_intact(q, &e) || camfile_write(f->target->dir, shot, &f->cap, 1, &f->also, &e);
		if (rc) {
			if (f->wrc == 0)
				unlink(f->path);
			join_check(f);
			json_decref(f->also);
			f->also = NULL;
			cam_capture_free(&f->cap);
			sw_err_prefix(&e, "%s", what);
			return fail(q, "io", &e);
		}
		if (decoding) {
			f->active = 1;
			return 0;
		}
		/* written: from here on it is a frame like any other, its first file on disk and
		 * its bytes the capture's */
		cap->files[0].data = sw_flow_take(&f->flow);
		cap->files[0].flow = NULL;
		sw_flow_destroy(&f->flow);
		f->early = 0;
		from = arrived = 1;
	} else if (f->early) {
		/* another file of the capture is the frame (a RAW after a PNG): the file written is
		 * one of the others, renamed to its name; its bytes are gone (given back as they
		 * were decoded), and what was decoded into the stream is not the frame, so the solve
		 * reads the frames from disk */
		int decoding = f->stream != NULL;
		char written[PATH_MAX], name[96], path[PATH_MAX];
		snprintf(written, sizeof written, "%s", f->path);
		int wrc = drop_early(f, 1, &e);
		cap->files[0].data = NULL;
		cap->files[0].size = 0;
		cap->files[0].flow = NULL;
		if (decoding) {
			ps_stream_free(q->stream);
			q->stream = NULL;
			q->stream_off = 1;
		}
		struct scan *target = shot->white_card ? &q->white : &q->scan;
		camfile_name(shot, cap, 0, name, sizeof name);
		if (!wrc && (sw_path_join(path, sizeof path, target->dir, name) || rename(written, path) < 0))
			wrc = sw_err_errno(&e, "renaming %s to %s", written, name);
		if (wrc) {
			cam_capture_free(cap);
			sw_err_prefix(&e, "%s", what);
			return fail(q, "io", &e);
		}
		from = 1;
	}
	memset(f, 0, sizeof *f);
	f->arrived = arrived;
	f->q = q;
	f->shot = shot;
	f->index = index;
	f->steps = steps;
	f->target = shot->white_card ? &q->white : &q->scan;
	f->cap = *cap;
	snprintf(f->what, sizeof f->what, "%s", what);
	camfile_name(shot, &f->cap, camfile_primary(&f->cap), f->rel, sizeof f->rel);
	/* Decoding always runs for checked frames; the first frame is decoded even without checks
	 * so that a camera delivering garbage is caught before a whole scan. A frame decoded from
	 * the downloaded bytes is decoded while its files are written (RAW is developed from the
	 * file, after). */
	char ext[8];
	camfile_ext(&f->cap.files[camfile_primary(&f->cap)], ext, sizeof ext);
	int decode = q->o.check || shot->role == ROLE_DARK || index == 0, early = decode && !camfile_is_raw(ext);
	/* a light or dark frame of the scan goes into the solve's stream as it is checked */
	if (early && f->target == &q->scan && (shot->role == ROLE_LIGHT || shot->role == ROLE_DARK))
		f->stream = stream_for(q, frame_srgb(q, &f->cap));
	if (early) {
		atomic_store(&f->holders, 2);
		if (pthread_create(&f->th, NULL, check_main, f) == 0)
			f->threaded = 1;
	}
	if (folder_intact(q, &e) || camfile_write(f->target->dir, shot, &f->cap, from, &f->also, &e)) {
		if (f->threaded)
			pthread_join(f->th, NULL);
		f->threaded = 0;
		img_free(&f->im);
		cam_capture_free(&f->cap);
		sw_err_prefix(&e, "%s", what);
		return fail(q, "io", &e);
	}
	f->active = 1;
	if (f->threaded) {
		release_bytes(f); /* written */
	} else if (decode) {
		atomic_store(&f->holders, 1);
		if (pthread_create(&f->th, NULL, check_main, f) == 0)
			f->threaded = 1;
		else
			check_main(f);
	}
	return 0;
}

/* Waits for f's check and records the frame in scan.json, or fails the scan with what the
 * check found. Returns 0 (also when f holds no frame), or -1 with q->res set. */
static int record_frame(struct seq_frame *f)
{
	if (!f->active)
		return 0;
	finish_check(f);
	f->active = 0;
	struct seq *q = f->q;
	const struct seq_shot *shot = f->shot;
	struct scan *target = f->target;
	struct sw_err e = { 0 };
	int rc = 0;
	/* A folder removed meanwhile is the cause, whatever the check made of the frame. */
	if (folder_intact(q, &e)) {
		sw_err_prefix(&e, "%s", f->what);
		rc = fail(q, "io", &e);
		goto out;
	}
	if (f->rc) {
		rc = fail(q, f->code, &f->err);
		goto out;
	}
	/* 8-bit frames are camera JPEGs or PNGs: sRGB, unless the camera says otherwise; what the
	 * camera tells about the files wins over guesses; camera.focal_px over EXIF. */
	if (f->decoded && !f->cap.color[0] && !json_object_get(q->camera->scene, "color"))
		target->srgb = f->u8;
	if (f->cap.color[0])
		target->srgb = !strcmp(f->cap.color, "srgb");
	if (f->cap.focal_px > 0 && !(q->o.focal_px > 0))
		target->focal_px = f->cap.focal_px;
	if (scan_add_frame(target, shot->role, shot->light, shot->bd, f->rel, &e)) {
		rc = fail(q, "io", &e);
		goto out;
	}
	if (f->also) {
		scan_frame_set(target, target->nframes - 1, "also", f->also);
		f->also = NULL;
	}
	if (scan_save(target, &e)) {
		rc = fail(q, "io", &e);
		goto out;
	}
	if (target == &q->scan) {
		q->res.frames = q->scan.nframes;
		q->res.arriving += f->arrived;
	}
	if (target == &q->scan && (shot->role == ROLE_LIGHT || shot->role == ROLE_DARK))
		stream_frame(q, shot, f->rel, &f->im, f->streamed);
	progress(q, "capture", f->index + 1, f->steps);
out:
	img_free(&f->im);
	json_decref(f->also);
	f->also = NULL;
	cam_capture_free(&f->cap);
	return rc;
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
		fail(q, "interrupted", &e);
		return 1;
	}
	pthread_mutex_lock(&q->lock);
	if (q->stop_by[0])
		sw_err_set(&e, "cancel requested by %s", q->stop_by);
	else
		sw_err_set(&e, "cancelled");
	pthread_mutex_unlock(&q->lock);
	fail(q, "cancelled", &e);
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
		return fail(q, "io", &e);
	set_state(q, SEQ_SOLVING, NULL);
	if (q->o.kind == SEQ_CALIBRATE) {
		char out[PATH_MAX];
		json_t *doc = NULL;
		progress(q, "calibrate", 0, 1);
		if (sw_path_join(out, sizeof out, q->res.dir, "calib.json"))
			return sw_err_set(&e, "path too long"), fail(q, "io", &e);
		if (calibrate_scan(q->res.dir, out, &doc, &e))
			return fail(q, "solve", &e);
		if (!doc && sw_json_load(out, &doc, &e))
			return fail(q, "solve", &e);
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
				return fail(q, "io", &e);
			}
		}
		int rc = sw_json_write_atomic(q->o.calibration, doc, &e);
		json_decref(doc);
		if (rc)
			return fail(q, "io", &e);
		snprintf(q->res.material, sizeof q->res.material, "%s", q->o.calibration);
		progress(q, "calibrate", 1, 1);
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
		int why = stopped(q);
		if (why)
			return stop_code(q, why), -1;
		return fail(q, "solve", &e);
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
		fail(q, "lights", &e);
		goto end;
	}
	apply_scene(q);
	if (apply_calibration(q, &e)) {
		fail(q, "io", &e);
		goto end;
	}
	if (scan_save(&q->scan, &e)) {
		fail(q, "io", &e);
		goto end;
	}
	heartbeat_start(q);
	/* From lights off: a controller that went away is reconnected here, not mid-scan. */
	if (lights_all_off(q->lights, &e)) {
		sw_err_prefix(&e, "switching the lights off before the first frame");
		fail(q, "lights", &e);
		goto end;
	}
	progress(q, "capture", 0, n);
	for (int i = 0; i < n; i++) {
		if ((why = stopped(q)))
			break;
		if (shots[i].white_card && !q->white.root) {
			char dir[PATH_MAX], id[160];
			snprintf(id, sizeof id, "%s-white-card", q->res.id);
			if (sw_path_join(dir, sizeof dir, q->res.dir, "white-card") || sw_mkdir_p(dir, 0755, &e)) {
				fail(q, "io", &e);
				break;
			}
			scan_init(&q->white, dir, id);
			scan_set(&q->white, "kind", json_string("flatfield"));
		}
		if (shots[i].prompt) {
			if (record_frame(frame))
				break;
			if (lights_all_off(q->lights, &e)) {
				fail(q, "lights", &e);
				break;
			}
			if ((why = wait_operator(q, shots[i].prompt)))
				break;
		}
		char what[64];
		shot_what(&shots[i], what, sizeof what);
		struct cam_capture cap;
		memset(&cap, 0, sizeof cap);
		struct seq_sink sk = { { sink_begin }, q, &shots[i], i, n, what, next, frame };
		int rc = shoot(q, &shots[i], i, what, &cap, &sk.base);
		/* The frame before was taken first: what its check found comes first. */
		if (record_frame(frame) || rc != 0) {
			drop_early(next, 0, NULL);
			cam_capture_free(&cap);
			if (rc > 0 && !q->res.code[0])
				why = stopped(q);
			break;
		}
		if (store_frame(q, &shots[i], i, n, what, &cap, next))
			break;
		struct seq_frame *t = frame;
		frame = next;
		next = t;
		if ((why = stopped(q)))
			break;
	}
	record_frame(frame);
end:;
	/* Every end switches every light off. */
	struct sw_err off;
	if (lights_all_off(q->lights, &off)) {
		LOG_E("scan %s: switching the lights off: %s", q->res.id, off.msg);
		if (!q->res.code[0])
			fail(q, "lights", &off);
	}
	heartbeat_stop(q);
	/* What is kept is what is on disk: a folder or frames removed under the scan. */
	if (folder_intact(q, &e)) {
		q->res.frames = 0;
		if (!q->res.code[0])
			fail(q, "io", &e);
	} else if ((q->res.frames = frames_present(&q->scan, &e)) < q->scan.nframes && !q->res.code[0]) {
		fail(q, "io", &e);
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
