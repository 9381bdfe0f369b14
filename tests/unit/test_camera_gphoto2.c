/* test_camera_gphoto2.c: the gphoto2 camera backend against real libgphoto2, talking PTP/IP to
 * build/vcam on a free loopback port: settings read back, captures byte for byte, RAW+JPEG
 * pairs, Device Busy retried, a dropped connection failing cleanly and reconnecting, a stall
 * and a hang timing out with a clear error, a camera in auto mode reported; downloads through
 * a sink: streamed chunk by chunk while a reader watches, byte for byte what capture gives
 * without one, a drop mid-download and a camera sending more than it announced failing the
 * flow; cameras that are not vcam (vcam's personalities: Canon, Nikon, Sony, a bare PTP camera
 * with no properties), odd settings (text, range, no choices, read-only), a capture with no
 * file, an unknown object format, and libgphoto2 answering GP_OK without a widget or with a
 * toggle (gp_camera_get_single_config and sw_log wrapped: test_camera_gphoto2.ldflags). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <gphoto2/gphoto2.h>

#include "base/config.h"
#include "base/flow.h"
#include "base/fs.h"
#include "base/log.h"
#include "rig/rig.h"

#define NFRAMES 4

static char vcam_path[4096];
static char tmpdir[256];
static unsigned char *frame_data[NFRAMES];
static size_t frame_size[NFRAMES];
static unsigned char *big_data; /* the one frame of bigscan: 1 MiB of noise, 17 packets */
static size_t big_size;

/* ---- a scan folder of small PNGs --------------------------------------------------------- */

struct mem {
	unsigned char *p;
	size_t n;
};

static void put(struct mem *m, const void *p, size_t n)
{
	m->p = realloc(m->p, m->n + n);
	assert_non_null(m->p);
	memcpy(m->p + m->n, p, n);
	m->n += n;
}

static void put32be(struct mem *m, uint32_t x)
{
	unsigned char b[4] = { (unsigned char)(x >> 24), (unsigned char)(x >> 16), (unsigned char)(x >> 8), (unsigned char)x };
	put(m, b, 4);
}

static void chunk(struct mem *m, const char *type, const unsigned char *d, size_t n)
{
	put32be(m, (uint32_t)n);
	struct mem c = { 0 };
	put(&c, type, 4);
	if (n)
		put(&c, d, n);
	put(m, c.p, c.n);
	put32be(m, (uint32_t)crc32(0, c.p, (uInt)c.n));
	free(c.p);
}

/* An 8-bit grey PNG of w x h filled with v (with noise, pseudo-random from seed v, so that it
 * does not compress); with exif, an eXIf chunk saying 50 mm, 1/60 s. */
static struct mem make_png(uint32_t w, uint32_t h, unsigned v, int exif, int noise)
{
	struct mem m = { 0 };
	put(&m, "\x89PNG\r\n\x1a\n", 8);
	unsigned char ihdr[13] = { 0 };
	for (int i = 0; i < 4; i++) {
		ihdr[i] = (unsigned char)(w >> (24 - 8 * i));
		ihdr[4 + i] = (unsigned char)(h >> (24 - 8 * i));
	}
	ihdr[8] = 8;
	chunk(&m, "IHDR", ihdr, 13);
	if (exif) {
		static const unsigned char tiff[] = {
			'M', 'M', 0, 42, 0, 0, 0, 8,
			0, 1, 0x87, 0x69, 0, 4, 0, 0, 0, 1, 0, 0, 0, 26, 0, 0, 0, 0,      /* IFD0 */
			0, 2, 0x92, 0x0A, 0, 5, 0, 0, 0, 1, 0, 0, 0, 56,                 /* Exif IFD */
			0x82, 0x9A, 0, 5, 0, 0, 0, 1, 0, 0, 0, 64, 0, 0, 0, 0,
			0, 0, 0, 50, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 60,                 /* rationals */
		};
		chunk(&m, "eXIf", tiff, sizeof tiff);
	}
	size_t rawn = (size_t)(w + 1) * h;
	unsigned char *raw = calloc(1, rawn);
	uint32_t x = v | 1;
	for (uint32_t y = 0; y < h; y++) {
		if (!noise) {
			memset(raw + y * (w + 1) + 1, (int)v, w);
			continue;
		}
		for (uint32_t i = 0; i < w; i++) {
			x ^= x << 13;
			x ^= x >> 17;
			x ^= x << 5;
			raw[y * (w + 1) + 1 + i] = (unsigned char)(x >> 24);
		}
	}
	uLongf zn = compressBound(rawn);
	unsigned char *z = malloc(zn);
	assert_int_equal(compress(z, &zn, raw, rawn), Z_OK);
	chunk(&m, "IDAT", z, zn);
	chunk(&m, "IEND", NULL, 0);
	free(raw);
	free(z);
	return m;
}

static void write_file(const char *path, const void *p, size_t n)
{
	struct sw_err err;
	if (sw_write_file_atomic(path, p, n, &err))
		fail_msg("%s", err.msg);
}

/* Frames in shooting order: dark, light 0, 1, 2; scan.json lists them in another order. */
static void make_scan(void)
{
	char path[512];
	snprintf(path, sizeof path, "%s/scan/frames", tmpdir);
	struct sw_err err;
	assert_int_equal(sw_mkdir_p(path, 0755, &err), 0);
	static const char *const names[NFRAMES] = { "dark", "light-0", "light-1", "light-2" };
	for (int i = 0; i < NFRAMES; i++) {
		struct mem m = make_png(16 + (uint32_t)i, 12, 10 + 40 * (unsigned)i, i > 0, 0);
		snprintf(path, sizeof path, "%s/scan/frames/%s.png", tmpdir, names[i]);
		write_file(path, m.p, m.n);
		frame_data[i] = m.p;
		frame_size[i] = m.n;
	}
	const char *json =
		"{\"format\": \"swatch-scan/1\", \"id\": \"t\", \"color\": \"srgb\", \"frames\": ["
		"{\"role\": \"light\", \"light\": 2, \"file\": \"frames/light-2.png\"},"
		"{\"role\": \"light\", \"light\": 0, \"file\": \"frames/light-0.png\"},"
		"{\"role\": \"dark\", \"file\": \"frames/dark.png\"},"
		"{\"role\": \"light\", \"light\": 1, \"file\": \"frames/light-1.png\"}]}\n";
	snprintf(path, sizeof path, "%s/scan/scan.json", tmpdir);
	write_file(path, json, strlen(json));

	/* bigscan: one dark frame large enough to arrive in many packets */
	snprintf(path, sizeof path, "%s/bigscan/frames", tmpdir);
	assert_int_equal(sw_mkdir_p(path, 0755, &err), 0);
	struct mem m = make_png(1024, 1024, 7, 0, 1);
	snprintf(path, sizeof path, "%s/bigscan/frames/dark.png", tmpdir);
	write_file(path, m.p, m.n);
	big_data = m.p;
	big_size = m.n;
	const char *bigjson = "{\"format\": \"swatch-scan/1\", \"id\": \"b\", \"color\": \"srgb\", \"frames\": ["
			      "{\"role\": \"dark\", \"file\": \"frames/dark.png\"}]}\n";
	snprintf(path, sizeof path, "%s/bigscan/scan.json", tmpdir);
	write_file(path, bigjson, strlen(bigjson));
}

