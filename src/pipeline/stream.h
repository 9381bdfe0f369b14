/* stream.h: a solve fed frame by frame. swatchd's frame check decodes each light (and the
 * dark frame) from its bytes straight into the frame stack as it measures it
 * (ps_stream_decode), while the camera is still sending it when it can; a frame the check
 * decoded whole (a RAW it developed) is handed over as that image, and one it did not decode
 * (with checks off, one not read as it downloaded) once on disk, and a thread of the stream's
 * decodes it. That
 * thread also faults in the solve's outputs once the first frame gives their size. When the
 * last frame is in, the solve starts from memory: solve_scan takes the prepared stack through
 * solve_opts.prepared. */
#ifndef SW_STREAM_H
#define SW_STREAM_H

#include "base/err.h"
#include "img/img.h"
#include "solve/frames.h"

/* What a solve can start from: the frames decoded, the outputs allocated and faulted in. */
struct solve_prepared {
	struct ps_frames f;
	struct img normal, albedo, conf;  /* ps_outputs_alloc'd (empty when not) */
};
void solve_prepared_free(struct solve_prepared *p);

struct ps_stream;

/* Starts a stream for n lights (with a dark frame when with_dark); srgb and saturation as
 * for frames_begin; raw_half: a RAW file handed over undecoded is developed at half size
 * (solve.raw_half, as the frame check develops it). Returns NULL with err when it cannot (n out of range, no thread). */
struct ps_stream *ps_stream_new(int n, int with_dark, int srgb, double saturation, int raw_half, struct sw_err *err);
/* Hands over light k (FRAMES_DARK: the dark frame) in the file at path (name: for errors).
 * decoded, when not NULL, is the file already decoded (RGB order): the stream takes it over
 * (it is left empty). Never waits for decoding. */
void ps_stream_add(struct ps_stream *s, int k, const char *path, const char *name, struct img *decoded);
/* The same with what decoding told (meta may be NULL): a RAW file the caller developed goes in
 * as linear whatever the stream's colour, not developed again. */
struct img_meta;
void ps_stream_add_image(struct ps_stream *s, int k, const char *path, const char *name, struct img *decoded,
			 const struct img_meta *meta);
/* Decodes light k (FRAMES_DARK: the dark frame) from a file's bytes (not RAW), in memory or
 * still arriving (flow.h: a download, decoded as it comes), into the stack on the calling
 * thread, now, while the stream's thread may decode others; obs (may be NULL) sees the samples
 * band by band (frames_add_arriving). Returns 0, or -1 or FRAMES_GONE with err (the stream has
 * then failed). */
int ps_stream_decode(struct ps_stream *s, int k, struct sw_flow *bytes, const char *name, frames_observer obs,
		     void *ctx, struct sw_err *err);
/* Waits until every frame handed over so far is in the stack (or one failed). */
void ps_stream_wait(struct ps_stream *s);
/* Waits for every frame handed over. Returns 0 with the stack complete and its outputs moved
 * into *out, or -1 with err (a frame that failed to decode, one never handed over). */
int ps_stream_finish(struct ps_stream *s, struct solve_prepared *out, struct sw_err *err);
/* Stops the thread (dropping what is queued) and frees everything. NULL is fine. */
void ps_stream_free(struct ps_stream *s);

#endif
