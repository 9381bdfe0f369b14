/* solve_bench.c: the solver's benchmark (issue 11). For 6, 12 and 24 MP scans of six lights
 * (RGB 16-bit PNG) it times `swatch solve` stage by stage (each stage's best of three runs)
 * with its peak RSS, and beside it, on
 * the same stack in memory: the memory-bandwidth floor (reading the decoded input once), the
 * solve kernel in this process, and the usual numpy least squares (bench/numpy_lstsq.py).
 * Scans are synthesised once into BUILD/bench-scans/ and reused. Timings only: it never
 * fails on a slow machine. SWATCH_BENCH_SIZES=6,12,24 (megapixels) picks the sizes. The
 * streamed solve is timed with the scan's distant lights and again with point lights (a
 * calib.json of lamps 500 mm away: the falloff and light vector per pixel). */
#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stddef.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "img/img.h"
#include "pipeline/pipeline.h"
#include "pipeline/stream.h"
#include "solve/calib.h"
#include "solve/frames.h"
#include "solve/nearlight.h"
#include "solve/photometric.h"

#define NL 6                /* lights */
#define GEN_VERSION 1       /* bump when the synthetic scan changes: cached scans regenerate */
#define PNG_LEVEL 1         /* the test input's zlib level: fast to write, a real PNG to read */
#define MAX_SIZES 8

static const double TARGET_FLOOR_X = 4.0;  /* solve <= 4x the floor (24 MP) */
static const double TARGET_NUMPY_X = 50.0; /* numpy >= 50x the solve (24 MP) */
static const double TARGET_RSS_X = 2.0;    /* peak RSS <= 2x the decoded input */
static const double TARGET_EXPORT_S = 0.5; /* all maps written in 0.5 s (24 MP, issue 25) */
static const double TARGET_FOLDER_MB = 250; /* the default material folder (24 MP, issue 27) */
static const double TARGET_STREAM_S = 1.0; /* streamed: maps 1 s after the last frame (24 MP) */

static char g_build[PATH_MAX];
static int g_threads = 1;
static int g_kernel = PS_KERNEL_AUTO; /* the one ps_solve picked */

/* ---- the synthetic scan ------------------------------------------------------------------
 * A weave-like height field h = A sin(X) sin(Y) (X, Y: thread phase along columns, rows), a
 * plaid albedo with a few bright threads that saturate, six lights at 40 degrees elevation,
 * a little hashed noise. Deterministic: the PNG files and the in-memory stack agree sample
 * for sample. */

#include "benchgen.h"
#include "benchsolve.h"

static inline uint32_t hash3(uint32_t a, uint32_t b, uint32_t c)
{
	uint32_t h = a * 0x9E3779B1u ^ (b + 0x7F4A7C15u) * 0x85EBCA77u ^ c * 0xC2B2AE3Du;
	h ^= h >> 15;
	h *= 0x2C1B3C6Du;
	h ^= h >> 12;
	return h;
}

/* One row of light k: RGB samples at out[x * stride + c * cstride]. */
static void gen_row(const struct gen *g, int k, int y, uint16_t *out, size_t stride, size_t cstride)
{
	const float A = 0.9f, lx = (float)g->L[k][0], ly = (float)g->L[k][1], lz = (float)g->L[k][2];
	static const float base[3][3] = { { 0.75f, 0.30f, 0.20f }, { 0.25f, 0.55f, 0.70f }, { 0.9f, 0.85f, 0.8f } };
	int band_y = (y / 46) % 3;
	for (int x = 0; x < g->w; x++) {
		/* image rows go down, the camera's y goes up */
		float hx = A * g->cx[x] * g->sy[y], hy = -A * g->sx[x] * g->cy[y];
		float nx = -hx, ny = -hy, nz = 1.0f;
		float inv = 1.0f / sqrtf(nx * nx + ny * ny + nz * nz);
		float s = (nx * lx + ny * ly + nz * lz) * inv;
		s = s > 0 ? s : 0;
		int band = (band_y + (x / 46) % 3) % 3;
		float yarn = 0.8f + 0.25f * g->sx[x] * g->sy[y];
		uint32_t hsh = hash3((uint32_t)x, (uint32_t)y, (uint32_t)k);
		for (int c = 0; c < 3; c++) {
			float noise = ((float)((hsh >> (c * 8)) & 255) - 127.5f) * (0.002f / 128.0f);
			float v = 1.2f * base[band][c] * yarn * s + 0.01f + noise;
			float q = v * 65535.0f + 0.5f;
			out[(size_t)x * stride + (size_t)c * cstride] =
				(uint16_t)(q < 0 ? 0 : q > 65535.0f ? 65535.0f : q);
		}
	}
}

struct frame_job {
	const struct gen *g;
	const char *dir;
	int next;  /* atomic: next light to write */
	int failed;
};

static void *write_frames(void *arg)
{
	struct frame_job *j = arg;
	const struct gen *g = j->g;
	struct img im;
	struct sw_err err = { { 0 }, 0 };
	if (img_alloc(&im, g->w, g->h, 3, IMG_U16, &err)) {
		fprintf(stderr, "solve_bench: %s\n", err.msg);
		__atomic_store_n(&j->failed, 1, __ATOMIC_RELAXED);
		return NULL;
	}
	for (;;) {
		int k = __atomic_fetch_add(&j->next, 1, __ATOMIC_RELAXED);
		if (k >= NL)
			break;
		for (int y = 0; y < g->h; y++)
			gen_row(g, k, y, (uint16_t *)im.data + (size_t)y * (size_t)g->w * 3, 3, 1);
		char path[PATH_MAX + 32];
		snprintf(path, sizeof path, "%s/frames/light-%d.png", j->dir, k);
		if (img_write_png(path, &im, PNG_LEVEL, &err)) {
			fprintf(stderr, "solve_bench: %s\n", err.msg);
			__atomic_store_n(&j->failed, 1, __ATOMIC_RELAXED);
			break;
		}
	}
	img_free(&im);
	return NULL;
}