/* ---- running vcam ------------------------------------------------------------------------ */

struct vcam {
	pid_t pid;
	int out;     /* its stdout */
	int port;
};

static int read_line(int fd, char *buf, size_t size, int timeout_ms)
{
	size_t n = 0;
	while (n + 1 < size) {
		struct pollfd pf = { .fd = fd, .events = POLLIN };
		if (poll(&pf, 1, timeout_ms) <= 0)
			return -1;
		ssize_t r = read(fd, buf + n, 1);
		if (r <= 0)
			return -1;
		if (buf[n] == '\n')
			break;
		n++;
	}
	buf[n] = '\0';
	return 0;
}

/* Starts vcam serving tmpdir/SCANDIR with extra flags; port 0 picks a free one. */
static void vcam_startv(struct vcam *v, const char *scandir, int port, va_list ap)
{
	char scan[512], portstr[16];
	snprintf(scan, sizeof scan, "%s/%s", tmpdir, scandir);
	snprintf(portstr, sizeof portstr, "%d", port);
	const char *argv[24] = { vcam_path, "--scan", scan, "--port", portstr };
	int argc = 5;
	const char *a;
	while ((a = va_arg(ap, const char *)) && argc < 22)
		argv[argc++] = a;
	argv[argc] = NULL;
	int pfd[2];
	assert_int_equal(pipe(pfd), 0);
	/* libgphoto2 2.5.30's ptp2 closes fd 0 in every gp_camera_exit (seen with strace -k:
	 * close(0) from camera_exit), so once stdin is gone the pipe could get fd 0 and be
	 * closed under the test by the next camera_close: keep it above 2 */
	if (pfd[0] < 3) {
		int fd = fcntl(pfd[0], F_DUPFD_CLOEXEC, 3);
		assert_true(fd >= 3);
		close(pfd[0]);
		pfd[0] = fd;
	}
	v->pid = fork();
	assert_true(v->pid >= 0);
	if (v->pid == 0) {
		dup2(pfd[1], 1);
		close(pfd[0]);
		close(pfd[1]);
		execv(vcam_path, (char *const *)argv);
		_exit(127);
	}
	close(pfd[1]);
	v->out = pfd[0];
	char line[128];
	assert_int_equal(read_line(v->out, line, sizeof line, 5000), 0);
	assert_int_equal(sscanf(line, "listening on %d", &v->port), 1);
}

/* Starts vcam on the small frames with extra flags (NULL-terminated). */
static void vcam_start(struct vcam *v, int port, ...)
{
	va_list ap;
	va_start(ap, port);
	vcam_startv(v, "scan", port, ap);
	va_end(ap);
}

/* Starts vcam on bigscan (its one big frame), on a free port. */
static void vcam_start_big(struct vcam *v, ...)
{
	va_list ap;
	va_start(ap, v);
	vcam_startv(v, "bigscan", 0, ap);
	va_end(ap);
}

static void vcam_stop(struct vcam *v)
{
	if (v->pid > 0) {
		kill(v->pid, SIGTERM);
		waitpid(v->pid, NULL, 0);
	}
	close(v->out);
	v->pid = 0;
}

/* Counts lines of vcam's output starting with prefix, reading what is there now. */
static int vcam_count(struct vcam *v, const char *prefix)
{
	char line[512];
	int n = 0;
	while (read_line(v->out, line, sizeof line, 100) == 0)
		n += strncmp(line, prefix, strlen(prefix)) == 0;
	return n;
}

static struct sw_config *config_for(int port)
{
	struct sw_config *cfg = cfg_new();
	struct sw_err err;
	char buf[512];
	assert_int_equal(cfg_set(cfg, "camera.backend", "gphoto2", &err), 0);
	assert_int_equal(cfg_set(cfg, "camera.model", "PTP/IP Camera", &err), 0);
	snprintf(buf, sizeof buf, "ptpip:127.0.0.1:%d", port); /* the backend adds the event port */
	assert_int_equal(cfg_set(cfg, "camera.port", buf, &err), 0);
	snprintf(buf, sizeof buf, "%s/state", tmpdir);
	assert_int_equal(cfg_set(cfg, "daemon.state_dir", buf, &err), 0);
	assert_int_equal(cfg_set(cfg, "camera.timeout_ms", "3000", &err), 0);
	assert_int_equal(cfg_set(cfg, "camera.quiet_ms", "300", &err), 0);
	return cfg;
}

static void set(struct sw_config *cfg, const char *key, const char *value)
{
	struct sw_err err;
	if (cfg_set(cfg, key, value, &err))
		fail_msg("%s", err.msg);
}

static void open_ok(struct camera *c, struct sw_config *cfg)
{
	struct sw_err err = { 0 };
	if (camera_open(c, cfg, NULL, &err))
		fail_msg("camera_open: %s", err.msg);
	assert_int_equal(c->state, CAM_READY);
	assert_string_equal(c->model, "PTP/IP Camera");
}

static struct cam_shot shot_n(int i)
{
	struct cam_shot s = { .role = i == 0 ? "dark" : "light", .light = i - 1, .index = i };
	return s;
}

