/* png_bench.c: decoding one 16-bit RGB PNG frame at 6 and 24 MP, side by side in one run:
 * OpenCV's imdecode (libpng) against our decoder (src/img/pngdec.c) on one thread and on
 * two, each into a buffer kept from the run before (as img_reader does). The frame is the
 * solve benchmark's light-0.png when BUILD/bench-scans holds it, else a synthetic weave of the
 * same kind written once (zlib level 1) into BUILD/bench-png/. Beside them, inflate alone over
 * the same stream into a kept, pre-faulted buffer: zlib's (uncompress, the IDAT data gathered
 * into one buffer) and ours (src/img/inflate.c) on the same gathered buffer and reading the
 * IDAT chunks where they lie, as pngdec does; then ours against zlib's. Inflate alone is the
 * floor for a decoder that inflates on one thread. Best and median of SWATCH_BENCH_RUNS
 * (default 5) runs, MB/s of decoded samples, and the process CPU time of the median run (two
 * threads: more CPU than wall). Timings only: it never fails on a slow machine. */
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <zlib.h>

#include "base/fs.h"
#include "img/cv.h"
#include "img/img.h"
#include "img/inflate.h"
#include "img/pngdec.h"

#define MAX_RUNS 32

static double clock_s(clockid_t id)
{
	struct timespec ts;
	clock_gettime(id, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static double now(void)
{
	return clock_s(CLOCK_MONOTONIC);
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
	double best, median, cpu;
};

/* The zlib stream of a PNG's IDAT chunks, gathered (*z, malloc'd); *raw: its inflated size. */
static int idat_stream(const unsigned char *p, size_t len, unsigned char **z, size_t *zn, size_t *raw)
{
	*z = malloc(len);
	*zn = 0;
	if (!*z || len < 33)
		return -1;
	uint32_t w = (uint32_t)p[16] << 24 | (uint32_t)p[17] << 16 | (uint32_t)p[18] << 8 | p[19];
	uint32_t h = (uint32_t)p[20] << 24 | (uint32_t)p[21] << 16 | (uint32_t)p[22] << 8 | p[23];
	*raw = ((size_t)w * 6 + 1) * h; /* 16-bit RGB */
	for (size_t at = 8; at + 12 <= len;) {
		uint32_t n = (uint32_t)p[at] << 24 | (uint32_t)p[at + 1] << 16 | (uint32_t)p[at + 2] << 8 | p[at + 3];
		if (at + 12 + n > len)
			return -1;
		if (!memcmp(p + at + 4, "IDAT", 4)) {
			memcpy(*z + *zn, p + at + 8, n);
			*zn += n;
		}
		at += 12 + n;
	}
	return 0;
}

/* Our inflate's input: one buffer (the gathered stream), or the PNG's IDAT chunks. */
struct in_src {
	const unsigned char *p;
	size_t len, at;
	int chunks;
};

static int in_next(void *ctx, const unsigned char **p, size_t *n)
{
	struct in_src *s = ctx;
	if (!s->chunks) {
		if (s->at)
			return 0;
		s->at = s->len;
		*p = s->p;
		*n = s->len;
		return 1;
	}
	while (s->at + 12 <= s->len) {
		const unsigned char *c = s->p + s->at;
		uint32_t k = (uint32_t)c[0] << 24 | (uint32_t)c[1] << 16 | (uint32_t)c[2] << 8 | c[3];
		if (k > s->len - s->at - 12)
			return -1;
		s->at += 12 + (size_t)k;
		if (!memcmp(c + 4, "IDAT", 4)) {
			*p = c + 8;
			*n = k;
			return 1;
		}
	}
	return 0;
}

/* Our inflate over a zlib stream (its header skipped) into raw (rawn bytes, 64 spare after
 * them): 0 when the stream gives exactly rawn bytes. */
static int our_inflate(const unsigned char *p, size_t len, int chunks, unsigned char *raw, size_t rawn)
{
	static struct infl st;
	struct in_src s = { p, len, chunks ? 8 : 0, chunks };
	unsigned char h[2];
	size_t got, more;
	infl_init(&st, 15, in_next, &s);
	if (infl_bytes(&st, h, 2) || infl_read(&st, raw, rawn, &got) != 0 || got != rawn)
		return -1;
	return infl_read(&st, raw + rawn, 64, &more) == INFL_END && more == 0 ? 0 : -1;
}

enum { W_CV, W_OURS1, W_OURS2, W_ZLIB, W_INFL, W_INFL_IDAT, W_N };

/* One of the ways above; the inflate ones check their output against zlib's once. */
static int time_way(int way, const char *buf, size_t len, int runs, struct stats *st)
{
	struct img im = { 0 };
	struct sw_err err = { { 0 }, 0 };
	unsigned char *z = NULL, *raw = NULL, *ref = NULL;
	size_t zn = 0, rawn = 0;
	if (way >= W_ZLIB) {
		if (idat_stream((const unsigned char *)buf, len, &z, &zn, &rawn) || !(raw = malloc(rawn + 64)) ||
		    !(ref = malloc(rawn))) {
			fprintf(stderr, "png_bench: cannot gather the IDAT stream\n");
			free(z);
			free(raw);
			return -1;
		}
		uLongf n = rawn;
		if (uncompress(ref, &n, z, zn) != Z_OK || n != rawn) {
			fprintf(stderr, "png_bench: zlib cannot inflate the IDAT stream\n");
			free(z);
			free(raw);
			free(ref);
			return -1;
		}
	}
	double t[MAX_RUNS], cpu[MAX_RUNS];
	int rc = 0;
	for (int r = -1; r < runs && rc == 0; r++) { /* run -1 warms the buffer */
		double t0 = now(), c0 = clock_s(CLOCK_PROCESS_CPUTIME_ID);
		int bgr;
		if (way == W_CV) {
			rc = cvw_decode_into(buf, len, "frame", &im, &bgr, &err);
		} else if (way == W_ZLIB) {
			uLongf n = rawn;
			rc = uncompress(raw, &n, z, zn) == Z_OK && n == rawn ? 0 : sw_err_set(&err, "inflate failed");
		} else if (way >= W_INFL) {
			rc = our_inflate(way == W_INFL ? z : (const unsigned char *)buf, way == W_INFL ? zn : len,
					 way == W_INFL_IDAT, raw, rawn);
			if (rc || (r < 0 && memcmp(raw, ref, rawn)))
				rc = sw_err_set(&err, "our inflate failed, or differs from zlib's");
		} else {
			rc = pngdec_decode_into(buf, len, "frame", &im, 0, way, &err);
		}
		double dt = now() - t0, dc = clock_s(CLOCK_PROCESS_CPUTIME_ID) - c0;
		if (r >= 0) {
			t[r] = dt;
			cpu[r] = dc;
		}
	}
	img_free(&im);
	free(z);
	free(raw);
	free(ref);
	if (rc) {
		fprintf(stderr, "png_bench: %s\n", err.msg);
		return -1;
	}
	/* the CPU time of the median run: sort indices by wall time */
	int idx[MAX_RUNS];
	for (int i = 0; i < runs; i++)
		idx[i] = i;
	for (int i = 1; i < runs; i++)
		for (int j = i; j > 0 && t[idx[j]] < t[idx[j - 1]]; j--) {
			int x = idx[j];
			idx[j] = idx[j - 1];
			idx[j - 1] = x;
		}
	st->best = t[idx[0]];
	st->median = runs % 2 ? t[idx[runs / 2]] : 0.5 * (t[idx[runs / 2 - 1]] + t[idx[runs / 2]]);
	st->cpu = cpu[idx[runs / 2]];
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
	printf("%-6s %-24s %9s %9s %8s %8s %8s\n", "size", "decoder", "best s", "median s", "cpu s", "MB/s",
	       "vs cv");
	for (int i = 0; i < 2; i++) {
		char *buf;
		size_t len;
		char which[PATH_MAX];
		if (frame_bytes(build, dims[i][0], dims[i][1], &buf, &len, which, sizeof which))
			return 1;
		double mb = (double)dims[i][0] * dims[i][1] * 6 / 1e6;
		printf("%d MP: %s (%.1f MB file, %.1f MB decoded)\n", dims[i][0] * dims[i][1] / 1000000, which,
		       (double)len / 1e6, mb);
		static const char *names[W_N] = { "OpenCV imdecode", "pngdec 1 thread", "pngdec 2 threads",
						  "(zlib inflate alone)", "(our inflate alone)", "(ours, IDAT in place)" };
		struct stats st[W_N];
		for (int way = 0; way < W_N; way++) {
			if (time_way(way, buf, len, runs, &st[way])) {
				free(buf);
				return 1;
			}
			printf("%-6s %-24s %9.3f %9.3f %8.3f %8.0f %7.2fx\n", i ? "24 MP" : "6 MP", names[way],
			       st[way].best, st[way].median, st[way].cpu, mb / st[way].best, st[0].best / st[way].best);
		}
		printf("%-6s our inflate vs zlib's: %.2fx (best), %.2fx (median); IDAT in place %.2fx, %.2fx\n",
		       i ? "24 MP" : "6 MP", st[W_ZLIB].best / st[W_INFL].best, st[W_ZLIB].median / st[W_INFL].median,
		       st[W_ZLIB].best / st[W_INFL_IDAT].best, st[W_ZLIB].median / st[W_INFL_IDAT].median);
		free(buf);
	}
	return 0;
}
