/* png_bench.c: decoding one 16-bit RGB PNG frame at 6 and 24 MP, side by side in one run:
 * OpenCV's imdecode (libpng) against our decoder (src/img/pngdec.c) on one thread and on
 * two, each into a buffer kept from the run before (as img_reader does). The frame is the
 * solve benchmark's light-0.png when BUILD/bench-scans holds it, else a synthetic weave of the
 * same kind written once (zlib level 1) into BUILD/bench-png/. Best and median of
 * SWATCH_BENCH_RUNS (default 5) runs, MB/s of decoded samples. Timings only: it never fails
 * on a slow machine. */
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "img/cv.h"
#include "img/img.h"
#include "img/pngdec.h"
#include "util/fs.h"

#define MAX_RUNS 32

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* A lit weave: sinusoidal threads, a plaid albedo, hashed noise of about 0.2%. */
static void synth(struct img *im)
{
	uint16_t *p = im->data;
	for (int y = 0; y < im->h; y++)
		for (int x = 0; x < im->w; x++) {
			double sx = sin(2 * M_PI * x / 23.0), sy = sin(2 * M_PI * y / 25.3);
			double shade = 0.55 + 0.35 * sx * sy;
			int band = ((x / 46) + (y / 46)) % 3;
			uint32_t h = (uint32_t)x * 0x9E3779B1u ^ (uint32_t)y * 0x85EBCA77u;
			h ^= h >> 15;
			h *= 0x2C1B3C6Du;
			h ^= h >> 12;
			for (int c = 0; c < 3; c++) {
				double base = 0.3 + 0.2 * ((band + c) % 3);
				double v = base * shade + (((h >> (8 * c)) & 255) - 127.5) * (0.002 / 128.0);
				v = v < 0 ? 0 : v > 1 ? 1 : v;
				p[((size_t)y * (size_t)im->w + (size_t)x) * 3 + (size_t)c] = (uint16_t)(v * 65535.0 + 0.5);
			}
		}
}

/* The frame's bytes: the solve bench's when present, else ours (written once). */
static int frame_bytes(const char *build, int w, int h, char **buf, size_t *len, char *which, size_t wn)
{
	struct sw_err err = { { 0 }, 0 };
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/bench-scans/%dx%d/frames/light-0.png", build, w, h);
	struct stat st;
	if (stat(path, &st) != 0) {
		snprintf(path, sizeof path, "%s/bench-png/weave-%dx%d.png", build, w, h);
		if (stat(path, &st) != 0) {
			char dir[PATH_MAX];
			snprintf(dir, sizeof dir, "%s/bench-png", build);
			mkdir(dir, 0755);
			struct img im;
			if (img_alloc(&im, w, h, 3, IMG_U16, &err))
				goto fail;
			synth(&im);
			int rc = img_write_png(path, &im, 1, &err);
			img_free(&im);
			if (rc)
				goto fail;
		}
	}
	snprintf(which, wn, "%s", path);
	if (sw_read_file(path, (size_t)1 << 31, buf, len, &err))
		goto fail;
	return 0;
fail:
	fprintf(stderr, "png_bench: %s\n", err.msg);
	return -1;
}

struct stats {
	double best, median;
};

/* way 0: OpenCV; 1, 2: ours on that many threads. */
static int time_way(int way, const char *buf, size_t len, int runs, struct stats *st)
{
	struct img im = { 0 };
	struct sw_err err = { { 0 }, 0 };
	double t[MAX_RUNS];
	for (int r = -1; r < runs; r++) { /* run -1 warms the buffer */
		double t0 = now();
		int bgr, rc;
		if (way == 0)
			rc = cvw_decode_into(buf, len, "frame", &im, &bgr, &err);
		else
			rc = pngdec_decode_into(buf, len, "frame", &im, 0, way, &err);
		double dt = now() - t0;
		if (rc) {
			fprintf(stderr, "png_bench: %s\n", err.msg);
			img_free(&im);
			return -1;
		}
		if (r >= 0)
			t[r] = dt;
	}
	img_free(&im);
	qsort(t, (size_t)runs, sizeof *t, cmp_double);
	st->best = t[0];
	st->median = runs % 2 ? t[runs / 2] : 0.5 * (t[runs / 2 - 1] + t[runs / 2]);
	return 0;
}

int main(int argc, char **argv)
{
	(void)argc;
	char build[PATH_MAX];
	ssize_t sl = readlink("/proc/self/exe", build, sizeof build - 1);
	if (sl <= 0) {
		fprintf(stderr, "%s: cannot find its own path\n", argv[0]);
		return 1;
	}
	build[sl] = 0; /* BUILD/bench/png_bench */
	*strrchr(build, '/') = 0;
	*strrchr(build, '/') = 0;
	int runs = 5;
	const char *env = getenv("SWATCH_BENCH_RUNS");
	if (env && atoi(env) > 0)
		runs = atoi(env) < MAX_RUNS ? atoi(env) : MAX_RUNS;
	static const int dims[2][2] = { { 3000, 2000 }, { 6000, 4000 } };
	printf("PNG decode, 16-bit RGB frame, into a kept buffer; %d runs each (best / median)\n", runs);
	printf("%-6s %-24s %9s %9s %8s %8s\n", "size", "decoder", "best s", "median s", "MB/s", "vs cv");
	for (int i = 0; i < 2; i++) {
		char *buf;
		size_t len;
		char which[PATH_MAX];
		if (frame_bytes(build, dims[i][0], dims[i][1], &buf, &len, which, sizeof which))
			return 1;
		double mb = (double)dims[i][0] * dims[i][1] * 6 / 1e6;
		printf("%d MP: %s (%.1f MB file, %.1f MB decoded)\n", dims[i][0] * dims[i][1] / 1000000, which,
		       (double)len / 1e6, mb);
		static const char *names[3] = { "OpenCV imdecode", "pngdec 1 thread", "pngdec 2 threads" };
		struct stats st[3];
		for (int way = 0; way < 3; way++) {
			if (time_way(way, buf, len, runs, &st[way])) {
				free(buf);
				return 1;
			}
			printf("%-6s %-24s %9.3f %9.3f %8.0f %7.2fx\n", i ? "24 MP" : "6 MP", names[way], st[way].best,
			       st[way].median, mb / st[way].best, st[0].best / st[way].best);
		}
		free(buf);
	}
	return 0;
}
