/* frames.h: the light frames of a scan as the solver wants them: linear, planar 16-bit codes
 * (one plane per light and channel: the decoded input, no bigger), saturated samples marked,
 * the dark frame kept beside them and subtracted where a sample is read, flat field applied
 * in place. Also the solve mask. Owned by the solver (photometric, calib).
 *
 * Frames can be added one at a time as they arrive (frames_begin, frames_add from any thread,
 * frames_end): swatchd decodes each frame of a scan while the next is being shot. */
#ifndef SW_FRAMES_H
#define SW_FRAMES_H

#include <pthread.h>
#include <stdint.h>

#include "base/err.h"
#include "scan/scan.h"

/* A saturated sample holds this code in all three channels; other samples are below it. */
#define PS_SAT16 65535u

/* The stack is blocked: PS_LANES pixels at a time, every frame's R, G, B planes of those
 * pixels side by side (planar within the block, 48 bytes a frame), so the solve reads one
 * sequential stream while its loops stay planar (vector loads of 8 samples). */
#define PS_LANES 8

struct ps_frames {
	int n, w, h;              /* lights, frame size (0 until the first frame is added) */
	uint16_t *q;              /* the blocks: see ps_at (NULL until the first frame) */
	size_t nblocks;           /* ceil(w * h / PS_LANES); the last block's extra lanes are 0 */
	int slots;                /* frames a block holds: n, plus one for the dark frame */
	int slot[SCAN_MAX_LIGHTS];/* light k's frame within a block (a view of a subset maps) */
	int dark_slot;            /* the dark frame's, or -1 */
	int dark;                 /* 1: the dark frame is in dark_slot, subtracted on reading */
	int dark_present;         /* 1 when a dark frame was given (in dark_slot or folded in) */
	float unit;               /* the linear value of one code */
	int flatfield;            /* 1 when per-light gain maps were applied */
	double focal_mm;          /* EXIF of light 0, 0 unknown */
	int half;                 /* 1: RAW frames developed at half size (img_meta.half): one pixel
	                           * a 2x2 Bayer quad (solve.raw_half) */
	double saturation;        /* the threshold used (fraction of full scale) */
	int saturation_checked;   /* 0 for float frames, which have no full scale */
	/* frames_begin .. frames_end */
	int srgb;                 /* the scan's frames are sRGB encoded (RAW is linear whatever) */
	int unit_exp;             /* float sources: unit = 2^unit_exp / 65535 */
	int kind;                 /* integer or float samples, from the first frame */
	uint64_t added;           /* bit k: light k is in; bit 63: the dark frame */
	float lum_max[SCAN_MAX_LIGHTS]; /* brightest luminance of each light as added */
	uint16_t *lut8, *lut16;   /* source code -> linear code, until frames_end */
	char first[64];           /* the file that fixed w x h, for errors */
	pthread_mutex_t lock;
	int locked_init;
};

/* The block of pixel i: frame `slot`'s 3 x PS_LANES codes. */
static inline uint16_t *ps_block(const struct ps_frames *f, size_t blk, int slot)
{
	return f->q + (blk * (size_t)f->slots + (size_t)slot) * 3 * PS_LANES;
}

/* Channel ch of frame `slot` at pixel i. */
static inline uint16_t *ps_at(const struct ps_frames *f, int slot, int ch, size_t i)
{
	return ps_block(f, i / PS_LANES, slot) + ch * PS_LANES + i % PS_LANES;
}

/* 1 when light k is saturated at pixel i (all three channels hold PS_SAT16). */
static inline int ps_sample_sat(const struct ps_frames *f, int k, size_t i)
{
	return *ps_at(f, f->slot[k], 0, i) == PS_SAT16;
}

/* The linear value of channel ch of light k at pixel i, dark subtracted (meaningless where
 * ps_sample_sat). */
static inline float ps_sample(const struct ps_frames *f, int k, int ch, size_t i)
{
	int v = *ps_at(f, f->slot[k], ch, i);
	if (f->dark) {
		int d = *ps_at(f, f->dark_slot, ch, i);
		v = v > d ? v - d : 0;
	}
	return (float)v * f->unit;
}

/* Rec. 709 luminance of light k at pixel i, saturated samples read as 1 (full scale). */
static inline float ps_lum(const struct ps_frames *f, int k, size_t i)
{
	if (ps_sample_sat(f, k, i))
		return 1.0f;
	return 0.2126f * ps_sample(f, k, 0, i) + 0.7152f * ps_sample(f, k, 1, i) +
	       0.0722f * ps_sample(f, k, 2, i);
}

/* Allocates the blocks for w x h (not zeroed but for the last block's extra lanes), with
 * room for a dark frame when f->dark_slot >= 0. For frames_add, and for tests and benchmarks
 * that fill a stack by hand. */
