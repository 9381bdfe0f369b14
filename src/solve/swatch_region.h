/* swatch_region.h: where the swatch lies in the frame when the scan has no mask (a swatchd
 * scan: the camera knows nothing of it), found from the relief: woven or knitted fabric has
 * it, the table, the cards around the swatch and its shadows beside it are flat
 * (docs/MAPS.md "Tile"). The tile is searched and cut inside it. */
#ifndef SW_SWATCH_REGION_H
#define SW_SWATCH_REGION_H

#include <jansson.h>

#include "base/err.h"
#include "img/img.h"

struct swatch_region {
	int found;          /* 1: mask holds the region found */
	int fills;          /* 1: nothing stands out (the swatch fills the frame, or nothing has
	                     * relief): mask holds the frame but the bead's disc */
	int box[4];         /* x, y, w, h of the region in pixels (found) */
	double fraction;    /* the region's share of the frame (found) */
	double decades;     /* how far the relief's energy on the swatch lies above the rest's,
	                     * in powers of ten (the two classes' mean log energies) */
	double cell_px;     /* the side of the cells the energy is judged in */
	int lattice_vectors; /* the relief's lattice vectors the repeat was judged at (0: none) */
	char why[160];      /* in words: what was found, or why nothing */
};

/* Finds the swatch in the normal map n (F32, 3 channels): the energy of the normals'
 * differences over a short lag, averaged in cells and smoothed, split in two classes on a
 * log scale (Otsu); the swatch is the largest 4-connected part of the cells within half a
 * power of ten of the upper class's median where the relief also repeats (given nv of its
 * lattice vectors, in pixels: the difference at each vector under 0.35 of that at its half),
 * its holes filled and its edge pulled in by the smoothing's sigma (half of it with the
 * repeat). The bead's disc (bead: x, y, radius in pixels; radius <= 0: none) takes no part.
 * When the classes lie less than a power of ten apart, fills is 1 and the mask is the frame
 * but the bead; when the region holds less than a tenth of the frame, found and fills are 0
 * and mask is left empty. mask (F32, 1 channel, 1 inside; img_free it) is filled when found
 * or fills. threads: 0 every core. Returns 0, or -1 with err (out of memory, n not a
 * normal map). */
int swatch_region_find(const struct img *n, const double bead[3], const double lattice[][2], int nv,
		       int threads, struct img *mask, struct swatch_region *out, struct sw_err *err);

/* swatch_region_find with the relief's own lattice: tile_find_lattice over the whole frame of
 * n (the table is flat: it adds nothing to the normals' autocorrelation), which tells the
 * weave from what merely has relief. What a maskless solve cuts its tile in and a maskless
 * `swatch check` compares in. The same returns; err says "swatch region: ..." when the
 * lattice search fails. */
int swatch_region_of(const struct img *n, const double bead[3], int threads, struct img *mask,
		     struct swatch_region *out, struct sw_err *err);

/* material.json's and check.json's "swatch_region": from ("relief", "frame" or "none"), why,
 * decades, cell_px, repeat, and box_px and fraction when there is a region. */
json_t *swatch_region_json(const struct swatch_region *r);

#endif
