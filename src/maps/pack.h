/* pack.h: a material folder packed into one file to send (`swatch export`): a binary glTF
 * (GLB) with its buffer and every texture embedded, or a ZIP of the glTF, the MaterialX
 * document, material.json and every texture they name (docs/MAPS.md "Export"). */
#ifndef SW_PACK_H
#define SW_PACK_H

#include "base/err.h"

/* Writes out (a .glb) from dir/material.gltf: its buffers (data: URIs or files) and images
 * (files relative to dir, PNG or JPEG) in the one BIN chunk, the JSON pointing at them
 * through bufferViews. Returns 0, or -1 with err naming the file or reference at fault (no
 * partial file is left). */
int pack_glb(const char *dir, const char *out, struct sw_err *err);
/* Writes out (a .zip): material.gltf, material.mtlx, material.json and every file their
 * images and MaterialX filename inputs name, at the same relative paths, deflated (level
 * 1..9; 0 stores). A referenced file that is missing, or a reference leaving dir, is an error
 * naming it. */
int pack_zip(const char *dir, const char *out, int level, struct sw_err *err);

#endif
