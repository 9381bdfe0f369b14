/* decode_bench.c: what cameras deliver, whole scan to maps (issue 25). For a six-light scan at
 * 24 MP (SWATCH_BENCH_MP) in three forms, JPEG (8-bit sRGB, quality 92, 4:2:2, as cameras
 * write them), 16-bit linear PNG and DNG (14-bit Bayer in 16-bit samples, tests/lib/dngwrite),
 * it times `swatch solve` with every map and the preview: wall time, each stage (material.json's
 * timings), peak RSS. Beside it, in the same run, the single-thread decode of the same six
 * files by the reference decoders: libjpeg-turbo's djpeg (and the library through jpegdec on
 * one thread), OpenCV's imdecode (libpng) for the PNGs (and pngdec on one thread), LibRaw's
 * dcraw_emu with swatch's options (OMP_NUM_THREADS=1); the DNG stack once more with
 * `swatch solve --raw-half` (solve.raw_half: LibRaw's half size) beside `dcraw_emu -h`; and the usual numpy least squares
 * (bench/numpy_lstsq.py, as RelightLab solves) on the JPEG stack decoded. The frames are a lit
 * weave made here (our own model: the figures are speed, not accuracy), written once into
 * BUILD/bench-decode/ and reused. Best of SWATCH_BENCH_RUNS (default 1) runs. Timings only: it
 * never fails on a slow machine. */
#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <jpeglib.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "dngwrite.h"
#include "img/cv.h"
#include "img/img.h"
#include "img/jpegdec.h"
#include "img/pngdec.h"
#include "solve/frames.h"
#include "scan/scan.h"

#define NL 6
#define GEN_VERSION 1 /* bump when the frames change: cached scans regenerate */
#define JPEG_QUALITY 92

static const double TARGET_JPEG_X = 1.0; /* swatch solve <= the six JPEGs' 1-thread decode */
static const double TARGET_DNG_X = 1.2;  /* ... <= 1.2x LibRaw's 1-thread develop of the six */
static const double TARGET_RSS_X = 2.0;  /* peak RSS <= 2x the decoded input */

static char g_build[PATH_MAX];

enum form { F_JPEG, F_PNG, F_DNG, NFORMS };
static const char *const form_name[NFORMS] = { "JPEG", "PNG16", "DNG" };
static const char *const form_ext[NFORMS] = { "jpg", "png", "dng" };

/* ---- the scene: a lit weave ---------------------------------------------------------------- */

#include "benchgen.h"
#include "benchsolve.h"

/* Linear RGB of light k at (x, y), in [0, 1]. */
static void gen_px(const struct gen *g, int k, int x, int y, float rgb[3])
{
	static const float base[3][3] = { { 0.75f, 0.30f, 0.20f }, { 0.25f, 0.55f, 0.70f }, { 0.9f, 0.85f, 0.8f } };
	const float A = 0.9f;
	float hx = A * g->cx[x] * g->sy[y], hy = -A * g->sx[x] * g->cy[y];
	float nx = -hx, ny = -hy, nz = 1.0f;
	float inv = 1.0f / sqrtf(nx * nx + ny * ny + nz * nz);
	float s = (nx * (float)g->L[k][0] + ny * (float)g->L[k][1] + nz * (float)g->L[k][2]) * inv;
	s = s > 0 ? s : 0;
	int band = ((y / 46) % 3 + (x / 46) % 3) % 3;
	float yarn = 0.8f + 0.25f * g->sx[x] * g->sy[y];
	uint32_t hsh = (uint32_t)x * 0x9E3779B1u ^ (uint32_t)y * 0x85EBCA77u ^ (uint32_t)k * 0xC2B2AE3Du;
	hsh ^= hsh >> 15;
	hsh *= 0x2C1B3C6Du;
	for (int c = 0; c < 3; c++) {
		float noise = ((float)((hsh >> (c * 8)) & 255) - 127.5f) * (0.002f / 128.0f);
		float v = 1.1f * base[band][c] * yarn * s + 0.01f + noise;
		rgb[c] = v < 0 ? 0 : v > 1 ? 1 : v;
	}
}

struct dng_scene {
	const struct gen *g;
	int k;
};

static double dng_px(void *ctx, int x, int y, int c)
{
	const struct dng_scene *d = ctx;
	float rgb[3];
	gen_px(d->g, d->k, x, y, rgb);
	return rgb[c];
}