/* Writes the scan folder dir (frames/light-K.png, scan.json with the lights, a stamp). */
static int write_scan(const struct gen *g, const char *dir)
{
	char path[PATH_MAX + 32];
	struct sw_err err = { { 0 }, 0 };
	snprintf(path, sizeof path, "%s/frames", dir);
	if (sw_mkdir_p(path, 0755, &err)) {
		fprintf(stderr, "solve_bench: %s\n", err.msg);
		return -1;
	}
	struct frame_job j = { g, dir, 0, 0 };
	int nt = g_threads > NL ? NL : g_threads;
	pthread_t th[NL];
	int started = 0;
	for (int t = 1; t < nt; t++)
		if (pthread_create(&th[started], NULL, write_frames, &j) == 0)
			started++;
	write_frames(&j);
	for (int t = 0; t < started; t++)
		pthread_join(th[t], NULL);
	if (j.failed)
		return -1;
	json_t *s = json_object();
	json_object_set_new(s, "format", json_string("swatch-scan/1"));
	char id[64];
	snprintf(id, sizeof id, "bench-%dx%d", g->w, g->h);
	json_object_set_new(s, "id", json_string(id));
	json_object_set_new(s, "color", json_string("linear"));
	json_t *fr = json_array(), *li = json_array();
	for (int k = 0; k < NL; k++) {
		char file[32];
		snprintf(file, sizeof file, "frames/light-%d.png", k);
		json_array_append_new(fr, json_pack("{s:s, s:i, s:s}", "role", "light", "light", k, "file", file));
		json_array_append_new(li, json_pack("[f, f, f]", g->L[k][0], g->L[k][1], g->L[k][2]));
	}
	json_object_set_new(s, "frames", fr);
	json_object_set_new(s, "lights", li);
	json_object_set_new(s, "mm_per_px", json_real(0.05));
	snprintf(path, sizeof path, "%s/scan.json", dir);
	int rc = json_dump_file(s, path, JSON_INDENT(2));
	json_decref(s);
	if (rc)
		return -1;
	snprintf(path, sizeof path, "%s/bench-stamp", dir);
	FILE *f = fopen(path, "w");
	if (!f)
		return -1;
	fprintf(f, "%d %d %d %d\n", GEN_VERSION, g->w, g->h, PNG_LEVEL);
	return fclose(f);
}

/* The bench scan under point lights, in pdir: its frames linked, scan.json without lights
 * and with a focal length (the camera 600 mm over the swatch), and a calib.json of the lamps
 * 500 mm from the centre along the scan's directions, powers 1 (what `swatch calibrate`
 * leaves in the folder: the solve takes SCANDIR/calib.json). */
static int write_point_scan(const struct gen *g, const char *dir, const char *pdir)
{
	char path[PATH_MAX + 32], target[PATH_MAX + 32];
	struct sw_err err = { { 0 }, 0 };
	if (sw_mkdir_p(pdir, 0755, &err)) {
		fprintf(stderr, "solve_bench: %s\n", err.msg);
		return -1;
	}
	snprintf(path, sizeof path, "%s/frames", pdir);
	snprintf(target, sizeof target, "%s/frames", dir);
	unlink(path);
	if (symlink(target, path))
		return -1;
	const double mm_per_px = 0.05, focal = 600.0 / mm_per_px;
	json_t *s = json_object();
	json_object_set_new(s, "format", json_string("swatch-scan/1"));
	char id[64];
	snprintf(id, sizeof id, "bench-point-%dx%d", g->w, g->h);
	json_object_set_new(s, "id", json_string(id));
	json_object_set_new(s, "color", json_string("linear"));
	json_t *fr = json_array();
	for (int k = 0; k < NL; k++) {
		char file[32];
		snprintf(file, sizeof file, "frames/light-%d.png", k);
		json_array_append_new(fr, json_pack("{s:s, s:i, s:s}", "role", "light", "light", k, "file", file));
	}
	json_object_set_new(s, "frames", fr);
	json_object_set_new(s, "mm_per_px", json_real(mm_per_px));
	json_object_set_new(s, "camera", json_pack("{s:f}", "focal_px", focal));
	snprintf(path, sizeof path, "%s/scan.json", pdir);
	int rc = json_dump_file(s, path, JSON_INDENT(2));
	json_decref(s);
	if (rc)
		return -1;
	struct nl_geom geo;
	if (nl_geom_init(&geo, g->w, g->h, focal, mm_per_px, NULL, &err)) {
		fprintf(stderr, "solve_bench: %s\n", err.msg);
		return -1;
	}
	struct calib c;
	memset(&c, 0, sizeof c);
	c.n = NL;
	c.w = g->w;
	c.h = g->h;
	c.perspective = 1;
	c.focal_px = focal;
	c.point = 1;
	c.plane_z_mm = geo.plane_z;
	snprintf(c.sphere_from, sizeof c.sphere_from, "file");
	snprintf(c.position_from, sizeof c.position_from, "config");
	snprintf(c.power_from, sizeof c.power_from, "shading");
	for (int k = 0; k < NL; k++) {
		for (int i = 0; i < 3; i++)
			c.lights[k].position[i] = geo.ref[i] + 500.0 * g->L[k][i];
		c.lights[k].power = 1;
	}
	nl_at_ref(&c, geo.ref);
	json_t *j = calib_to_json(&c);
	snprintf(path, sizeof path, "%s/calib.json", pdir);
	rc = json_dump_file(j, path, JSON_INDENT(1));
	json_decref(j);
	return rc ? -1 : 0;
}

static int scan_is_current(const struct gen *g, const char *dir)
{
	char path[PATH_MAX + 32];
	snprintf(path, sizeof path, "%s/bench-stamp", dir);
	FILE *f = fopen(path, "r");
	if (!f)
		return 0;
	int v, w, h, l;
	int ok = fscanf(f, "%d %d %d %d", &v, &w, &h, &l) == 4 && v == GEN_VERSION && w == g->w &&
		 h == g->h && l == PNG_LEVEL;
	fclose(f);
	return ok;
}

/* ---- the stack in memory ------------------------------------------------------------------ */

/* Decoded input: planar uint16 [light][channel][pixel], what the PNGs hold. */
static uint16_t *make_stack_u16(const struct gen *g)
{
	size_t np = (size_t)g->w * (size_t)g->h;
	uint16_t *s = sw_try_malloc_array(np * NL * 3, sizeof(uint16_t));
	if (!s)
		return NULL;
	for (int k = 0; k < NL; k++)
		for (int y = 0; y < g->h; y++)
			gen_row(g, k, y, s + (size_t)k * 3 * np + (size_t)y * (size_t)g->w, 1, np);
	return s;
}

