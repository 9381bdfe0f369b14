/* test_sequencer.c: the scan sequencer on the mock rig: shooting order and lights from the
 * trace, cancel, camera faults, frame checks (overlapping the next shot), perforated scans,
 * crash recovery, labels. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <dirent.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <math.h>

#include "capture/framecheck.h"
#include "capture/sequencer.h"
#include "pipeline/pipeline.h"
#include "dngwrite.h"
#include "synthscan.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"

#include <stdatomic.h>

/* LibRaw's develops, counted: test_sequencer.ldflags wraps LibRaw::dcraw_process (its mangled
 * name; `this` is the first argument) */
static atomic_int raw_develops;
int __real__ZN6LibRaw13dcraw_processEv(void *self);
int __wrap__ZN6LibRaw13dcraw_processEv(void *self);
int __wrap__ZN6LibRaw13dcraw_processEv(void *self)
{
	atomic_fetch_add(&raw_develops, 1);
	return __real__ZN6LibRaw13dcraw_processEv(self);
}

static char base[4096];
static int counter;

static const char *tmpdir(const char *tag)
{
	static char path[4096];
	snprintf(path, sizeof path, "%s/%s-%d", base, tag, ++counter);
	struct sw_err err;
	assert_int_equal(sw_mkdir_p(path, 0755, &err), 0);
	return path;
}

struct rig {
	char dir[4096], replay[4096], scans[4096], trace_path[4096];
	struct sw_config *cfg;
	struct rig_trace *trace;
	struct lights lights;
	struct camera camera;
	/* events */
	pthread_mutex_t lock;
	pthread_cond_t cond;
	int waiting, step, steps;
	char last_state[16];
};

static void rig_setup(struct rig *r, const struct tscan_opts *so, const char *const *overrides)
{
	struct sw_err err;
	memset(r, 0, sizeof *r);
	snprintf(r->dir, sizeof r->dir, "%s", tmpdir("rig"));
	snprintf(r->replay, sizeof r->replay, "%s/replay", r->dir);
	snprintf(r->scans, sizeof r->scans, "%s/scans", r->dir);
	snprintf(r->trace_path, sizeof r->trace_path, "%s/trace", r->dir);
	struct tscan_opts def;
	tscan_opts_default(&def);
	assert_int_equal(tscan_write(r->replay, so ? so : &def, &err), 0);
	r->cfg = cfg_new();
	assert_int_equal(cfg_set(r->cfg, "camera.replay", r->replay, &err), 0);
	assert_int_equal(cfg_set(r->cfg, "scan.dir", r->scans, &err), 0);
	assert_int_equal(cfg_set(r->cfg, "daemon.state_dir", r->dir, &err), 0);
	assert_int_equal(cfg_set(r->cfg, "rig.trace", r->trace_path, &err), 0);
	assert_int_equal(cfg_set(r->cfg, "scan.settle_ms", "0", &err), 0);
	assert_int_equal(cfg_set(r->cfg, "scan.solve", "false", &err), 0);
	for (int i = 0; overrides && overrides[i]; i++)
		if (cfg_override(r->cfg, overrides[i], &err)) {
			fprintf(stderr, "%s\n", err.msg);
			fail();
		}
	r->trace = rig_trace_open(r->trace_path, &err);
	assert_non_null(r->trace);
	if (lights_open(&r->lights, r->cfg, r->trace, &err) || camera_open(&r->camera, r->cfg, r->trace, &err)) {
		fprintf(stderr, "%s\n", err.msg);
		fail();
	}
	pthread_mutex_init(&r->lock, NULL);
	pthread_cond_init(&r->cond, NULL);
}

static void rig_teardown(struct rig *r)
{
	camera_close(&r->camera);
	lights_close(&r->lights);
	rig_trace_close(r->trace);
	cfg_free(r->cfg);
	pthread_mutex_destroy(&r->lock);
	pthread_cond_destroy(&r->cond);
}

/* ov and, when solve, scan.solve=true: with the solve on, light and dark frames are checked
 * as they are decoded into its stream (no image of the whole frame). */
static const char *const *with_solve(const char *const *ov, int solve, const char *out[16])
{
	int n = 0;
	for (; ov && ov[n] && n < 14; n++)
		out[n] = ov[n];
	if (solve)
		out[n++] = "scan.solve=true";
	out[n] = NULL;
	return out;
}

static void on_state(void *user, enum seq_state st, const char *scan, const char *prompt)
{
	struct rig *r = user;
	(void)scan;
	pthread_mutex_lock(&r->lock);
	snprintf(r->last_state, sizeof r->last_state, "%s", seq_state_name(st));
	if (st == SEQ_WAITING) {
		assert_non_null(prompt);
		r->waiting++;
	}
	pthread_cond_broadcast(&r->cond);
	pthread_mutex_unlock(&r->lock);
}

static void on_progress(void *user, const char *scan, const char *stage, int step, int steps)
{
	struct rig *r = user;
	(void)scan;
	pthread_mutex_lock(&r->lock);
	if (!strcmp(stage, "capture")) {
		r->step = step;
		r->steps = steps;
	}
	pthread_cond_broadcast(&r->cond);
	pthread_mutex_unlock(&r->lock);
}

struct run {
	struct rig *r;
	struct seq q;
	int rc;
	pthread_t th;
};

static void run_begin(struct run *x, struct rig *r, int perforated, const char *label)
{
	struct seq_opts o;
	struct sw_err err;
	seq_opts_from_config(&o, r->cfg);
	o.perforated = perforated;
	if (label)
		snprintf(o.label, sizeof o.label, "%s", label);
	struct seq_events ev = { on_state, on_progress, r };
	x->r = r;
	if (seq_begin(&x->q, &o, &r->lights, &r->camera, &ev, &err)) {
		fprintf(stderr, "%s\n", err.msg);
		fail();
	}
}

static void *run_thread(void *arg)
{
	struct run *x = arg;
	x->rc = seq_run(&x->q);
	return NULL;
}

/* The trace as lines; checks that every capture had exactly its light on and that the last
 * lights line is 0. Returns the number of captures. */
