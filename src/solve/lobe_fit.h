/* lobe_fit.h: the reflectance fit after the normals. What a Lambertian solve leaves over the
 * whole swatch (each sample's residual against its pixel's fit, glints rejected by
 * highlight.h included) is fitted with one lobe for the material (maps/lobe.h): an
 * anisotropic Ward specular lobe (weight, roughness along and across, direction in the map)
 * and a sheen lobe (weight, roughness). Each pixel sees a glint or two at most, but the
 * swatch holds facets at every tilt, so the lobe is sampled across pixels.
 *
 * The model is fitted to the residual as the least-squares solve leaves it: each candidate
 * lobe is projected through the pixel's own fit (the part of a lobe a Lambertian fit absorbs
 * is not in the residual), and both residual and lobe are taken relative to their block
 * means per light (blocks of highlight.h's size): the smooth part of the residual is the
 * light model's error (near lights, powers), which no lobe explains. Weights by linear least
 * squares (non-negative) over a grid of roughness, anisotropy and direction, refined around
 * the best. Where the normals and albedo came from the colour (lobe_fit_opts.diffuse) the
 * residual is instead each sample less the diffuse they predict, the lobe at the pixel's own
 * normal and not projected. When the lobe takes less than LOBE_MIN_GAIN of the residual away, the data
 * cannot tell: nothing is found and the specular stays 0; so too on a surface too flat to
 * sample the lobe at more than the lights' few angles (LOBE_MIN_TILT_DEG).
 *
 * The normals and albedo are not solved again with the lobe taken out: on the rendered
 * scenes that made them far worse (the broad lobes found there are mostly absorbed by each
 * pixel's fit, so the part the fit sees fixes the lobe's weight poorly). */
#ifndef SW_LOBE_FIT_H
#define SW_LOBE_FIT_H

#include <jansson.h>
#include <stdint.h>

#include "base/err.h"
#include "img/img.h"
#include "maps/lobe.h"
#include "solve/frames.h"
#include "solve/nearlight.h"
#include "solve/photometric.h"

#define LOBE_MIN_GAIN 0.03      /* of the residual's sum of squares */
#define LOBE_ANISO_GAIN 0.005   /* ... more for an anisotropic lobe over the isotropic one */
#define LOBE_MAX_PIXELS 20000   /* pixels sampled across the swatch */
#define LOBE_MIN_TILT_DEG 3.0  /* the normals' spread a lobe can be measured from */
#define LOBE_BOTH 0             /* 1: a specular and a sheen lobe together */
#define LOBE_SCALES 16          /* the weights' scales tried against held-out samples */
#define LOBE_CAP_SHARE 0.05     /* the lobe alone may be brighter than this share of the
				 * samples it lights, no more */

struct lobe_fit_opts {
	double shadow;     /* the solve's shadow rejection (ps_opts.shadow) */
	double min_gain;   /* 0: LOBE_MIN_GAIN */
	int highlights;    /* 1: the normals came through hl_reject (its shadow test,
			    * hl_usable_robust, chose each pixel's lights), 0: the kernels' */
	int threads;       /* 0: every core */
	/* NULL, or w*h bytes: 1 where normal and albedo predict the pixel's diffuse part whole
	 * (sf_opts.solved: solved from the colour's part orthogonal to white, which no lobe
	 * reaches). There each sample's residual is the sample less that prediction, every
	 * usable light's (the glints drop rejected too: they are the lobe), with the lobe
	 * evaluated at the pixel's own normal and not projected through a fit, since no fit
	 * took any of it. Elsewhere the leave-one-out residual above. */
	const uint8_t *diffuse;
	const struct img *albedo; /* the diffuse pixels' albedo (linear RGB; with diffuse) */
	/* Point lights (NULL: distant, L's directions everywhere, the view straight down): the
	 * camera and plane, the lamps' positions (mm, camera frame) and their mean distance
	 * from the swatch centre, with the frames scaled as nl_apply scales them. The lobe is
	 * then taken at each pixel's own light and view directions, times |P_k - X| / dist (the
	 * share of a lamp's falloff the scaling leaves on a lobe). */
	const struct nl_geom *geom;
	const double (*pos)[3];
	double dist;
};

struct lobe_fit_report {
	long pixels, samples;    /* sampled */
	double rms_before;       /* the residual's RMS (high-passed, over the samples'
				  * mean), before the lobe ... */
	double rms_after;        /* ... and after it */
	double gain;             /* 1 - SSE after / SSE before */
	double gain_spec, gain_sheen, gain_aniso; /* what each part adds (its removal costs) */
	double tilt_deg;         /* the normals' RMS angle about their local mean */
	double scale;            /* the share of the fitted weights kept: the one of 1/LOBE_SCALES
				  * .. 1 whose prediction of held-out samples improves most on
				  * Lambert's for the light it improves least (0: none helps all) */
	double loo_gain;         /* that light's 1 - SSE / Lambert's SSE */
	char why[200];           /* what was found, or why nothing was */
};

