/* fabgen.h: procedural fabric maps of known repeat for the tile, matte and height tests: a
 * plain or 2/2 twill weave of round threads at any angle, or a jersey knit (V-shaped loops on
 * wales and courses); an optional colour pattern (a plaid, stripes along one axis, a two-colour
 * check, or a print of random blobs that does not repeat) and holes at the thread gaps, with
 * their truth (lattice, height, alpha). This is our own model, not a measurement. */
#ifndef SW_TEST_FABGEN_H
#define SW_TEST_FABGEN_H

#include "maps/material.h"

enum fab_weave { FAB_PLAIN, FAB_TWILL, FAB_KNIT };

struct fab_spec {
	int w, h;
	double period;     /* thread pitch in pixels */
	double angle_deg;  /* the weave's rotation in image coordinates */
	enum fab_weave weave;
	int plaid;         /* colour repeat in threads along both axes, 0 none */
	int stripe_x, stripe_y; /* colour repeat in threads (knit: wales, courses) along x or y
	                         * alone (override plaid on their axis) */
	int check;         /* woven: a two-colour check of check threads a block (repeat 2 * check) */
	int printed;       /* the colour pattern printed on: the albedo is the pattern alone (the
	                    * weave does not show in it) */
	int print;         /* random colour blobs all over: no repeat */
	double course;     /* knit: course height in pixels (default 0.8 period) */
	double amp;        /* thread height in pixels */
	double noise;      /* Gaussian noise sigma added to albedo and normal components */
	int holes;         /* 1: holes between the threads; m->alpha holds their truth */
	unsigned seed;
};

/* Fills m (albedo, normal, confidence, alpha when holes) and, when not NULL, the truth height
 * (1 channel, pixels) and the primitive lattice basis in pixels (lat[0], lat[1]): the common
 * lattice of the weave and its colour pattern (with a print: the weave's). Returns 0. */
int fab_make(const struct fab_spec *s, struct material *m, struct img *height, double lat[2][2]);

/* Gaussian noise with a small deterministic generator. */
double fab_gauss(unsigned *state);

/* 1 when the basis (a, b) spans the lattice of (ta, tb) with every vector within tol
 * (relative) of a truth lattice vector; prints why not. */
int fab_same_lattice(const double a[2], const double b[2], const double ta[2], const double tb[2], double tol);
/* 1 when v is within tol (relative) of a vector of the truth lattice. */
int fab_on_lattice(const double v[2], const double ta[2], const double tb[2], double tol);

#endif