static int check_trace(const char *path, int perforated_mask)
{
	char *text;
	struct sw_err err;
	assert_int_equal(sw_read_file(path, 1 << 20, &text, NULL, &err), 0);
	long mask = -1;
	int captures = 0;
	for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
		int k;
		char a[32], b[32];
		if (sscanf(line, "lights %ld", &mask) == 1)
			continue;
		captures++;
		if (sscanf(line, "capture light %d", &k) == 1) {
			if (mask != (1L << k))
				fail_msg("'%s' with lights %ld", line, mask);
		} else if (!strcmp(line, "capture dark")) {
			assert_int_equal(mask, 0);
		} else if (sscanf(line, "capture %31s %31s", a, b) == 2) {
			assert_int_equal(mask, perforated_mask);
		} else {
			fail_msg("unexpected trace line '%s'", line);
		}
	}
	assert_int_equal(mask, 0);
	free(text);
	return captures;
}

static json_t *load_manifest(const char *dir)
{
	char path[4096];
	json_t *j;
	struct sw_err err;
	snprintf(path, sizeof path, "%s/scan.json", dir);
	if (sw_json_load(path, &j, &err))
		fail_msg("%s", err.msg);
	return j;
}

static void test_plan_order(void **state)
{
	(void)state;
	struct lights l = { .count = 6, .backlight = 6 };
	struct seq_opts o = { 0 };
	struct seq_shot s[SEQ_SHOTS_MAX];
	struct sw_err err;
	o.dark_frame = 1;
	o.perforated = 1;
	o.clean_frames = 1;
	int n = seq_plan(&o, &l, s, SEQ_SHOTS_MAX, &err);
	assert_int_equal(n, 11);
	assert_int_equal(s[0].role, ROLE_DARK);
	for (int k = 0; k < 6; k++) {
		assert_int_equal(s[1 + k].role, ROLE_LIGHT);
		assert_int_equal(s[1 + k].light, k);
		assert_int_equal(s[1 + k].mask, 1u << k);
	}
	assert_int_equal(s[7].role, ROLE_BACKDROP);
	assert_int_equal(s[7].bd, BACKDROP_BLACK);
	assert_int_equal(s[8].bd, BACKDROP_WHITE);
	assert_int_equal(s[9].role, ROLE_CLEAN);
	assert_int_equal(s[9].bd, BACKDROP_BLACK);
	assert_int_equal(s[10].bd, BACKDROP_WHITE);
	assert_non_null(s[7].prompt);
	assert_non_null(s[8].prompt);
	/* operator mode: both cards lit by every front light */
	assert_int_equal(s[7].mask, 0x3fu);
	assert_int_equal(s[8].mask, 0x3fu);
	/* The backlight swaps backdrops itself: no prompt until the swatch must go. The front
	 * lights are off: panel off (a dark frame), then the panel alone. */
	o.backlight = 1;
	n = seq_plan(&o, &l, s, SEQ_SHOTS_MAX, &err);
	assert_int_equal(n, 11);
	assert_null(s[7].prompt);
	assert_null(s[8].prompt);
	assert_int_equal(s[7].bd, BACKDROP_BLACK);
	assert_int_equal(s[7].mask, 0u);
	assert_int_equal(s[8].bd, BACKDROP_WHITE);
	assert_int_equal(s[8].mask, 0x40u);
	assert_non_null(s[9].prompt);
	assert_int_equal(s[9].mask, 0u);
	assert_int_equal(s[10].mask, 0x40u);
	l.backlight = -1;
	assert_int_equal(seq_plan(&o, &l, s, SEQ_SHOTS_MAX, &err), -1);
	assert_non_null(strstr(err.msg, "backlight"));
}

static void test_full_scan(void **state)
{
	(void)state;
	struct rig r;
	rig_setup(&r, NULL, NULL);
	struct run x;
	run_begin(&x, &r, 0, "linen");
	assert_non_null(strstr(x.q.res.id, "-linen"));
	assert_int_equal(seq_run(&x.q), 0);
	assert_string_equal(x.q.res.status, "done");
	assert_int_equal(x.q.res.frames, 7);
	assert_int_equal(check_trace(r.trace_path, 0), 7);
	struct scan s;
	struct sw_err err;
	if (scan_load(x.q.res.dir, &s, SCAN_CHECK_FRAMES, &err))
		fail_msg("%s", err.msg);
	assert_string_equal(s.status, "done");
	assert_int_equal(s.nlights, 6);
	assert_non_null(scan_role_frame(&s, ROLE_DARK, BACKDROP_NONE));
	assert_true(s.has_lights); /* the mock camera's scene */
	assert_string_equal(json_string_value(json_object_get(s.root, "label")), "linen");
	assert_null(json_object_get(s.root, "error"));
	scan_free(&s);
	seq_end(&x.q);
	/* A second scan in the same second gets its own folder. */
	run_begin(&x, &r, 0, "linen");
	assert_int_equal(seq_run(&x.q), 0);
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_fail_at(void **state)
{
	(void)state;
	struct rig r;
	const char *ov[] = { "camera.fail_at=3", NULL };
	rig_setup(&r, NULL, ov);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), -1);
	assert_string_equal(x.q.res.status, "failed");
	assert_string_equal(x.q.res.code, "camera");
	assert_non_null(strstr(x.q.res.err.msg, "light 2"));
	assert_int_equal(x.q.res.frames, 3);
	assert_int_equal(check_trace(r.trace_path, 0), 4);
	json_t *j = load_manifest(x.q.res.dir);
	assert_string_equal(json_string_value(json_object_get(j, "status")), "failed");
	json_t *e = json_object_get(j, "error");
	assert_string_equal(json_string_value(json_object_get(e, "code")), "camera");
	assert_int_equal(json_array_size(json_object_get(j, "frames")), 3);
	json_decref(j);
	for (int k = 0; k < 2; k++) {
		char p[4096];
		snprintf(p, sizeof p, "%s/frames/light-%d.png", x.q.res.dir, k);
		assert_true(sw_exists(p));
	}
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_disconnect_and_reconnect(void **state)
{
	(void)state;
	struct rig r;
	const char *ov[] = { "camera.disconnect_at=2", NULL };
	rig_setup(&r, NULL, ov);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), -1);
	assert_string_equal(x.q.res.code, "camera");
	assert_int_equal(r.camera.state, CAM_ABSENT);
	seq_end(&x.q);
	/* The next scan reconnects first (and fails at the same capture again). */
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), -1);
	assert_int_equal(x.q.res.frames, 2);
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_corrupt(void **state)
{
	(void)state;
	struct rig r;
	const char *ov[] = { "camera.corrupt_at=2", NULL };
	for (int solve = 0; solve <= 1; solve++) {
		const char *ovs[16];
		rig_setup(&r, NULL, with_solve(ov, solve, ovs));
		struct run x;
		run_begin(&x, &r, 0, NULL);
		assert_int_equal(seq_run(&x.q), -1);
		assert_string_equal(x.q.res.code, "frame");
		assert_non_null(strstr(x.q.res.err.msg, "light 1"));
		assert_int_equal(x.q.res.frames, 2);
		seq_end(&x.q);
		rig_teardown(&r);
	}
}

