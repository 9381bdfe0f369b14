/* page.h: the material's results page, index.html in the material folder: one self-contained
 * file (every image embedded at viewing size as a data: URI, no network, no server) with the
 * maps side by side, the preview, the relighting check's figure for each light (when `swatch
 * check` has run), the tile shown 3 x 3, the key figures of material.json, and a WebGL viewer
 * where the light is dragged over the tiled material (docs/MAPS.md "Results page"). */
#ifndef SW_PAGE_H
#define SW_PAGE_H

#include <jansson.h>

#include "base/err.h"

struct material;

/* Writes dir/index.html from the material folder dir: mj is its material.json (NULL: read
 * from dir), scandir the scan folder (NULL: dir/..) whose check/check.json and check.png give
 * the relighting check when present. Returns 0, or -1 with err naming the file at fault. */
int page_write(const char *dir, const json_t *mj, const char *scandir, struct sw_err *err);

/* page_write with the full-frame maps the solve holds (m, NULL: none): the page's images of
 * albedo.png, normal.png, height.png, confidence.png and alpha.png are made from m as those
 * files encode it, on threads threads (0: every core), not read back from the folder (a 24 MP
 * map is 50 to 300 MB of PNG); every other image (the tile's, the preview) from its file.
 * m's maps must be the ones written into dir. */
int page_write_maps(const char *dir, const json_t *mj, const char *scandir, const struct material *m,
		    int threads, struct sw_err *err);

#endif
