/* testshot.h: one full frame shot under one light and measured for the operator before a
 * scan (`swatchctl test-shot`, and swatchd's pre-flight when scan.preflight is on): per
 * channel the clipped fraction, the headroom to saturation and the black level, a focus
 * measure on the weave, and whether the chrome bead is found. The swatch is the frame but
 * the bead's disc (when found). */
#ifndef SW_TESTSHOT_H
#define SW_TESTSHOT_H

#include <jansson.h>

#include "base/err.h"
#include "img/img.h"
#include "rig/rig.h"

struct testshot {
	int w, h, channels;
	double clipped[3];      /* fraction of the swatch's pixels at or above saturation, per channel */
	double headroom[3];     /* stops from the 99.9th percentile of the swatch to full scale */
	double black[3];        /* the 0.1st percentile of the frame, fraction of full scale */
	double focus;           /* variance of the Laplacian of the luminance over its mean squared
	                         * (the swatch, 2x reduced): higher is sharper; blur lowers it */
	int bead;               /* 1 when the chrome bead was found */
	double bead_center[2], bead_radius;
	char bead_error[256];   /* why not, when !bead */
};

/* Measures a decoded frame (U8, U16 or F32 with 1..4 channels; F32 full scale 1).
 * saturation: the level counted as clipped, fraction of full scale (solve.saturation).
 * Returns 0, or -1 with err. */
int testshot_measure(const struct img *frame, double saturation, double focal_px, struct testshot *t,
		     struct sw_err *err);
/* The chrome bead in one frame (beadfind.h: the lit lamp's highlight in the bead's dark disc;
 * focal_px 0: orthographic): sets t->bead and its circle, or t->bead_error. */
void testshot_find_bead(const struct img *frame, double focal_px, struct testshot *t);
/* Light k alone on, one capture, every light off, the capture's first file decoded and
 * measured. Returns 0, or -1 with err (lights, camera, a file that does not decode). */
int testshot_take(struct lights *l, struct camera *c, int k, double saturation, double focal_px,
		  struct testshot *t, struct sw_err *err);
/* {"light", "size", "channels": {"R": {"clipped", "headroom_stops", "black"}, ...}, "focus",
 * "bead": {"found", "center", "radius" | "error"}}. */
json_t *testshot_json(const struct testshot *t, int light);
/* 1 when the exposure would clip the swatch: a channel's clipped fraction over max_clipped;
 * msg then names the light, the channels and their fractions. */
int testshot_clips(const struct testshot *t, int light, double max_clipped, char *msg, size_t n);

#endif
