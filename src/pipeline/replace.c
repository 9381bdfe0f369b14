/* replace.c: solving into a new material folder and swapping it with the old one. */
#include "pipeline/replace.h"

#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <limits.h>
#include <stdio.h>
#include <string.h>

#include "base/fs.h"

static int remove_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	return remove(path) < 0 && errno != ENOENT ? -1 : 0;
}

int solve_remove_tree(const char *path, struct sw_err *err)
{
	if (!sw_exists(path))
		return 0;
	if (nftw(path, remove_one, 16, FTW_DEPTH | FTW_PHYS) < 0) {
		sw_err_set(err, "removing %s: %s", path, strerror(errno));
		return -1;
	}
	return 0;
}

int solve_scan_replace(const char *scandir, const struct solve_opts *o, struct solve_result *res,
		       struct sw_err *err)
{
	char fresh[PATH_MAX], mat[PATH_MAX];
	struct sw_err e2 = { 0 };
	memset(res, 0, sizeof *res);
	if (sw_path_join(fresh, sizeof fresh, scandir, SOLVE_NEW_DIR) ||
	    sw_path_join(mat, sizeof mat, scandir, "material")) {
		sw_err_set(err, "%s: path too long", scandir);
		return -1;
	}
	if (solve_remove_tree(fresh, err))
		return -1;
	struct solve_opts so = *o;
	so.outdir = fresh;
	if (solve_scan(scandir, &so, res, err)) {
		solve_remove_tree(fresh, &e2);
		return -1;
	}
	/* material.json is written last: the new folder is whole; now one rename swaps them */
	int had = sw_exists(mat);
	int rc = had ? renameat2(AT_FDCWD, fresh, AT_FDCWD, mat, RENAME_EXCHANGE) : rename(fresh, mat);
	if (rc) {
		sw_err_set(err, "putting the new material %s in place of %s: %s", fresh, mat, strerror(errno));
		solve_result_free(res);
		solve_remove_tree(fresh, &e2);
		return -1;
	}
	/* fresh now holds the old material */
	if (had && solve_remove_tree(fresh, &e2))
		json_array_append_new(json_object_get(res->material, "warnings"),
				      json_sprintf("the old material was replaced but not all removed: %s", e2.msg));
	if (!realpath(mat, res->material_dir))
		snprintf(res->material_dir, sizeof res->material_dir, "%s", mat);
	return 0;
}