static int write_jpeg(const char *path, const struct img *im)
{
	FILE *f = fopen(path, "wb");
	if (!f)
		return -1;
	struct jpeg_compress_struct c;
	struct jpeg_error_mgr e;
	c.err = jpeg_std_error(&e);
	jpeg_create_compress(&c);
	jpeg_stdio_dest(&c, f);
	c.image_width = (JDIMENSION)im->w;
	c.image_height = (JDIMENSION)im->h;
	c.input_components = 3;
	c.in_color_space = JCS_RGB;
	jpeg_set_defaults(&c);
	jpeg_set_quality(&c, JPEG_QUALITY, TRUE);
	c.comp_info[0].h_samp_factor = 2; /* 4:2:2 */
	c.comp_info[0].v_samp_factor = 1;
	jpeg_start_compress(&c, TRUE);
	while (c.next_scanline < c.image_height) {
		JSAMPROW row = (JSAMPROW)im->data + (size_t)c.next_scanline * (size_t)im->w * 3;
		jpeg_write_scanlines(&c, &row, 1);
	}
	jpeg_finish_compress(&c);
	jpeg_destroy_compress(&c);
	return fclose(f);
}

struct gen_job {
	const struct gen *g;
	const char *root;
	int next; /* atomic: next (form, light) to write */
	int failed;
};

static void *gen_worker(void *arg)
{
	struct gen_job *j = arg;
	const struct gen *g = j->g;
	for (;;) {
		int i = __atomic_fetch_add(&j->next, 1, __ATOMIC_RELAXED);
		if (i >= NFORMS * NL)
			break;
		int form = i / NL, k = i % NL;
		char path[PATH_MAX + 64];
		snprintf(path, sizeof path, "%s/%s/frames/light-%d.%s", j->root, form_name[form], k, form_ext[form]);
		struct sw_err err = { { 0 }, 0 };
		int rc = 0;
		if (form == F_DNG) {
			struct dng_opts o;
			dng_opts_default(&o);
			o.w = g->w;
			o.h = g->h;
			o.bits = 16;
			o.white = 16383; /* 14-bit data, as cameras store it */
			o.black = 512;
			struct dng_scene d = { g, k };
			o.scene = dng_px;
			o.scene_ctx = &d;
			rc = dng_write(path, &o, &err);
		} else {
			struct img im;
			rc = img_alloc(&im, g->w, g->h, 3, form == F_JPEG ? IMG_U8 : IMG_U16, &err);
			for (int y = 0; rc == 0 && y < g->h; y++)
				for (int x = 0; x < g->w; x++) {
					float rgb[3];
					gen_px(g, k, x, y, rgb);
					size_t o = ((size_t)y * (size_t)g->w + (size_t)x) * 3;
					for (int c = 0; c < 3; c++) {
						if (form == F_JPEG)
							((uint8_t *)im.data)[o + c] =
								(uint8_t)lroundf(linear_to_srgb(rgb[c]) * 255.0f);
						else
							((uint16_t *)im.data)[o + c] = (uint16_t)lroundf(rgb[c] * 65535.0f);
					}
				}
			if (rc == 0)
				rc = form == F_JPEG ? write_jpeg(path, &im) : img_write_png(path, &im, 1, &err);
			img_free(&im);
		}
		if (rc) {
			fprintf(stderr, "decode_bench: %s: %s\n", path, err.msg[0] ? err.msg : strerror(errno));
			__atomic_store_n(&j->failed, 1, __ATOMIC_RELAXED);
		}
	}
	return NULL;
}

static int write_manifest(const struct gen *g, const char *dir, enum form form)
{
	json_t *s = json_object();
	json_object_set_new(s, "format", json_string("swatch-scan/1"));
	char id[64];
	snprintf(id, sizeof id, "decode-bench-%s", form_name[form]);
	json_object_set_new(s, "id", json_string(id));
	json_object_set_new(s, "color", json_string(form == F_JPEG ? "srgb" : "linear"));
	json_t *fr = json_array(), *li = json_array();
	for (int k = 0; k < NL; k++) {
		char file[32];
		snprintf(file, sizeof file, "frames/light-%d.%s", k, form_ext[form]);
		json_array_append_new(fr, json_pack("{s:s, s:i, s:s}", "role", "light", "light", k, "file", file));
		json_array_append_new(li, json_pack("[f, f, f]", g->L[k][0], g->L[k][1], g->L[k][2]));
	}
	json_object_set_new(s, "frames", fr);
	json_object_set_new(s, "lights", li);
	json_object_set_new(s, "mm_per_px", json_real(0.05));
	char path[PATH_MAX + 32];
	snprintf(path, sizeof path, "%s/scan.json", dir);
	int rc = json_dump_file(s, path, JSON_INDENT(2));
	json_decref(s);
	return rc;
}

