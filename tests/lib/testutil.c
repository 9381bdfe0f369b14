/* testutil.c: see testutil.h. */
#include "testutil.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base/fs.h"

const char *tu_tmpdir(const char *tag)
{
	static char path[PATH_MAX];
	static int n;
	const char *base = getenv("SWATCH_TMP");
	snprintf(path, sizeof path, "%s/%s-%d-%d", base && *base ? base : "/tmp", tag, (int)getpid(), n++);
	struct sw_err err;
	if (sw_mkdir_p(path, 0755, &err)) {
		fprintf(stderr, "tu_tmpdir: %s\n", err.msg);
		abort();
	}
	return path;
}

void tu_write(const char *dir, const char *name, const void *data, size_t len)
{
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/%s", dir, name);
	char *slash = strrchr(path, '/');
	struct sw_err err;
	*slash = '\0';
	if (sw_mkdir_p(path, 0755, &err)) {
		fprintf(stderr, "tu_write: %s\n", err.msg);
		abort();
	}
	*slash = '/';
	FILE *f = fopen(path, "wb");
	if (!f || fwrite(data, 1, len, f) != len) {
		perror(path);
		abort();
	}
	fclose(f);
}

void tu_write_str(const char *dir, const char *name, const char *text)
{
	tu_write(dir, name, text, strlen(text));
}

const char *tu_uwpsm(const char *sub)
{
	static char path[PATH_MAX];
	const char *shared = getenv("SWATCH_SHARED");
	if (!shared || !*shared)
		shared = "../shared";
	snprintf(path, sizeof path, "%s/data/uw-psm/%s", shared, sub);
	if (access(path, R_OK) != 0) {
		printf("skip: %s is absent (the real uw-psm captures live in ../shared, which a fresh clone lacks)\n", path);
		return NULL;
	}
	return path;
}

double tu_angle_deg(const double a[3], const double b[3])
{
	double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
	double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
	double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
	double c = d / (la * lb);
	c = c > 1 ? 1 : c < -1 ? -1 : c;
	return acos(c) * 180.0 / M_PI;
}