static void test_cancel(void **state)
{
	(void)state;
	struct rig r;
	const char *ov[] = { "camera.latency_ms=60", NULL };
	rig_setup(&r, NULL, ov);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	pthread_create(&x.th, NULL, run_thread, &x);
	pthread_mutex_lock(&r.lock);
	while (r.step < 2)
		pthread_cond_wait(&r.cond, &r.lock);
	pthread_mutex_unlock(&r.lock);
	seq_cancel(&x.q, SEQ_STOP_CANCEL);
	pthread_join(x.th, NULL);
	assert_int_equal(x.rc, -1);
	assert_string_equal(x.q.res.status, "cancelled");
	assert_in_range(x.q.res.frames, 2, 4);
	check_trace(r.trace_path, 0);
	json_t *j = load_manifest(x.q.res.dir);
	assert_string_equal(json_string_value(json_object_get(j, "status")), "cancelled");
	json_decref(j);
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_shutdown_interrupts(void **state)
{
	(void)state;
	struct rig r;
	const char *ov[] = { "scan.settle_ms=5000", NULL };
	rig_setup(&r, NULL, ov);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	pthread_create(&x.th, NULL, run_thread, &x);
	usleep(100000);
	double t0 = sw_now();
	seq_cancel(&x.q, SEQ_STOP_SHUTDOWN);
	pthread_join(x.th, NULL);
	assert_true(sw_now() - t0 < 2.0); /* the settle wait is interruptible */
	assert_string_equal(x.q.res.status, "interrupted");
	check_trace(r.trace_path, 0);
	seq_end(&x.q);
	rig_teardown(&r);
}

static void expect_check_fails(const struct tscan_opts *so, const char *const *ov, const char *what,
			 const char *what2)
{
	for (int solve = 0; solve <= 1; solve++) {
		struct rig r;
		const char *ovs[16];
		rig_setup(&r, so, with_solve(ov, solve, ovs));
		struct run x;
		run_begin(&x, &r, 0, NULL);
		assert_int_equal(seq_run(&x.q), -1);
		assert_string_equal(x.q.res.code, "check");
		if (!strstr(x.q.res.err.msg, what) || !strstr(x.q.res.err.msg, what2))
			fail_msg("expected '%s' and '%s' in: %s", what, what2, x.q.res.err.msg);
		check_trace(r.trace_path, 0);
		seq_end(&x.q);
		rig_teardown(&r);
	}
}

/* A frame of another size than the first fails the check, naming the light and both sizes,
 * whether it is decoded whole or into the solve's stream. */
static void test_check_size(void **state)
{
	(void)state;
	for (int solve = 0; solve <= 1; solve++) {
		struct rig r;
		const char *ovs[16];
		rig_setup(&r, NULL, with_solve(NULL, solve, ovs));
		struct img small;
		struct sw_err err;
		assert_int_equal(img_alloc(&small, 64, 48, 3, IMG_U16, &err), 0);
		char path[4200];
		snprintf(path, sizeof path, "%s/frames/light-3.png", r.replay);
		assert_int_equal(img_write_png(path, &small, 1, &err), 0);
		img_free(&small);
		struct run x;
		run_begin(&x, &r, 0, NULL);
		assert_int_equal(seq_run(&x.q), -1);
		printf("  solve %s: %s: %s\n", solve ? "on" : "off", x.q.res.code, x.q.res.err.msg);
		assert_string_equal(x.q.res.code, "check");
		assert_non_null(strstr(x.q.res.err.msg, "light 3"));
		assert_non_null(strstr(x.q.res.err.msg, "64x48"));
		seq_end(&x.q);
		rig_teardown(&r);
	}
}

static int same_map(const char *a, const char *b)
{
	struct img x, y;
	struct sw_err err;
	if (img_load(a, &x, NULL, &err) || img_load(b, &y, NULL, &err))
		fail_msg("%s", err.msg);
	int same = x.w == y.w && x.h == y.h && x.c == y.c && x.type == y.type && !memcmp(x.data, y.data, img_bytes(&x));
	img_free(&x);
	img_free(&y);
	return same;
}

/* With the solve on, each light and dark frame goes into the solve's stream as its check
 * decodes it (16-bit linear and 8-bit sRGB frames, and JPEGs, decoded as they download; with
 * checks off, the first and the dark frame, the others from their files); the maps equal those
 * of the same scan solved from disk. */
static void test_streamed_scan(void **state)
{
	(void)state;
	/* 16-bit, 8-bit, checks off, and bigger frames from a camera sending 8 MB/s: each (about
	 * 1.8 MB) then arrives in steps over a fifth of a second, decoded and written as it does */
	for (int run = 0; run < 5; run++) {
		const int bits = run == 1 || run == 4 ? 8 : 16;
		struct tscan_opts so;
		tscan_opts_default(&so);
		so.bits = bits;
		so.jpeg = run == 4; /* JPEGs from the camera at 8 MB/s, decoded as they arrive */
		if (run >= 3) {
			so.w = 640;
			so.h = 480;
		}
		const char *ov[] = { "scan.solve=true", "solve.preview=false",
				     run == 2 ? "scan.check_frames=false" : run >= 3 ? "camera.transfer_mb_s=8" : NULL,
				     NULL };
		struct rig r;
		rig_setup(&r, &so, ov);
		struct run x;
		run_begin(&x, &r, 0, NULL);
		assert_int_equal(seq_run(&x.q), 0);
		assert_string_equal(x.q.res.status, "done");
		assert_int_equal(x.q.res.streamed, 1);
		assert_int_equal(x.q.res.arriving, x.q.res.frames); /* every frame read as it came */
		struct solve_opts o;
		solve_opts_default(&o);
		o.preview = 0;
		char out[4200];
		snprintf(out, sizeof out, "%s/from-disk", r.dir);
		o.outdir = out;
		struct solve_result res;
		struct sw_err err;
		if (solve_scan(x.q.res.dir, &o, &res, &err))
			fail_msg("%s", err.msg);
		solve_result_free(&res);
		const char *maps[] = { "normal.png", "albedo.png", "confidence.png" };
		for (int i = 0; i < 3; i++) {
			char a[4300], b[4300];
			snprintf(a, sizeof a, "%s/%s", x.q.res.material, maps[i]);
			snprintf(b, sizeof b, "%s/%s", out, maps[i]);
			if (!same_map(a, b))
				fail_msg("%d-bit%s: %s streamed differs from the scan solved from disk", bits,
					 run == 2 ? ", checks off" : run == 3 ? ", 8 MB/s" : run == 4 ? " JPEG, 8 MB/s" : "",
					 maps[i]);
			printf("  %d-bit%s %s: streamed and from disk identical\n", bits,
			       run == 2 ? ", checks off" : run == 3 ? ", 8 MB/s" : run == 4 ? " JPEG, 8 MB/s" : "", maps[i]);
		}
		seq_end(&x.q);
		rig_teardown(&r);
	}
}

/* A frame whose PNG the decode as it downloads gives up on only at its end (an ancillary chunk
 * with a bad CRC after the image data, which OpenCV reads with a warning), once its bytes were
 * given back: it is checked from its file instead, the solve reads the frames from disk, and
 * the scan is done with every frame kept as the camera sent it. */
static void test_declined_at_the_end(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.w = 640;
	so.h = 480;
	const char *ov[] = { "scan.solve=true", "solve.preview=false", "camera.transfer_mb_s=8", NULL };
	struct rig r;
	rig_setup(&r, &so, ov);
	char path[4200];
	snprintf(path, sizeof path, "%s/frames/light-2.png", r.replay);
	char *bytes;
	size_t len;
	struct sw_err err;
	assert_int_equal(sw_read_file(path, 1 << 26, &bytes, &len, &err), 0);
	static const unsigned char text[] = { 0, 0, 0, 2, 't', 'E', 'X', 't', 'a', 0, 0, 0, 0, 0 };
	char *odd = malloc(len + sizeof text);
	assert_non_null(odd);
	memcpy(odd, bytes, len - 12);
	memcpy(odd + len - 12, text, sizeof text);
	memcpy(odd + len - 12 + sizeof text, bytes + len - 12, 12);
	assert_int_equal(sw_write_file_atomic(path, odd, len + sizeof text, &err), 0);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), 0);
	assert_string_equal(x.q.res.status, "done");
	assert_int_equal(x.q.res.arriving, x.q.res.frames);
	printf("  %d frames, the solve %s\n", x.q.res.frames,
	       x.q.res.streamed ? "streamed (the frame was whole when declined)" : "from disk");
	char kept[4200];
	snprintf(kept, sizeof kept, "%s/frames/light-2.png", x.q.res.dir);
	char *back;
	size_t blen;
	assert_int_equal(sw_read_file(kept, 1 << 26, &back, &blen, &err), 0);
	assert_int_equal(blen, len + sizeof text);
	assert_memory_equal(back, odd, blen);
	free(back);
	free(odd);
	free(bytes);
	seq_end(&x.q);
	rig_teardown(&r);
}