/* The stack as frames_load leaves it (blocked linear codes, saturated samples marked), from
 * the planar stack s. */
static int make_frames(const struct gen *g, const uint16_t *s, double saturation, struct ps_frames *f)
{
	struct sw_err err = { { 0 }, 0 };
	size_t np = (size_t)g->w * (size_t)g->h;
	if (frames_begin(f, NL, 0, 0, saturation, &err) || frames_alloc(f, g->w, g->h, &err)) {
		fprintf(stderr, "solve_bench: %s\n", err.msg);
		frames_free(f);
		return -1;
	}
	f->saturation_checked = 1;
	const unsigned sq = (unsigned)ceil(saturation * 65535.0);
	for (int k = 0; k < NL; k++) {
		const uint16_t *r = s + (size_t)k * 3 * np, *gg = r + np, *b = gg + np;
		for (size_t i = 0; i < np; i++) {
			int sat = r[i] >= sq || gg[i] >= sq || b[i] >= sq;
			*ps_at(f, k, 0, i) = sat ? PS_SAT16 : r[i] > 65534 ? 65534 : r[i];
			*ps_at(f, k, 1, i) = sat ? PS_SAT16 : gg[i] > 65534 ? 65534 : gg[i];
			*ps_at(f, k, 2, i) = sat ? PS_SAT16 : b[i] > 65534 ? 65534 : b[i];
		}
	}
	return 0;
}

/* ---- the memory floor: every sample read once, with every core ----------------------------- */

struct sum_job {
	const void *base;
	size_t count;     /* samples */
	int bytes;        /* 2: uint16, 4: float */
	int next;         /* atomic chunk index */
	double acc;       /* result, to keep the reads alive */
	pthread_mutex_t lock;
};

#define SUM_CHUNK ((size_t)1 << 16)

__attribute__((target_clones("avx2", "default")))
static uint64_t sum_u16(const uint16_t *p, size_t n)
{
	uint32_t s = 0; /* 65536 samples of at most 65535 fit */
	for (size_t i = 0; i < n; i++)
		s += p[i];
	return s;
}

__attribute__((target_clones("avx2", "default")))
static float sum_f32(const float *p, size_t n)
{
	float s[16] = { 0 };
	size_t i = 0;
	for (; i + 16 <= n; i += 16)
		for (int l = 0; l < 16; l++)
			s[l] += p[i + (size_t)l];
	for (; i < n; i++)
		s[0] += p[i];
	float t = 0;
	for (int l = 0; l < 16; l++)
		t += s[l];
	return t;
}

static void *sum_worker(void *arg)
{
	struct sum_job *j = arg;
	double acc = 0;
	size_t chunks = (j->count + SUM_CHUNK - 1) / SUM_CHUNK;
	for (;;) {
		size_t c = (size_t)__atomic_fetch_add(&j->next, 1, __ATOMIC_RELAXED);
		if (c >= chunks)
			break;
		size_t at = c * SUM_CHUNK, n = at + SUM_CHUNK > j->count ? j->count - at : SUM_CHUNK;
		if (j->bytes == 2)
			acc += (double)sum_u16((const uint16_t *)j->base + at, n);
		else
			acc += sum_f32((const float *)j->base + at, n);
	}
	pthread_mutex_lock(&j->lock);
	j->acc += acc;
	pthread_mutex_unlock(&j->lock);
	return NULL;
}

/* Seconds to read count samples of `bytes` each at base once (best of reps). */
static double read_floor(const void *base, size_t count, int bytes, int reps)
{
	double best = 1e30;
	for (int r = 0; r < reps; r++) {
		struct sum_job j = { base, count, bytes, 0, 0, PTHREAD_MUTEX_INITIALIZER };
		pthread_t th[256];
		int started = 0;
		double t0 = sw_now();
		for (int t = 1; t < g_threads && t < 256; t++)
			if (pthread_create(&th[started], NULL, sum_worker, &j) == 0)
				started++;
		sum_worker(&j);
		for (int t = 0; t < started; t++)
			pthread_join(th[t], NULL);
		double dt = sw_now() - t0;
		best = dt < best ? dt : best;
		if (j.acc == 42.0) /* never: keeps the sum observable */
			fprintf(stderr, ".");
	}
	return best;
}

/* ---- running swatch solve in a child ----------------------------------------------------- */

#define SOLVE_RUNS 3

/* Each stage's time the least of best's and r's, the peak RSS the larger (first: r as is). */
static void run_best(struct run *best, const struct run *r, int first)
{
	if (first) {
		*best = *r;
		return;
	}
	double *b[] = { &best->load, &best->calibrate, &best->solve, &best->flatten, &best->matte, &best->height,
			&best->tile, &best->export_maps, &best->export_files, &best->finish, &best->total };
	const double *v[] = { &r->load, &r->calibrate, &r->solve, &r->flatten, &r->matte, &r->height,
			      &r->tile, &r->export_maps, &r->export_files, &r->finish, &r->total };
	for (size_t i = 0; i < sizeof b / sizeof *b; i++)
		if (*v[i] < *b[i])
			*b[i] = *v[i];
	if (r->rss_bytes > best->rss_bytes)
		best->rss_bytes = r->rss_bytes;
}

/* ---- numpy ------------------------------------------------------------------------------- */

static double run_numpy(const char *raw, const struct gen *g)
{
	char lights[512] = "", cmd[PATH_MAX * 2 + 1024];
	for (int k = 0; k < NL; k++) {
		size_t l = strlen(lights);
		snprintf(lights + l, sizeof lights - l, "%s%.9f,%.9f,%.9f", k ? ";" : "", g->L[k][0],
			 g->L[k][1], g->L[k][2]);
	}
	snprintf(cmd, sizeof cmd, "/usr/bin/python3 bench/numpy_lstsq.py '%s' %d %d %d '%s'", raw, NL,
		 g->w, g->h, lights);
	FILE *p = popen(cmd, "r");
	if (!p)
		return NAN;
	char line[256];
	double s = NAN;
	while (fgets(line, sizeof line, p)) {
		double v;
		if (sscanf(line, "numpy_seconds %lf", &v) == 1)
			s = v;
	}
	if (pclose(p) != 0)
		return NAN;
	return s;
}

