/* circle.h: circles through image points: Kasa's algebraic least-squares fit, and the robust
 * search for the circle most points lie on (random triples of points, the circle through
 * each counted by its inliers, then refitted to them). Shared by the calibration's sphere
 * finder (solve/calib.c: the outline of the bead's dark region in the median frame) and the
 * one-frame bead finder (capture/beadfind.c: the dark disc's edge points along rays). */
#ifndef SW_CIRCLE_H
#define SW_CIRCLE_H

/* The circle fitted to the n points (px, py): centre and radius; 0, or -1 when they are
 * degenerate (collinear, fewer than three). */
int circle_fit(const double *px, const double *py, int n, double *cx, double *cy, double *r);

/* How circle_robust searches. */
struct circle_search {
	int tries;          /* random triples drawn */
	unsigned seed;      /* the seed of the LCG that draws them (the same seed, the same triples) */
	double tol;         /* a point within tol of a circle is its inlier */
	double rmin, rmax;  /* a triple's circle counts only with its radius in [rmin, rmax] */
	int hold;           /* 1: and only when it holds (hx, hy) strictly inside */
	double hx, hy;
	int max_outside;    /* >= 0: and only when at most this many points lie tol or more outside it */
	int refits;         /* refits of the best circle to its inliers */
	int refit_all;      /* 1: each refit takes its inliers from all n points; 0: from the last fit's */
};

/* The circle found: votes, the best triple's inliers (0: no triple's circle counted, and the
 * circle is zero); inliers, those of the last refit (votes when no refit held three points). */
struct circle_found {
	double cx, cy, r;
	int votes, inliers;
};

/* The circle most of the n points (px, py) lie on, as s says. Returns 0 with *c, or -1 out of
 * memory (the refits' inliers). */
int circle_robust(const double *px, const double *py, int n, const struct circle_search *s, struct circle_found *c);

#endif