/* The files at a and b hold the same bytes. */
static void assert_same_file(const char *a, const char *b)
{
	char *pa, *pb;
	size_t la, lb;
	struct sw_err err;
	if (sw_read_file(a, 1 << 26, &pa, &la, &err) || sw_read_file(b, 1 << 26, &pb, &lb, &err))
		fail_msg("%s", err.msg);
	if (la != lb || memcmp(pa, pb, la) != 0)
		fail_msg("%s and %s differ", a, b);
	free(pa);
	free(pb);
}

/* RAW frames (DNG) from a camera sending at 4 MB/s: each is written as it downloads (the
 * first developed from that file for its check), and kept byte for byte. */
static void test_raw_written_as_it_comes(void **state)
{
	(void)state;
	const char *ov[] = { "scan.check_frames=false", "camera.transfer_mb_s=4", NULL };
	struct rig r;
	rig_setup(&r, NULL, ov);
	json_t *m = load_manifest(r.replay);
	json_t *frames = json_object_get(m, "frames"), *fr;
	size_t i;
	struct sw_err err;
	json_array_foreach(frames, i, fr)
	{
		char name[256], path[4400];
		snprintf(name, sizeof name, "frames/f%zu.dng", i);
		snprintf(path, sizeof path, "%s/%s", r.replay, name);
		struct dng_opts d;
		dng_opts_default(&d);
		d.w = 640; /* 600 KB: three of the mock camera's steps */
		d.h = 480;
		d.level = 0.1 + 0.1 * (double)i;
		assert_int_equal(dng_write(path, &d, &err), 0);
		json_object_set_new(fr, "file", json_string(name));
	}
	json_object_set_new(m, "color", json_string("linear"));
	char mpath[4200];
	snprintf(mpath, sizeof mpath, "%s/scan.json", r.replay);
	assert_int_equal(sw_json_write_atomic(mpath, m, &err), 0);
	camera_close(&r.camera); /* again, on the DNG replay */
	assert_int_equal(camera_open(&r.camera, r.cfg, r.trace, &err), 0);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	if (seq_run(&x.q))
		fail_msg("%s: %s", x.q.res.code, x.q.res.err.msg);
	assert_int_equal(x.q.res.frames, (int)json_array_size(frames));
	assert_int_equal(x.q.res.arriving, x.q.res.frames);
	json_t *got = load_manifest(x.q.res.dir);
	json_array_foreach(json_object_get(got, "frames"), i, fr)
	{
		const char *file = json_string_value(json_object_get(fr, "file"));
		assert_non_null(strstr(file, ".dng"));
		char a[4400], b[4400];
		snprintf(a, sizeof a, "%s/%s", x.q.res.dir, file);
		snprintf(b, sizeof b, "%s/frames/f%zu.dng", r.replay, i);
		assert_same_file(a, b);
	}
	printf("  %d DNG frames written as they came, kept byte for byte\n", x.q.res.frames);
	json_decref(got);
	json_decref(m);
	seq_end(&x.q);
	rig_teardown(&r);
}