static int dump_stack(const char *path, const uint16_t *s, size_t n)
{
	char tmp[PATH_MAX + 8];
	snprintf(tmp, sizeof tmp, "%s.tmp", path);
	FILE *f = fopen(tmp, "wb");
	if (!f)
		return -1;
	size_t done = fwrite(s, sizeof *s, n, f);
	if (fclose(f) || done != n)
		return -1;
	return rename(tmp, path);
}

/* ---- the scan streamed, as swatchd solves it ------------------------------------------------
 * In a child: each frame is handed to a solve stream (pipeline/stream.h) and the next only after
 * it is decoded, as if the camera took at least that long to deliver it; the clock starts when
 * the last frame arrives and stops when the maps are in memory, done (writing them aside:
 * solve_scan's export times are taken off). */

struct stream_run {
	double ready;      /* last frame handed over -> maps done, writing aside */
	double solve_all;  /* the same, writing included */
	double rss_bytes;
	int ok;
};

/* The solve's progress: when the export stage starts, the maps are in memory. */
static void on_stage(void *user, const char *stage, int step, int steps)
{
	(void)step, (void)steps;
	if (strcmp(stage, "export") == 0)
		*(double *)user = sw_now();
}

static void stream_child(const char *scandir, const char *outdir, int fd)
{
	struct sw_err err = { { 0 }, 0 };
	struct scan s;
	if (scan_load(scandir, &s, 0, &err))
		goto fail;
	struct solve_opts o;
	solve_opts_default(&o);
	o.preview = 0;
	o.outdir = outdir;
	struct ps_stream *st = ps_stream_new(s.nlights, scan_role_frame(&s, ROLE_DARK, BACKDROP_NONE) != NULL,
					     s.srgb, o.saturation, 0, &err);
	if (!st)
		goto fail;
	double t_last = 0;
	for (int k = 0; k < s.nlights; k++) {
		char path[PATH_MAX];
		const struct scan_frame *fr = scan_light_frame(&s, k);
		if (scan_path(&s, fr->file, path, sizeof path))
			goto fail;
		t_last = sw_now();
		ps_stream_add(st, k, path, fr->file, NULL);
		if (k + 1 < s.nlights)
			ps_stream_wait(st);
	}
	struct solve_prepared prep;
	if (ps_stream_finish(st, &prep, &err))
		goto fail;
	ps_stream_free(st);
	o.prepared = &prep;
	double t_export = 0;
	o.progress = on_stage;
	o.user = &t_export;
	struct solve_result res;
	if (solve_scan(scandir, &o, &res, &err))
		goto fail;
	double all = sw_now() - t_last;
	/* ready: the export stage reached, less the tile's files written before it (the maps,
	 * material.json and its fsync, which flushes the maps on ext4, all come after) */
	json_t *t = json_object_get(res.material, "timings");
	double ready = t_export - t_last - json_number_value(json_object_get(t, "export_tile"));
	dprintf(fd, "%.6f %.6f\n", ready, all);
	solve_result_free(&res);
	solve_prepared_free(&prep);
	scan_free(&s);
	_exit(0);
fail:
	fprintf(stderr, "solve_bench: streamed solve of %s: %s\n", scandir, err.msg);
	_exit(1);
}

static int run_streamed(const char *scandir, const char *outdir, struct stream_run *r)
{
	memset(r, 0, sizeof *r);
	int p[2];
	if (pipe(p))
		return -1;
	fflush(stdout);
	pid_t pid = fork();
	if (pid < 0)
		return -1;
	if (pid == 0) {
		/* a fresh image (this process's own memory would count in the child's peak RSS):
		 * this program again, told to run stream_child */
		close(p[0]);
		char fd[16];
		snprintf(fd, sizeof fd, "%d", p[1]);
		execl("/proc/self/exe", "solve_bench", "--stream-child", scandir, outdir, fd, (char *)NULL);
		fprintf(stderr, "solve_bench: cannot run itself: %s\n", strerror(errno));
		_exit(127);
	}
	close(p[1]);
	char buf[128] = { 0 };
	ssize_t n = read(p[0], buf, sizeof buf - 1);
	close(p[0]);
	int status;
	struct rusage ru;
	if (wait4(pid, &status, 0, &ru) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0 || n <= 0)
		return -1;
	if (sscanf(buf, "%lf %lf", &r->ready, &r->solve_all) != 2)
		return -1;
	r->rss_bytes = (double)ru.ru_maxrss * 1024.0;
	r->ok = 1;
	return 0;
}

/* ---- swatchd on the mock rig --------------------------------------------------------------
 * The real daemon scans the bench scan (the mock camera replays its frames, its lights come
 * from its scan.json) and solves it, as an operator's scan: frames written, checked while the
 * next is shot, streamed into the solve. The clock starts when the camera hands over the last
 * frame (rig.trace's "downloaded" line, CLOCK_MONOTONIC) and stops at the solve's export
 * progress event (read through swatchctl --json, on the same clock), less the tile's files
 * written before it, as for the stream above. The frame check runs in full but its camera
 * shift limit is raised to 1000 px: the bench's synthetic shading moves its phase correlation
 * by up to ~260 px from light to light, which a real weave does not. The camera is run two
 * ways. Sending: each capture takes 0.3 s (exposure, the camera's processing), then the file
 * comes at 100 MB/s, what a USB 3 camera sustains (the 24 MP PNG, 119 MB, in 1.2 s); swatchd
 * decodes and writes it as it comes. Unpaced: each capture takes 1 s, then the file comes as
 * fast as the page cache reads it (about 0.1 s), and the decode falls behind the download.
 * With no delay at all the replay outruns any camera and frames queue. */
struct daemon_run {
	double ready;      /* last frame downloaded -> maps in memory */
	double rss_bytes;  /* swatchd's VmHWM */
	int ok;
};

static long vm_hwm_kib(pid_t pid)
{
	char path[64], line[256];
	snprintf(path, sizeof path, "/proc/%d/status", (int)pid);
	FILE *f = fopen(path, "r");
	long v = -1;
	while (f && fgets(line, sizeof line, f))
		if (!strncmp(line, "VmHWM:", 6))
			v = strtol(line + 6, NULL, 10);
	if (f)
		fclose(f);
	return v;
}