/* Fits f's lobe from the pixels inside mask (NULL: all) whose confidence is > 0, at the
 * normals of normal (each pixel's lobe at its neighbours' mean normal), drop being
 * highlight.h's rejected lights per pixel (may be NULL). out->found 0 when the data cannot
 * tell (rep->why says so). Returns 0, or -1 with err (sizes). */
int lobe_fit(const struct ps_frames *f, const struct ps_lights *L, const float *mask,
	     const struct img *normal, const struct img *conf, const uint8_t *drop, const struct lobe_fit_opts *o, struct lobe *out,
	     struct lobe_fit_report *rep, struct sw_err *err);

/* The normals lobe_fit evaluates the lobe at, as a map: each pixel's neighbours' mean
 * (solved ones, the pixel's own where none is), the pixel's own where diffuse (may be NULL:
 * lobe_fit_opts.diffuse) marks it. out allocated here. Returns 0, or -1 with err. */
int lobe_normals(const struct img *normal, const struct img *conf, const float *mask, const uint8_t *diffuse,
		 struct img *out, struct sw_err *err);

/* Solves the pixels inside mask (conf > 0) again with the lobe's share out of their
 * samples: x = P (y - E_k lobe(n0, l_k)) over the lights each pixel's solve used (minus
 * drop's), n0 lobe_normal's (lobe_normals of the plain fit), then each channel's albedo against
 * the new shading over the same samples with the lobe out. The Lambertian fit absorbs the
 * part of a lobe that looks like a cosine (a broad lobe much of it), so relighting the plain
 * fit's albedo and normal plus the lobe counts that part twice: `swatch check --lobe`
 * relights these, with the lobe at n0 as it was fitted (lobe_fit's model: the lobe at a
 * fixed normal; evaluated at the new normal and solved again in turn, the two feed each
 * other, and on twill-stripe a lobe that predicts held-out lights better at n0 predicts them
 * worse). Pixels that do not solve keep theirs, and so do those o->diffuse marks (their
 * diffuse came from the colour, which holds none of the lobe). Returns the pixels rewritten
 * (0 when !lobe->found). */
long lobe_resolve(const struct ps_frames *f, const struct ps_lights *L, const float *mask, const struct lobe *lobe,
		  const uint8_t *drop, const struct lobe_fit_opts *o, const struct img *lobe_normal, struct img *normal,
		  struct img *albedo, const struct img *conf);

/* Where the swatch's specular lobe is stronger or weaker (a satin's face yarn against its
 * ground): per pixel, the weight of the lobe's specular shape (roughness and direction as
 * fitted) that best explains the residual lobe_fit sees there (against the colour's diffuse,
 * or the leave-one-out residual with the lobe put through the same prediction), as the least
 * squares over a Gaussian window of LOBE_MAP_SIGMA px (sum of residual x lobe over sum of
 * lobe squared); relative to the swatch's weight: the map's mean is 1 over the pixels whose
 * window sees the lobe (their sum of lobe squared at least LOBE_MAP_MIN of the median
 * pixel's), 1 where the window sees too little to tell, clamped to [0, LOBE_MAP_MAX]. Each
 * pixel's specular is lobe->specular x the map. */
#define LOBE_MAP_SIGMA 1.0
#define LOBE_MAP_MIN 0.05
#define LOBE_MAP_MAX 4.0

struct lobe_map_stats {
	long pixels;            /* inside the mask and solved */
	long told;              /* of those, whose window saw enough of the lobe */
	double p05, p50, p95;   /* the map's percentiles over those */
};

/* The map into out (F32, 1 channel, w x h; allocated here; 1 outside the mask), from the
 * same inputs as lobe_fit (o->diffuse and o->albedo included) and its lobe. Returns 0 (no
 * map, out->data NULL, when the lobe has no specular), or -1 with err. */
int lobe_weight_map(const struct ps_frames *f, const struct ps_lights *L, const float *mask, const struct img *normal,
		    const struct img *conf, const uint8_t *drop, const struct lobe_fit_opts *o, const struct lobe *lobe,
		    struct img *out, struct lobe_map_stats *st, struct sw_err *err);

/* Rescales map (lobe_weight_map's) into [0, 1] for the files: divided by its 99.5th
 * percentile (at least 1), clipped at 1 above it. Returns that scale (lobe.map_scale). */
double lobe_map_to_unit(struct img *map);

/* material.json's "reflectance": {"found", "note", "model", "specular", "roughness_along",
 * "roughness_across", "anisotropy_ratio", "anisotropy_deg" (null when isotropic), "sheen",
 * "sheen_roughness", "residual_rms_before", "residual_rms_after", "gain", "gain_specular",
 * "gain_sheen", "gain_anisotropy", "pixels", "samples"} (docs/MAPS.md). A new reference. */
json_t *lobe_report_json(const struct lobe *l, const struct lobe_fit_report *rep);
/* material.json's "shading" for the lobe (render.h's: "model" "ward", "specular",
 * "ward_along", "ward_across", "aniso_deg", "sheen", "sheen_roughness"). */
json_t *lobe_shading_json(const struct lobe *l);

#endif