static int make_scans(const struct gen *g, const char *root)
{
	char stamp[PATH_MAX + 32], want[64];
	snprintf(stamp, sizeof stamp, "%s/bench-stamp", root);
	snprintf(want, sizeof want, "%d %d %d %d", GEN_VERSION, g->w, g->h, JPEG_QUALITY);
	char *have = NULL;
	size_t len;
	struct sw_err err = { { 0 }, 0 };
	if (sw_read_file(stamp, 256, &have, &len, &err) == 0 && len == strlen(want) && !memcmp(have, want, len)) {
		free(have);
		return 0;
	}
	free(have);
	printf("writing the scans into %s (once)\n", root);
	fflush(stdout);
	for (int f = 0; f < NFORMS; f++) {
		char dir[PATH_MAX + 32];
		snprintf(dir, sizeof dir, "%s/%s/frames", root, form_name[f]);
		if (sw_mkdir_p(dir, 0755, &err)) {
			fprintf(stderr, "decode_bench: %s\n", err.msg);
			return -1;
		}
		snprintf(dir, sizeof dir, "%s/%s", root, form_name[f]);
		if (write_manifest(g, dir, (enum form)f))
			return -1;
	}
	struct gen_job j = { g, root, 0, 0 };
	pthread_t th;
	int two = pthread_create(&th, NULL, gen_worker, &j) == 0;
	gen_worker(&j);
	if (two)
		pthread_join(th, NULL);
	if (j.failed)
		return -1;
	return sw_write_file_atomic(stamp, want, strlen(want), &err);
}

/* ---- swatch solve ---------------------------------------------------------------------------- */

/* ---- the references -------------------------------------------------------------------------- */

/* Wall time of a shell command run once per light, one after the other (NAN: it failed or the
 * tool is missing). */
static double time_tool(const char *tool, const char *fmt, const char *dir, enum form form)
{
	char probe[256];
	snprintf(probe, sizeof probe, "command -v %s >/dev/null 2>&1", tool);
	if (system(probe) != 0)
		return NAN;
	double total = 0;
	for (int k = 0; k < NL; k++) {
		char file[PATH_MAX + 64], cmd[2 * PATH_MAX + 256];
		snprintf(file, sizeof file, "%s/frames/light-%d.%s", dir, k, form_ext[form]);
		snprintf(cmd, sizeof cmd, fmt, file);
		double t0 = sw_now();
		if (system(cmd) != 0)
			return NAN;
		total += sw_now() - t0;
	}
	return total;
}

/* The six files decoded on this thread by our decoder or OpenCV's, from their bytes in memory
 * into a kept buffer (the files' reading not timed). */
static double time_inproc(const char *dir, enum form form, int opencv)
{
	double total = 0;
	struct img im = { 0 };
	for (int k = 0; k < NL; k++) {
		char file[PATH_MAX + 64];
		snprintf(file, sizeof file, "%s/frames/light-%d.%s", dir, k, form_ext[form]);
		char *buf;
		size_t len;
		struct sw_err err = { { 0 }, 0 };
		if (sw_read_file(file, (size_t)1 << 31, &buf, &len, &err))
			return NAN;
		double t0 = sw_now();
		int rc;
		if (opencv) {
			img_free(&im);
			rc = cvw_decode(buf, len, file, &im, &err);
		} else if (form == F_JPEG) {
			rc = jpegdec_decode_into(buf, len, file, &im, 0, &err);
		} else {
			rc = pngdec_decode_into(buf, len, file, &im, 0, 1, &err);
		}
		total += sw_now() - t0;
		free(buf);
		if (rc) {
			fprintf(stderr, "decode_bench: %s\n", err.msg);
			img_free(&im);
			return NAN;
		}
	}
	img_free(&im);
	return total;
}

/* The solve's load alone, in this process: the six frames into the stack on every core
 * (frames_load, the stack's pages faulted in as it fills). */