/* RAW frames (DNG) with checks and the solve on: each is developed once, for its check and
 * the solve's stream both, and the maps equal the offline solve's (which develops each once
 * more, from disk); with solve.raw_half at half size, both ways. */
static void raw_developed_once(int half)
{
	const char *ov[] = { "scan.solve=true", "solve.preview=false", half ? "solve.raw_half=true" : NULL, NULL };
	struct rig r;
	rig_setup(&r, NULL, ov);
	json_t *m = load_manifest(r.replay);
	json_t *frames = json_object_get(m, "frames"), *fr;
	size_t i;
	struct sw_err err;
	int lights = 0;
	json_array_foreach(frames, i, fr)
	{
		char name[256], path[4400];
		snprintf(name, sizeof name, "frames/f%zu.dng", i);
		snprintf(path, sizeof path, "%s/%s", r.replay, name);
		struct dng_opts d;
		dng_opts_default(&d);
		d.w = 96;
		d.h = 80;
		d.bits = 12;
		if (strcmp(json_string_value(json_object_get(fr, "role")), "light"))
			d.level = 0.01; /* the dark frame (and any other): dark */
		assert_int_equal(dng_write(path, &d, &err), 0);
		json_object_set_new(fr, "file", json_string(name));
		lights += !strcmp(json_string_value(json_object_get(fr, "role")), "light");
	}
	json_object_set_new(m, "color", json_string("linear"));
	char mpath[4200];
	snprintf(mpath, sizeof mpath, "%s/scan.json", r.replay);
	assert_int_equal(sw_json_write_atomic(mpath, m, &err), 0);
	camera_close(&r.camera);
	assert_int_equal(camera_open(&r.camera, r.cfg, r.trace, &err), 0);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	atomic_store(&raw_develops, 0);
	if (seq_run(&x.q))
		fail_msg("%s: %s", x.q.res.code, x.q.res.err.msg);
	int developed = atomic_load(&raw_develops);
	printf("  %d DNG frames (%d lights)%s: %d develops, the solve %s\n", x.q.res.frames, lights,
	       half ? " at half size" : "", developed, x.q.res.streamed ? "streamed" : "from disk");
	assert_string_equal(x.q.res.status, "done");
	assert_int_equal(x.q.res.streamed, 1);
	assert_int_equal(developed, x.q.res.frames); /* each once: checked, then streamed */
	struct solve_opts o;
	solve_opts_default(&o);
	o.preview = 0;
	o.raw_half = half;
	char out[4200];
	snprintf(out, sizeof out, "%s/from-disk", r.dir);
	o.outdir = out;
	struct solve_result res;
	if (solve_scan(x.q.res.dir, &o, &res, &err))
		fail_msg("%s", err.msg);
	solve_result_free(&res);
	const char *maps[] = { "normal.png", "albedo.png", "confidence.png" };
	for (int k = 0; k < 3; k++) {
		char a[4300], b[4300];
		snprintf(a, sizeof a, "%s/%s", x.q.res.material, maps[k]);
		snprintf(b, sizeof b, "%s/%s", out, maps[k]);
		if (!same_map(a, b))
			fail_msg("DNG: %s streamed differs from the scan solved from disk", maps[k]);
		struct img im;
		if (img_load(a, &im, NULL, &err))
			fail_msg("%s", err.msg);
		assert_int_equal(im.w, half ? 48 : 96);
		assert_int_equal(im.h, half ? 40 : 80);
		img_free(&im);
	}
	json_decref(m);
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_raw_developed_once(void **state)
{
	(void)state;
	raw_developed_once(0);
}

static void test_raw_half_developed_once(void **state)
{
	(void)state;
	raw_developed_once(1);
}

/* The mock camera with a second file to each capture, a DNG: the PNG the sink began to read
 * as the frame turns out not to be it. */
static int pair_capture(struct camera *c, const struct cam_shot *shot, struct cam_capture *out, struct sw_err *err)
{
	if (camera_mock_ops.capture(c, shot, out, err))
		return -1;
	struct dng_opts d;
	dng_opts_default(&d);
	d.w = 96;
	d.h = 80;
	d.level = 0.2 + 0.05 * shot->index;
	struct cam_file *f = &out->files[1];
	if (dng_encode(&d, &f->data, &f->size, err))
		return -1;
	snprintf(f->name, sizeof f->name, "IMG_%04d.DNG", shot->index);
	snprintf(f->mime, sizeof f->mime, "image/x-adobe-dng");
	out->nfiles = 2;
	return 0;
}

/* A capture of a PNG then a RAW file, the PNG read as it downloads (decoded into the stream,
 * written, its bytes given back): the RAW is the frame; the PNG is kept beside it under its
 * own name, byte for byte; the stream is dropped and the solve reads the frames from disk. */
static void test_frame_not_the_first_file(void **state)
{
	(void)state;
	const char *ov[] = { "scan.solve=true", "solve.preview=false", "scan.check_frames=false",
			     "camera.transfer_mb_s=8", NULL };
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.w = 640; /* big enough for bytes to be given back */
	so.h = 480;
	struct rig r;
	rig_setup(&r, &so, ov);
	struct camera_ops pair = camera_mock_ops;
	pair.capture = pair_capture;
	r.camera.ops = &pair;
	struct run x;
	run_begin(&x, &r, 0, NULL);
	int rc = seq_run(&x.q);
	printf("  scan: %s%s%s; streamed %d\n", x.q.res.status, rc ? ": " : "", rc ? x.q.res.err.msg : "",
	       x.q.res.streamed);
	assert_int_equal(rc, 0);
	assert_int_equal(x.q.res.frames, 7);
	assert_int_equal(x.q.res.streamed, 0);
	json_t *m = load_manifest(x.q.res.dir);
	json_t *fr;
	size_t i;
	json_array_foreach(json_object_get(m, "frames"), i, fr)
	{
		const char *file = json_string_value(json_object_get(fr, "file"));
		const char *also = json_string_value(json_array_get(json_object_get(fr, "also"), 0));
		assert_non_null(strstr(file, ".dng"));
		assert_non_null(also);
		assert_non_null(strstr(also, "-2.png"));
		/* the PNG as the camera sent it: the replay's frame of that role */
		const char *role = json_string_value(json_object_get(fr, "role"));
		char a[4400], b[4400];
		snprintf(a, sizeof a, "%s/%s", x.q.res.dir, also);
		if (!strcmp(role, "dark"))
			snprintf(b, sizeof b, "%s/frames/dark.png", r.replay);
		else
			snprintf(b, sizeof b, "%s/frames/light-%d.png", r.replay,
				 (int)json_integer_value(json_object_get(fr, "light")));
		assert_same_file(a, b);
	}
	json_decref(m);
	seq_end(&x.q);
	r.camera.ops = &camera_mock_ops;
	rig_teardown(&r);
}

static void test_check_dead_light(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.dead_light = 2;
	expect_check_fails(&so, NULL, "light 2", "did not fire");
	/* Without a dark frame, compared with the lit frames before it. */
	so.dark = 0;
	const char *ov[] = { "scan.dark_frame=false", NULL };
	expect_check_fails(&so, ov, "light 2", "did not fire");
}

static void test_check_saturated(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.saturate_light = 1;
	expect_check_fails(&so, NULL, "light 1", "saturated");
}

static void test_check_moved(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.shift_light = 3;
	so.shift_px = 6;
	expect_check_fails(&so, NULL, "light 3", "moved");
}

/* A frame is decoded and checked while the next one is shot: when frame k is recorded (its
 * progress event), the camera has already taken frame k + 1; the last is recorded after it. */
struct overlap {
	const char *trace;
	int captures_at[SEQ_SHOTS_MAX + 1];
	int last_step;
};

static int count_captures(const char *path)
{
	char *text;
	struct sw_err err;
	assert_int_equal(sw_read_file(path, 1 << 20, &text, NULL, &err), 0);
	int n = 0;
	for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n"))
		n += !strncmp(line, "capture ", 8);
	free(text);
	return n;
}

static void overlap_progress(void *user, const char *scan, const char *stage, int step, int steps)
{
	struct overlap *o = user;
	(void)scan;
	(void)steps;
	if (strcmp(stage, "capture") || step < 0 || step > SEQ_SHOTS_MAX)
		return;
	o->captures_at[step] = count_captures(o->trace);
	o->last_step = step;
}

static void test_check_overlaps_next_shot(void **state)
{
	(void)state;
	struct rig r;
	rig_setup(&r, NULL, NULL);
	struct overlap o = { .trace = r.trace_path };
	struct seq q;
	struct seq_opts opts;
	struct sw_err err;
	seq_opts_from_config(&opts, r.cfg);
	assert_true(opts.check);
	struct seq_events ev = { NULL, overlap_progress, &o };
	assert_int_equal(seq_begin(&q, &opts, &r.lights, &r.camera, &ev, &err), 0);
	assert_int_equal(seq_run(&q), 0);
	int n = q.res.steps;
	assert_int_equal(o.last_step, n);
	for (int step = 1; step < n; step++)
		if (o.captures_at[step] != step + 1)
			fail_msg("frame %d recorded after %d captures, not %d", step - 1, o.captures_at[step], step + 1);
	assert_int_equal(o.captures_at[n], n);
	seq_end(&q);
	rig_teardown(&r);
}

/* A frame that fails its check is found while the next is shot: the scan fails naming it,
 * and keeps the frames before it only. */
static void test_check_failure_keeps_earlier_frames(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.dead_light = 2; /* shot 3: dark, light 0, light 1 come before it */
	struct rig r;
	rig_setup(&r, &so, NULL);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), -1);
	assert_string_equal(x.q.res.code, "check");
	assert_non_null(strstr(x.q.res.err.msg, "light 2"));
	assert_int_equal(x.q.res.frames, 3);
	json_t *j = load_manifest(x.q.res.dir);
	assert_int_equal(json_array_size(json_object_get(j, "frames")), 3);
	assert_string_equal(json_string_value(json_object_get(j, "status")), "failed");
	json_decref(j);
	assert_int_equal(check_trace(r.trace_path, 0), 5); /* the next shot was taken meanwhile */
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_checks_off(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.dead_light = 2;
	struct rig r;
	const char *ov[] = { "scan.check_frames=false", NULL };
	rig_setup(&r, &so, ov);
	struct run x;
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), 0);
	seq_end(&x.q);
	rig_teardown(&r);
}

