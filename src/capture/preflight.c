/* preflight.c: what a scan checks before the first shutter (preflight.h). */
#include "capture/preflight.h"
#include "capture/testshot.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"
#include "solve/calib.h"

/* ---- pre-flight ------------------------------------------------------------------------ */

int seq_check_scan_dir(const char *dir, struct sw_err *err)
{
	if (!dir[0])
		return sw_err_set(err, "scan.dir is not set");
	if (sw_mkdir_p(dir, 0755, err))
		return sw_err_prefix(err, "scan.dir");
	struct stat st;
	if (stat(dir, &st) < 0)
		return sw_err_errno(err, "scan.dir %s", dir);
	if (!S_ISDIR(st.st_mode))
		return sw_err_set(err, "scan.dir %s is not a directory", dir);
	/* what a scan does first: a file created in it (permissions, a read-only mount, /proc) */
	char probe[PATH_MAX];
	if (snprintf(probe, sizeof probe, "%s/.swatchd-probe-XXXXXX", dir) >= (int)sizeof probe)
		return sw_err_set(err, "scan.dir %s: path too long", dir);
	int fd = mkstemp(probe);
	if (fd < 0)
		return sw_err_errno(err, "scan.dir %s is not writable: creating a file in it", dir);
	close(fd);
	unlink(probe);
	return 0;
}

void seq_space_needed(const struct cam_frame_info *fi, int shots, int perforated, double *frames,
		      double *maps)
{
	double px = (double)fi->w * (double)fi->h;
	/* a shot's files, else a 16-bit RGB PNG stored (the largest a frame file gets) */
	double shot = fi->file_bytes > 0 ? fi->file_bytes : px * 6 + 4096;
	*frames = shot * shots;
	/* the maps uncompressed (what compression saves depends on the fabric): albedo and
	 * normal 6 bytes a pixel, height 2, confidence 1, alpha 2 and the base colour 8 when
	 * perforated; the tile and the material files are small beside them */
	*maps = px * (6 + 6 + 2 + 1 + (perforated ? 2 + 8 : 0)) + (1 << 20);
}

int seq_check_space(const char *dir, const struct cam_frame_info *fi, int shots, int perforated,
		    struct sw_err *err)
{
	double frames, maps;
	seq_space_needed(fi, shots, perforated, &frames, &maps);
	struct statvfs vs;
	if (statvfs(dir, &vs) < 0)
		return sw_err_errno(err, "scan.dir %s: free space", dir);
	double avail = (double)vs.f_bavail * (double)vs.f_frsize, need = (frames + maps) * 1.1;
	if (avail >= need)
		return 0;
	return sw_err_set(err, "scan.dir %s has %.1f MB free; this scan needs about %.1f MB: %d frames of "
			  "%dx%d (%.1f MB) and their maps (%.1f MB), with 10%% to spare: free some space "
			  "or point scan.dir at a larger disk", dir, avail / 1e6, need / 1e6, shots, fi->w,
			  fi->h, frames / 1e6, maps / 1e6);
}

/* The rig's calibration, when the scan will use it (apply_calibration), must have a light
 * per light of the rig: else the solve fails, after the whole capture. */
static int check_calibration(const struct seq_opts *o, const struct lights *l, const struct camera *c,
			     struct sw_err *err)
{
	if (o->kind != SEQ_SCAN || o->use_sphere || !sw_exists(o->calibration))
		return 0;
	const json_t *sl = c && json_is_object(c->scene) ? json_object_get(c->scene, "lights") : NULL;
	if (json_is_array(sl) && json_array_size(sl) == (size_t)l->count)
		return 0; /* the scan carries its lights (apply_scene) */
	struct calib *cal = sw_xcalloc(1, sizeof *cal);
	int rc = 0;
	if (calib_load(o->calibration, cal, err))
		rc = sw_err_prefix(err, "calibration.file");
	else if (cal->n != l->count)
		rc = sw_err_set(err, "calibration %s has %d lights but the rig has %d (lights.count): "
				"calibrate again (swatchctl calibrate), or set lights.count to the rig's lights",
				o->calibration, cal->n, l->count);
	free(cal);
	return rc;
}

/* Everything that can be known before the first shutter: scan.dir (checked at each scan: a
 * disk may have gone), the plan, the calibration the scan will use, the camera (there, its
 * settings usable: the backend's prepare) and that it can take every planned shot (the mock
 * camera's replay has its frames). Returns the plan's length, or -1 with err and code (io,
 * rig). Nothing is created or switched. */
int seq_preflight(const struct seq_opts *o, struct lights *l, struct camera *c, struct seq_shot *shots,
		     const char **code, struct sw_err *err)
{
	*code = "io";
	if (seq_check_scan_dir(o->scan_root, err))
		return -1;
	*code = "rig";
	int n = seq_plan(o, l, shots, SEQ_SHOTS_MAX, err);
	if (n < 0)
		return -1;
	if (check_calibration(o, l, c, err))
		return -1;
	if (camera_prepare(c, err))
		return sw_err_prefix(err, "camera");
	/* room for the frames and the maps, when the camera tells their size (else the
	 * export's own errors, ENOSPC named, are what stops a full disk) */
	struct cam_frame_info fi;
	struct sw_err ferr;
	if (!o->check_space) {
		LOG_D("pre-flight: scan.check_space is off");
	} else if (camera_frame_info(c, &fi, &ferr) == 0) {
		if (seq_check_space(o->scan_root, &fi, n, o->perforated, err)) {
			*code = "io";
			return -1;
		}
	} else {
		LOG_W("pre-flight: no free-space check for this scan: %s", ferr.msg);
	}
	for (int i = 0; i < n; i++) {
		struct cam_shot cs = {
			.role = scan_role_name(shots[i].role),
			.light = shots[i].light,
			.backdrop = shots[i].bd ? scan_backdrop_name(shots[i].bd) : NULL,
			.index = i,
		};
		if (camera_can_shoot(c, &cs, err))
			return sw_err_prefix(err, "capture %d of %d", i + 1, n);
	}
	if (o->preflight_shot && o->kind == SEQ_SCAN) {
		/* scan.preflight: one frame under light 0, all off again, nothing kept */
		struct testshot t;
		char msg[512];
		if (testshot_take(l, c, 0, o->fc.saturation, o->focal_px, &t, err))
			return sw_err_prefix(err, "pre-flight test shot");
		if (testshot_clips(&t, 0, o->preflight_max_clipped, msg, sizeof msg)) {
			sw_err_set(err, "pre-flight: %s", msg);
			return -1;
		}
	}
	return n;
}
