/* framecheck.h: the quick checks the sequencer runs on each frame right after download: did
 * the light fire (brighter than the dark frame, or than the other lit frames when there is
 * no dark frame), is the frame largely saturated, did the camera move (phase correlation on
 * a reduced luminance image) since a frame lit alike: a light frame since the light frame
 * before it; the first backdrop frame (every light on) since the light frames' sum, the
 * second since the first, both on where the edges are (the holes and the swatch's outline
 * change sign from one backdrop to the other). Of correlation peaks nearly as high as the
 * highest the nearest to no shift is taken: a weave matches itself one repeat away nearly as
 * well as in place, so a move of over half the weave's repeat between backdrops is refused
 * but may be named by what is left of it past a whole repeat. Clean frames (no swatch) are
 * not checked for movement. A context struct carries what earlier frames of the scan told. */
#ifndef SW_FRAMECHECK_H
#define SW_FRAMECHECK_H

#include "base/err.h"
#include "img/img.h"
#include "scan/scan.h"

struct fc_opts {
	double min_gain;        /* scan.check_min_gain */
	double max_saturated;   /* scan.check_max_saturated: fraction of pixels */
	double max_shift_px;    /* scan.check_max_shift_px, full-resolution pixels */
	double saturation;      /* a sample at or above this fraction of full scale is saturated */
};

/* What one frame measured (filled even when a check fails). */
struct fc_report {
	double mean;            /* mean luminance, 0..1 of full scale */
	double saturated;       /* fraction of pixels with a saturated sample */
	double shift_px;        /* estimated shift from the frame it is checked against (see
	                         * above), -1 not measured */
};

struct fc_state {
	int have_dark;
	double dark_mean;
	double max_lit_mean;    /* brightest light frame so far */
	int prev_light;         /* light index of prev, -1 none */
	struct img prev;        /* reduced luminance of the previous light frame (F32, 1 ch) */
	struct img lit_sum;     /* the light frames' reduced luminance summed (a first backdrop
	                         * frame, every light on, is compared with it) */
	struct img backdrop;    /* the first backdrop frame's (a later one is compared with it) */
	enum backdrop backdrop_bd; /* which backdrop that was */
	int scale;              /* reduction factor of prev, lit_sum and backdrop */
	int w, h;               /* full size of the first frame */
};

void fc_opts_default(struct fc_opts *o);
void fc_init(struct fc_state *st);
void fc_fini(struct fc_state *st);

/* Checks one decoded frame of the given role (light index for ROLE_LIGHT, backdrop for
 * ROLE_BACKDROP and ROLE_CLEAN) and remembers what
 * later frames need. Returns 0 when it passes, or -1 with err naming the light and what was
 * wrong ("light 3 did not fire: ..."); rep (may be NULL) gets the measurements. */
int fc_check(struct fc_state *st, const struct fc_opts *o, const struct img *frame,
	     enum frame_role role, int light, enum backdrop bd, struct fc_report *rep,
	     struct sw_err *err);

/* A frame measured band by band as it is decoded, instead of whole: fc_meas_begin for its
 * size, fc_meas_rows for each band of rows top to bottom (all of the frame's width, in the
 * samples fc_check takes), then fc_check_measured, which judges as fc_check does. */
struct fc_meas {
	int w, h, scale;
	double saturation;      /* fc_opts.saturation */
	enum img_type type;     /* of the samples (the first band's) */
	double fs, limit;       /* full scale, saturation level, in samples */
	double sum;             /* luminance over the rows so far, of full scale */
	size_t nsat;            /* saturated pixels */
	int rows;               /* rows measured */
	struct img small;       /* reduced luminance being summed */
};
int fc_meas_begin(struct fc_meas *m, const struct fc_opts *o, int w, int h, struct sw_err *err);
/* band: frame rows y0 to y0 + band->h; a band at y0 = 0 starts the frame over. Returns 0,
 * or -1 for a band out of turn or of the wrong width or type (m then stays incomplete, which
 * fc_check_measured reports). */
int fc_meas_rows(struct fc_meas *m, const struct img *band, int y0);
void fc_meas_free(struct fc_meas *m);
/* fc_check on what m measured (every row of the frame); m is freed. */
int fc_check_measured(struct fc_state *st, const struct fc_opts *o, struct fc_meas *m, enum frame_role role,
		      int light, enum backdrop bd, struct fc_report *rep, struct sw_err *err);

/* Estimates the translation between two 1-channel F32 images of one size by phase
 * correlation on the frequencies below the pattern's own repeat (as between light frames).
 * Returns 0 with *dx, *dy (b is a moved by dx, dy) and *peak (correlation peak height, 0..1:
 * low means the estimate is unreliable), or -1 with err. */
int fc_shift(const struct img *a, const struct img *b, double *dx, double *dy, double *peak,
	     struct sw_err *err);

#endif
