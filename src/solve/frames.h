/* frames.h: the light frames of a scan as the solver wants them: linear, planar float (one
 * plane per light and channel), dark frame subtracted, flat field applied, saturated samples
 * marked. Also the solve mask. Owned by the solver (photometric, calib). */
#ifndef SW_FRAMES_H
#define SW_FRAMES_H

#include "scan/scan.h"
#include "util/err.h"

/* A saturated sample holds this value in all three channels (tests use ps_is_sat). */
#define PS_SAT 1e30f
#define PS_SAT_TEST 1e29f

struct ps_frames {
	int n, w, h;              /* lights, frame size */
	float *rgb[SCAN_MAX_LIGHTS][3]; /* planar R, G, B of light k (one allocation per light) */
	int dark;                 /* 1 when a dark frame was subtracted */
	int flatfield;            /* 1 when per-light gain maps were applied */
	double focal_mm;          /* EXIF of the first light frame, 0 unknown */
	double saturation;        /* the threshold used (fraction of full scale) */
	int saturation_checked;   /* 0 for float frames, which have no full scale */
};

static inline int ps_is_sat(float v)
{
	return v >= PS_SAT_TEST;
}

/* Rec. 709 luminance of light k at pixel i, saturated samples read as 1 (full scale). */
static inline float ps_lum(const struct ps_frames *f, int k, size_t i)
{
	float r = f->rgb[k][0][i];
	if (ps_is_sat(r))
		return 1.0f;
	return 0.2126f * r + 0.7152f * f->rgb[k][1][i] + 0.0722f * f->rgb[k][2][i];
}

/* Loads the light frames of s (srgb decoded, linear as they are), subtracts the dark frame
 * when there is one and marks samples at or above `saturation` of full scale. A frame of
 * another size, an unreadable frame or a black light frame is an error naming it. */
int frames_load(const struct scan *s, double saturation, struct ps_frames *f, struct sw_err *err);
/* Multiplies light k by gain[k] (one plane each, w*h); saturated samples stay marked. */
void frames_apply_gain(struct ps_frames *f, float *const *gain);
void frames_free(struct ps_frames *f);

/* n bytes for a big plane (frames, maps), 2 MiB aligned and advised for transparent huge
 * pages: first-touch page faults are a large share of a solve at 24 MP, worst in a VM.
 * Not zeroed. Release with free(). NULL when memory is short. */
void *frames_big_alloc(size_t n);
/* An F32 image whose data comes from frames_big_alloc (img_free releases it). */
int frames_img_alloc(struct img *im, int w, int h, int c, struct sw_err *err);

/* Loads one image file of s as a 1-channel float map of w x h (a mask: > 0.5 inside),
 * or -1 with err when it is missing or of another size. */
int frames_load_mask(const struct scan *s, const char *file, int w, int h, float **out,
		     struct sw_err *err);

#endif