static double time_load(const char *dir, int raw_half)
{
	struct sw_err err = { { 0 }, 0 };
	struct scan s;
	if (scan_load(dir, &s, 0, &err)) {
		fprintf(stderr, "decode_bench: %s\n", err.msg);
		return NAN;
	}
	struct ps_frames f;
	double t0 = sw_now();
	int rc = frames_load_opts(&s, 0.98, 0, raw_half, &f, &err);
	double t = sw_now() - t0;
	scan_free(&s);
	if (rc) {
		fprintf(stderr, "decode_bench: %s\n", err.msg);
		return NAN;
	}
	frames_free(&f);
	return t;
}

/* numpy's least squares on the JPEG stack as the solve decodes it (planar uint16 for
 * bench/numpy_lstsq.py, written once beside the scans). */
static double run_numpy(const struct gen *g, const char *root)
{
	char dir[PATH_MAX + 32], raw[PATH_MAX + 64];
	snprintf(dir, sizeof dir, "%s/%s", root, form_name[F_JPEG]);
	snprintf(raw, sizeof raw, "%s/stack.u16", root);
	struct sw_err err = { { 0 }, 0 };
	struct scan s;
	if (scan_load(dir, &s, 0, &err)) {
		fprintf(stderr, "decode_bench: %s\n", err.msg);
		return NAN;
	}
	struct ps_frames f;
	int rc = frames_load(&s, 0.98, &f, &err);
	scan_free(&s);
	if (rc) {
		fprintf(stderr, "decode_bench: %s\n", err.msg);
		return NAN;
	}
	size_t np = (size_t)g->w * (size_t)g->h;
	uint16_t *plane = sw_try_malloc_array(np, sizeof *plane);
	FILE *fo = plane ? fopen(raw, "wb") : NULL;
	int bad = !fo;
	for (int k = 0; k < NL && !bad; k++)
		for (int c = 0; c < 3 && !bad; c++) {
			for (size_t i = 0; i < np; i++)
				plane[i] = *ps_at(&f, f.slot[k], c, i);
			bad = fwrite(plane, sizeof *plane, np, fo) != np;
		}
	if (fo && fclose(fo))
		bad = 1;
	free(plane);
	frames_free(&f);
	if (bad) {
		unlink(raw);
		return NAN;
	}
	char lights[512] = "", cmd[PATH_MAX * 2 + 1024];
	for (int k = 0; k < NL; k++) {
		size_t l = strlen(lights);
		snprintf(lights + l, sizeof lights - l, "%s%.9f,%.9f,%.9f", k ? ";" : "", g->L[k][0], g->L[k][1],
			 g->L[k][2]);
	}
	snprintf(cmd, sizeof cmd, "/usr/bin/python3 bench/numpy_lstsq.py '%s' %d %d %d '%s'", raw, NL, g->w, g->h,
		 lights);
	FILE *p = popen(cmd, "r");
	double secs = NAN;
	if (p) {
		char line[256];
		while (fgets(line, sizeof line, p)) {
			double v;
			if (sscanf(line, "numpy_seconds %lf", &v) == 1)
				secs = v;
		}
		if (pclose(p) != 0)
			secs = NAN;
	}
	unlink(raw); /* 0.9 GB at 24 MP: not kept */
	return secs;
}

static double file_bytes(const char *dir, enum form form)
{
	double total = 0;
	for (int k = 0; k < NL; k++) {
		char file[PATH_MAX + 64];
		snprintf(file, sizeof file, "%s/frames/light-%d.%s", dir, k, form_ext[form]);
		struct stat st;
		if (stat(file, &st) == 0)
			total += (double)st.st_size;
	}
	return total;
}

static void fmt(char *b, size_t n, double v, const char *unit)
{
	if (isnan(v))
		snprintf(b, n, "-");
	else
		snprintf(b, n, "%.2f%s", v, unit);
}

