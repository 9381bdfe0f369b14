/* preflight.h: what can be known before the first shutter of a scan (preflight.c; the
 * sequencer's, seq_begin). */
#ifndef SW_PREFLIGHT_H
#define SW_PREFLIGHT_H

#include "base/err.h"
#include "capture/sequencer.h"
#include "rig/rig.h"

/* scan.dir (checked at each scan: a disk may have gone), the plan (into shots, at most
 * SEQ_SHOTS_MAX), the calibration the scan will use, the camera (there, its settings usable:
 * the backend's prepare) and that it can take every planned shot (the mock camera's replay
 * has its frames); with o->preflight_shot (scan.preflight) a test shot under light 0 that
 * must not clip the swatch (testshot.h; the light is switched off again, nothing kept).
 * Returns the plan's length, or -1 with err and *code ("io" or "rig"). Nothing is created,
 * and no light switched but for that test shot. */
int seq_preflight(const struct seq_opts *o, struct lights *l, struct camera *c, struct seq_shot *shots,
		  const char **code, struct sw_err *err);

#endif
