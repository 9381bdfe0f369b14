/* recover.c: crash recovery: scans left unfinished by a daemon that died (seq_mark_interrupted,
 * sequencer.h). */
#include "capture/sequencer.h"

#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"

/* ---- crash recovery -------------------------------------------------------------------- */

int seq_mark_interrupted(const char *root, struct sw_err *err)
{
	DIR *d = opendir(root);
	if (!d) {
		if (errno == ENOENT)
			return 0;
		return sw_err_errno(err, "scan.dir %s", root);
	}
	int marked = 0;
	struct dirent *de;
	while ((de = readdir(d))) {
		if (de->d_name[0] == '.' || !sw_path_is_contained(de->d_name))
			continue;
		char dir[PATH_MAX], path[PATH_MAX];
		if (sw_path_join(dir, sizeof dir, root, de->d_name) ||
		    sw_path_join(path, sizeof path, dir, "scan.json") || !sw_exists(path))
			continue;
		json_t *j;
		struct sw_err e;
		if (sw_json_load(path, &j, &e)) {
			LOG_W("scan %s: %s", de->d_name, e.msg);
			continue;
		}
		char st[32];
		snprintf(st, sizeof st, "%s", json_string_value(json_object_get(j, "status")) ?: "");
		if (!strcmp(st, "capturing") || !strcmp(st, "waiting") || !strcmp(st, "solving")) {
			char msg[160];
			snprintf(msg, sizeof msg, "the daemon stopped (a crash or a kill) while the scan was %s", st);
			json_t *eo = json_object();
			json_object_set_new(eo, "code", json_string("interrupted"));
			json_object_set_new(eo, "message", json_string(msg));
			json_object_set_new(eo, "frames_kept",
					    json_integer((json_int_t)json_array_size(json_object_get(j, "frames"))));
			json_object_set_new(j, "status", json_string("interrupted"));
			json_object_set_new(j, "error", eo);
			if (sw_json_write_atomic(path, j, &e))
				LOG_E("scan %s: marking interrupted: %s", de->d_name, e.msg);
			else {
				LOG_W("scan %s was left %s: marked interrupted", de->d_name, st);
				marked++;
			}
		}
		json_decref(j);
	}
	closedir(d);
	return marked;
}