int main(int argc, char **argv)
{
	(void)argc;
	/* BUILD is where this binary lives: BUILD/bench/decode_bench */
	ssize_t sl = readlink("/proc/self/exe", g_build, sizeof g_build - 1);
	if (sl <= 0) {
		fprintf(stderr, "%s: cannot find its own path\n", argv[0]);
		return 1;
	}
	g_build[sl] = 0;
	*strrchr(g_build, '/') = 0;
	*strrchr(g_build, '/') = 0;
	const char *mp_s = getenv("SWATCH_BENCH_MP");
	int mp = mp_s && atoi(mp_s) > 0 ? atoi(mp_s) : 24;
	const char *runs_s = getenv("SWATCH_BENCH_RUNS");
	int runs = runs_s && atoi(runs_s) > 0 ? atoi(runs_s) : 1;
	/* 3:2 frames, even sides (the DNG's Bayer quads) */
	int h = (int)lround(sqrt(mp * 1e6 / 1.5) / 2) * 2, w = (int)lround(h * 1.5 / 2) * 2;
	struct gen g;
	gen_init(&g, w, h);
	char root[PATH_MAX];
	snprintf(root, sizeof root, "%s/bench-decode", g_build);
	if (make_scans(&g, root)) {
		fprintf(stderr, "decode_bench: could not write the scans\n");
		gen_fini(&g);
		return 0;
	}
	char la[64] = "?";
	FILE *lf = fopen("/proc/loadavg", "r");
	if (lf) {
		if (!fgets(la, sizeof la, lf))
			snprintf(la, sizeof la, "?");
		fclose(lf);
		la[strcspn(la, "\n")] = 0;
	}
	printf("decode_bench: %d MP (%dx%d), %d lights, `swatch solve` with every map and the preview, best of %d;\n"
	       "load average at the start: %s (the machine may be shared: compare within this run)\n",
	       mp, w, h, NL, runs, la);
	/* the rows: each form, then the DNG stack at half size (ROW_HALF) */
	enum { ROW_HALF = NFORMS, NROWS };
	static const char *const row_name[NROWS] = { "JPEG", "PNG16", "DNG", "DNG/2" };
	struct run best[NROWS];
	double ref[NROWS], lib[NROWS], files[NROWS], decoded[NROWS], load[NROWS];
	for (int row = 0; row < NROWS; row++) {
		int f = row == ROW_HALF ? F_DNG : row, half = row == ROW_HALF;
		char dir[PATH_MAX + 32], out[PATH_MAX + 64];
		snprintf(dir, sizeof dir, "%s/%s", root, form_name[f]);
		snprintf(out, sizeof out, "%s/%s-material%s", root, form_name[f], half ? "-half" : "");
		files[row] = file_bytes(dir, (enum form)f);
		/* what the solve decodes: a quarter of the pixels at half size */
		decoded[row] = (double)w * h * 3 * NL * (f == F_JPEG ? 1 : 2) / (half ? 4 : 1);
		if (half) {
			ref[row] = time_tool("dcraw_emu",
					     "OMP_NUM_THREADS=1 dcraw_emu -4 -w -o 1 -h -t 0 -Z - '%s' >/dev/null 2>&1", dir,
					     (enum form)f);
			lib[row] = NAN;
		} else if (f == F_JPEG) {
			ref[row] = time_tool("djpeg", "djpeg -outfile /dev/null '%s'", dir, (enum form)f);
			lib[row] = time_inproc(dir, (enum form)f, 0);
		} else if (f == F_PNG) {
			ref[row] = time_inproc(dir, (enum form)f, 1);
			lib[row] = time_inproc(dir, (enum form)f, 0);
		} else {
			ref[row] = time_tool("dcraw_emu",
					     "OMP_NUM_THREADS=1 dcraw_emu -4 -w -o 1 -q 0 -t 0 -Z - '%s' >/dev/null 2>&1", dir,
					     (enum form)f);
			lib[row] = NAN;
		}
		load[row] = time_load(dir, half);
		memset(&best[row], 0, sizeof best[row]);
		for (int r = 0; r < runs; r++) {
			struct run x;
			if (run_solve_exe_with(g_build, dir, out, 1, half ? "--raw-half" : NULL, &x))
				break;
			if (!best[row].ok || x.wall < best[row].wall)
				best[row] = x;
		}
	}
	double numpy = run_numpy(&g, root);

	printf("\n%-6s %9s %9s  %-26s %9s %7s %8s %7s\n", "stack", "files MB", "decoded", "1-thread decode of the six",
	       "solve", "x ref", "peak RSS", "x dec");
	for (int f = 0; f < NROWS; f++) {
		char r1[32], r2[32], s[32], x[32], rss[32], rx[32], refs[64];
		fmt(r1, sizeof r1, ref[f], " s");
		fmt(r2, sizeof r2, lib[f], " s");
		const char *rn = f == F_JPEG ? "djpeg" : f == F_PNG ? "OpenCV" : f == ROW_HALF ? "dcraw_emu -h" : "dcraw_emu";
		const char *ln = f == F_JPEG ? "jpegdec" : f == F_PNG ? "pngdec" : "";
		if (f >= F_DNG)
			snprintf(refs, sizeof refs, "%s %s", rn, r1);
		else
			snprintf(refs, sizeof refs, "%s %s, %s %s", rn, r1, ln, r2);
		fmt(s, sizeof s, best[f].ok ? best[f].wall : NAN, " s");
		fmt(x, sizeof x, best[f].ok ? best[f].wall / ref[f] : NAN, "x");
		fmt(rss, sizeof rss, best[f].ok ? best[f].rss_bytes / 1e9 : NAN, " GB");
		fmt(rx, sizeof rx, best[f].ok ? best[f].rss_bytes / decoded[f] : NAN, "x");
		printf("%-6s %9.1f %7.0f MB  %-26s %9s %7s %8s %7s\n", row_name[f], files[f] / 1e6, decoded[f] / 1e6, refs,
		       s, x, rss, rx);
	}
	printf("\nstages (material.json timings, s; the results page after the total; the export's and the page's\n"
	       "CPU seconds over every thread, timings_cpu; the material folder's size)\n"
	       "%-6s %6s %6s %6s %7s %6s %6s %6s %6s %7s %6s %6s %6s %7s %6s %9s\n", "stack", "load",
	       "calib", "solve", "flatten", "matte", "height", "tile", "files", "preview", "export", "total", "page",
	       "exp-cpu", "pg-cpu", "folder");
	for (int f = 0; f < NROWS; f++) {
		const struct run *r = &best[f];
		if (!r->ok) {
			printf("%-6s (the solve failed)\n", row_name[f]);
			continue;
		}
		printf("%-6s %6.2f %6.2f %6.2f %7.2f %6.2f %6.2f %6.2f %6.2f %7.2f %6.2f %6.2f %6.2f %7.2f %6.2f %6.1f MB\n",
		       row_name[f], r->load, r->calibrate, r->solve, r->flatten, r->matte, r->height, r->tile, r->export_files,
		       r->preview, r->export_maps, r->total, r->page, r->export_cpu, r->page_cpu, r->folder_bytes / 1e6);
	}
	printf("\nthe load alone in this process (frames_load on every core, right after the references):\n");
	for (int f = 0; f < NROWS; f++) {
		char l[32], x[32];
		fmt(l, sizeof l, load[f], " s");
		fmt(x, sizeof x, load[f] / ref[f], "x");
		printf("  %-6s %s, %s the 1-thread reference\n", row_name[f], l, x);
	}
	{
		char hx[32];
		fmt(hx, sizeof hx, best[ROW_HALF].ok && best[F_DNG].ok ? best[ROW_HALF].wall / ref[F_DNG] : NAN, "x");
		printf("\nDNG/2 (swatch solve --raw-half, maps at half the frames' size): %s full-size dcraw_emu\n", hx);
	}
	char np[32];
	fmt(np, sizeof np, numpy, " s");
	printf("\nnumpy least squares (RelightLab's way, the solve alone) on the JPEG stack decoded: %s\n", np);
	printf("targets: JPEG solve <= %.1fx djpeg: %s; DNG solve <= %.1fx dcraw_emu: %s; peak RSS <= %.0fx decoded:"
	       " %s %s %s\n",
	       TARGET_JPEG_X,
	       !best[F_JPEG].ok || isnan(ref[F_JPEG]) ? "-" : best[F_JPEG].wall <= TARGET_JPEG_X * ref[F_JPEG] ? "met" : "not met",
	       TARGET_DNG_X,
	       !best[F_DNG].ok || isnan(ref[F_DNG]) ? "-" : best[F_DNG].wall <= TARGET_DNG_X * ref[F_DNG] ? "met" : "not met",
	       TARGET_RSS_X, best[F_JPEG].ok && best[F_JPEG].rss_bytes <= TARGET_RSS_X * decoded[F_JPEG] ? "JPEG met" : "JPEG not met",
	       best[F_PNG].ok && best[F_PNG].rss_bytes <= TARGET_RSS_X * decoded[F_PNG] ? "PNG16 met" : "PNG16 not met",
	       best[F_DNG].ok && best[F_DNG].rss_bytes <= TARGET_RSS_X * decoded[F_DNG] ? "DNG met" : "DNG not met");
	gen_fini(&g);
	return 0;
}
