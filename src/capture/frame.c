/* frame.c: one frame from the shutter to scan.json (frame.h): shot, read while it downloads
 * (a PNG the solve streams), stored, decoded and checked on a thread of its own while the
 * next frame is shot, recorded. */
#include "capture/frame.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/flow.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"
#include "capture/camfile.h"

void seq_shot_what(const struct seq_shot *shot, char *what, size_t size)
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
int seq_shoot(struct seq *q, const struct seq_shot *shot, int index, const char *what,
	      struct cam_capture *cap, struct cam_sink *sink)
{
	struct sw_err e = { 0 };
	if (lights_set(q->lights, shot->mask, &e)) {
		sw_err_prefix(&e, "%s: switching lights", what);
		return seq_fail(q, "lights", &e);
	}
	if (seq_settle(q, q->o.settle_ms))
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
		return seq_fail(q, "camera", &e);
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
		return seq_fail(q, "lights", &e);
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
		q->stream = ps_stream_new(q->nlights, q->o.dark_frame, srgb, q->o.solve_opts.saturation,
					  q->o.solve_opts.raw_half, &e);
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

static void stream_frame(struct seq *q, const struct seq_shot *shot, const char *rel, struct img *im,
			 const struct img_meta *meta, int streamed)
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
	/* the check's image is the file decoded (a RAW developed once, for both: meta says it is
	 * linear) */
	ps_stream_add_image(q->stream, shot->role == ROLE_DARK ? FRAMES_DARK : shot->light, path, rel,
			    im->data ? im : NULL, meta);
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
	/* a RAW is developed here once, for the check and the solve: at half size when the solve
	 * wants it so (solve.raw_half), the white card's too (its frames must match the scan's) */
	if (camfile_decode(f->target->dir, f->rel, &f->cap.files[camfile_primary(&f->cap)], q->o.solve_opts.raw_half,
			   &im, &f->meta, &f->err)) {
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
int seq_drop_early(struct seq_frame *f, int keep, struct sw_err *werr)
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

/* The camera's sink. A light or dark PNG or JPEG frame of the scan that the solve streams is
 * decoded into the stack and written while it downloads, so that both end soon after its last
 * byte; a RAW file is written as it downloads (LibRaw develops it from the file afterwards,
 * once, for the check and the stream), which takes the write off the time between shots.
 * Anything else (a PNG of a scene of unknown colour, TIFF, EXR) is downloaded whole and taken
 * from there. */
struct sw_flow *seq_sink_begin(struct cam_sink *base, int file, const char *name, const char *mime,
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
	/* a PNG's colour is the scene's (its depth is not known yet); a JPEG is sRGB unless the
	 * scene says otherwise (frame_srgb's guess) */
	int scene_color = json_object_get(q->camera->scene, "color") != NULL, jpeg = !strcmp(ext, ".jpg");
	if ((!strcmp(ext, ".png") || jpeg) && !shot->white_card && (shot->role == ROLE_LIGHT || shot->role == ROLE_DARK) &&
	    (scene_color || jpeg))
		stream = stream_for(q, scene_color ? q->scan.srgb : 1);
	struct sw_err e = { { 0 }, 0 };
	/* (a folder removed is not made again: store_frame says so) */
	if ((!stream && !camfile_is_raw(ext)) || seq_folder_intact(q, &e))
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
		seq_drop_early(f, 0, NULL);
		return NULL;
	}
	return &f->flow;
}

/* Writes the shot's files into its scan folder and starts their check; f takes cap. Returns
 * 0, or -1 with q->res set (cap freed). */
int seq_store_frame(struct seq *q, const struct seq_shot *shot, int index, int steps,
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
			rc = seq_folder_intact(q, &e) || camfile_write(f->target->dir, shot, &f->cap, 1, &f->also, &e);
		if (rc) {
			if (f->wrc == 0)
				unlink(f->path);
			join_check(f);
			json_decref(f->also);
			f->also = NULL;
			cam_capture_free(&f->cap);
			sw_err_prefix(&e, "%s", what);
			return seq_fail(q, "io", &e);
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
		int wrc = seq_drop_early(f, 1, &e);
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
			return seq_fail(q, "io", &e);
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
	if (seq_folder_intact(q, &e) || camfile_write(f->target->dir, shot, &f->cap, from, &f->also, &e)) {
		if (f->threaded)
			pthread_join(f->th, NULL);
		f->threaded = 0;
		img_free(&f->im);
		cam_capture_free(&f->cap);
		sw_err_prefix(&e, "%s", what);
		return seq_fail(q, "io", &e);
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
int seq_record_frame(struct seq_frame *f)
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
	if (seq_folder_intact(q, &e)) {
		sw_err_prefix(&e, "%s", f->what);
		rc = seq_fail(q, "io", &e);
		goto out;
	}
	if (f->rc) {
		rc = seq_fail(q, f->code, &f->err);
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
		rc = seq_fail(q, "io", &e);
		goto out;
	}
	if (f->also) {
		scan_frame_set(target, target->nframes - 1, "also", f->also);
		f->also = NULL;
	}
	if (scan_save(target, &e)) {
		rc = seq_fail(q, "io", &e);
		goto out;
	}
	if (target == &q->scan) {
		q->res.frames = q->scan.nframes;
		q->res.arriving += f->arrived;
	}
	if (target == &q->scan && (shot->role == ROLE_LIGHT || shot->role == ROLE_DARK))
		stream_frame(q, shot, f->rel, &f->im, &f->meta, f->streamed);
	seq_progress(q, "capture", f->index + 1, f->steps);
out:
	img_free(&f->im);
	json_decref(f->also);
	f->also = NULL;
	cam_capture_free(&f->cap);
	return rc;
}
