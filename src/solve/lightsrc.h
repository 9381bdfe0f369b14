/* lightsrc.h: where a solve of a scan folder takes its light directions from. One rule for
 * `swatch solve`, `swatch check` and swatchd's worker, in this order:
 *   1. scan.json's `lights`;
 *   2. a calib.json named by the caller (`--calib`);
 *   3. the calib.json named by scan.json's `calibration`;
 *   4. SCANDIR/calib.json when it exists (what `swatch calibrate SCANDIR` writes);
 *   5. the chrome sphere in the frames.
 * A file of 2 or 3 that cannot be read, or whose light count differs from the scan's, is an
 * error; the file of 4 was not asked for, so then the sphere is used and a note says why. */
#ifndef SW_LIGHTSRC_H
#define SW_LIGHTSRC_H

#include <stddef.h>

#include "base/err.h"
#include "scan/scan.h"
#include "solve/calib.h"

enum lightsrc_kind {
	LIGHTSRC_SCAN,     /* scan.json's lights */
	LIGHTSRC_FILE,     /* a calib.json: the caller's or scan.json's `calibration` */
	LIGHTSRC_FOUND,    /* SCANDIR/calib.json, found there */
	LIGHTSRC_SPHERE,   /* the chrome sphere in the frames */
};

/* Applies the rule to scan s (calib: the caller's calib.json, NULL none) for nlights frames.
 * For LIGHTSRC_FILE and LIGHTSRC_FOUND, c is loaded from path. When SCANDIR/calib.json is
 * there but not used (scan.json has lights, or the file is unreadable or has another light
 * count), note (may be NULL) says so and why, else it is "". Returns the kind, or -1 with
 * err naming the file (rules 2 and 3 only). */
int lightsrc_find(const struct scan *s, const char *calib, int nlights, struct calib *c,
		  char *path, size_t pathsz, char *note, size_t notesz, struct sw_err *err);

#endif
