/* beadfind.h: the chrome bead in one frame (test shot, live view), where the calibration's
 * sphere finder (calib_find_sphere) needs every light's frame: the bead is a mirror in a dark
 * room, so in any one frame it is a dark disc (the part mirroring the room above its horizon)
 * holding one sharp highlight (the lit lamp), ringed by the mirrored, lit table. The frame's
 * brightest compact spots are the candidates; the bead's is the one whose surroundings are
 * darkest the farthest out. Rays cast from it find the dark disc's edge (where the luminance
 * first rises past a threshold just above the dark core's level); a robust circle fitted to
 * those edge points (rays that run into the bead's attached shadow give outliers) is the
 * horizon, refined at full resolution, and the sphere is the one whose horizon that is
 * (calib_sphere_from_horizon: perspective with a focal length, else orthographic). Frames of
 * more than 1024 px a side are searched 2x..nx reduced. */
#ifndef SW_BEADFIND_H
#define SW_BEADFIND_H

#include "base/err.h"
#include "img/img.h"

struct bead_found {
	double center[2], radius;   /* the sphere's image circle, pixel-centre coordinates */
	double horizon;             /* the dark disc's radius (its edge: the horizon) */
	double highlight[2];        /* the lit lamp's highlight on it */
	int edge_points, inliers;   /* the rays' edge points and those on the circle */
};

/* The bead in frame (U8, U16 or F32 full scale 1, 1..4 channels); focal_px 0: orthographic.
 * Returns 0 with b, or -1 with err saying what was not found ("no bead found: ..."). */
int bead_find_frame(const struct img *frame, double focal_px, struct bead_found *b, struct sw_err *err);

#endif
