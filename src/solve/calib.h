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
	double dir[3];            /* unit, from the surface toward the light (camera frame) */
	double intensity;         /* relative; 1 when equal */
	double highlight[2];      /* subpixel (u, v) of the highlight, pixel-centre coordinates */
};

struct calib {
	int n;
	struct calib_light lights[SCAN_MAX_LIGHTS];
	double center[2], radius; /* the sphere's image circle */
	char sphere_from[16];     /* "scan.json", "mask", "found", "file" */
	int perspective;          /* 1: true perspective from focal_px; 0: orthographic guess */
	double focal_px;
	int w, h;                 /* frame size (principal point at the centre) */
};

/* Finds the sphere's image circle: from s->sphere when given, else from the scan's mask when
 * it is one disc (mask may be NULL), else by itself from the highlights and the dark disc
 * around them (the part mirroring the dark room above the horizon; focal_px, 0 unknown, gives
 * the horizon's place under perspective). Returns 0, or -1 with err "no sphere found ...". */
int calib_find_sphere(const struct ps_frames *f, const struct scan *s, const float *mask,
		      double focal_px, struct calib *c, struct sw_err *err);
/* With c's sphere set: each light's highlight and direction. focal_px 0 means orthographic.
 * A light with no highlight or with two is an error naming it. */
int calib_lights(const struct ps_frames *f, double focal_px, struct calib *c, struct sw_err *err);
/* The light direction for a highlight at (u, v) on sphere c (perspective when c->perspective). */
void calib_reflect(const struct calib *c, double u, double v, double dir[3]);

json_t *calib_to_json(const struct calib *c);
/* Reads a calib.json. Returns 0, or -1 with err naming the file and key. */
int calib_load(const char *path, struct calib *c, struct sw_err *err);

#endif
