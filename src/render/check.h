/* check.h: the leave-one-light-out relighting check of a scan (`swatch check`). For each
 * light k: solve normals and albedo from the other lights, relight them under light k
 * (Lambert, the light as calibrated) and compare with the captured frame k inside the
 * swatch. A light whose prediction is far worse than the others' is flagged: a shifted
 * swatch, a wrong light direction, a swapped frame or a specular fabric. The solve is a
 * callback, so the check does not depend on how the solver is reached. */
#ifndef SW_CHECK_H
#define SW_CHECK_H

#include <jansson.h>

#include "base/err.h"
#include "img/img.h"
#include "maps/lobe.h"

#define CHECK_MAX_LIGHTS 64
/* A light is flagged when its PSNR is this many dB below the median of the lights (see
 * check_run for the re-check without the worst light). */
#define CHECK_FLAG_DB 6.0

/* Solves maps from n frames (F32, linear, one size) under unit light directions lights
 * (camera frame) with relative intensities gains (may be NULL: all 1), inside mask (F32 1
 * channel, may be NULL). Fills albedo (F32, the frames' channels, linear; relight as
 * albedo * gain * max(0, n.l) reproduces a frame) and normal (F32 3 channels, unit).
 * Returns 0, or -1 with err. */
typedef int (*check_solve_fn)(void *user, const struct img *const *frames,
			      const double (*lights)[3], const double *gains, int n,
			      const struct img *mask, struct img *albedo, struct img *normal,
			      struct sw_err *err);

struct check_input {
	int n;                              /* lights, 4..CHECK_MAX_LIGHTS */
	const struct img *const *frames;    /* frame of light i, F32 linear */
	const int *index;                   /* the scan's light index of frame i (NULL: i) */
	const double (*lights)[3];          /* unit directions */
	const double *gains;                /* relative intensities (NULL: 1) */
	const struct img *mask;             /* where to compare (NULL: everywhere) */
	double flag_db;                     /* 0: CHECK_FLAG_DB */
	const struct lobe *lobe;            /* relit with each prediction (maps/lobe.h), read
					     * after each solve, which may set it; NULL or not
					     * found: Lambert only */
	const struct img *lobe_normal;      /* the normals the lobe is evaluated at, read
					     * after each solve as lobe (NULL or no data: the
					     * solve's normal) */
};

struct check_light {
	int index;
	double rmse, psnr;
	double recheck_psnr;   /* PSNR solved without the worst light too (the worst light and
	                        * checks of 4 lights: psnr): what its flag compares */
	long pixels;
	int flagged;
};

struct check_result {
	int n;
	struct check_light lights[CHECK_MAX_LIGHTS];
	double median_psnr, min_psnr;
	int worst;             /* the light with the lowest PSNR (position in the input) */
	double recheck_psnr;   /* median PSNR of the others solved without the worst light
	                        * (n >= 5; else median_psnr): what the flags compare with */
	int nflagged;
	double seconds;
};

/* Runs the check: per light k, solve from the others, relight k, RMSE and PSNR inside the
 * mask. Then, with 5 or more lights, the re-check: the worst light w is left out of every
 * solve and each other light predicted again; a light is flagged when its PSNR (w: its
 * first one; the others: the re-check's) is flag_db below the re-check's median. sheet,
 * when not NULL, receives the contact sheet (F32 RGB linear, check_sheet_layout): a title
 * saying what is measured, the median, the re-check's median and the flag threshold, column
 * heads "captured", "predicted", "|difference| x 4", then a row per light of those three
 * thumbnails (at most thumb_w px wide; 0: 320) with its label at the left (check_sheet_label:
 * white, amber for the worst light, red and framed in red when flagged). Returns 0, or -1
 * with err naming the light. */
int check_run(const struct check_input *in, check_solve_fn solve, void *user,
	      struct check_result *res, struct img *sheet, int thumb_w, struct sw_err *err);

/* Where the contact sheet puts things: thumbnails tw x th, the first at (x0, y0), light k's
 * row at y0 + k * (th + 4), column c at x0 + c * (tw + 4); its label in the label_w px left
 * of x0; three lines of text (line px apart, text_px high) above y0; the sheet w x h. */
struct check_sheet_layout {
	int tw, th, x0, y0, label_w, line, w, h;
	double text_px;
};
void check_sheet_layout(int n, int frame_w, int frame_h, int thumb_w, struct check_sheet_layout *L);
/* The label of light k's row: "light I", "PSNR dB", then "FLAGGED" or "worst" (the worst
 * light), or "w/o W: P" (its PSNR in dB without the worst light W, which the flag compares),
 * or "". Returns 2 when flagged, 1 for the worst light, else 0. */
int check_sheet_label(const struct check_result *res, int k, char lines[3][32]);

/* check.json's content: {"format": "swatch-check/1", "lights": [{"index", "rmse", "psnr",
 * "recheck_psnr", "pixels", "flagged"}], "median_psnr", "min_psnr", "recheck" {"without", "median_psnr"},
 * "flag_db", "flagged": [indices],
 * "ok": no light flagged}. A new reference. */
json_t *check_result_json(const struct check_result *res, double flag_db);

/* A plain least-squares photometric stereo solve (grey normals, per-channel albedo), the
 * default solve_fn for tests and for scans without a solver configuration. user unused. */
int check_solve_lstsq(void *user, const struct img *const *frames, const double (*lights)[3],
		      const double *gains, int n, const struct img *mask, struct img *albedo,
		      struct img *normal, struct sw_err *err);

/* ---- a scan folder through the solver (check_scan.c) ---- */

struct check_scan_opts {
	const char *calib;     /* a calib.json when the scan has no lights; NULL: the scan's
	                        * `calibration`, else SCANDIR/calib.json, else the chrome
	                        * sphere (written to OUTDIR/calib.json); solve/lightsrc.h */
	double flag_db;        /* 0: CHECK_FLAG_DB */
	int thumb;             /* contact sheet thumbnail width, 0: 320 */
	double shadow;         /* the solver's shadow rejection (0: its default) */
	double saturation;     /* samples at or above this fraction of full scale are left
	                        * out of the comparison (0: the solver's default) */
	int threads;           /* 0: every core */
	int no_highlights;     /* 1: no highlight rejection in the solves (solve.highlights) */
	int no_lobe;           /* 1: no lobe fitted and relit */
	int lobe;              /* 1: the lobe fitted and relit (else as solve.lobe's default) */
};

/* The check of a scan folder: frames loaded and linearised as the solver loads them (dark
 * frame subtracted), the lights as the solver finds them, each leave-one-out solve by
 * ps_solve inside the scan's mask; the comparison is inside the mask, away from saturated
 * samples and the chrome sphere. Writes outdir/check.json and outdir/check.png. *report
 * (may be NULL) receives check.json's document (new reference). Returns 0, or -1 with err. */
int check_scan(const char *scandir, const char *outdir, const struct check_scan_opts *o,
	       struct check_result *res, json_t **report, struct sw_err *err);

#endif
