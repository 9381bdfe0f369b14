/* solve_export_bench.c: writing a 24 MP material's maps (issues 25 and 27), in one run: the writers
 * before (16-bit PNG with stored deflate blocks and uncompressed 32-bit float EXR, both files
 * of every map; then compressed PNG through zlib level 1, the default before our deflate
 * coder) beside export_maps as it is (compressed PNG through img/deflate.c only, and PNG +
 * half/ZIP EXR with export.formats = png,exr), and the PNG and EXR writers' settings one map
 * at a time (SWATCH_BENCH_SETTINGS=0 leaves that table out). Time: best of SWATCH_BENCH_RUNS
 * (default 3) runs; size: the files' bytes.
 *
 * The maps: a solve's, from BUILD/bench-scans/6000x4000-material (solve_bench's 24 MP scan,
 * which bench/run.sh runs just before this one) when it is there, else
 * BUILD/bench-scans/3000x2000-material's repeated 2 x 2 (a deflate window is 32 KB: a repeat
 * 3000 px away does not compress). Both synthetic: the noise, which decides how much 16-bit
 * maps compress, is the synth model's; the table says which was used. SWATCH_BENCH_MAPS=DIR
 * takes a material folder's maps instead (its PNGs read back: e.g. decode_bench's solve of
 * the 24 MP JPEG scan, BUILD/bench-decode/JPEG/material, real noise). BUILD is where this
 * binary lives (BUILD/bench/), or SWATCH_BENCH_BUILD. Each export line gives the best wall
 * time and the best CPU time (every thread's, CLOCK_PROCESS_CPUTIME_ID: what the writers cost
 * on a machine others load). Timings only: it never fails on a slow machine. */
#include <dirent.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <zlib.h>

#include "base/fs.h"
#include "img/img.h"
#include "maps/exrio.h"
#include "maps/mapio.h"
#include "maps/material.h"

static const double TARGET_EXPORT_S = 0.5;   /* all maps of a 24 MP scan (issue 25) */
static const double TARGET_FOLDER_MB = 250;  /* the default material folder (issue 27) */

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

static double file_mb(const char *path)
{
	struct stat st;
	return stat(path, &st) == 0 ? (double)st.st_size / 1e6 : 0;
}

/* Bytes of every file under dir (recursively). */
static double dir_mb(const char *dir)
{
	DIR *d = opendir(dir);
	if (!d)
		return 0;
	double mb = 0;
	struct dirent *e;
	while ((e = readdir(d))) {
		if (e->d_name[0] == '.')
			continue;
		char p[PATH_MAX];
		snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
		struct stat st;
		if (stat(p, &st) < 0)
			continue;
		mb += S_ISDIR(st.st_mode) ? dir_mb(p) : (double)st.st_size / 1e6;
	}
	closedir(d);
	return mb;
}

/* One line: each file of dir and its MB. */
static void print_files(const char *dir)
{
	DIR *d = opendir(dir);
	if (!d)
		return;
	printf("    by file:");
	struct dirent *e;
	while ((e = readdir(d))) {
		char p[PATH_MAX];
		struct stat st;
		snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
		if (e->d_name[0] != '.' && stat(p, &st) == 0 && S_ISREG(st.st_mode))
			printf(" %s %.1f", e->d_name, (double)st.st_size / 1e6);
	}
	printf(" (MB)\n");
	closedir(d);
}

static void rm_dir(const char *dir)
{
	DIR *d = opendir(dir);
	if (!d)
		return;
	struct dirent *e;
	while ((e = readdir(d))) {
		if (e->d_name[0] == '.')
			continue;
		char p[PATH_MAX];
		snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
		unlink(p);
	}
	closedir(d);
}