/* Captures shot i and checks it is frame k, byte for byte. */
static void capture_is(struct camera *c, int i, int k)
{
	struct cam_shot s = shot_n(i);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	if (camera_capture(c, &s, &cap, &err))
		fail_msg("capture %d: %s", i, err.msg);
	assert_int_equal(cap.nfiles, 1);
	assert_int_equal(cap.files[0].size, frame_size[k]);
	assert_memory_equal(cap.files[0].data, frame_data[k], frame_size[k]);
	assert_string_equal(cap.files[0].mime, "image/png");
	assert_non_null(strstr(cap.files[0].name, ".PNG"));
	assert_string_equal(cap.color, "srgb"); /* 8-bit PNG frames */
	assert_true(cap.focal_px == 0);         /* camera.sensor_width_mm unknown */
	if (k > 0) {
		assert_true(cap.focal_mm > 49.99 && cap.focal_mm < 50.01);
		assert_true(cap.exposure_s > 0.0166 && cap.exposure_s < 0.0167);
	} else {
		assert_true(cap.focal_mm == 0);
	}
	cam_capture_free(&cap);
}

/* ---- wrapped: libgphoto2's get_single_config and the log ---------------------------------- */

/* What __wrap_gp_camera_get_single_config answers: the real thing, GP_OK leaving the widget as
 * it was (libgphoto2 2.5.30's ptp2 does that for a camera with no device properties), or a
 * toggle widget for every name. */
enum { GSC_REAL, GSC_UNTOUCHED, GSC_TOGGLE };
static int gsc_mode = GSC_REAL;

int __real_gp_camera_get_single_config(Camera *camera, const char *name, CameraWidget **widget, GPContext *context);
int __wrap_gp_camera_get_single_config(Camera *camera, const char *name, CameraWidget **widget, GPContext *context);
int __wrap_gp_camera_get_single_config(Camera *camera, const char *name, CameraWidget **widget, GPContext *context)
{
	if (gsc_mode == GSC_UNTOUCHED)
		return GP_OK;
	if (gsc_mode == GSC_TOGGLE) {
		int rc = gp_widget_new(GP_WIDGET_TOGGLE, name, widget);
		if (rc >= GP_OK) {
			int on = 1;
			gp_widget_set_name(*widget, name);
			gp_widget_set_value(*widget, &on);
		}
		return rc;
	}
	return __real_gp_camera_get_single_config(camera, name, widget, context);
}

/* The warnings the backend logged since log_reset(), one a line. */
static char warnings[8192];

static void log_reset(void)
{
	warnings[0] = '\0';
}

