/* synth.h: a synthetic rig for tests and the demo: a procedural woven (or knitted) fabric with
 * an exactly periodic repeat, lit by point lights at finite distance (with falloff), a chrome
 * sphere beside it, a perspective camera looking straight down, sensor noise, optional 8-bit
 * sRGB JPEG frames, optional holes with backdrop frames. Writes a scan folder and its truth
 * (truth/: normal, albedo, height, alpha maps; lights.json; truth.json). */
#ifndef SW_SYNTH_H
#define SW_SYNTH_H

#include "base/err.h"

enum synth_weave { WEAVE_PLAIN, WEAVE_TWILL, WEAVE_KNIT, WEAVE_BURLAP };

struct synth_opts {
	enum synth_weave weave;
	int w, h;              /* frame size (default 768 x 512) */
	int lights;            /* number of lights (default 6) */
	unsigned seed;         /* light layout jitter and noise */
	int jpeg;              /* 1: 8-bit sRGB JPEG frames (color srgb); 0: 16-bit linear PNG */
	int holes;             /* perforated: gaps between threads, backdrop and clean frames
	                        * (burlap always) */
	int sphere_corner;     /* 1: the sphere in the top-right corner; 0: beside the swatch */
	int sphere_hint;       /* 1: write the sphere's image circle into scan.json */
	int no_sphere;         /* 1: leave the sphere out (tests of "no sphere found") */
	int white_card;        /* 1: the same rig and lights over a flat white card instead of the
	                        * swatch and sphere: a `flatfield` scan for the others */
	int mask;              /* 1: write swatch-mask.png (the swatch rectangle) as `mask` */
	int dark;              /* 1: a black level in every frame, and a dark frame */
	int plaid;             /* 1: a plaid colour pattern repeating over 12 threads */
	double focal_px;       /* 0: equal to the width (about 53 degrees across) */
	double noise;          /* sensor noise sigma, fraction of full scale */
	double twill_angle;    /* degrees from the horizontal of the twill's diagonal (45) */
	double pitch_px;       /* thread pitch in pixels; 0: by weave */
	double light_distance; /* mm from the swatch centre to each light; 0: 3 swatch widths */
	double mm_per_px;      /* on the swatch plane (0.2) */
};

void synth_opts_default(struct synth_opts *o);
/* Parses plain|twill|knit|burlap. Returns 0, or -1 when unknown. */
int synth_weave_parse(const char *name, enum synth_weave *out);
const char *synth_weave_name(enum synth_weave w);
/* Writes the scan folder dir (created) with its truth. Returns 0, or -1 with err. */
int synth_scan(const char *dir, const struct synth_opts *o, struct sw_err *err);

#endif
