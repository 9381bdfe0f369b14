/* synthscan.h: small synthetic scan folders for tests: a woven, textured swatch lit by n
 * lights from known directions, a chrome sphere, optional dark, backdrop and clean frames,
 * and faults (a light that does not fire, a saturated frame, a camera that moved). */
#ifndef SW_TEST_SYNTHSCAN_H
#define SW_TEST_SYNTHSCAN_H

#include "base/err.h"

struct tscan_opts {
	int w, h;               /* frame size (default 96 x 80) */
	int nlights;            /* default 6 */
	int dark;               /* write a dark frame */
	int perforated;         /* backdrop black and white frames, holes in the swatch */
	int clean;              /* clean black and white frames */
	int bits;               /* 16 (linear, default) or 8 (sRGB) */
	int jpeg;               /* 8-bit sRGB frames as JPEG files (bits is then 8) */
	int dead_light;         /* this light's frame is as dark as the dark frame; -1 none */
	int saturate_light;     /* this light's frame is mostly saturated; -1 none */
	int shift_light;        /* this light's frame (and later ones) moved by shift_px; -1 none */
	int shift_px;
	int no_lights;           /* leave the light directions out of scan.json */
};

void tscan_opts_default(struct tscan_opts *o);
/* Writes DIR/scan.json and DIR/frames/... Returns 0, or -1 with err. */
int tscan_write(const char *dir, const struct tscan_opts *o, struct sw_err *err);

#endif