int frames_alloc(struct ps_frames *f, int w, int h, struct sw_err *err);

/* Starts an empty stack of n lights, with room for a dark frame when with_dark (frames come
 * with frames_add). srgb: the manifest's colour (RAW frames are linear whatever it says).
 * Samples at or above `saturation` of full scale are marked saturated. */
int frames_begin(struct ps_frames *f, int n, int with_dark, int srgb, double saturation,
		 struct sw_err *err);
/* Decodes the file at path as light k (0 <= k < n) or, for k = FRAMES_DARK, the dark frame,
 * into the stack, through reader's buffers (NULL: fresh ones). Safe to call from several
 * threads at once for different k, each with its own reader. A frame of another size or
 * kind, or an unreadable one, is an error naming `name`. */
#define FRAMES_DARK (-1)
struct img_reader;
int frames_add(struct ps_frames *f, struct img_reader *reader, int k, const char *path,
	       const char *name, struct sw_err *err);
/* Sees a frame's decoded samples (RGB order, as img_decode gives them) as frames_add_bytes
 * puts them into the stack: bands of rows from y0 down of a frame h rows high, top to
 * bottom, from one thread, valid during the call, each before the stack takes it (a frame
 * the stack refuses, of another size, is still seen: its size tells why). A band at y0 = 0
 * starts the frame over (a PNG that pngdec gives up on after its bands is decoded again
 * whole). */
typedef void (*frames_observer)(void *ctx, const struct img *band, int y0, int h);
/* frames_add from the bytes of a file in memory (not RAW, which is developed from its file),
 * named `name`; obs (may be NULL) with ctx sees the samples. */
int frames_add_bytes(struct ps_frames *f, int k, const void *buf, size_t len, const char *name,
		     frames_observer obs, void *ctx, struct sw_err *err);
/* The same for a file still arriving (flow.h, a camera's download): a PNG or a JPEG
 * (pngdec.h, jpegdec.h) is decoded as its bytes come, anything else once they are all there. Returns 0, -1 with err, or FRAMES_GONE
 * (err says why) for a PNG pngdec leaves to OpenCV after the flow gave its bytes back
 * (sw_flow_readers): the caller decodes the file from elsewhere (its copy on disk). */
#define FRAMES_GONE 1
struct sw_flow;
int frames_add_arriving(struct ps_frames *f, int k, struct sw_flow *flow, const char *name, frames_observer obs,
			void *ctx, struct sw_err *err);
/* The same from an image already decoded (bgr: its first three channels are B, G, R); meta
 * tells RAW (linear) and the focal length. */
struct img_meta;
int frames_add_image(struct ps_frames *f, int k, const struct img *im, int bgr,
		     const struct img_meta *meta, const char *name, struct sw_err *err);
/* Checks that every light is in and that none is black (after the dark frame). s names the
 * files in errors (may be NULL). */
int frames_end(struct ps_frames *f, const struct scan *s, struct sw_err *err);
/* 1 when every light of f (and the dark frame when want_dark) has been added. */
int frames_complete(const struct ps_frames *f, int want_dark);

/* Loads the light frames of s (and its dark frame), decoding two or more at a time: begin,
 * add (on `threads` threads, 0: every core), end. */
int frames_load(const struct scan *s, double saturation, struct ps_frames *f, struct sw_err *err);
int frames_load_threads(const struct scan *s, double saturation, int threads, struct ps_frames *f,
			struct sw_err *err);
/* The same with RAW frames developed at half size when raw_half is 1 (f->half then says so;
 * frames that are not RAW are decoded as they are, and one of another size is an error). */
int frames_load_opts(const struct scan *s, double saturation, int threads, int raw_half, struct ps_frames *f,
		     struct sw_err *err);
/* 1 when every light frame and the dark frame of s is a RAW file (by extension, as img_load
 * tells them): what solve.raw_half applies to. */
int frames_all_raw(const struct scan *s);
/* Multiplies light k by gain[k] (one plane each, w*h), after folding the dark frame into the
 * codes; a sample the gain lifts past full scale reads as saturated. */
void frames_apply_gain(struct ps_frames *f, float *const *gain);
void frames_free(struct ps_frames *f);

/* Loads one image file of s as a 1-channel float map of w x h (a mask: > 0.5 inside),
 * or -1 with err when it is missing or of another size. A file of twice the size (2w x 2h,
 * or one more: the frames were RAW developed at half size) is binned 2x2 first, a pixel
 * inside when most of its quad is. */
int frames_load_mask(const struct scan *s, const char *file, int w, int h, float **out,
		     struct sw_err *err);

#endif