/* The time of the trace's last "downloaded light" line, or -1. */
static double last_download(const char *trace)
{
	FILE *f = fopen(trace, "r");
	char line[256];
	double t = -1;
	while (f && fgets(line, sizeof line, f)) {
		char *at = strstr(line, " t=");
		if (at && !strncmp(line, "downloaded light", 16))
			t = strtod(at + 3, NULL);
	}
	if (f)
		fclose(f);
	return t;
}

static int run_daemon(const char *scandir, int sending, struct daemon_run *r)
{
	memset(r, 0, sizeof *r);
	char tmp[] = "/tmp/swatch-solve-bench.XXXXXX";
	if (!mkdtemp(tmp))
		return -1;
	char swatchd[PATH_MAX + 16], swatchctl[PATH_MAX + 16], o[6][PATH_MAX + 48], sock[PATH_MAX + 16], log[PATH_MAX + 8];
	snprintf(swatchd, sizeof swatchd, "%s/swatchd", g_build);
	snprintf(swatchctl, sizeof swatchctl, "%s/swatchctl", g_build);
	snprintf(sock, sizeof sock, "%s/sock", tmp);
	snprintf(log, sizeof log, "%s/log", tmp);
	snprintf(o[0], sizeof o[0], "socket.path=%s", sock);
	snprintf(o[1], sizeof o[1], "scan.dir=%s/scans", tmp);
	snprintf(o[2], sizeof o[2], "camera.replay=%s", scandir);
	snprintf(o[3], sizeof o[3], "daemon.state_dir=%s/state", tmp);
	snprintf(o[4], sizeof o[4], "rig.trace=%s/trace", tmp);
	snprintf(o[5], sizeof o[5], "%s/trace", tmp);
	int rc = -1;
	fflush(stdout);
	pid_t pid = fork();
	if (pid < 0)
		goto out;
	if (pid == 0) {
		if (!freopen(log, "w", stderr))
			_exit(127);
		execl(swatchd, "swatchd", "--foreground", "-o", o[0], "-o", o[1], "-o", o[2], "-o", o[3], "-o", o[4],
		      "-o", "rig.trace_times=true", "-o", "scan.settle_ms=0", "-o", "scan.dark_frame=false",
		      "-o", "scan.check_max_shift_px=1000", "-o", "daemon.log_level=warn", "-o",
		      sending ? "camera.latency_ms=300" : "camera.latency_ms=1000", "-o",
		      sending ? "camera.transfer_mb_s=100" : "camera.transfer_mb_s=0", (char *)NULL);
		_exit(127);
	}
	for (int i = 0; i < 400 && access(sock, F_OK) != 0; i++)
		usleep(25000);
	char cmd[3 * PATH_MAX];
	snprintf(cmd, sizeof cmd, "'%s' -s '%s' --json scan --wait 2>&1", swatchctl, sock);
	FILE *p = popen(cmd, "r");
	if (!p)
		goto stop;
	char line[1 << 16], material[PATH_MAX] = "";
	double t_export = -1;
	while (fgets(line, sizeof line, p)) {
		double t = sw_now();
		json_t *ev = json_loads(line, 0, NULL);
		const char *kind = json_string_value(json_object_get(ev, "event"));
		const char *stage = json_string_value(json_object_get(ev, "stage"));
		if (kind && !strcmp(kind, "progress") && stage && !strcmp(stage, "export") && t_export < 0)
			t_export = t;
		if (kind && !strcmp(kind, "done") && json_string_value(json_object_get(ev, "material")))
			snprintf(material, sizeof material, "%s", json_string_value(json_object_get(ev, "material")));
		if (kind && !strcmp(kind, "error"))
			fprintf(stderr, "solve_bench: swatchd's scan failed: %s", line);
		json_decref(ev);
	}
	int st = pclose(p);
	long hwm = vm_hwm_kib(pid);
	double t_last = last_download(o[5]);
	if (st != 0 || t_export < 0 || t_last < 0 || !material[0]) {
		fprintf(stderr, "solve_bench: swatchd's scan of %s did not finish (log in %s)\n", scandir, log);
		goto stop;
	}
	char mj[PATH_MAX + 32];
	snprintf(mj, sizeof mj, "%s/material.json", material);
	json_t *m = json_load_file(mj, 0, NULL);
	double tile_files = json_number_value(json_object_get(json_object_get(m, "timings"), "export_tile"));
	json_decref(m);
	r->ready = t_export - t_last - tile_files;
	r->rss_bytes = hwm * 1024.0;
	r->ok = 1;
	rc = 0;
stop:
	kill(pid, SIGTERM);
	waitpid(pid, NULL, 0);
out:
	if (rc == 0) {
		snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmp);
		if (system(cmd) != 0)
			fprintf(stderr, "solve_bench: could not remove %s\n", tmp);
	}
	return rc;
}

/* ---- the table ----------------------------------------------------------------------------- */

struct result {
	int mp, w, h;
	struct run run;
	double decoded_bytes, floor_u16, kernel, kernel_fresh, numpy;
	double by_kernel[PS_KERNEL_AVX512 + 1]; /* faulted-in outputs, each kernel (NAN: not here) */
	struct stream_run st, st_point; /* the scan's distant lights; point lights */
	struct daemon_run dm, dm_unpaced; /* the camera sending at 100 MB/s; unpaced */
	double gen_s;
	int generated;
};

static void fmt_s(char *b, size_t n, double s, double mp)
{
	if (!isfinite(s))
		snprintf(b, n, "%8s %8s", "-", "");
	else if (s < 5e-4)
		snprintf(b, n, "%8.4f %8s", s, "");
	else
		snprintf(b, n, "%8.3f %8.1f", s, mp / s);
}

static void row(const char *name, const struct result *rs, int n, size_t off)
{
	printf("%-28s", name);
	for (int i = 0; i < n; i++) {
		char b[64];
		double v = *(const double *)((const char *)&rs[i] + off);
		fmt_s(b, sizeof b, v, rs[i].w * (double)rs[i].h / 1e6);
		printf(" | %s", b);
	}
	printf("\n");
}

static void row_text(const char *name, const struct result *rs, int n,
		     void (*cell)(const struct result *, char *, size_t))
{
	printf("%-28s", name);
	for (int i = 0; i < n; i++) {
		char b[64];
		cell(&rs[i], b, sizeof b);
		printf(" | %17s", b);
	}
	printf("\n");
}

