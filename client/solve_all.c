/* solve_all.c: many scan folders solved, N at a time, with a progress bar and a summary. */
#include "solve_all.h"

#include <dirent.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "base/fs.h"
#include "pipeline/replace.h"

struct one {
	char name[NAME_MAX + 1];
	char dir[PATH_MAX];
	int rc;                   /* 0 solved, -1 failed */
	struct sw_err err;
	double residual;
	int warnings;
};

struct batch {
	struct one *scans;
	int n;
	const struct solve_opts *o;
	pthread_mutex_t lock;
	int next, done, failed;
	int bar;                  /* stderr is a terminal */
	int quiet;
};

static void draw(struct batch *b, const char *last)
{
	if (b->quiet)
		return;
	if (!b->bar) {
		if (b->done)
			fprintf(stderr, "%d/%d %s\n", b->done, b->n, last);
		return;
	}
	int width = 30, fill = b->n ? width * b->done / b->n : width;
	char bar[64];
	for (int i = 0; i < width; i++)
		bar[i] = i < fill ? '#' : '.';
	bar[width] = '\0';
	fprintf(stderr, "\r\033[K[%s] %d/%d solved%s%.0d%s  %s", bar, b->done, b->n, b->failed ? ", " : "",
		b->failed, b->failed ? " failed" : "", last);
}

static void *worker(void *arg)
{
	struct batch *b = arg;
	for (;;) {
		pthread_mutex_lock(&b->lock);
		int i = b->next < b->n ? b->next++ : -1;
		pthread_mutex_unlock(&b->lock);
		if (i < 0)
			return NULL;
		struct one *s = &b->scans[i];
		struct solve_result res;
		s->rc = solve_scan_replace(s->dir, b->o, &res, &s->err);
		if (s->rc == 0) {
			s->residual = json_number_value(json_object_get(json_object_get(res.material, "residual"),
									"relative_rms_median"));
			s->warnings = (int)json_array_size(json_object_get(res.material, "warnings"));
			solve_result_free(&res);
		}
		pthread_mutex_lock(&b->lock);
		b->done++;
		b->failed += s->rc != 0;
		char what[PATH_MAX + 16];
		snprintf(what, sizeof what, "%s %s", s->name, s->rc ? "FAILED" : "ok");
		draw(b, what);
		pthread_mutex_unlock(&b->lock);
	}
}

static int by_name(const void *a, const void *b)
{
	return strcmp(((const struct one *)a)->name, ((const struct one *)b)->name);
}

int solve_all(const char *dir, const struct solve_opts *o, int failed_only, int jobs, int quiet)
{
	DIR *d = opendir(dir);
	if (!d) {
		fprintf(stderr, "swatch solve: --all %s: cannot read the folder: %m\n", dir);
		return 1;
	}
	struct batch b = { .o = NULL, .quiet = quiet };
	int cap = 0, skipped = 0;
	struct dirent *de;
	while ((de = readdir(d))) {
		char p[PATH_MAX], mj[PATH_MAX];
		if (de->d_name[0] == '.')
			continue;
		snprintf(p, sizeof p, "%s/%s/scan.json", dir, de->d_name);
		if (!sw_exists(p))
			continue;
		snprintf(mj, sizeof mj, "%s/%s/material/material.json", dir, de->d_name);
		if (failed_only && sw_exists(mj)) {
			skipped++;
			continue;
		}
		if (b.n == cap) {
			struct one *ns = realloc(b.scans, (size_t)(cap = cap ? 2 * cap : 32) * sizeof *ns);
			if (!ns) {
				closedir(d);
				free(b.scans);
				fprintf(stderr, "swatch solve: out of memory\n");
				return 1;
			}
			b.scans = ns;
		}
		struct one *s = &b.scans[b.n++];
		memset(s, 0, sizeof *s);
		snprintf(s->name, sizeof s->name, "%s", de->d_name);
		snprintf(s->dir, sizeof s->dir, "%s/%s", dir, de->d_name);
	}
	closedir(d);
	if (b.n == 0) {
		printf("no scan to solve in %s%s\n", dir, skipped ? " (every scan has a whole material; drop --failed to solve them again)" : "");
		free(b.scans);
		return skipped ? 0 : 1;
	}
	qsort(b.scans, (size_t)b.n, sizeof *b.scans, by_name);
	if (jobs < 1)
		jobs = 1;
	if (jobs > b.n)
		jobs = b.n;
	/* the cores shared among the jobs, unless --threads said how many each */
	struct solve_opts so = *o;
	if (so.threads == 0) {
		long cores = sysconf(_SC_NPROCESSORS_ONLN);
		so.threads = cores > jobs ? (int)(cores / jobs) : 1;
	}
	b.o = &so;
	b.bar = isatty(STDERR_FILENO);
	pthread_mutex_init(&b.lock, NULL);
	draw(&b, "");
	pthread_t th[64];
	int started = 0;
	for (int i = 0; i < jobs && i < 64; i++)
		if (pthread_create(&th[i], NULL, worker, &b) == 0)
			started++;
	if (started == 0)
		worker(&b);
	for (int i = 0; i < started; i++)
		pthread_join(th[i], NULL);
	pthread_mutex_destroy(&b.lock);
	if (b.bar && !quiet)
		fprintf(stderr, "\n");
	printf("%d scan%s in %s: %d solved, %d failed%s", b.n, b.n == 1 ? "" : "s", dir, b.n - b.failed, b.failed,
	       skipped ? "" : "\n");
	if (skipped)
		printf(" (%d with a whole material skipped: --failed)\n", skipped);
	for (int i = 0; i < b.n; i++) {
		struct one *s = &b.scans[i];
		if (s->rc)
			printf("  FAILED %s: %s\n", s->name, s->err.msg);
		else if (!quiet)
			printf("  ok     %s: relative residual median %.4f%s%.0d%s\n", s->name, s->residual,
			       s->warnings ? ", " : "", s->warnings, s->warnings ? (s->warnings == 1 ? " warning" : " warnings") : "");
	}
	int rc = b.failed ? 1 : 0;
	free(b.scans);
	return rc;
}
