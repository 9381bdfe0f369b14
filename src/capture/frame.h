/* frame.h: the sequencer's two halves and what they share (internal to src/capture/): one
 * frame's way from the shutter to scan.json (frame.c: shot, read while it downloads, stored,
 * decoded and checked on a thread of its own, recorded) and the scan around it
 * (sequencer.c: the state machine, whose helpers the frame path calls). */
#ifndef SW_SEQ_FRAME_H
#define SW_SEQ_FRAME_H

#include <jansson.h>
#include <limits.h>
#include <pthread.h>
#include <stdatomic.h>

#include "base/err.h"
#include "base/flow.h"
#include "capture/sequencer.h"
#include "img/img.h"
#include "pipeline/stream.h"
#include "rig/rig.h"

/* A frame between its download and its entry in scan.json. Decoding and checking it (tens of
 * ms for a PNG, up to seconds for a large RAW) runs on a thread of its own while the next
 * frame is shot; the frame is recorded, or fails the scan, before the next one is stored, the
 * scan waits for the operator, or it ends. So a frame that fails its check is found one shot
 * later than it was taken, and nothing after it is kept. A PNG light or dark frame the solve
 * streams starts earlier, with its download (seq_sink_begin): decoded and written as its bytes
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
	struct img_meta meta;         /* what decoding it told (RAW: developed, linear) */
	struct ps_stream *stream;     /* the check decodes the frame into it (NULL: whole) */
	int streamed;                 /* ... and did: the stream has it */
	atomic_int holders;           /* of the downloaded bytes: the writer and the check; the
	                               * last to finish frees them (0: record_frame does) */
	/* a frame read while it downloads (seq_sink_begin): its primary file arrives in flow, a
	 * thread writes it (wth) and the check decodes it into the stream as it comes */
	int early, arrived;           /* early: flow and wth live; arrived: it was read so */
	int redo;                     /* the check needs the file from disk (FRAMES_GONE) */
	struct sw_flow flow;
	pthread_t wth;
	int wrc;                      /* the writer's result, err in werr */
	struct sw_err werr;
	char path[PATH_MAX];          /* where the writer puts it */
};

/* What seq_sink_begin needs to start on a frame: the shot, and the frames before and being shot. */
struct seq_sink {
	struct cam_sink base;
	struct seq *q;
	const struct seq_shot *shot;
	int index, steps;
	const char *what;
	struct seq_frame *f, *prev;
};

/* ---- frame.c ---- */

/* "light 3", "dark frame", "backdrop white": the shot in messages. */
void seq_shot_what(const struct seq_shot *shot, char *what, size_t size);

/* Switches the shot's lights, waits for them to settle, fires and downloads into cap, through
 * sink (may be NULL). Returns 0 (cap filled), 1 when the scan was stopped meanwhile, or -1
 * with q->res set (cap may be filled: the caller frees it). */
int seq_shoot(struct seq *q, const struct seq_shot *shot, int index, const char *what,
	      struct cam_capture *cap, struct cam_sink *sink);

/* The camera's sink. A light or dark PNG frame of the scan that the solve streams is decoded
 * into the stack and written while it downloads, so that both end soon after its last byte;
 * a RAW file is written as it downloads (LibRaw develops it from the file afterwards, as
 * before), which takes the write off the time between shots. Anything else (a JPEG, a scene
 * of unknown colour) is downloaded whole and taken from there, as before. */
struct sw_flow *seq_sink_begin(struct cam_sink *base, int file, const char *name, const char *mime,
			       size_t size);

/* Writes the shot's files into its scan folder and starts their check; f takes cap. Returns
 * 0, or -1 with q->res set (cap freed). */
int seq_store_frame(struct seq *q, const struct seq_shot *shot, int index, int steps,
		    const char *what, struct cam_capture *cap, struct seq_frame *f);

/* Waits for f's check and records the frame in scan.json, or fails the scan with what the
 * check found. Returns 0 (also when f holds no frame), or -1 with q->res set. */
int seq_record_frame(struct seq_frame *f);

/* A frame read while downloading that will not be recorded as it is (its capture failed, the
 * frame before failed the scan, or another file of the capture is the frame): both threads
 * joined, the file written removed (unless keep), the flow and its buffer freed: a cam_file
 * lent it must not be read after. Returns the writer's result (werr, may be NULL, its err). */
int seq_drop_early(struct seq_frame *f, int keep, struct sw_err *werr);

/* ---- sequencer.c ---- */

/* Records how the scan failed (code, message) in q->res. Returns -1. */
int seq_fail(struct seq *q, const char *code, const struct sw_err *e);

/* A progress event: stage, step of steps. */
void seq_progress(struct seq *q, const char *stage, int step, int steps);

/* Sleeps ms unless stopped. Returns the stop reason (0 when the time passed). */
int seq_settle(struct seq *q, long ms);

/* Why the scan must stop (a seq_stop reason), 0 when it goes on. */
int seq_stopped(struct seq *q);

/* 0 while the scan folder seq_begin made is still in place; -1 with err when it was removed
 * or replaced (writing on would re-create it with frames missing). */
int seq_folder_intact(const struct seq *q, struct sw_err *err);

#endif