static void c_rss(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, "%.2f GB", r->run.rss_bytes / 1e9);
}
static void c_decoded(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, "%.2f GB", r->decoded_bytes / 1e9);
}
static void c_rss_x(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, "%.2fx", r->run.rss_bytes / r->decoded_bytes);
}
static void c_floor_gbs(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, "%.1f GB/s", r->decoded_bytes / r->floor_u16 / 1e9);
}
static void c_solve_floor(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, "%.2fx", r->run.solve / r->floor_u16);
}
static void c_kernel_floor(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, "%.2fx", r->kernel / r->floor_u16);
}
static void c_numpy_solve(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, "%.1fx", r->numpy / r->run.solve);
}
static void c_st_ready(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->st.ok ? "%.3f s" : "failed", r->st.ready);
}
static void c_stp_ready(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->st_point.ok ? "%.3f s" : "failed", r->st_point.ready);
}
static void c_st_all(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->st.ok ? "%.3f s" : "failed", r->st.solve_all);
}
static void c_st_rss(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->st.ok ? "%.2fx" : "failed", r->st.rss_bytes / r->decoded_bytes);
}
static void c_dm_ready(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->dm.ok ? "%.3f s" : "failed", r->dm.ready);
}
static void c_dm_rss(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->dm.ok ? "%.2fx" : "failed", r->dm.rss_bytes / r->decoded_bytes);
}
static void c_dmu_ready(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->dm_unpaced.ok ? "%.3f s" : "failed", r->dm_unpaced.ready);
}
static void c_dmu_rss(const struct result *r, char *b, size_t n)
{
	snprintf(b, n, r->dm_unpaced.ok ? "%.2fx" : "failed", r->dm_unpaced.rss_bytes / r->decoded_bytes);
}
static void c_folder(const struct result *r, char *b, size_t n)
{
	if (isfinite(r->run.folder_bytes))
		snprintf(b, n, "%.1f MB", r->run.folder_bytes / 1e6);
	else
		snprintf(b, n, "-");
}

static void c_export(const struct result *r, char *b, size_t n)
{
	double e = r->run.export_maps + (isfinite(r->run.export_files) ? r->run.export_files : 0);
	snprintf(b, n, "%.2f s", e);
}

static const char *verdict(int met)
{
	return met ? "met" : "MISSED";
}

static int parse_sizes(int *mp, int max)
{
	const char *env = getenv("SWATCH_BENCH_SIZES");
	if (!env || !*env)
		env = "6,12,24";
	int n = 0;
	const char *p = env;
	while (*p && n < max) {
		char *end;
		long v = strtol(p, &end, 10);
		if (end == p || v < 1 || v > 100) {
			fprintf(stderr, "solve_bench: SWATCH_BENCH_SIZES: '%s' is not a list of megapixels\n", env);
			return -1;
		}
		mp[n++] = (int)v;
		p = *end == ',' ? end + 1 : end;
		if (*end && *end != ',')
			return -1;
	}
	return n;
}

/* A 3:2 frame of about mp megapixels, even sides (6 MP: 3000x2000, 24 MP: 6000x4000). */
static void size_for(int mp, int *w, int *h)
{
	double hh = sqrt(mp * 1e6 / 1.5);
	*h = ((int)(hh + 0.5) + 8) / 16 * 16;
	*w = *h * 3 / 2;
	if (mp == 6) { *w = 3000; *h = 2000; }
	if (mp == 24) { *w = 6000; *h = 4000; }
}