/* Smooth-ish noise defined on every integer pixel. */
static double texture(int x, int y)
{
	unsigned h = (unsigned)(x + 1000) * 374761393u + (unsigned)(y + 1000) * 668265263u;
	h = (h ^ (h >> 13)) * 1274126177u;
	return 0.3 + 0.4 * (double)((h ^ (h >> 16)) & 0xffff) / 65536.0 + 0.2 * ((x / 6 + y / 6) & 1);
}

static void test_shift_estimate(void **state)
{
	(void)state;
	struct img a, b;
	struct sw_err err;
	assert_int_equal(img_alloc(&a, 64, 48, 1, IMG_F32, &err), 0);
	assert_int_equal(img_alloc(&b, 64, 48, 1, IMG_F32, &err), 0);
	for (int y = 0; y < 48; y++)
		for (int x = 0; x < 64; x++) {
			*img_f32(&a, x, y) = (float)texture(x, y);
			*img_f32(&b, x, y) = (float)(1.7 * texture(x - 3, y - 2)); /* moved and brighter */
		}
	double dx, dy, peak;
	assert_int_equal(fc_shift(&a, &b, &dx, &dy, &peak, &err), 0);
	assert_true(fabs(dx - 3) < 0.6);
	assert_true(fabs(dy - 2) < 0.6);
	assert_true(peak > 0.1);
	assert_int_equal(fc_shift(&a, &a, &dx, &dy, &peak, &err), 0);
	assert_true(fabs(dx) < 0.1 && fabs(dy) < 0.1);
	img_free(&a);
	img_free(&b);
}

