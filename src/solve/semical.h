/* semical.h: the lamps' relative powers (and their distances along the rays from the bead)
 * from a swatch that is not flat: semi-calibrated photometric stereo, the powers and the
 * normals solved together.
 *
 * A cell of a few pixels, every light lighting it (no attached shadow, nothing saturated),
 * sees z_k = E_k b . l_k with b = rho n (the cell's mean: the model is linear in b) and
 * l_k = (P_k - X) / |P_k - X|^3 |P_k - X_c|^2 (the falloff, relative to the swatch centre's).
 * With d_k = 1 / E_k every cell gives d_k z_k = b . l_k, linear in (d, b): b eliminated, d is
 * the eigenvector of the smallest eigenvalue of
 *     Q = sum_p diag(z_p) (I - L_p (L_p^T L_p)^-1 L_p^T) diag(z_p) / |z_p|^2,
 * closed form (no alternation to a biased fixed point), up to one scale (mean 1). The
 * eigenvalue is what no choice of powers explains; the lamps' distances along their rays are
 * where it is least. Cells whose own residual is far above the others' (a glint, a cast
 * shadow, interreflection) are dropped. On a flat swatch every b is the same and only the
 * light vectors' change across it (the lamps' nearness) tells the powers, which the noise
 * swamps (a small gap to the next eigenvalue); nearlight.c keeps its flat fit there, whose
 * prior is then right, and asks this only of a swatch that tilts. The eigenvalue's minimum
 * is biased by what the model lacks (the fold's height, the lobe), so the sigmas it gives
 * are lower bounds: nonflat-unequal's lamps come 3 to 10 mm off at 0.3 mm sigma. */
#ifndef SW_SEMICAL_H
#define SW_SEMICAL_H

#include "base/err.h"
#include "solve/calib.h"
#include "solve/frames.h"
#include "solve/nearlight.h"

struct sc_report {
	int cells;          /* cells used (after the robust pass) */
	double ev0;         /* the smallest eigenvalue over the cells (mean residual per cell) */
	double gap;         /* the next eigenvalue over it */
	double moved_mm;    /* the largest move of a lamp along its ray */
};

/* Gives c's lamps (placed: c->point, positions on their rays) their powers from the swatch's
 * frames f inside mask (NULL all; the bead left out), and with fit_distances also their
 * distances along the rays (sigma from the eigenvalue's curvature). Returns 0 and sets c's
 * position, power, position_sigma_mm, dir and intensity (nl_at_ref at g->ref); 1 when the
 * frames cannot tell (fewer than 4 lamps, too few usable cells, a small gap: a flat swatch),
 * c untouched and why in note; -1 with err on bad input. */
int sc_fit(struct calib *c, const struct nl_geom *g, const struct ps_frames *f, const float *mask,
	   int fit_distances, struct sc_report *rep, char *note, size_t notesz, struct sw_err *err);

#endif