int main(int argc, char **argv)
{
	if (argc == 5 && strcmp(argv[1], "--stream-child") == 0)
		stream_child(argv[2], argv[3], atoi(argv[4])); /* (run_streamed's child; exits) */
	/* BUILD is where this binary lives: BUILD/bench/solve_bench */
	char self[PATH_MAX];
	ssize_t sl = readlink("/proc/self/exe", self, sizeof self - 1);
	if (sl <= 0) {
		fprintf(stderr, "%s: cannot find its own path\n", argv[0]);
		return 1;
	}
	self[sl] = 0;
	*strrchr(self, '/') = 0;
	*strrchr(self, '/') = 0;
	snprintf(g_build, sizeof g_build, "%s", self);
	g_threads = (int)sysconf(_SC_NPROCESSORS_ONLN);
	g_threads = g_threads < 1 ? 1 : g_threads;

	int mps[MAX_SIZES];
	int ns = parse_sizes(mps, MAX_SIZES);
	if (ns <= 0)
		return 1;
	struct result rs[MAX_SIZES];
	memset(rs, 0, sizeof rs);
	struct ps_opts po = { 0.1, 0.98, 0, 0 };

	for (int i = 0; i < ns; i++) {
		struct result *r = &rs[i];
		r->mp = mps[i];
		size_for(r->mp, &r->w, &r->h);
		size_t np = (size_t)r->w * (size_t)r->h;
		struct gen g;
		gen_init(&g, r->w, r->h);
		char dir[PATH_MAX], out[PATH_MAX + 16], raw[PATH_MAX + 16];
		snprintf(dir, sizeof dir, "%s/bench-scans/%dx%d", g_build, r->w, r->h);
		snprintf(out, sizeof out, "%s-material", dir);
		snprintf(raw, sizeof raw, "%s-stack-u16.raw", dir);
		fprintf(stderr, "solve_bench: %d MP (%dx%d)...\n", r->mp, r->w, r->h);
		if (!scan_is_current(&g, dir)) {
			double t0 = sw_now();
			if (write_scan(&g, dir)) {
				fprintf(stderr, "solve_bench: could not write %s\n", dir);
				return 1;
			}
			r->gen_s = sw_now() - t0;
			r->generated = 1;
			unlink(raw);
		}
		/* the pipeline, in a child of its own (its peak RSS is the solve's); each stage's
		 * best of SOLVE_RUNS, as the floor is a best of its runs */
		for (int rep = 0; rep < SOLVE_RUNS; rep++) {
			struct run one;
			if (run_solve_exe_with(g_build, dir, out, 0, NULL, &one))
				return 1;
			run_best(&r->run, &one, rep == 0);
		}
		/* and streamed, as swatchd runs it */
		char sout[PATH_MAX + 32];
		snprintf(sout, sizeof sout, "%s-streamed", dir);
		if (run_streamed(dir, sout, &r->st))
			fprintf(stderr, "solve_bench: the streamed solve of %s failed\n", dir);
		/* and streamed with point lights */
		char pdir[PATH_MAX + 32], pout[PATH_MAX + 48];
		snprintf(pdir, sizeof pdir, "%s-point", dir);
		snprintf(pout, sizeof pout, "%s-streamed", pdir);
		if (write_point_scan(&g, dir, pdir) || run_streamed(pdir, pout, &r->st_point))
			fprintf(stderr, "solve_bench: the streamed point-light solve of %s failed\n", pdir);
		/* and by swatchd itself */
		if (run_daemon(dir, 1, &r->dm))
			fprintf(stderr, "solve_bench: swatchd's scan of %s failed\n", dir);
		if (run_daemon(dir, 0, &r->dm_unpaced))
			fprintf(stderr, "solve_bench: swatchd's scan of %s (camera unpaced) failed\n", dir);
		/* the same stack in memory: floor, kernel, numpy */
		uint16_t *s = make_stack_u16(&g);
		if (!s) {
			fprintf(stderr, "solve_bench: out of memory for the %d MP stack\n", r->mp);
			return 1;
		}
		r->decoded_bytes = (double)np * NL * 3 * sizeof(uint16_t);
		r->floor_u16 = read_floor(s, np * NL * 3, 2, 3);
		struct stat st;
		if (stat(raw, &st) != 0 || (double)st.st_size != r->decoded_bytes)
			if (dump_stack(raw, s, np * NL * 3)) {
				fprintf(stderr, "solve_bench: could not write %s\n", raw);
				return 1;
			}
		struct ps_frames f;
		if (make_frames(&g, s, po.saturation, &f))
			return 1;
		free(s);
		struct ps_lights L;
		memset(&L, 0, sizeof L);
		L.n = NL;
		for (int k = 0; k < NL; k++) {
			memcpy(L.dir[k], g.L[k], sizeof L.dir[k]);
			L.intensity[k] = 1.0;
		}
		/* the kernel twice over: into fresh outputs (page faults and all, as `swatch solve`
		 * pays them) and into outputs faulted in beforehand (as swatchd has them, during the
		 * capture) */
		r->kernel = r->kernel_fresh = 1e30;
		struct img nm, al, cf;
		struct ps_stats pst;
		struct sw_err err = { { 0 }, 0 };
		for (int rep = 0; rep < 2; rep++) {
			double t0 = sw_now();
			if (ps_solve(&f, &L, NULL, &po, &nm, &al, &cf, &pst, &err)) {
				fprintf(stderr, "solve_bench: ps_solve: %s\n", err.msg);
				return 1;
			}
			double dt = sw_now() - t0;
			r->kernel_fresh = dt < r->kernel_fresh ? dt : r->kernel_fresh;
			img_free(&nm);
			img_free(&al);
			img_free(&cf);
		}
		if (ps_outputs_alloc(f.w, f.h, &nm, &al, &cf, 1, &err)) {
			fprintf(stderr, "solve_bench: %s\n", err.msg);
			return 1;
		}
		for (int rep = 0; rep < 3; rep++) {
			double t0 = sw_now();
			if (ps_solve_into(&f, &L, NULL, &po, &nm, &al, &cf, &pst, &err)) {
				fprintf(stderr, "solve_bench: ps_solve: %s\n", err.msg);
				return 1;
			}
			double dt = sw_now() - t0;
			r->kernel = dt < r->kernel ? dt : r->kernel;
		}
		g_kernel = pst.kernel;
		/* and each slower kernel this CPU runs, for comparison */
		for (int k = 0; k <= PS_KERNEL_AVX512; k++)
			r->by_kernel[k] = NAN;
		for (int k = PS_KERNEL_PORTABLE; k < g_kernel; k++) {
			if (ps_kernel_pick(k) != k)
				continue;
			struct ps_opts ko = po;
			ko.kernel = k;
			r->by_kernel[k] = 1e30;
			for (int rep = 0; rep < (k == PS_KERNEL_PORTABLE ? 1 : 2); rep++) {
				double t0 = sw_now();
				if (ps_solve_into(&f, &L, NULL, &ko, &nm, &al, &cf, &pst, &err)) {
					fprintf(stderr, "solve_bench: ps_solve: %s\n", err.msg);
					return 1;
				}
				double dt = sw_now() - t0;
				r->by_kernel[k] = dt < r->by_kernel[k] ? dt : r->by_kernel[k];
			}
		}
		img_free(&nm);
		img_free(&al);
		img_free(&cf);
		frames_free(&f);
		r->numpy = run_numpy(raw, &g);
		gen_fini(&g);
	}

	int gen_any = 0;
	for (int i = 0; i < ns; i++)
		gen_any |= rs[i].generated;
	printf("solve_bench: %d lights, RGB 16-bit PNG (zlib %d), lights from scan.json, no mask, "
	       "%d threads%s\n", NL, PNG_LEVEL, g_threads,
	       gen_any ? "; some scans were synthesised in this run" : "; scans reused from bench-scans/");
	char label[40];
	snprintf(label, sizeof label, "stage (best of %d solves)", SOLVE_RUNS);
	printf("%-28s", label);
	for (int i = 0; i < ns; i++) {
		char b[64];
		snprintf(b, sizeof b, "%d MP %dx%d", rs[i].mp, rs[i].w, rs[i].h);
		printf(" | %17s", b);
	}
	printf("\n%-28s", "");
	for (int i = 0; i < ns; i++)
		printf(" | %8s %8s", "s", "MP/s");
	printf("\n");
	row("load", rs, ns, offsetof(struct result, run.load));
	row("calibrate", rs, ns, offsetof(struct result, run.calibrate));
	row("solve (with rejection)", rs, ns, offsetof(struct result, run.solve));
	row("flatten", rs, ns, offsetof(struct result, run.flatten));
	if (rs[0].run.have_finish_split) {
		row("matte", rs, ns, offsetof(struct result, run.matte));
		row("height", rs, ns, offsetof(struct result, run.height));
		row("tile", rs, ns, offsetof(struct result, run.tile));
		row("export glTF/MaterialX/tile", rs, ns, offsetof(struct result, run.export_files));
	} else {
		row("finish (matte,height,tile)", rs, ns, offsetof(struct result, run.finish));
		printf("  (matte, height, tile: not split out: finish_material on this branch does not time its stages)\n");
	}
	row("export maps (export.formats)", rs, ns, offsetof(struct result, run.export_maps));
	row_text("material folder size", rs, ns, c_folder);
	row("total", rs, ns, offsetof(struct result, run.total));
	row_text("peak RSS", rs, ns, c_rss);
	row_text("decoded input (u16)", rs, ns, c_decoded);
	row_text("peak RSS / decoded input", rs, ns, c_rss_x);
	printf("-- same stack in memory, this process --\n");
	row("floor: read input once", rs, ns, offsetof(struct result, floor_u16));
	row_text("  bandwidth (u16 planes)", rs, ns, c_floor_gbs);
	row("ps_solve, fresh outputs", rs, ns, offsetof(struct result, kernel_fresh));
	char kname[64];
	snprintf(kname, sizeof kname, "ps_solve, faulted in (%s)", ps_kernel_name(g_kernel));
	row(kname, rs, ns, offsetof(struct result, kernel));
	for (int k = PS_KERNEL_PORTABLE; k < g_kernel; k++)
		if (isfinite(rs[0].by_kernel[k])) {
			snprintf(kname, sizeof kname, "  the %s kernel", ps_kernel_name(k));
			row(kname, rs, ns, offsetof(struct result, by_kernel) + (size_t)k * sizeof(double));
		}
	row("numpy lstsq (luminance)", rs, ns, offsetof(struct result, numpy));
	row_text("solve / floor", rs, ns, c_solve_floor);
	row_text("ps_solve kernel / floor", rs, ns, c_kernel_floor);
	row_text("numpy / solve", rs, ns, c_numpy_solve);
	row_text("export, all maps", rs, ns, c_export);
	printf("-- streamed, as swatchd solves: frames decoded as they arrive --\n");
	row_text("last frame -> maps ready", rs, ns, c_st_ready);
	row_text("  with point lights", rs, ns, c_stp_ready);
	row_text("last frame -> maps written", rs, ns, c_st_all);
	row_text("peak RSS / decoded input", rs, ns, c_st_rss);
	printf("-- swatchd on the mock rig: a scan of the same frames, checked and streamed --\n");
	printf("   camera sending at 100 MB/s, frames read as they come:\n");
	row_text("last byte -> maps ready", rs, ns, c_dm_ready);
	row_text("swatchd peak RSS / input", rs, ns, c_dm_rss);
	printf("   camera unpaced, the file as fast as the page cache reads it:\n");
	row_text("last frame -> maps ready", rs, ns, c_dmu_ready);
	row_text("swatchd peak RSS / input", rs, ns, c_dmu_rss);
	printf("render 1280x720: see render_bench's table; daemon overhead per shot: see "
	       "daemon_load_bench's\n");

	/* the targets, judged at the largest size measured (24 MP by default) */
	const struct result *big = &rs[0];
	for (int i = 1; i < ns; i++)
		if (rs[i].mp > big->mp)
			big = &rs[i];
	double sf = big->run.solve / big->floor_u16, nsx = big->numpy / big->run.solve;
	double rx = big->run.rss_bytes / big->decoded_bytes;
	double ex = big->run.export_maps + (isfinite(big->run.export_files) ? big->run.export_files : 0);
	printf("targets at %d MP%s:\n", big->mp, big->mp == 24 ? "" : " (the issue's are at 24 MP)");
	printf("  solve <= %.0fx floor:          %6.2fx  %s\n", TARGET_FLOOR_X, sf, verdict(sf <= TARGET_FLOOR_X));
	printf("  numpy >= %.0fx solve:          %6.1fx  %s\n", TARGET_NUMPY_X, nsx,
	       isfinite(nsx) ? verdict(nsx >= TARGET_NUMPY_X) : "not measured (numpy failed)");
	printf("  peak RSS <= %.0fx decoded input: %6.2fx  %s\n", TARGET_RSS_X, rx, verdict(rx <= TARGET_RSS_X));
	if (big->st.ok) {
		double sx = big->st.rss_bytes / big->decoded_bytes;
		printf("    and streamed:                %6.2fx  %s\n", sx, verdict(sx <= TARGET_RSS_X));
	}
	if (big->dm.ok) {
		double dx = big->dm.rss_bytes / big->decoded_bytes;
		printf("    and in swatchd:              %6.2fx  %s\n", dx, verdict(dx <= TARGET_RSS_X));
	}
	if (big->dm_unpaced.ok) {
		double dx = big->dm_unpaced.rss_bytes / big->decoded_bytes;
		printf("    in swatchd, camera unpaced:  %6.2fx  %s\n", dx, verdict(dx <= TARGET_RSS_X));
	}
	printf("  export of all maps <= %.1f s:  %6.2fs  %s\n", TARGET_EXPORT_S, ex, verdict(ex <= TARGET_EXPORT_S));
	if (isfinite(big->run.folder_bytes))
		printf("  material folder <= %.0f MB:    %6.1f MB %s\n", TARGET_FOLDER_MB, big->run.folder_bytes / 1e6,
		       verdict(big->run.folder_bytes / 1e6 <= TARGET_FOLDER_MB));
	if (big->st.ok)
		printf("  maps within 1 s of the last frame:  %6.2fs  %s (the stream)\n", big->st.ready,
		       verdict(big->st.ready <= TARGET_STREAM_S));
	else
		printf("  maps within 1 s of the last frame: not measured (the streamed solve failed)\n");
	if (big->st_point.ok)
		printf("    with point lights:            %6.2fs  %s (the stream)\n", big->st_point.ready,
		       verdict(big->st_point.ready <= TARGET_STREAM_S));
	else
		printf("    with point lights: not measured (the streamed solve failed)\n");
	if (big->dm.ok)
		printf("    in swatchd, camera sending:   %6.2fs  %s\n", big->dm.ready,
		       verdict(big->dm.ready <= TARGET_STREAM_S));
	else
		printf("    in swatchd: not measured (the daemon's scan failed)\n");
	if (big->dm_unpaced.ok)
		printf("    in swatchd, camera unpaced:   %6.2fs  %s\n", big->dm_unpaced.ready,
		       verdict(big->dm_unpaced.ready <= TARGET_STREAM_S));
	return 0;
}