static void test_perforated_operator(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.perforated = 1;
	struct rig r;
	rig_setup(&r, &so, NULL);
	struct run x;
	run_begin(&x, &r, 1, "burlap");
	assert_int_equal(seq_continue(&x.q), -1); /* not waiting yet */
	pthread_create(&x.th, NULL, run_thread, &x);
	for (int w = 1; w <= 2; w++) {
		pthread_mutex_lock(&r.lock);
		while (r.waiting < w)
			pthread_cond_wait(&r.cond, &r.lock);
		pthread_mutex_unlock(&r.lock);
		while (seq_continue(&x.q))
			usleep(1000);
	}
	pthread_join(x.th, NULL);
	assert_int_equal(x.rc, 0);
	assert_int_equal(x.q.res.frames, 9);
	assert_int_equal(check_trace(r.trace_path, 63), 9);
	json_t *j = load_manifest(x.q.res.dir);
	assert_true(json_is_true(json_object_get(j, "perforated")));
	json_decref(j);
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_cancel_while_waiting(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.perforated = 1;
	struct rig r;
	rig_setup(&r, &so, NULL);
	struct run x;
	run_begin(&x, &r, 1, NULL);
	pthread_create(&x.th, NULL, run_thread, &x);
	pthread_mutex_lock(&r.lock);
	while (r.waiting < 1)
		pthread_cond_wait(&r.cond, &r.lock);
	pthread_mutex_unlock(&r.lock);
	assert_true(seq_is_waiting(&x.q));
	seq_cancel(&x.q, SEQ_STOP_CANCEL);
	pthread_join(x.th, NULL);
	assert_string_equal(x.q.res.status, "cancelled");
	assert_int_equal(x.q.res.frames, 7);
	check_trace(r.trace_path, 63);
	seq_end(&x.q);
	rig_teardown(&r);
}

static void test_labels(void **state)
{
	(void)state;
	struct rig r;
	rig_setup(&r, NULL, NULL);
	const char *bad[] = { "a/b", "..", ".hidden", "../../etc", "sp ace", "x\ny",
			      NULL };
	for (int i = 0; bad[i]; i++) {
		struct seq q;
		struct seq_opts o;
		struct sw_err err;
		seq_opts_from_config(&o, r.cfg);
		snprintf(o.label, sizeof o.label, "%s", bad[i]);
		assert_int_equal(seq_begin(&q, &o, &r.lights, &r.camera, NULL, &err), -1);
		seq_end(&q);
	}
	rig_teardown(&r);
}

/* A calibration of n lights (swatch-calib/1) from scan id at path. */
static void write_calib(const char *path, int n, const char *id)
{
	json_t *ls = json_array();
	for (int k = 0; k < n; k++) {
		double a = 6.283185307179586 * k / n;
		json_array_append_new(ls, json_pack("{s:i, s:[f, f, f], s:f}", "index", k, "direction",
						    0.5 * cos(a), 0.5 * sin(a), 0.8, "intensity", 1.0));
	}
	json_t *j = json_pack("{s:s, s:s, s:o}", "format", "swatch-calib/1", "scan", id, "lights", ls);
	struct sw_err err;
	assert_int_equal(sw_json_write_atomic(path, j, &err), 0);
	json_decref(j);
}

/* The number of entries in dir (0 when it does not exist). */
static int entries(const char *dir)
{
	DIR *d = opendir(dir);
	if (!d)
		return 0;
	int n = 0;
	struct dirent *e;
	while ((e = readdir(d)))
		n += strcmp(e->d_name, ".") && strcmp(e->d_name, "..");
	closedir(d);
	return n;
}

/* 1 when the trace has a capture or a light switched on. */
static int trace_shot(const char *path)
{
	char *text;
	struct sw_err err;
	if (sw_read_file(path, 1 << 20, &text, NULL, &err))
		return 0;
	int shot = strstr(text, "capture") != NULL;
	for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
		long m;
		if (sscanf(line, "lights %ld", &m) == 1 && m != 0)
			shot = 1;
	}
	free(text);
	return shot;
}

/* seq_begin's pre-flight: a scan the rig cannot finish is refused before the first shutter,
 * with code "rig" and a message naming what is wrong, nothing created, no light on. */
static void test_preflight(void **state)
{
	(void)state;
	struct sw_err err;
	/* the rig's calibration has 6 lights, the rig 8 */
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.no_lights = 1;
	so.nlights = 8;
	const char *ov[] = { "lights.count=8", NULL };
	struct rig r;
	rig_setup(&r, &so, ov);
	char cal[4200];
	snprintf(cal, sizeof cal, "%s/calib.json", r.dir);
	write_calib(cal, 6, "2026-01-01T00-00-00-calibration");
	struct seq q;
	struct seq_opts o;
	seq_opts_from_config(&o, r.cfg);
	assert_int_equal(seq_begin(&q, &o, &r.lights, &r.camera, NULL, &err), -1);
	fprintf(stderr, "  %s\n", err.msg);
	assert_string_equal(q.res.code, "rig");
	assert_non_null(strstr(err.msg, "has 6 lights but the rig has 8"));
	assert_non_null(strstr(err.msg, cal));
	seq_end(&q);
	assert_int_equal(entries(r.scans), 0);
	assert_false(trace_shot(r.trace_path));
	/* with a calibration of 8 it starts */
	write_calib(cal, 8, "2026-01-01T00-00-00-calibration");
	assert_int_equal(seq_begin(&q, &o, &r.lights, &r.camera, NULL, &err), 0);
	seq_end(&q);
	rig_teardown(&r);

	/* a perforated scan on a replay without backdrop frames */
	rig_setup(&r, NULL, NULL);
	seq_opts_from_config(&o, r.cfg);
	o.perforated = 1;
	assert_int_equal(seq_begin(&q, &o, &r.lights, &r.camera, NULL, &err), -1);
	fprintf(stderr, "  %s\n", err.msg);
	assert_string_equal(q.res.code, "rig");
	assert_non_null(strstr(err.msg, "no backdrop black frame"));
	seq_end(&q);
	assert_int_equal(entries(r.scans), 0);
	assert_false(trace_shot(r.trace_path));

	/* scan.dir: a file, then a folder nothing can be created in */
	char file[4200];
	snprintf(file, sizeof file, "%s/not-a-dir", r.dir);
	assert_int_equal(sw_write_file_atomic(file, "x", 1, &err), 0);
	assert_int_equal(seq_check_scan_dir(file, &err), -1);
	assert_non_null(strstr(err.msg, "scan.dir"));
	assert_int_equal(seq_check_scan_dir("/proc/scans", &err), -1);
	fprintf(stderr, "  %s\n", err.msg);
	assert_non_null(strstr(err.msg, "scan.dir"));
	assert_int_equal(seq_check_scan_dir("/proc", &err), -1);
	fprintf(stderr, "  %s\n", err.msg);
	assert_non_null(strstr(err.msg, "scan.dir /proc is not writable"));
	seq_opts_from_config(&o, r.cfg);
	snprintf(o.scan_root, sizeof o.scan_root, "%s", file);
	assert_int_equal(seq_begin(&q, &o, &r.lights, &r.camera, NULL, &err), -1);
	assert_string_equal(q.res.code, "io");
	seq_end(&q);
	assert_int_equal(seq_check_scan_dir(r.scans, &err), 0);
	rig_teardown(&r);
}

