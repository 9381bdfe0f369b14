/* lightsrc.c: see lightsrc.h. */
#include "solve/lightsrc.h"

#include <stdio.h>
#include <string.h>

#include "base/fs.h"

int lightsrc_find(const struct scan *s, const char *calib, int nlights, struct calib *c,
		  char *path, size_t pathsz, char *note, size_t notesz, struct sw_err *err)
{
	char found[PATH_MAX + 16];
	char dummy[1];
	if (!note) {
		note = dummy;
		notesz = sizeof dummy;
	}
	note[0] = '\0';
	path[0] = '\0';
	memset(c, 0, sizeof *c);
	snprintf(found, sizeof found, "%s/calib.json", s->dir);
	int have_found = sw_exists(found);
	if (s->has_lights) {
		if (have_found && !calib && !s->calibration[0])
			snprintf(note, notesz, "%s not used: scan.json has its own lights", found);
		return LIGHTSRC_SCAN;
	}
	if (calib || s->calibration[0]) {
		if (calib)
			snprintf(path, pathsz, "%s", calib);
		else if (s->calibration[0] == '/')
			snprintf(path, pathsz, "%s", s->calibration);
		else
			scan_path(s, s->calibration, path, pathsz);
		if (calib_load(path, c, err))
			return -1;
		if (c->n != nlights)
			return sw_err_set(err, "%s has %d lights but the scan has %d", path, c->n, nlights);
		return LIGHTSRC_FILE;
	}
	if (!have_found)
		return LIGHTSRC_SPHERE;
	struct sw_err e = { { 0 }, 0 };
	if (calib_load(found, c, &e)) {
		snprintf(note, notesz, "%s not used (%s): light directions from the chrome sphere", found, e.msg);
	} else if (c->n != nlights) {
		snprintf(note, notesz, "%s not used: it has %d lights but the scan has %d frames of "
			 "lights; light directions from the chrome sphere", found, c->n, nlights);
	} else {
		snprintf(path, pathsz, "%s", found);
		return LIGHTSRC_FOUND;
	}
	memset(c, 0, sizeof *c);
	return LIGHTSRC_SPHERE;
}
