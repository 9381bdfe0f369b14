/* benchsolve.h: `swatch solve` run in a child by the benches (solve_bench.c, decode_bench.c):
 * its wall time and peak RSS, and the stage times it wrote into material.json. Include after
 * <jansson.h>, <math.h>, <sys/resource.h>, <sys/wait.h>, <unistd.h> and base/fs.h. */
#ifndef SW_BENCHSOLVE_H
#define SW_BENCHSOLVE_H

struct run {
	double wall, rss_bytes;
	double load, calibrate, solve, flatten, finish, preview, export_maps, total; /* timings */
	double page;                              /* timings.page (after total; NAN: not recorded) */
	double export_cpu, page_cpu;              /* timings_cpu.export, .page: CPU s, every thread (NAN: none) */
	double matte, height, tile, export_files; /* finish.timings (NAN: not recorded) */
	int have_finish_split;                    /* finish.timings was there */
	double folder_bytes;                      /* material.json's folder_bytes (NAN: not recorded) */
	int ok;
};

static double num(json_t *o, const char *key)
{
	json_t *v = json_object_get(o, key);
	return json_is_number(v) ? json_number_value(v) : NAN;
}

/* build/swatch solve SCANDIR -o OUTDIR -q (with --no-preview unless preview, and one more
 * option when extra is not NULL: --raw-half) into r. Returns 0 with r->ok, or -1 (said on
 * stderr). */
static int run_solve_exe_with(const char *build, const char *scandir, const char *outdir, int preview,
			      const char *extra, struct run *r)
{
	memset(r, 0, sizeof *r);
	char exe[PATH_MAX + 16];
	snprintf(exe, sizeof exe, "%s/swatch", build);
	fflush(stdout);
	double t0 = sw_now();
	pid_t pid = fork();
	if (pid < 0)
		return -1;
	if (pid == 0) {
		const char *argv[10];
		int n = 0;
		argv[n++] = exe;
		argv[n++] = "solve";
		argv[n++] = scandir;
		argv[n++] = "-o";
		argv[n++] = outdir;
		argv[n++] = "-q";
		if (!preview)
			argv[n++] = "--no-preview";
		if (extra)
			argv[n++] = extra;
		argv[n] = NULL;
		execv(exe, (char *const *)argv);
		fprintf(stderr, "bench: %s: %s\n", exe, strerror(errno));
		_exit(127);
	}
	int status;
	struct rusage ru;
	if (wait4(pid, &status, 0, &ru) != pid)
		return -1;
	r->wall = sw_now() - t0;
	if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
		fprintf(stderr, "bench: swatch solve %s failed (status %d)\n", scandir, status);
		return -1;
	}
	r->rss_bytes = (double)ru.ru_maxrss * 1024.0;
	char path[PATH_MAX + 32];
	snprintf(path, sizeof path, "%s/material.json", outdir);
	json_error_t je;
	json_t *m = json_load_file(path, 0, &je);
	if (!m) {
		fprintf(stderr, "bench: %s: %s\n", path, je.text);
		return -1;
	}
	json_t *t = json_object_get(m, "timings");
	r->load = num(t, "load");
	r->calibrate = num(t, "calibrate");
	r->solve = num(t, "solve");
	r->flatten = num(t, "flatten");
	r->finish = num(t, "finish");
	r->preview = num(t, "preview");
	r->export_maps = num(t, "export");
	r->total = num(t, "total");
	r->page = num(t, "page");
	r->folder_bytes = num(m, "folder_bytes");
	json_t *ct = json_object_get(m, "timings_cpu");
	r->export_cpu = num(ct, "export");
	r->page_cpu = num(ct, "page");
	/* the finish stages (tile branch) time themselves under finish.timings */
	json_t *ft = json_object_get(json_object_get(m, "finish"), "timings");
	r->matte = r->height = r->tile = r->export_files = NAN;
	if (json_is_object(ft)) {
		r->have_finish_split = 1;
		r->matte = num(ft, "matte_s");
		r->height = num(ft, "height_s");
		r->tile = num(ft, "tile_s");
		r->export_files = num(ft, "export_s");
	}
	json_decref(m);
	r->ok = 1;
	return 0;
}

#endif