/* A scan that does not carry its lights records (and copies) the rig's current calibration;
 * with scan.sphere it does not. */
static void test_calibration_recorded(void **state)
{
	(void)state;
	struct tscan_opts so;
	tscan_opts_default(&so);
	so.no_lights = 1;
	struct rig r;
	rig_setup(&r, &so, NULL);
	char cal[4200];
	snprintf(cal, sizeof cal, "%s/calib.json", r.dir);
	struct sw_err err;
	write_calib(cal, r.lights.count, "2026-01-01T00-00-00-calibration");
	struct run x;
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), 0);
	json_t *j = load_manifest(x.q.res.dir);
	assert_string_equal(json_string_value(json_object_get(j, "calibration")), "calib.json");
	json_t *from = json_object_get(j, "calibration_from");
	assert_string_equal(json_string_value(json_object_get(from, "file")), cal);
	assert_string_equal(json_string_value(json_object_get(from, "scan")), "2026-01-01T00-00-00-calibration");
	json_decref(j);
	char copy[4200];
	snprintf(copy, sizeof copy, "%s/calib.json", x.q.res.dir);
	assert_true(sw_exists(copy));
	seq_end(&x.q);
	assert_int_equal(cfg_set(r.cfg, "scan.sphere", "true", &err), 0);
	run_begin(&x, &r, 0, NULL);
	assert_int_equal(seq_run(&x.q), 0);
	j = load_manifest(x.q.res.dir);
	assert_null(json_object_get(j, "calibration"));
	json_decref(j);
	seq_end(&x.q);
	rig_teardown(&r);
}

/* calibrate: shoots dark and lights into a "-calibration" scan, then the solver's
 * calibrate_scan; its failure is recorded like any other. */
static void test_calibrate_kind(void **state)
{
	(void)state;
	struct rig r;
	rig_setup(&r, NULL, NULL);
	struct seq q;
	struct seq_opts o;
	struct sw_err err;
	seq_opts_from_config(&o, r.cfg);
	o.kind = SEQ_CALIBRATE;
	assert_int_equal(seq_begin(&q, &o, &r.lights, &r.camera, NULL, &err), 0);
	assert_non_null(strstr(q.res.id, "-calibration"));
	int rc = seq_run(&q);
	assert_int_equal(check_trace(r.trace_path, 0), 7);
	json_t *j = load_manifest(q.res.dir);
	assert_string_equal(json_string_value(json_object_get(j, "kind")), "calibration");
	assert_null(json_object_get(j, "lights")); /* the scene's lights are not copied */
	if (rc == 0) {
		assert_true(sw_exists(o.calibration));
	} else {
		assert_string_equal(q.res.code, "solve");
		assert_string_equal(json_string_value(json_object_get(j, "status")), "failed");
	}
	json_decref(j);
	seq_end(&q);
	rig_teardown(&r);
}

static void test_mark_interrupted(void **state)
{
	(void)state;
	const char *root = tmpdir("crash");
	char dir[4096];
	snprintf(dir, sizeof dir, "%s/2026-01-01T00-00-00", root);
	struct scan s;
	struct sw_err err;
	assert_int_equal(sw_mkdir_p(dir, 0755, &err), 0);
	scan_init(&s, dir, "2026-01-01T00-00-00");
	assert_int_equal(scan_save(&s, &err), 0);
	scan_free(&s);
	snprintf(dir, sizeof dir, "%s/2026-01-01T00-00-01", root);
	assert_int_equal(sw_mkdir_p(dir, 0755, &err), 0);
	scan_init(&s, dir, "2026-01-01T00-00-01");
	snprintf(s.status, sizeof s.status, "done");
	assert_int_equal(scan_save(&s, &err), 0);
	scan_free(&s);
	assert_int_equal(seq_mark_interrupted(root, &err), 1);
	snprintf(dir, sizeof dir, "%s/2026-01-01T00-00-00", root);
	json_t *j = load_manifest(dir);
	assert_string_equal(json_string_value(json_object_get(j, "status")), "interrupted");
	assert_string_equal(json_string_value(json_object_get(json_object_get(j, "error"), "code")), "interrupted");
	json_decref(j);
	assert_int_equal(seq_mark_interrupted(root, &err), 0);
}

int main(void)
{
	sw_log_init(SW_LOG_STDERR, SW_LOG_ERROR, "test");
	const char *t = getenv("SWATCH_TMP");
	snprintf(base, sizeof base, "%s/test_sequencer.%d", t && *t ? t : "/tmp", (int)getpid());
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_plan_order),
		cmocka_unit_test(test_full_scan),
		cmocka_unit_test(test_streamed_scan),
		cmocka_unit_test(test_declined_at_the_end),
		cmocka_unit_test(test_raw_written_as_it_comes),
		cmocka_unit_test(test_raw_developed_once),
		cmocka_unit_test(test_raw_half_developed_once),
		cmocka_unit_test(test_frame_not_the_first_file),
		cmocka_unit_test(test_fail_at),
		cmocka_unit_test(test_disconnect_and_reconnect),
		cmocka_unit_test(test_corrupt),
		cmocka_unit_test(test_cancel),
		cmocka_unit_test(test_shutdown_interrupts),
		cmocka_unit_test(test_check_dead_light),
		cmocka_unit_test(test_check_overlaps_next_shot),
		cmocka_unit_test(test_check_failure_keeps_earlier_frames),
		cmocka_unit_test(test_check_saturated),
		cmocka_unit_test(test_check_moved),
		cmocka_unit_test(test_check_size),
		cmocka_unit_test(test_checks_off),
		cmocka_unit_test(test_shift_estimate),
		cmocka_unit_test(test_perforated_operator),
		cmocka_unit_test(test_cancel_while_waiting),
		cmocka_unit_test(test_labels),
		cmocka_unit_test(test_calibration_recorded),
		cmocka_unit_test(test_preflight),
		cmocka_unit_test(test_calibrate_kind),
		cmocka_unit_test(test_mark_interrupted),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