static int load_map(const char *dir, const char *name, int c, int srgb, int signed_, struct img *out)
{
	char p[PATH_MAX];
	struct sw_err err;
	struct img raw;
	snprintf(p, sizeof p, "%s/%s.exr", dir, name);
	int exr = sw_exists(p);
	if (!exr)
		snprintf(p, sizeof p, "%s/%s.png", dir, name);
	if (img_load(p, &raw, NULL, &err))
		return -1;
	int rc = img_to_float(&raw, out, &err);
	img_free(&raw);
	if (rc || out->c < c)
		return -1;
	if (!exr && srgb)
		img_srgb_to_linear(out);
	if (!exr && signed_) {
		float *d = out->data;
		for (size_t i = 0, n = (size_t)out->w * out->h * out->c; i < n; i++)
			d[i] = d[i] * 2 - 1;
	}
	return 0;
}

/* src repeated fx x fy times (mirrored, so that the joins are continuous). */
static int repeat(struct img *im, int fx, int fy)
{
	if (fx == 1 && fy == 1)
		return 0;
	struct img o;
	struct sw_err err;
	if (img_alloc(&o, im->w * fx, im->h * fy, im->c, IMG_F32, &err))
		return -1;
	const float *s = im->data;
	float *d = o.data;
	for (int y = 0; y < o.h; y++) {
		int sy = y % (2 * im->h);
		sy = sy < im->h ? sy : 2 * im->h - 1 - sy;
		for (int x = 0; x < o.w; x++) {
			int sx = x % (2 * im->w);
			sx = sx < im->w ? sx : 2 * im->w - 1 - sx;
			memcpy(d + ((size_t)y * o.w + x) * o.c, s + ((size_t)sy * im->w + sx) * im->c, sizeof(float) * im->c);
		}
	}
	img_free(im);
	*im = o;
	return 0;
}

static int load_material(const char *dir, int fx, int fy, struct material *m)
{
	memset(m, 0, sizeof *m);
	if (load_map(dir, "albedo", 3, 1, 0, &m->albedo) || load_map(dir, "normal", 3, 0, 1, &m->normal) ||
	    load_map(dir, "confidence", 1, 0, 0, &m->confidence))
		return -1;
	if (load_map(dir, "height", 1, 0, 0, &m->height))
		memset(&m->height, 0, sizeof m->height);
	if (repeat(&m->albedo, fx, fy) || repeat(&m->normal, fx, fy) || repeat(&m->confidence, fx, fy) ||
	    (m->height.data && repeat(&m->height, fx, fy)))
		return -1;
	return 0;
}

/* The writers before this issue: every map as stored PNG and float EXR. */
static int old_export(const char *dir, const struct material *m, struct sw_err *err)
{
	const char *names[] = { "albedo", "normal", "height", "confidence" };
	const struct img *ims[] = { &m->albedo, &m->normal, &m->height, &m->confidence };
	enum mapio_enc enc[] = { MAPIO_SRGB, MAPIO_SIGNED, MAPIO_PLAIN, MAPIO_PLAIN };
	for (int i = 0; i < 4; i++) {
		if (!ims[i]->data)
			continue;
		char p[PATH_MAX];
		snprintf(p, sizeof p, "%s/%s.png", dir, names[i]);
		if (mapio_write_png16(p, ims[i], enc[i], 0, 1, 0, err))
			return -1;
		snprintf(p, sizeof p, "%s/%s.exr", dir, names[i]);
		if (mapio_write_exr(p, ims[i], 0, err))
			return -1;
	}
	return 0;
}

/* The default before our deflate coder: zlib level 1, default strategy, Up filter (the 8-bit
 * confidence unfiltered, Huffman only), the maps' encodings as export_maps's. */
