/* specfree.h: normals of a shiny swatch from the part of its colour a highlight cannot touch
 * (the dichromatic model). A dielectric's specular lobe (a satin's glint, a twill's sheen)
 * reflects the lamp's colour, white in a white-balanced frame, while the diffuse reflects the
 * yarn's: each sample is I_k = D_k rho + S_k (1, 1, 1). Its component orthogonal to white,
 * c_k = |I_k - (I_k . w) w| with w = (1, 1, 1) / sqrt 3, is D_k |rho_perp|: Lambertian
 * shading times a constant, whatever S_k is. Where a pixel's colour holds enough of it
 * (c over luminance summed over its lights at least SF_CHROMA), its normal is the least
 * squares of the c_k, over the lights it uses (not saturated, c_k above shadow x its
 * brightest), and its albedo the part orthogonal to white per channel against that shading
 * plus the white part the least specular of its lights gives (the second lowest
 * (I_k . w / sqrt 3) / shading: a highlight only adds to it).
 *
 * It runs only on a shiny swatch: on a matte one c is noisier than the luminance (three
 * channels differenced) and interreflection in the weave's valleys is more saturated than
 * the direct light, so its normals there are worse (plain-plaid 1.2 -> 1.8 deg in the
 * colourful pixels with the true lights). Shiny is measured (sf_white_share): in 8 x 8 px
 * blocks of the mask whose colour qualifies, each light's summed luminance L_k and c_k; a
 * Lambertian block has one L_k / c_k for every light, a specular one more white under the
 * lights whose mirror direction its facets face; the share of L that is above the second
 * lowest ratio, the median over the blocks, is the swatch's white share. On the rendered
 * scenes: satin-silk 0.13 (its JPEG 0.12), twill-stripe 0.040 (0.042), plain-plaid 0.004
 * (0.010), jersey-knit 0.003 (0.012); SF_GATE is 0.025. */
#ifndef SW_SPECFREE_H
#define SW_SPECFREE_H

#include <math.h>
#include <stdint.h>

#include "base/err.h"
#include "img/img.h"
#include "solve/frames.h"
#include "solve/photometric.h"

#define SF_CHROMA 1.0   /* a pixel's sum of c_k over its sum of luminance, to be solved from c */
#define SF_BLOCK_CHROMA 0.5 /* a block's, to count in the white share */
#define SF_GATE 0.025   /* the white share over which the swatch is shiny */
#define SF_MIN_BLOCKS 16
/* The white share over which the lamps' shading fit (nearlight.c) reads the colour, not the
 * luminance: a lobe that strong reads as falloff (satin-silk 0.13: lamps 58 mm off from the
 * luminance, 3.7 from the colour), while a sheen's is slight and the colour noisier
 * (twill-stripe 0.040: 4.2 mm from the luminance, 3.3 from the colour, its JPEG's 4.2 and 5.3) */
#define SF_SHADING_GATE 0.06

struct sf_opts {
	double shadow;  /* the solve's shadow rejection (ps_opts.shadow) */
	double chroma;  /* 0: SF_CHROMA (the white share's blocks: SF_BLOCK_CHROMA) */
	double gate;    /* 0: SF_GATE */
	int threads;    /* 0: every core */
	uint8_t *solved; /* NULL, or w*h bytes written: 1 where the pixel was solved from its
			  * colour (its normal and albedo then predict its diffuse part whole:
			  * lobe_fit_opts.diffuse), else 0 */
};

struct sf_stats {
	double white_share; /* the median block's (-1 when too few blocks qualify) */
	long blocks;        /* blocks it is the median of */
	int shiny;          /* white_share > gate: the normals were solved again */
	long pixels;        /* pixels solved from their colour */
};

/* Pixel i under light k: its luminance and c, the norm of its colour's part orthogonal to
 * white; returns 0 (and sets neither) when saturated. */
static inline int sf_sample(const struct ps_frames *f, int k, size_t i, double *lum, double *c)
{
	if (ps_sample_sat(f, k, i))
		return 0;
	double r = ps_sample(f, k, 0, i), g = ps_sample(f, k, 1, i), b = ps_sample(f, k, 2, i);
	double s = r + g + b, q = r * r + g * g + b * b - s * s / 3.0;
	*lum = 0.2126 * r + 0.7152 * g + 0.0722 * b;
	*c = q > 0 ? sqrt(q) : 0;
	return 1;
}

/* The white share of f inside mask (NULL: all); *blocks the blocks it is over. Returns -1
 * when fewer than SF_MIN_BLOCKS qualify (too little colour to tell). */
double sf_white_share(const struct ps_frames *f, const float *mask, double chroma, long *blocks);

/* Measures the white share and, when the swatch is shiny, solves each pixel of enough colour
 * again from its colour's part orthogonal to white, rewriting normal and albedo there
 * (ps_solve_into's outputs, in the solve's own light model L; conf is left as it is).
 * Returns 0, or -1 with err (sizes that do not match). */
int sf_solve(const struct ps_frames *f, const struct ps_lights *L, const float *mask, const struct sf_opts *o,
	     struct img *normal, struct img *albedo, struct sf_stats *st, struct sw_err *err);

#endif
