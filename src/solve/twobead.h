/* twobead.h: with two chrome beads in view, each lamp where the rays reflected from its two
 * highlights meet: the point closest to both lines in the least-squares sense (the midpoint
 * of their common perpendicular), how far apart the rays pass there (their gap) and the angle
 * between them. A lamp's distance then needs no rig geometry, white card or shading; only
 * its power still comes from the shading (solve/nearlight.h). */
#ifndef SW_TWOBEAD_H
#define SW_TWOBEAD_H

#include <stddef.h>

#include "solve/calib.h"

/* Below this angle between the two rays the lamp's place along them is not told well
 * enough: an error of e across a ray moves the meeting point e / sin(angle) along it. */
#define TB_MIN_ANGLE_DEG 2.0
/* Rays that pass farther apart than this fraction of the distance to where they meet do not
 * see the same lamp (a wrong highlight, a bead misplaced). */
#define TB_MAX_GAP_FRAC 0.05

struct tb_meet {
	double point[3];   /* the least-squares closest point of the two lines */
	double t1, t2;     /* where on each ray (origin + t dir) the closest approach lies */
	double gap;        /* the rays' distance there */
	double angle_deg;  /* between the rays' directions */
	double sigma;      /* the point's 1-sigma along the rays: gap / sin(angle) (the error
	                    * across the rays that shows as the gap, taken as also lying in their
	                    * plane, where it moves the point along them) */
};

/* The meeting of rays o1 + t d1 and o2 + t d2 (d1, d2 unit). Returns 0, or 1 with why (in
 * why, whysz bytes) when it gives no lamp: near parallel rays, or the closest approach
 * behind either origin. */
int tb_meet(const double o1[3], const double d1[3], const double o2[3], const double d2[3], struct tb_meet *m,
	    char *why, size_t whysz);

/* Places c's lamps where each light's ray from c's bead meets its ray from c2's (calib_bead
 * done on both; c2's highlights from calib_lights): each light's position, its sigma, the
 * second bead's highlight and ray, the gap and angle, c->beads 2; each light's ray_dir
 * becomes bead 1's ray through the lamp (its own kept in ray1_dir) so that the power fit
 * along the rays finds the lamp there. Returns 0, or 1 with c unchanged and note saying why
 * when any light's rays give no lamp or pass too far apart. */
int tb_place(struct calib *c, const struct calib *c2, char *note, size_t notesz);

#endif