static int zlib_export(const char *dir, const struct material *m, struct sw_err *err)
{
	const char *names[] = { "albedo", "normal", "height", "confidence" };
	const struct img *ims[] = { &m->albedo, &m->normal, &m->height, &m->confidence };
	enum mapio_enc enc[] = { MAPIO_SRGB, MAPIO_SIGNED, MAPIO_RANGE, MAPIO_PLAIN };
	for (int i = 0; i < 4; i++) {
		if (!ims[i]->data)
			continue;
		struct mapio_png o;
		mapio_png_default(&o);
		o.coder = MAPIO_CODER_ZLIB;
		o.level = 1;
		o.enc = enc[i];
		o.bits = i == 3 ? 8 : 16;
		o.strategy = i == 3 ? Z_HUFFMAN_ONLY : Z_DEFAULT_STRATEGY;
		o.filter = i == 3 ? MAPIO_FILTER_NONE : MAPIO_FILTER_UP;
		if (enc[i] == MAPIO_RANGE) {
			const float *d = ims[i]->data;
			float lo = d[0], hi = d[0];
			for (size_t k = 1, n = (size_t)ims[i]->w * ims[i]->h; k < n; k++) {
				lo = d[k] < lo ? d[k] : lo;
				hi = d[k] > hi ? d[k] : hi;
			}
			o.lo = lo;
			o.scale = hi > lo ? 1.0f / (hi - lo) : 0.0f;
		}
		char p[PATH_MAX];
		snprintf(p, sizeof p, "%s/%s.png", dir, names[i]);
		if (mapio_write_png(p, ims[i], &o, err))
			return -1;
	}
	return 0;
}

static int g_runs = 3;

typedef int (*export_fn)(const char *dir, const struct material *m, void *arg, struct sw_err *err);

static int run_old(const char *dir, const struct material *m, void *arg, struct sw_err *err)
{
	(void)arg;
	return old_export(dir, m, err);
}

static int run_zlib(const char *dir, const struct material *m, void *arg, struct sw_err *err)
{
	(void)arg;
	return zlib_export(dir, m, err);
}

static int run_new(const char *dir, const struct material *m, void *arg, struct sw_err *err)
{
	return export_maps_as(dir, m, arg, NULL, err);
}

/* Prints and returns the best time (INFINITY when it failed), the folder's MB in *mb_out. */
static double time_export(const char *label, const char *dir, const struct material *m, export_fn fn, void *arg,
			  double *mb_out)
{
	double best = INFINITY, best_cpu = INFINITY, mb = 0;
	for (int r = 0; r < g_runs; r++) {
		rm_dir(dir);
		struct sw_err err;
		double t = now(), c = clock_s(CLOCK_PROCESS_CPUTIME_ID);
		if (fn(dir, m, arg, &err)) {
			printf("  %-44s failed: %s\n", label, err.msg);
			return INFINITY;
		}
		t = now() - t;
		c = clock_s(CLOCK_PROCESS_CPUTIME_ID) - c;
		best = t < best ? t : best;
		best_cpu = c < best_cpu ? c : best_cpu;
		mb = dir_mb(dir);
	}
	printf("  %-44s %7.3f s  %6.3f CPU-s  %8.1f MB\n", label, best, best_cpu, mb);
	if (mb_out) {
		*mb_out = mb;
		print_files(dir);
	}
	return best;
}

struct one {
	const struct img *im;
	struct mapio_png png;
	struct exrio_opts exr;
	int is_exr;
};

static void time_one(const char *label, const char *path, struct one *o, double raw_mb)
{
	double best = INFINITY;
	for (int r = 0; r < g_runs; r++) {
		struct sw_err err;
		double t = now();
		int rc = o->is_exr ? exrio_write(path, o->im, &o->exr, &err) : mapio_write_png(path, o->im, &o->png, &err);
		if (rc) {
			printf("    %-40s failed: %s\n", label, err.msg);
			return;
		}
		t = now() - t;
		best = t < best ? t : best;
	}
	double mb = file_mb(path);
	printf("    %-40s %7.3f s  %7.1f MB  %5.1f%% of raw\n", label, best, mb, 100 * mb / raw_mb);
	unlink(path);
}

