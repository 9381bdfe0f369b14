/* solve_all.h: `swatch solve --all DIR`: every scan folder in DIR solved again, N at a time,
 * each material replaced atomically (pipeline/replace.h); a progress bar on a terminal and a
 * summary of what failed and why. */
#ifndef SW_SOLVE_ALL_H
#define SW_SOLVE_ALL_H

#include "pipeline/pipeline.h"

/* Solves the scans (folders with a scan.json, not hidden) of dir, in name order, jobs at a
 * time; failed_only: only those without a whole material (no material/material.json). o's
 * threads are shared among the jobs when 0. Returns 0 when every one solved, 1 when one
 * failed or none was found, with the summary on stdout and the progress on stderr. */
int solve_all(const char *dir, const struct solve_opts *o, int failed_only, int jobs, int quiet);

#endif
