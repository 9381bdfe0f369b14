/* nearlight.h: lights as points at a finite distance. The swatch's plane from the focal
 * length and mm_per_px; each lamp's distance along its ray from the bead and its power from
 * the low-frequency shading of a flat surface (the swatch, or a white card); per-pixel
 * falloff folded into the frames and the per-pixel light vectors' effect on the normals.
 *
 * The solve's model: light k at P_k (mm, camera frame), of radiant intensity E_k, lights
 * the surface point X with unit normal n and albedo rho as
 *     I_k = rho E_k n . (P_k - X) / |P_k - X|^3.
 * With X on the swatch's plane, v_k = P_k - X = (P_k - X_c) - (X - X_c): the offset from the
 * swatch centre X_c is the same for every light. The frames are scaled by
 * |v_k|^3 / (D E_k) (D: the lamps' mean distance from X_c), which leaves
 *     y_k = rho n . (P_k - X_c) / D  -  rho n . (X - X_c) / D,
 * the distant-light solve's model (directions (P_k - X_c) / D, equal powers) plus a term
 * common to all lights; the kernel solves the first, nl_correct the second exactly for the
 * pixel (x = x0 + u (d . x) with u = P e, d = (X - X_c) / D, e the solve's intensities,
 * 1 here). */
#ifndef SW_NEARLIGHT_H
#define SW_NEARLIGHT_H

#include "base/err.h"
#include "img/img.h"
#include "solve/calib.h"
#include "solve/frames.h"
#include "solve/photometric.h"

/* The camera and the swatch's plane. */
struct nl_geom {
	int w, h;
	double focal_px, cx, cy;
	double plane_z;   /* mm, < 0 */
	double ref[3];    /* the swatch centre on the plane (the mask's centroid) */
};

/* From the focal length and mm_per_px (the plane at z = -focal_px * mm_per_px); mask (may be
 * NULL) gives the centre. Returns 0, or -1 with err naming what is missing. */
int nl_geom_init(struct nl_geom *g, int w, int h, double focal_px, double mm_per_px, const float *mask,
		 struct sw_err *err);
/* The plane's point seen at pixel (u, v). */
void nl_plane_point(const struct nl_geom *g, double u, double v, double X[3]);

/* Where the lamps' distances come from. */
struct nl_fit_opts {
	double distance_mm;  /* > 0: every lamp this far from the swatch centre (the rig's geometry) */
	const char *from;    /* what to record when fitted: "shading", "white card" or "yarns" (a
	                      * perforated swatch's solid part, mask its eroded matte) */
	/* non-NULL: every light's position (and its sigma) is set already, on its ray, found so
	 * ("two-beads": solve/twobead.h); only the powers are fitted, from the shading in f */
	const char *positions_from;
	/* the share of a cell's pixels that must be usable (inside mask, off the bead, nothing
	 * saturated); 0: 0.8, a solid surface's. A perforated swatch's yarns fill less. */
	double cell_share;
};

/* Places c's lights on their rays (calib_bead first) and gives them powers: at
 * o->distance_mm from g's centre when given, else where the low-frequency shading of the flat
 * surface in f (inside mask, NULL all) is best explained, the powers from that shading
 * either way. Sets c->point, dir and intensity (at g->ref), position, power and sigma,
 * position_from. When the shading cannot tell the distance (no minimum, or one too loose),
 * the lights stay distant, c->point is 0 and c->model_note says why; returns 0 then too.
 * Returns -1 with err only on bad input. */
int nl_place_lights(struct calib *c, const struct nl_geom *g, const struct ps_frames *f, const float *mask,
		    const struct nl_fit_opts *o, struct sw_err *err);

/* Moves c's reference point to ref (mm): each light's dir and intensity (relative irradiance,
 * mean 1) there, from its position and power. */
void nl_at_ref(struct calib *c, const double ref[3]);

/* The solve's lights for point lights c: directions (P_k - ref) / D, intensities 1. */
void nl_solve_lights(const struct calib *c, struct ps_lights *L);

/* From a white card's frames f (inside mask, NULL all; c's bead disc left out) under c's
 * lamps: per light what the point-light model leaves (lamp anisotropy, vignetting, the card's
 * own albedo), resid[k] (w*h, allocated here, median 1 over the card), a cubic in the image
 * coordinates fitted robustly to cells of the card (cells off it by more than three
 * deviations, the bead's shadow, do not count); and the lamps' relative irradiance at g's
 * centre, irr[k] (mean 1). Returns 0, or -1 with err. */
int nl_card_residual(const struct calib *c, const struct nl_geom *g, const struct ps_frames *f, const float *mask,
		     float ***resid, double *irr, struct sw_err *err);

/* Scales light k's samples by |P_k - X|^3 / (D E_k) / resid[k] (resid NULL: 1), times one
 * scale for all lights that keeps the mask's brightest gain at 1 (returned in *scale: the
 * solved albedo is divided by it); power[k] is E_k. Folds the dark frame in like
 * frames_apply_gain. */
void nl_apply(struct ps_frames *f, const struct calib *c, const struct nl_geom *g, const double *power,
	      float *const *resid, const float *mask, int threads, double *scale);

/* The per-pixel light vectors' correction of the kernel's normals (see above), inside mask;
 * albedo scaled with the pixel's |x| / |x0| and by 1 / scale. L: nl_solve_lights'. */
void nl_correct(const struct nl_geom *g, const struct ps_lights *L, double D, struct img *normal,
		struct img *albedo, const float *mask, double scale, int threads);

/* D: the lamps' mean distance from the centre. */
double nl_mean_distance(const struct calib *c);
/* Lamp k's place t mm along its ray from the bead (ray_origin + t ray_dir) into P. */
void nl_lamp_at(const struct calib *c, int k, double t, double P[3]);

#endif