static void settings(const char *dir, const char *name, const struct img *im, enum mapio_enc enc, int bits)
{
	char p[PATH_MAX];
	snprintf(p, sizeof p, "%s/%s-try", dir, name);
	double raw = (double)im->w * im->h * im->c * bits / 8 / 1e6;
	const int sig = bits == 16 ? EXPORT_PNG_BITS : 8; /* export.png_bits' default */
	printf("  %s (%dx%d x %d, %d-bit, %d significant: %.1f MB raw)\n", name, im->w, im->h, im->c, bits, sig, raw);
	static const struct { int level, strategy; enum mapio_filter filter; const char *what; } pv[] = {
		{ -1, 0, MAPIO_FILTER_NONE, "PNG ours (Huffman, runs), no filter" },
		{ -1, 0, MAPIO_FILTER_SUB, "PNG ours (Huffman, runs), Sub" },
		{ -1, 0, MAPIO_FILTER_UP, "PNG ours (Huffman, runs), Up" },
		{ -1, 0, MAPIO_FILTER_PAETH, "PNG ours (Huffman, runs), Paeth" },
		{ 0, Z_DEFAULT_STRATEGY, MAPIO_FILTER_NONE, "PNG stored, no filter" },
		{ 1, Z_HUFFMAN_ONLY, MAPIO_FILTER_NONE, "PNG level 1 Huffman only, no filter" },
		{ 1, Z_HUFFMAN_ONLY, MAPIO_FILTER_UP, "PNG level 1 Huffman only, Up" },
		{ 1, Z_HUFFMAN_ONLY, MAPIO_FILTER_SUB, "PNG level 1 Huffman only, Sub" },
		{ 1, Z_RLE, MAPIO_FILTER_UP, "PNG level 1 RLE, Up" },
		{ 1, Z_RLE, MAPIO_FILTER_SUB, "PNG level 1 RLE, Sub" },
		{ 1, Z_DEFAULT_STRATEGY, MAPIO_FILTER_UP, "PNG level 1, Up" },
		{ 1, Z_DEFAULT_STRATEGY, MAPIO_FILTER_SUB, "PNG level 1, Sub" },
		{ 1, Z_DEFAULT_STRATEGY, MAPIO_FILTER_PAETH, "PNG level 1, Paeth" },
	};
	for (size_t i = 0; i < sizeof pv / sizeof pv[0]; i++) {
		struct one o = { .im = im };
		mapio_png_default(&o.png);
		o.png.bits = bits;
		o.png.sig = bits == 16 ? sig : 0;
		o.png.enc = enc;
		o.png.coder = pv[i].level < 0 ? MAPIO_CODER_OURS : MAPIO_CODER_ZLIB;
		o.png.level = pv[i].level < 0 ? 1 : pv[i].level;
		o.png.strategy = pv[i].strategy;
		o.png.filter = pv[i].filter;
		time_one(pv[i].what, p, &o, raw);
	}
	static const struct { int half; enum exrio_comp comp; int level; const char *what; } ev[] = {
		{ 1, EXRIO_NONE, -1, "EXR half, no compression" },
		{ 1, EXRIO_ZIP, 1, "EXR half, ZIP level 1" },
		{ 1, EXRIO_ZIP, 4, "EXR half, ZIP level 4" },
		{ 1, EXRIO_PIZ, -1, "EXR half, PIZ" },
		{ 0, EXRIO_ZIP, 1, "EXR float, ZIP level 1" },
	};
	for (size_t i = 0; i < sizeof ev / sizeof ev[0]; i++) {
		struct one o = { .im = im, .is_exr = 1 };
		exrio_opts_default(&o.exr);
		o.exr.half = ev[i].half;
		o.exr.comp = ev[i].comp;
		o.exr.zip_level = ev[i].level;
		time_one(ev[i].what, p, &o, raw);
	}
}

