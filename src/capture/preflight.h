/* preflight.h: what can be known before the first shutter of a scan (preflight.c; the
 * sequencer's, seq_begin). */
#ifndef SW_PREFLIGHT_H
#define SW_PREFLIGHT_H

#include "base/err.h"
#include "capture/sequencer.h"
#include "rig/rig.h"

/* The bytes a scan of `shots` shots of fi's frames writes: its frames and its material
 * folder's maps at most (uncompressed). */
void seq_space_needed(const struct cam_frame_info *fi, int shots, int perforated, double *frames,
		      double *maps);
/* 0 when dir's file system has room for them and a tenth more; else -1 with err giving the
 * free and the needed megabytes, the frames' count and size. */
int seq_check_space(const char *dir, const struct cam_frame_info *fi, int shots, int perforated,
		    struct sw_err *err);

/* scan.dir (checked at each scan: a disk may have gone), the plan (into shots, at most
 * SEQ_SHOTS_MAX), the calibration the scan will use, the camera (there, its settings usable:
 * the backend's prepare), room in scan.dir for the frames and maps (when the camera tells
 * its frames' size and scan.check_space is on: seq_check_space) and that it can take every
 * planned shot (the mock camera's replay has its frames); with o->preflight_shot
 * (scan.preflight) a test shot under light 0 that must not clip the swatch (testshot.h; the
 * light is switched off again, nothing kept). Returns the plan's length, or -1 with err and
 * *code ("io" or "rig"). Nothing is created, and no light switched but for that test shot. */
int seq_preflight(const struct seq_opts *o, struct lights *l, struct camera *c, struct seq_shot *shots,
		  const char **code, struct sw_err *err);

#endif