void __real_sw_log(enum sw_log_level level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void __wrap_sw_log(enum sw_log_level level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void __wrap_sw_log(enum sw_log_level level, const char *fmt, ...)
{
	char msg[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	if (level == SW_LOG_WARN) {
		size_t n = strlen(warnings);
		snprintf(warnings + n, sizeof warnings - n, "%s\n", msg);
	}
	__real_sw_log(level, "%s", msg);
}

static int count_in(const char *hay, const char *needle)
{
	int n = 0;
	for (const char *p = hay; (p = strstr(p, needle)); p++)
		n++;
	return n;
}

/* ---- tests ------------------------------------------------------------------------------- */

static int setup(void **state)
{
	(void)state;
	const char *b = getenv("SWATCH_BUILD");
	snprintf(vcam_path, sizeof vcam_path, "%s/vcam", b && *b ? b : "build");
	if (access(vcam_path, X_OK) != 0) {
		printf("skipping: %s is not there (make build/vcam)\n", vcam_path);
		return 0;
	}
	snprintf(tmpdir, sizeof tmpdir, "/tmp/swatch-camtest-XXXXXX");
	assert_non_null(mkdtemp(tmpdir));
	make_scan();
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	for (int i = 0; i < NFRAMES; i++)
		free(frame_data[i]);
	free(big_data);
	if (tmpdir[0]) {
		char cmd[512];
		snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
		if (system(cmd) != 0)
			fprintf(stderr, "could not remove %s\n", tmpdir);
	}
	return 0;
}

#define NEED_VCAM() do { if (!tmpdir[0]) skip(); } while (0)

/* libgphoto2's ptp2 closes fd 0 when it lets go of a PTP/IP camera; the backend takes fd 0
 * again (/dev/null), so that no file or socket opened later gets it and is closed under its
 * owner by the next camera_close or reconnect. */
static void test_fd0_kept(void **state)
{
	(void)state;
	NEED_VCAM();
	if (fcntl(0, F_GETFD) < 0)
		assert_int_equal(open("/dev/null", O_RDONLY), 0);
	struct vcam v;
	vcam_start(&v, 0, NULL);
	struct sw_config *cfg = config_for(v.port);
	int closed = -1, next_fd = 0; /* the round fd 0 was found closed in; the fd opened after */
	for (int round = 0; round < 2 && closed < 0; round++) {
		struct camera c;
		open_ok(&c, cfg);
		capture_is(&c, 0, 0);
		camera_close(&c);
		int fd = open("/dev/null", O_RDONLY); /* gets fd 0 when it is free */
		if (fcntl(0, F_GETFD) < 0 || fd == 0)
			closed = round, next_fd = fd;
		else
			close(fd);
	}
	/* (vcam stopped first: a failure here must not leave it running) */
	cfg_free(cfg);
	vcam_stop(&v);
	if (closed >= 0)
		fail_msg("round %d: camera_close left fd 0 free (the next open got fd %d)", closed, next_fd);
}

static void test_scan_sequence(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, NULL);
	struct sw_config *cfg = config_for(v.port);
	set(cfg, "camera.iso", "200");
	set(cfg, "camera.shutterspeed", "1/60");
	set(cfg, "camera.aperture", "8");
	set(cfg, "camera.whitebalance", "Daylight");
	struct camera c;
	open_ok(&c, cfg);
	struct sw_err err = { 0 };
	if (camera_prepare(&c, &err))
		fail_msg("prepare: %s", err.msg);
	/* dark, light 0..2, then the order cycles */
	for (int i = 0; i < NFRAMES + 2; i++)
		capture_is(&c, i, i % NFRAMES);
	assert_int_equal(vcam_count(&v, "deleted"), NFRAMES + 2);
	/* libgphoto2's settings went to the state directory, not the test's HOME */
	char path[512];
	snprintf(path, sizeof path, "%s/state/.gphoto/settings", tmpdir);
	assert_true(sw_exists(path));
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static void test_settings_rejected(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, NULL);
	struct sw_config *cfg = config_for(v.port);
	set(cfg, "camera.iso", "123");
	struct camera c;
	open_ok(&c, cfg);
	struct sw_err err = { 0 };
	assert_int_equal(camera_prepare(&c, &err), -1);
	assert_non_null(strstr(err.msg, "camera.iso: '123' is not one of the camera's values (100, 200"));
	assert_int_equal(c.state, CAM_READY);
	camera_close(&c);
	cfg_free(cfg);

	/* a setting the camera does not have */
	cfg = config_for(v.port);
	set(cfg, "camera.imageformat", "RAW");
	open_ok(&c, cfg);
	assert_int_equal(camera_prepare(&c, &err), -1);
	assert_string_equal(err.msg, "camera.imageformat: the camera has no image format setting");
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static void test_auto_mode_reported(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--mode", "auto", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	struct sw_err err = { 0 };
	assert_int_equal(camera_prepare(&c, &err), -1);
	assert_non_null(strstr(err.msg, "exposure program 'P', not manual"));
	assert_int_equal(c.state, CAM_READY);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static void test_raw_jpeg_pair(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--pair", "jpeg", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	struct cam_shot s = shot_n(0);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	if (camera_capture(&c, &s, &cap, &err))
		fail_msg("capture: %s", err.msg);
	assert_int_equal(cap.nfiles, 2);
	assert_memory_equal(cap.files[0].data, frame_data[0], frame_size[0]);
	assert_string_equal(cap.files[1].mime, "image/jpeg");
	assert_non_null(strstr(cap.files[1].name, ".JPG"));
	/* the dark frame has no EXIF; the JPEG beside it says 35 mm */
	assert_true(cap.focal_mm > 34.99 && cap.focal_mm < 35.01);
	cam_capture_free(&cap);
	assert_int_equal(vcam_count(&v, "deleted"), 2);
	camera_close(&c);
	vcam_stop(&v);

	/* RAW beside the frame, from a camera that never says the capture is complete: the
	 * files are collected until camera.quiet_ms passes without a new one */
	vcam_start(&v, 0, "--pair", "dng", "--no-complete", NULL);
	cam_capture_free(&cap);
	cfg_free(cfg);
	cfg = config_for(v.port);
	open_ok(&c, cfg);
	double t0 = sw_now();
	s = shot_n(1);
	if (camera_capture(&c, &s, &cap, &err))
		fail_msg("capture: %s", err.msg);
	double dt = sw_now() - t0;
	assert_true(dt >= 0.3 && dt < 1.5); /* quiet_ms is 300 */
	assert_int_equal(cap.nfiles, 2);
	assert_memory_equal(cap.files[0].data, frame_data[0], frame_size[0]);
	assert_non_null(strstr(cap.files[1].name, ".DNG"));
	assert_string_equal(cap.files[1].mime, "image/x-adobe-dng");
	assert_true(cap.focal_mm > 34.99 && cap.focal_mm < 35.01);
	cam_capture_free(&cap);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static void test_busy_retried(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--busy", "2", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	double t0 = sw_now();
	capture_is(&c, 0, 0);
	double dt = sw_now() - t0;
	assert_true(dt >= 0.3); /* 100 + 200 ms of backoff */
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);

	/* busy for longer than the retries allow: fails, the camera is still there */
	vcam_start(&v, 0, "--busy", "5", NULL);
	cfg = config_for(v.port);
	set(cfg, "camera.busy_retries", "2");
	open_ok(&c, cfg);
	struct cam_shot s = shot_n(0);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	assert_int_equal(camera_capture(&c, &s, &cap, &err), -1);
	assert_non_null(strstr(err.msg, "camera stayed busy: 2 retries"));
	assert_int_equal(c.state, CAM_READY);
	assert_int_equal(cap.nfiles, 0);
	/* two more busy answers are left: the third retry of the next capture gets through */
	set(cfg, "camera.busy_retries", "3");
	camera_close(&c);
	open_ok(&c, cfg);
	capture_is(&c, 0, 0);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static void test_drop_and_reconnect(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--drop-at", "3", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	for (int i = 0; i < 3; i++)
		capture_is(&c, i, i);
	struct cam_shot s = shot_n(3);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	double t0 = sw_now();
	assert_int_equal(camera_capture(&c, &s, &cap, &err), -1);
	assert_true(sw_now() - t0 < 5.0);
	assert_int_equal(c.state, CAM_ABSENT);
	assert_int_equal(cap.nfiles, 0);
	assert_non_null(strstr(err.msg, "capture 3: "));
	/* absent until reconnected */
	assert_int_equal(camera_capture(&c, &s, &cap, &err), -1);
	assert_string_equal(err.msg, "camera is absent");
	/* the next scan: prepare reconnects, and the camera starts its frames again */
	if (camera_prepare(&c, &err))
		fail_msg("prepare after the drop: %s", err.msg);
	assert_int_equal(c.state, CAM_READY);
	for (int i = 0; i < NFRAMES; i++)
		capture_is(&c, i, i);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static void test_stall_times_out(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--stall-at", "1", NULL);
	struct sw_config *cfg = config_for(v.port);
	set(cfg, "camera.timeout_ms", "1500");
	struct camera c;
	open_ok(&c, cfg);
	capture_is(&c, 0, 0);
	struct cam_shot s = shot_n(1);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	double t0 = sw_now();
	assert_int_equal(camera_capture(&c, &s, &cap, &err), -1);
	double dt = sw_now() - t0;
	assert_true(dt >= 1.4 && dt < 4.0);
	assert_string_equal(err.msg, "capture 1: no picture from the camera within 1500 ms (camera.timeout_ms)");
	assert_int_equal(c.state, CAM_ABSENT);
	assert_int_equal(camera_reconnect(&c, &err), 0);
	capture_is(&c, 0, 0);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static void test_hang_times_out(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--hang-at", "0", NULL);
	struct sw_config *cfg = config_for(v.port);
	set(cfg, "camera.timeout_ms", "1000");
	struct camera c;
	open_ok(&c, cfg);
	struct cam_shot s = shot_n(0);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	double t0 = sw_now();
	assert_int_equal(camera_capture(&c, &s, &cap, &err), -1);
	double dt = sw_now() - t0;
	printf("hang: failed after %.2f s: %s\n", dt, err.msg);
	assert_true(dt < 4.0); /* libgphoto2's PTP/IP read timeout is 2.5 s */
	assert_non_null(strstr(err.msg, "capture 0: firing the shutter: "));
	assert_int_equal(c.state, CAM_ABSENT);
	assert_int_equal(camera_reconnect(&c, &err), 0);
	capture_is(&c, 0, 0);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

static int free_port(void)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	socklen_t sl = sizeof sa;
	assert_int_equal(bind(fd, (struct sockaddr *)&sa, sizeof sa), 0);
	getsockname(fd, (struct sockaddr *)&sa, &sl);
	close(fd);
	return ntohs(sa.sin_port);
}

static void test_absent_at_open(void **state)
{
	(void)state;
	NEED_VCAM();
	int port = free_port();
	struct sw_config *cfg = config_for(port);
	struct camera c;
	struct sw_err err = { 0 };
	assert_int_equal(camera_open(&c, cfg, NULL, &err), -1);
	assert_int_equal(c.state, CAM_ABSENT);
	assert_non_null(strstr(err.msg, "camera (gphoto2): connecting to 'PTP/IP Camera' on ptpip:127.0.0.1:"));
	/* still nobody there: the try fails, and the next one waits for its backoff */
	assert_int_equal(camera_reconnect(&c, &err), -1);
	assert_int_equal(camera_reconnect(&c, &err), -1);
	assert_non_null(strstr(err.msg, "next try in"));
	/* the camera is plugged in */
	struct vcam v;
	vcam_start(&v, port, NULL);
	usleep(300 * 1000);
	if (camera_reconnect(&c, &err))
		fail_msg("reconnect: %s", err.msg);
	assert_int_equal(c.state, CAM_READY);
	capture_is(&c, 0, 0);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* ---- downloads through a sink ------------------------------------------------------------ */

#define STEPS_MAX 256

/* What a reader of one flow saw: each amount that had arrived while the flow was still
 * arriving and the file not whole, then the state and amount once it ended. */
struct watch {
	struct sw_flow *fl;
	pthread_t thread;
	size_t steps[STEPS_MAX];
	int nsteps;
	enum sw_flow_state end;
	size_t end_avail;
};

struct test_sink {
	struct cam_sink base;
	int decline;            /* begin returns NULL (the camera downloads as usual) */
	int nbegun;
	int index[CAM_FILES_MAX];
	char name[CAM_FILES_MAX][128];
	char mime[CAM_FILES_MAX][64];
	size_t size[CAM_FILES_MAX];
	struct sw_flow flows[CAM_FILES_MAX];
	struct watch watch[CAM_FILES_MAX];
};

static void *watch_main(void *arg)
{
	struct watch *w = arg;
	size_t need = 1;
	for (;;) {
		enum sw_flow_state st;
		size_t n = sw_flow_wait(w->fl, need, &st);
		if (st != SW_FLOW_ARRIVING) {
			w->end = st;
			w->end_avail = n;
			return NULL;
		}
		if (n < w->fl->cap && w->nsteps < STEPS_MAX)
			w->steps[w->nsteps++] = n;
		need = n + 1; /* past cap: waits for the end */
	}
}

static struct sw_flow *test_begin(struct cam_sink *base, int file, const char *name, const char *mime, size_t size)
{
	struct test_sink *s = (struct test_sink *)base;
	assert_true(s->nbegun < CAM_FILES_MAX);
	int k = s->nbegun++;
	s->index[k] = file;
	snprintf(s->name[k], sizeof s->name[k], "%s", name);
	snprintf(s->mime[k], sizeof s->mime[k], "%s", mime);
	s->size[k] = size;
	if (s->decline)
		return NULL;
	struct sw_err err;
	if (sw_flow_init(&s->flows[k], size, &err))
		fail_msg("%s", err.msg);
	s->watch[k].fl = &s->flows[k];
	assert_int_equal(pthread_create(&s->watch[k].thread, NULL, watch_main, &s->watch[k]), 0);
	return &s->flows[k];
}

static void sink_init(struct test_sink *s, int decline)
{
	memset(s, 0, sizeof *s);
	s->base.begin = test_begin;
	s->decline = decline;
}

/* Joins the readers (every flow has ended once capture returned) and frees the flows. Call
 * before freeing the capture that took their buffers. */
static void sink_join(struct test_sink *s)
{
	for (int k = 0; k < s->nbegun && !s->decline; k++)
		assert_int_equal(pthread_join(s->watch[k].thread, NULL), 0);
}

static void sink_free(struct test_sink *s)
{
	for (int k = 0; k < s->nbegun && !s->decline; k++)
		sw_flow_destroy(&s->flows[k]);
	s->nbegun = 0;
}

static int capture_with(struct camera *c, int i, struct cam_sink *sink, struct cam_capture *cap, struct sw_err *err)
{
	struct cam_shot s = shot_n(i);
	s.sink = sink;
	return camera_capture(c, &s, cap, err);
}

/* A RAW+JPEG pair of big frames: through a sink, the same bytes as without one, and the first
 * file seen arriving in steps before its download ended. */
static void test_sink_streams_pair(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start_big(&v, "--pair", "jpeg", "--object-rate-mb-s", "20", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	struct cam_capture plain, cap;
	struct sw_err err = { 0 };
	if (capture_with(&c, 0, NULL, &plain, &err))
		fail_msg("capture without a sink: %s", err.msg);
	assert_int_equal(plain.nfiles, 2);
	assert_int_equal(plain.files[0].size, big_size);
	assert_memory_equal(plain.files[0].data, big_data, big_size);

	struct test_sink sink;
	sink_init(&sink, 0);
	if (capture_with(&c, 0, &sink.base, &cap, &err))
		fail_msg("capture with a sink: %s", err.msg);
	sink_join(&sink);
	assert_int_equal(sink.nbegun, 2);
	assert_int_equal(cap.nfiles, 2);
	for (int k = 0; k < 2; k++) {
		struct cam_file *f = &cap.files[k];
		assert_int_equal(sink.index[k], k);
		assert_string_equal(sink.name[k], f->name);
		assert_string_equal(sink.mime[k], f->mime);
		assert_string_equal(f->mime, plain.files[k].mime);
		assert_int_equal(sink.size[k], f->size);
		assert_int_equal(f->size, plain.files[k].size);
		assert_memory_equal(f->data, plain.files[k].data, f->size);
		assert_ptr_equal(f->data, sink.flows[k].data); /* the flow's buffer, not a copy */
		assert_int_equal(sink.watch[k].end, SW_FLOW_COMPLETE);
		assert_int_equal(sink.watch[k].end_avail, f->size);
	}
	assert_string_equal(cap.files[0].mime, "image/png");
	assert_string_equal(cap.files[1].mime, "image/jpeg");
	assert_true(cap.focal_mm > 34.99 && cap.focal_mm < 35.01);
	/* the big file came in steps, seen while it was still arriving */
	struct watch *w = &sink.watch[0];
	printf("sink: %zu bytes seen arriving in %d steps before the end (", big_size, w->nsteps);
	for (int i = 0; i < w->nsteps; i++)
		printf("%s%zu", i ? " " : "", w->steps[i]);
	printf(")\n");
	assert_true(w->nsteps >= 2);
	for (int i = 1; i < w->nsteps; i++)
		assert_true(w->steps[i] > w->steps[i - 1]);
	assert_true(w->steps[0] > 0 && w->steps[w->nsteps - 1] < big_size);
	cam_capture_free(&cap);
	sink_free(&sink);
	cam_capture_free(&plain);
	assert_int_equal(vcam_count(&v, "deleted"), 4);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* Small frames through a sink that takes them, then one that declines them: a scan's frames
 * byte for byte either way, and the sink told each file's index, name and size. */
static void test_sink_small_and_declined(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	for (int decline = 0; decline < 2; decline++) {
		for (int i = 0; i < NFRAMES; i++) {
			struct test_sink sink;
			sink_init(&sink, decline);
			struct cam_capture cap;
			struct sw_err err = { 0 };
			if (capture_with(&c, i, &sink.base, &cap, &err))
				fail_msg("capture %d: %s", i, err.msg);
			sink_join(&sink);
			assert_int_equal(sink.nbegun, 1);
			assert_int_equal(sink.index[0], 0);
			assert_int_equal(sink.size[0], frame_size[i]);
			assert_string_equal(sink.mime[0], "image/png");
			assert_int_equal(cap.nfiles, 1);
			assert_string_equal(cap.files[0].name, sink.name[0]);
			assert_string_equal(cap.files[0].mime, "image/png");
			assert_int_equal(cap.files[0].size, frame_size[i]);
			assert_memory_equal(cap.files[0].data, frame_data[i], frame_size[i]);
			if (!decline) {
				assert_ptr_equal(cap.files[0].data, sink.flows[0].data);
				assert_int_equal(sink.watch[0].end, SW_FLOW_COMPLETE);
			}
			cam_capture_free(&cap);
			sink_free(&sink);
		}
		/* the next scan's frames start again from dark */
		camera_close(&c);
		open_ok(&c, cfg);
	}
	assert_int_equal(vcam_count(&v, "deleted"), 2 * NFRAMES);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* The connection drops halfway through a streamed download: the flow ends failed with part
 * of the file there, the capture fails and gives nothing, and the camera comes back. */
static void test_sink_drop_mid_download(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start_big(&v, "--object-rate-mb-s", "20", "--drop-in-object", "0", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	struct test_sink sink;
	sink_init(&sink, 0);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	double t0 = sw_now();
	assert_int_equal(capture_with(&c, 0, &sink.base, &cap, &err), -1);
	printf("drop mid-download: failed after %.2f s: %s\n", sw_now() - t0, err.msg);
	assert_true(sw_now() - t0 < 5.0);
	sink_join(&sink);
	assert_int_equal(sink.nbegun, 1);
	assert_int_equal(sink.watch[0].end, SW_FLOW_FAILED);
	assert_int_equal(atomic_load(&sink.flows[0].state), SW_FLOW_FAILED);
	assert_true(sink.watch[0].end_avail > 0 && sink.watch[0].end_avail < big_size);
	assert_true(sink.flows[0].owned); /* the flow still owns its buffer: freed with it */
	assert_memory_equal(sink.flows[0].data, big_data, sink.watch[0].end_avail);
	assert_non_null(strstr(err.msg, "capture 0: downloading /"));
	assert_non_null(strstr(err.msg, ".PNG: "));
	assert_int_equal(cap.nfiles, 0);
	assert_int_equal(c.state, CAM_ABSENT);
	sink_free(&sink);
	assert_int_equal(vcam_count(&v, "drop in object after 524288 of"), 1);
	/* back again, and the next download through a sink is whole */
	assert_int_equal(camera_reconnect(&c, &err), 0);
	sink_init(&sink, 0);
	if (capture_with(&c, 0, &sink.base, &cap, &err))
		fail_msg("capture after the drop: %s", err.msg);
	sink_join(&sink);
	assert_int_equal(cap.files[0].size, big_size);
	assert_memory_equal(cap.files[0].data, big_data, big_size);
	assert_int_equal(sink.watch[0].end, SW_FLOW_COMPLETE);
	cam_capture_free(&cap);
	sink_free(&sink);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* A camera that announces fewer bytes than it sends: the download is refused with the file's
 * name; one that announces more: the file is what arrived. */
static void test_sink_announced_size(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start_big(&v, "--announce-delta", "-100", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	struct test_sink sink;
	sink_init(&sink, 0);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	assert_int_equal(capture_with(&c, 0, &sink.base, &cap, &err), -1);
	printf("announced short: %s\n", err.msg);
	sink_join(&sink);
	assert_int_equal(sink.size[0], big_size - 100);
	assert_int_equal(sink.watch[0].end, SW_FLOW_FAILED);
	char want[128];
	snprintf(want, sizeof want, ".PNG: the camera sent more than the %zu bytes it announced", big_size - 100);
	assert_non_null(strstr(err.msg, want));
	assert_non_null(strstr(err.msg, "capture 0: downloading /"));
	assert_int_equal(cap.nfiles, 0);
	sink_free(&sink);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);

	vcam_start_big(&v, "--announce-delta", "100", NULL);
	cfg = config_for(v.port);
	open_ok(&c, cfg);
	sink_init(&sink, 0);
	if (capture_with(&c, 0, &sink.base, &cap, &err))
		fail_msg("capture: %s", err.msg);
	sink_join(&sink);
	assert_int_equal(sink.size[0], big_size + 100);
	assert_int_equal(sink.watch[0].end, SW_FLOW_COMPLETE);
	assert_int_equal(sink.watch[0].end_avail, big_size);
	assert_int_equal(cap.files[0].size, big_size);
	assert_memory_equal(cap.files[0].data, big_data, big_size);
	cam_capture_free(&cap);
	sink_free(&sink);
	assert_int_equal(vcam_count(&v, "deleted"), 1);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}


/* ---- cameras that are not vcam ----------------------------------------------------------- */

static const char *scene_exposure(const struct camera *c)
{
	return json_string_value(json_object_get(c->scene, "exposure"));
}

/* Each personality: opened, its own settings applied and read back, the exposure checked
 * (nothing recorded), the capture target put in RAM where it has one, and a scan's frames
 * byte for byte. */
static void test_personalities(void **state)
{
	(void)state;
	NEED_VCAM();
	static const struct {
		const char *name;
		const char *iso, *shutter, *aperture; /* what a user of that camera would write */
		const char *warning;                  /* the one warning at open, or NULL */
	} P[] = {
		{ "canon", "200", "1/60", "8", NULL },
		{ "nikon", "200", "1/60", "f/8", NULL },
		/* libgphoto2 2.5.30 lists Sony's store destination with data type 0 and cannot
		 * pack a value for it: the capture target stays as it is, said */
		{ "sony", "", "", "", "camera: setting the capture target to sdram failed: Bad parameters\n" },
	};
	for (size_t p = 0; p < sizeof P / sizeof *P; p++) {
		struct vcam v;
		vcam_start(&v, 0, "--personality", P[p].name, NULL);
		struct sw_config *cfg = config_for(v.port);
		set(cfg, "camera.iso", P[p].iso);
		set(cfg, "camera.shutterspeed", P[p].shutter);
		set(cfg, "camera.aperture", P[p].aperture);
		struct camera c;
		log_reset();
		open_ok(&c, cfg);
		struct sw_err err = { 0 };
		if (camera_prepare(&c, &err))
			fail_msg("%s: prepare: %s", P[p].name, err.msg);
		printf("%s: warnings: %s\n", P[p].name, warnings[0] ? warnings : "none\n");
		assert_string_equal(warnings, P[p].warning ? P[p].warning : "");
		assert_null(c.scene);
		for (int i = 0; i < NFRAMES; i++)
			capture_is(&c, i, i);
		camera_close(&c);
		cfg_free(cfg);
		/* the three settings were set where asked */
		assert_int_equal(vcam_count(&v, "property "), *P[p].iso ? 3 : 0);
		vcam_stop(&v);
	}
}

/* Sony's ISO takes steps through an operation this camera lacks: refused naming the key, the
 * camera still there. */
static void test_sony_iso_refused(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--personality", "sony", NULL);
	struct sw_config *cfg = config_for(v.port);
	set(cfg, "camera.iso", "200");
	struct camera c;
	open_ok(&c, cfg);
	struct sw_err err = { 0 };
	assert_int_equal(camera_prepare(&c, &err), -1);
	printf("sony, camera.iso=200: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "camera.iso: setting iso to '200': Bad parameters"));
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* A PTP camera with no device properties: libgphoto2 answers GP_OK without a widget for every
 * setting. Opened and shot without reading a widget that is not there; the exposure unknown:
 * one warning, "exposure": "unchecked" for the scan; a setting asked for is refused by name. */
static void test_bare_camera(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--personality", "bare", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	log_reset();
	open_ok(&c, cfg);
	assert_int_equal(count_in(warnings, "PTP/IP Camera on ptpip:127.0.0.1:"), 1);
	assert_int_equal(count_in(warnings, "has no capture target setting"), 1);
	struct sw_err err = { 0 };
	for (int scan = 0; scan < 2; scan++) {
		if (camera_prepare(&c, &err))
			fail_msg("prepare %d: %s", scan, err.msg);
		assert_non_null(scene_exposure(&c));
		assert_string_equal(scene_exposure(&c), "unchecked");
		for (int i = 0; i < NFRAMES; i++)
			capture_is(&c, i, i);
	}
	printf("bare: warnings:\n%s", warnings);
	assert_int_equal(count_in(warnings, "reports no exposure program and no ISO: the exposure is unchecked"), 1);
	camera_close(&c);
	assert_null(c.scene);
	set(cfg, "camera.iso", "200");
	open_ok(&c, cfg);
	assert_int_equal(camera_prepare(&c, &err), -1);
	assert_string_equal(err.msg, "camera.iso: the camera has no ISO setting");
	assert_int_equal(c.state, CAM_READY);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* Odd ISO settings: a text (no enumeration), a range, a list of nothing, read-only. */
static void test_odd_settings(void **state)
{
	(void)state;
	NEED_VCAM();
	static const struct {
		const char *flag, *arg, *iso;
		const char *error; /* NULL: set and read back */
	} O[] = {
		{ "--iso-form", "none", "200", NULL },
		{ "--iso-form", "range", "800", NULL },
		{ "--iso-form", "range", "99999", "camera.iso: '99999' is not a number from 100 to 3200 (the camera's iso is a range)" },
		{ "--iso-form", "empty", "200", "camera.iso: the camera's iso offers no values to choose from" },
		{ "--read-only", NULL, "200", "camera.iso: the camera's iso is read-only (a mode dial or lens that fixes it?)" },
	};
	for (size_t o = 0; o < sizeof O / sizeof *O; o++) {
		struct vcam v;
		vcam_start(&v, 0, "--personality", "nikon", O[o].flag, O[o].arg, NULL);
		struct sw_config *cfg = config_for(v.port);
		set(cfg, "camera.iso", O[o].iso);
		struct camera c;
		log_reset();
		open_ok(&c, cfg);
		struct sw_err err = { 0 };
		int rc = camera_prepare(&c, &err);
		printf("%s %s, camera.iso=%s: %s\n", O[o].flag, O[o].arg ? O[o].arg : "", O[o].iso, rc ? err.msg : "ok");
		if (O[o].error) {
			assert_int_equal(rc, -1);
			assert_string_equal(err.msg, O[o].error);
			assert_int_equal(c.state, CAM_READY);
		} else {
			assert_int_equal(rc, 0);
			assert_int_equal(vcam_count(&v, "property 0x500f = "), 1);
			assert_null(c.scene); /* the ISO was read: a number, not auto */
		}
		capture_is(&c, 0, 0);
		camera_close(&c);
		cfg_free(cfg);
		vcam_stop(&v);
	}
	/* a read-only capture target: said, and the camera used as it is */
	struct vcam v;
	vcam_start(&v, 0, "--personality", "sony", "--read-only", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	log_reset();
	open_ok(&c, cfg);
	assert_int_equal(count_in(warnings, "capture target setting of PTP/IP Camera on ptpip:127.0.0.1:"), 1);
	assert_int_equal(count_in(warnings, " is read-only; its files stay where it puts them"), 1);
	capture_is(&c, 0, 0);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* A capture that completes with no file fails clearly, the camera still there; an object of a
 * format nobody knows downloads byte for byte. */
static void test_no_file_and_unknown_format(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, "--personality", "bare", "--no-file", NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	open_ok(&c, cfg);
	struct cam_shot s = shot_n(0);
	struct cam_capture cap;
	struct sw_err err = { 0 };
	assert_int_equal(camera_capture(&c, &s, &cap, &err), -1);
	assert_string_equal(err.msg, "capture 0: the camera completed the capture but announced no file");
	assert_int_equal(cap.nfiles, 0);
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);

	vcam_start(&v, 0, "--personality", "canon", "--object-format", "0xb999", NULL);
	cfg = config_for(v.port);
	open_ok(&c, cfg);
	for (int sink = 0; sink < 2; sink++) {
		struct test_sink ts;
		sink_init(&ts, 0);
		s = shot_n(1);
		s.sink = sink ? &ts.base : NULL;
		if (camera_capture(&c, &s, &cap, &err))
			fail_msg("capture of an unknown format: %s", err.msg);
		sink_join(&ts);
		assert_int_equal(cap.nfiles, 1);
		printf("object format 0xb999: %s, %s\n", cap.files[0].name, cap.files[0].mime);
		assert_int_equal(cap.files[0].size, frame_size[0]);
		assert_memory_equal(cap.files[0].data, frame_data[0], frame_size[0]);
		assert_string_equal(cap.color, "srgb"); /* told by the bytes, not the format */
		cam_capture_free(&cap);
		sink_free(&ts);
		camera_close(&c);
		open_ok(&c, cfg); /* frames from dark again */
	}
	camera_close(&c);
	cfg_free(cfg);
	vcam_stop(&v);
}

/* libgphoto2 answering GP_OK and leaving the widget as it was (what 2.5.30's ptp2 does for a
 * camera with no device properties), and a toggle where a list is expected: never a read of a
 * widget that is not there, clear errors naming the setting. */
static void test_widget_answers(void **state)
{
	(void)state;
	NEED_VCAM();
	struct vcam v;
	vcam_start(&v, 0, NULL);
	struct sw_config *cfg = config_for(v.port);
	struct camera c;
	struct sw_err err = { 0 };

	gsc_mode = GSC_UNTOUCHED;
	log_reset();
	open_ok(&c, cfg);
	assert_int_equal(count_in(warnings, "has no capture target setting"), 1);
	assert_int_equal(camera_prepare(&c, &err), 0);
	assert_string_equal(scene_exposure(&c), "unchecked");
	capture_is(&c, 0, 0);
	camera_close(&c);
	set(cfg, "camera.iso", "200");
	open_ok(&c, cfg);
	assert_int_equal(camera_prepare(&c, &err), -1);
	assert_string_equal(err.msg, "camera.iso: the camera has no ISO setting");
	camera_close(&c);

	gsc_mode = GSC_TOGGLE;
	log_reset();
	open_ok(&c, cfg);
	assert_int_equal(count_in(warnings, "capture target setting of PTP/IP Camera on ptpip:127.0.0.1:"), 1);
	assert_int_equal(count_in(warnings, " is a toggle, not a list of choices"), 1);
	assert_int_equal(camera_prepare(&c, &err), -1);
	assert_string_equal(err.msg, "camera.iso: the camera's iso is a toggle, not a setting that takes a value");
	camera_close(&c);
	set(cfg, "camera.iso", "");
	open_ok(&c, cfg);
	/* a toggle is no exposure program; the ISO reads as 1 */
	assert_int_equal(camera_prepare(&c, &err), 0);
	assert_string_equal(scene_exposure(&c), "unchecked");
	assert_int_equal(count_in(warnings, "reports no exposure program: the exposure is unchecked"), 1);
	capture_is(&c, 0, 0);
	camera_close(&c);
	gsc_mode = GSC_REAL;
	cfg_free(cfg);
	vcam_stop(&v);
}

/* Under SANITIZE=1: libgphoto2 leaks in a failed gp_camera_init (ptp2's iconv and params)
 * and libusb in its device list; the stacks need slow unwinding to name them. */
const char *__lsan_default_options(void);
const char *__lsan_default_options(void)
{
	return "fast_unwind_on_malloc=0:malloc_context_size=40";
}

const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void)
{
	return "leak:libgphoto2.so\nleak:libgphoto2_port.so\nleak:libusb-1.0.so\nleak:/libgphoto2/\n";
}

static void test_not_found(void **state)
{
	(void)state;
	NEED_VCAM();
	struct sw_config *cfg = config_for(1);
	struct camera c;
	struct sw_err err = { 0 };
	/* a model libgphoto2 does not know */
	set(cfg, "camera.model", "Kodak Brownie");
	assert_int_equal(camera_open(&c, cfg, NULL, &err), -1);
	assert_int_equal(c.state, CAM_ABSENT);
	assert_string_equal(err.msg, "camera (gphoto2): camera.model 'Kodak Brownie' is not a camera libgphoto2 knows (see gphoto2 --list-cameras)");
	camera_close(&c);
	/* a PTP/IP port and no model: nothing to autodetect there */
	set(cfg, "camera.model", "");
	assert_int_equal(camera_open(&c, cfg, NULL, &err), -1);
	assert_non_null(strstr(err.msg, "no camera detected on ptpip:127.0.0.1:1:1 (set camera.model"));
	camera_close(&c);
	/* neither: autodetection over USB finds nothing on this machine (skip if it does) */
	set(cfg, "camera.port", "");
	if (camera_open(&c, cfg, NULL, &err) == 0) {
		printf("a real camera is attached (%s): not checking the no-camera message\n", c.model);
	} else {
		assert_int_equal(c.state, CAM_ABSENT);
		assert_non_null(strstr(err.msg, "no camera detected: is it switched on"));
	}
	camera_close(&c);
	cfg_free(cfg);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_scan_sequence),
		cmocka_unit_test(test_fd0_kept),
		cmocka_unit_test(test_settings_rejected),
		cmocka_unit_test(test_auto_mode_reported),
		cmocka_unit_test(test_raw_jpeg_pair),
		cmocka_unit_test(test_busy_retried),
		cmocka_unit_test(test_drop_and_reconnect),
		cmocka_unit_test(test_stall_times_out),
		cmocka_unit_test(test_hang_times_out),
		cmocka_unit_test(test_absent_at_open),
		cmocka_unit_test(test_not_found),
		cmocka_unit_test(test_sink_streams_pair),
		cmocka_unit_test(test_sink_small_and_declined),
		cmocka_unit_test(test_sink_drop_mid_download),
		cmocka_unit_test(test_sink_announced_size),
		cmocka_unit_test(test_personalities),
		cmocka_unit_test(test_sony_iso_refused),
		cmocka_unit_test(test_bare_camera),
		cmocka_unit_test(test_odd_settings),
		cmocka_unit_test(test_no_file_and_unknown_format),
		cmocka_unit_test(test_widget_answers),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