int main(void)
{
	char self[PATH_MAX];
	const char *build = getenv("SWATCH_BENCH_BUILD");
	if (!build) {
		ssize_t sl = readlink("/proc/self/exe", self, sizeof self - 1);
		if (sl <= 0) {
			fprintf(stderr, "solve_export_bench: cannot find its own path\n");
			return 1;
		}
		self[sl] = 0;
		*strrchr(self, '/') = 0;
		*strrchr(self, '/') = 0;
		build = self;
	}
	if (getenv("SWATCH_BENCH_RUNS"))
		g_runs = atoi(getenv("SWATCH_BENCH_RUNS")) > 0 ? atoi(getenv("SWATCH_BENCH_RUNS")) : 3;
	char src[PATH_MAX], out[PATH_MAX];
	struct material m;
	const char *what;
	const char *given = getenv("SWATCH_BENCH_MAPS");
	snprintf(src, sizeof src, "%s/bench-scans/6000x4000-material", build);
	if (given && *given) {
		if (load_material(given, 1, 1, &m)) {
			fprintf(stderr, "solve_export_bench: SWATCH_BENCH_MAPS=%s: no albedo, normal and confidence "
				"PNG or EXR to read there\n", given);
			return 1;
		}
		what = given;
	} else if (sw_exists(src) && load_material(src, 1, 1, &m) == 0) {
		what = "solve_bench's 24 MP synthetic scan, solved";
	} else {
		snprintf(src, sizeof src, "%s/bench-scans/3000x2000-material", build);
		if (sw_exists(src) && load_material(src, 2, 2, &m) == 0) {
			what = "solve_bench's 6 MP synthetic scan, solved, its maps repeated 2 x 2";
		} else {
			fprintf(stderr, "solve_export_bench: no solved maps in %s/bench-scans (solve_bench "
				"writes them: SWATCH_BENCH_SIZES with 6 or 24)\n", build);
			return 1;
		}
	}
	snprintf(out, sizeof out, "%s/bench-export/out", build);
	struct sw_err err;
	if (sw_mkdir_p(out, 0755, &err)) {
		fprintf(stderr, "export_bench: %s\n", err.msg);
		return 1;
	}
	printf("maps %dx%d: %s; best of %d runs\n", m.normal.w, m.normal.h, what, g_runs);
	printf("all maps (albedo, normal, height, confidence):\n");
	time_export("before: stored PNG16 + float EXR, both", out, &m, run_old, NULL, NULL);
	time_export("before: PNG through zlib level 1, Up", out, &m, run_zlib, NULL, NULL);
	struct export_opts png, both, png16;
	export_opts_default(&png);
	both = png16 = png;
	both.formats = EXPORT_PNG | EXPORT_EXR;
	png16.png_bits = 16;
	double mb_png = 0;
	double t_png = time_export("export_maps, png (default: 12 of 16 bits)", out, &m, run_new, &png, &mb_png);
	time_export("export_maps, png, export.png_bits = 16", out, &m, run_new, &png16, NULL);
	time_export("export_maps, export.formats = png,exr", out, &m, run_new, &both, NULL);
	const char *st = getenv("SWATCH_BENCH_SETTINGS");
	if (!st || strcmp(st, "0")) {
		printf("one map at a time, by setting:\n");
		settings(out, "normal", &m.normal, MAPIO_SIGNED, 16);
		settings(out, "albedo", &m.albedo, MAPIO_SRGB, 16);
		settings(out, "confidence", &m.confidence, MAPIO_PLAIN, 8);
	}
	rm_dir(out);
	printf("targets at %dx%d:\n", m.normal.w, m.normal.h);
	printf("  export of all maps <= %.1f s:  %6.3f s  %s\n", TARGET_EXPORT_S, t_png, t_png <= TARGET_EXPORT_S ? "met" : "NOT met");
	printf("  maps' files <= %.0f MB:       %6.1f MB %s (the folder adds the tile and the material files)\n",
	       TARGET_FOLDER_MB, mb_png, mb_png <= TARGET_FOLDER_MB ? "met" : "NOT met");
	material_free(&m);
	return 0;
}
