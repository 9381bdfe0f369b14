/* replace.h: a solve that replaces a scan's material atomically (swatchd's `resolve`, `swatch
 * solve --all`): the new material is written beside the old one and the two folders swap in
 * one rename once the new one is whole; a failed solve leaves the old one as it was. */
#ifndef SW_REPLACE_H
#define SW_REPLACE_H

#include "pipeline/pipeline.h"

/* The folder a new material is solved into, inside the scan folder (hidden: not a map). */
#define SOLVE_NEW_DIR ".material.new"

/* Solves scandir into SCANDIR/.material.new (o->outdir is ignored; a leftover of an earlier
 * run is removed first), then swaps it with SCANDIR/material (renameat2 RENAME_EXCHANGE, or a
 * rename when there was none) and removes the old material. Returns 0 with res filled
 * (res->material_dir is SCANDIR/material), or -1 with err; on failure SCANDIR/material is
 * untouched and the partial new folder removed. */
int solve_scan_replace(const char *scandir, const struct solve_opts *o, struct solve_result *res,
		       struct sw_err *err);
/* Removes a folder and everything in it (no symlink followed). Returns 0 (also when absent),
 * or -1 with err. */
int solve_remove_tree(const char *path, struct sw_err *err);

#endif
