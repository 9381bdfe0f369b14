/* calib.h: light calibration from a chrome sphere in the light frames: finding the sphere
 * (scan.json hint, a disc-shaped mask, or by itself), each light's highlight to subpixel
 * precision, the reflected direction under perspective (or orthographic when no focal length
 * is known), and calib.json (swatch-calib/1) reading and writing. */
#ifndef SW_CALIB_H
#define SW_CALIB_H

#include <jansson.h>

#include "base/err.h"
#include "scan/scan.h"
#include "solve/frames.h"

#define CALIB_FORMAT "swatch-calib/1"

struct calib_light {
	double dir[3];            /* unit, from the surface toward the light (camera frame); with
	                           * point lights, at the swatch centre (calib.ref_mm) */
	double intensity;         /* relative irradiance (at the swatch centre with point lights); 1 when equal */
	double highlight[2];      /* subpixel (u, v) of the highlight, pixel-centre coordinates */
	/* the point-light model (calib.point): mm, camera frame (x right, y up, z toward the
	 * camera, the camera at the origin looking down -z) */
	double ray_origin[3];     /* the highlight's point on the bead */
	double ray_dir[3];        /* unit: the reflected ray toward the lamp */
	double position[3];       /* the lamp */
	double position_sigma_mm; /* its 1-sigma uncertainty along the ray */
	double power;             /* relative radiant intensity (mean 1) */
	/* with two beads (calib.beads 2; solve/twobead.h): the second bead's highlight and its
	 * reflected ray, and how the two rays meet. ray_dir above is then bead 1's ray through
	 * the lamp where they meet; ray1_dir keeps bead 1's own */
	double highlight2[2], ray2_origin[3], ray2_dir[3], ray1_dir[3];
	double ray_gap_mm;        /* the rays' distance at their closest approach */
	double ray_angle_deg;     /* the angle between them */
};

struct calib {
	int n;
	struct calib_light lights[SCAN_MAX_LIGHTS];
	double center[2], radius; /* the sphere's image circle */
	char sphere_from[16];     /* "scan.json", "mask", "found", "file" */
	int perspective;          /* 1: true perspective from focal_px; 0: orthographic guess */
	double focal_px;
	int w, h;                 /* frame size (principal point at the centre) */
	/* the bead in 3D (calib_bead; bead_radius_mm 0: not known) */
	double bead_center_mm[3], bead_radius_mm;
	char bead_from[24];       /* "diameter" (scan.json or config), "plane" (resting on the swatch's plane) */
	/* a second bead (calib_find_second_bead): its image circle (radius2 0: none found);
	 * beads 2 when it places the lamps (solve/twobead.h), with its place in 3D */
	int beads;
	double center2[2], radius2, bead2_center_mm[3], bead2_radius_mm;
	char bead2_from[24];
	char beads_note[240];     /* why a second bead is not used ("" when none is in view or it is) */
	/* point lights (0: distant lights, dir and intensity only) */
	int point;
	char position_from[24];   /* "two-beads" (where the rays from two beads meet),
	                           * "config" (calib.light_distance_mm), "white card", "shading",
	                           * "semi-calibrated" (with the powers, from the swatch's normals) */
	char power_from[24];      /* "white card", "shading" (a flat surface's), "semi-calibrated" */
	char power_note[240];     /* why the powers are found as they are ("" when plainly) */
	double tilt_deg;          /* the swatch's cells' mean tilt under the flat fit (0 not measured) */
	int shading_colour;       /* 1: the shading fit read the colour's part orthogonal to white (a
				   * shiny swatch, solve/specfree.h), not the luminance */
	char model_note[200];     /* why the model is the one it is */
	double ref_mm[3];         /* the swatch centre on its plane: where dir and intensity hold */
	double plane_z_mm;        /* the swatch's plane (z = -focal_px * mm_per_px), 0 unknown */
};

/* Finds the sphere's image circle: from s->sphere when given, else from the scan's mask when
 * it is one disc (mask may be NULL), else by itself from the highlights and the dark disc
 * around them (the part mirroring the dark room above the horizon; focal_px, 0 unknown, gives
 * the horizon's place under perspective). Returns 0, or -1 with err "no sphere found ...". */
int calib_find_sphere(const struct ps_frames *f, const struct scan *s, const float *mask,
		      double focal_px, struct calib *c, struct sw_err *err);
/* The sphere whose horizon (the edge of the dark disc a chrome bead shows in a dark room) is
 * the circle (cx, cy) r: orthographic, r sqrt(2); under perspective (c->perspective, with
 * c->focal_px, c->w and c->h set) moved and scaled until its horizon's image is that circle.
 * Sets c's center, radius and sphere_from ("found"). */
void calib_sphere_from_horizon(struct calib *c, double cx, double cy, double r);

/* A second bead beside c's (found first): the dark disc around each light's highlight off
 * c's bead and outside mask, as calib_find_sphere finds the first. Returns 0 with c2's
 * circle set and each bead told of the other (center2, radius2: calib_lights then leaves
 * out the spot where one bead mirrors the other), 1 when there is none (why in note: "" when
 * no second bead is in view, else what was wrong with the one found), -1 only on bad input. */
int calib_find_second_bead(const struct ps_frames *f, const float *mask, struct calib *c, struct calib *c2,
			   char *note, size_t notesz, struct sw_err *err);
/* 1 when pixel (x, y) lies on or around one of c's beads (1.5 radii and 2 px): what the
 * fits of the swatch's or a white card's shading leave out. */
int calib_near_bead(const struct calib *c, double x, double y);

/* With c's sphere set: each light's highlight and direction. focal_px 0 means orthographic.
 * A light with no highlight or with two is an error naming it; with a second bead known
 * (c->radius2 > 0), a spot where this bead mirrors it does not count as a second highlight. */
int calib_lights(const struct ps_frames *f, double focal_px, struct calib *c, struct sw_err *err);
/* The light direction for a highlight at (u, v) on sphere c (perspective when c->perspective). */
void calib_reflect(const struct calib *c, double u, double v, double dir[3]);

/* The highlight's point on the bead (in bead radii from the camera) and its reflected ray
 * toward the light, under perspective; returns -1 when c is orthographic. */
int calib_reflect_ray(const struct calib *c, double u, double v, double point[3], double dir[3]);
/* The bead's centre in mm (camera frame) from its image circle and focal length, and either
 * its diameter (diameter_mm > 0) or, with diameter 0, the assumption that it rests on the
 * swatch's plane at z = plane_z_mm (< 0); then each light's ray from its highlight.
 * Returns 0, or -1 with err (orthographic, no diameter and no plane). */
int calib_bead(struct calib *c, double diameter_mm, double plane_z_mm, struct sw_err *err);

json_t *calib_to_json(const struct calib *c);
/* Reads a calib.json. Returns 0, or -1 with err naming the file and key. */
int calib_load(const char *path, struct calib *c, struct sw_err *err);

#endif
