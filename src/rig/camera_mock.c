/* camera_mock.c: the mock camera: replays a scan folder (camera.replay). Each capture returns
 * the replayed frame of the role, light and backdrop being shot, as the file bytes a real
 * camera would download. Faults for tests: camera.fail_at (that capture fails, the camera
 * stays), camera.disconnect_at (the camera goes absent; reconnect brings it back),
 * camera.corrupt_at (a file that does not decode). camera.latency_ms delays each capture and
 * camera.transfer_mb_s paces its download, as a camera's link would; a replayed file is
 * handed to the shot's sink as it is read, a step at a time. Before a scan, can_shoot tells
 * whether the replay has the frames of the whole plan. */
#include "rig/rig.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/flow.h"
#include "base/fs.h"
#include "img/cv.h"
#include "scan/scan.h"

struct camera_mock {
	struct scan replay;
	struct cam_frame_info info; /* the replay's first frame, once read (w 0: not yet) */
	long fail_at, disconnect_at, corrupt_at, latency_ms;
	double transfer_mb_s; /* 0: as fast as the file reads */
	int previews;         /* preview frames given: the next is light (previews mod n) */
};

static const char *mime_of(const char *name)
{
	const char *dot = strrchr(name, '.');
	if (!dot)
		return "application/octet-stream";
	if (!strcasecmp(dot, ".png"))
		return "image/png";
	if (!strcasecmp(dot, ".jpg") || !strcasecmp(dot, ".jpeg"))
		return "image/jpeg";
	if (!strcasecmp(dot, ".tif") || !strcasecmp(dot, ".tiff"))
		return "image/tiff";
	if (!strcasecmp(dot, ".exr"))
		return "image/x-exr";
	if (!strcasecmp(dot, ".cr2"))
		return "image/x-canon-cr2";
	if (!strcasecmp(dot, ".nef"))
		return "image/x-nikon-nef";
	if (!strcasecmp(dot, ".dng"))
		return "image/x-adobe-dng";
	return "application/octet-stream";
}

/* The replayed scan's scene keys, for the new scan's manifest. */
static json_t *scene_of(const struct scan *s)
{
	static const char *const keys[] = { "color", "mm_per_px", "camera", "sphere", "lights" };
	json_t *o = json_object();
	for (size_t i = 0; i < sizeof keys / sizeof *keys; i++) {
		json_t *v = json_object_get(s->root, keys[i]);
		if (v)
			json_object_set_new(o, keys[i], json_deep_copy(v));
	}
	return o;
}

static int camera_mock_open(struct camera *c, const struct sw_config *cfg, struct sw_err *err)
{
	const char *dir = cfg_str(cfg, "camera.replay");
	if (!*dir)
		return sw_err_set(err, "camera.replay is not set: the mock camera needs a scan folder to replay");
	struct camera_mock *m = calloc(1, sizeof *m);
	if (!m)
		return sw_err_set(err, "out of memory");
	if (scan_load(dir, &m->replay, SCAN_PARTIAL, err)) {
		free(m);
		return sw_err_prefix(err, "camera.replay");
	}
	m->fail_at = cfg_int(cfg, "camera.fail_at");
	m->disconnect_at = cfg_int(cfg, "camera.disconnect_at");
	m->corrupt_at = cfg_int(cfg, "camera.corrupt_at");
	m->latency_ms = cfg_int(cfg, "camera.latency_ms");
	m->transfer_mb_s = cfg_dbl(cfg, "camera.transfer_mb_s");
	snprintf(c->model, sizeof c->model, "mock camera replaying %s", dir);
	c->scene = scene_of(&m->replay);
	c->priv = m;
	return 0;
}

static void sleep_ms(long ms)
{
	struct timespec ts = { ms / 1000, (ms % 1000) * 1000000L };
	while (nanosleep(&ts, &ts) < 0 && errno == EINTR)
		;
}

/* A black frame the size of the replay's first frame, for a dark shot the replay lacks. */
static int black_frame(const struct camera_mock *m, struct cam_file *f, struct sw_err *err)
{
	if (m->replay.nframes == 0)
		return sw_err_set(err, "the replayed scan has no frames");
	char path[PATH_MAX];
	if (scan_path(&m->replay, m->replay.frames[0].file, path, sizeof path))
		return sw_err_set(err, "path too long");
	struct img first, black;
	if (img_load(path, &first, NULL, err))
		return -1;
	int rc = img_alloc(&black, first.w, first.h, first.c, first.type, err);
	img_free(&first);
	if (rc)
		return -1;
	rc = cvw_encode(&black, ".png", 1, &f->data, &f->size, err);
	img_free(&black);
	if (rc)
		return -1;
	snprintf(f->name, sizeof f->name, "MOCK_DARK.png");
	snprintf(f->mime, sizeof f->mime, "image/png");
	return 0;
}

/* camera.corrupt_at's download gone wrong: a third of the file arrives (a small one whole),
 * scrambled past its first 16 bytes (the PNG signature and the IHDR's header). */
static size_t corrupt_keep(size_t size)
{
	return size > 64 ? size / 3 : size;
}

static void scramble(unsigned char *buf, size_t from, size_t to)
{
	for (size_t i = from < 16 ? 16 : from; i < to; i++)
		buf[i] ^= 0x5a;
}

/* The download step: what a camera's link hands over at a time. */
#define STEP ((size_t)256 << 10)

/* Sleeps until t0 + bytes at the transfer rate. */
static void pace(const struct camera_mock *m, struct timespec t0, size_t bytes)
{
	if (!(m->transfer_mb_s > 0))
		return;
	double due = (double)bytes / (m->transfer_mb_s * 1e6);
	struct timespec ts = { t0.tv_sec + (time_t)due, t0.tv_nsec + (long)((due - (double)(time_t)due) * 1e9) };
	if (ts.tv_nsec >= 1000000000L) {
		ts.tv_sec++;
		ts.tv_nsec -= 1000000000L;
	}
	while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
		;
}

/* Downloads the replayed file at path into file (name and mime set): into the sink's flow
 * when it takes one, else into a buffer of its own; corrupt: as camera.corrupt_at has it. */
static int download(const struct camera_mock *m, const char *path, struct cam_sink *sink, int corrupt,
		    struct cam_file *file, struct sw_err *err)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	struct stat st;
	if (fd < 0 || fstat(fd, &st) < 0 || !S_ISREG(st.st_mode) || st.st_size > ((off_t)1 << 31)) {
		int e = fd < 0 ? errno : EINVAL;
		if (fd >= 0)
			close(fd);
		errno = e;
		return sw_err_errno(err, "mock camera: %s", path);
	}
	size_t size = (size_t)st.st_size, keep = corrupt ? corrupt_keep(size) : size;
	struct sw_flow *fl = sink ? sink->begin(sink, 0, file->name, file->mime, keep) : NULL;
	unsigned char *buf = fl ? fl->data : sw_try_malloc_array(keep ? keep : 1, 1);
	if (!buf) {
		close(fd);
		return sw_err_set(err, "mock camera: out of memory for %zu bytes", keep);
	}
	struct timespec t0;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	size_t got = 0;
	while (got < keep) {
		size_t want = keep - got < STEP ? keep - got : STEP;
		ssize_t n = read(fd, buf + got, want);
		if (n < 0 && errno == EINTR)
			continue;
		if (n <= 0) {
			if (n == 0)
				sw_err_set(err, "mock camera: %s: shrank while being read", path);
			else
				sw_err_errno(err, "mock camera: reading %s", path);
			close(fd);
			if (fl)
				sw_flow_end(fl, 0);
			else
				free(buf);
			return -1;
		}
		if (corrupt)
			scramble(buf, got, got + (size_t)n);
		got += (size_t)n;
		pace(m, t0, got);
		if (fl)
			sw_flow_arrived(fl, got);
	}
	close(fd);
	if (fl)
		sw_flow_end(fl, 1);
	file->data = buf; /* (the flow's, lent, when there is one) */
	file->size = got;
	file->flow = fl;
	return 0;
}

/* The replayed frame for shot into *f (NULL: a dark shot the replay lacks, answered with a
 * black frame). Returns 0, or -1 with err naming the frame the replay lacks. */
static int replay_frame(const struct camera_mock *m, const struct cam_shot *shot, enum frame_role *role,
			const struct scan_frame **f, struct sw_err *err)
{
	*f = NULL;
	if (!strcmp(shot->role, "light"))
		*role = ROLE_LIGHT;
	else if (!strcmp(shot->role, "dark"))
		*role = ROLE_DARK;
	else if (!strcmp(shot->role, "backdrop"))
		*role = ROLE_BACKDROP;
	else if (!strcmp(shot->role, "clean"))
		*role = ROLE_CLEAN;
	else
		return sw_err_set(err, "mock camera: unknown role '%s'", shot->role);
	enum backdrop bd = BACKDROP_NONE;
	if (shot->backdrop)
		bd = !strcmp(shot->backdrop, "white") ? BACKDROP_WHITE : BACKDROP_BLACK;
	*f = *role == ROLE_LIGHT ? scan_light_frame(&m->replay, shot->light) : scan_role_frame(&m->replay, *role, bd);
	if (*f || *role == ROLE_DARK)
		return 0;
	if (*role == ROLE_LIGHT)
		return sw_err_set(err, "mock camera: the replayed scan %s has no frame for light %d",
				  m->replay.dir, shot->light);
	return sw_err_set(err, "mock camera: the replayed scan %s has no %s %s frame", m->replay.dir,
			  shot->role, shot->backdrop ? shot->backdrop : "");
}

static int camera_mock_can_shoot(struct camera *c, const struct cam_shot *shot, struct sw_err *err)
{
	enum frame_role role;
	const struct scan_frame *f;
	return replay_frame(c->priv, shot, &role, &f, err);
}

static int camera_mock_capture(struct camera *c, const struct cam_shot *shot,
			       struct cam_capture *out, struct sw_err *err)
{
	struct camera_mock *m = c->priv;
	if (m->latency_ms > 0)
		sleep_ms(m->latency_ms);
	if (shot->index == m->fail_at)
		return sw_err_set(err, "mock camera: capture %d fails (camera.fail_at)", shot->index);
	if (shot->index == m->disconnect_at) {
		c->state = CAM_ABSENT;
		return sw_err_set(err, "mock camera: unplugged at capture %d (camera.disconnect_at)",
				  shot->index);
	}
	enum frame_role role;
	const struct scan_frame *f;
	if (replay_frame(m, shot, &role, &f, err))
		return -1;
	struct cam_file *file = &out->files[0];
	int corrupt = shot->index == m->corrupt_at;
	if (!f) {
		if (black_frame(m, file, err))
			return sw_err_prefix(err, "mock camera");
		if (corrupt) {
			file->size = corrupt_keep(file->size);
			scramble(file->data, 0, file->size);
		}
	} else {
		char path[PATH_MAX];
		if (scan_path(&m->replay, f->file, path, sizeof path))
			return sw_err_set(err, "mock camera: path too long");
		const char *base = strrchr(f->file, '/');
		snprintf(file->name, sizeof file->name, "%s", base ? base + 1 : f->file);
		snprintf(file->mime, sizeof file->mime, "%s", mime_of(file->name));
		if (download(m, path, shot->sink, corrupt, file, err))
			return -1;
	}
	out->nfiles = 1;
	return 0;
}

static int camera_mock_reconnect(struct camera *c, struct sw_err *err)
{
	(void)c;
	(void)err;
	return 0;
}

static void camera_mock_close(struct camera *c)
{
	struct camera_mock *m = c->priv;
	if (!m)
		return;
	scan_free(&m->replay);
	free(m);
	json_decref(c->scene);
	c->scene = NULL;
	c->priv = NULL;
}

/* Live view: the replay's light frames in turn, as they are on disk. */
static int camera_mock_preview(struct camera *c, struct cam_file *out, struct sw_err *err)
{
	struct camera_mock *m = c->priv;
	int n = m->replay.nlights;
	if (n < 1)
		return sw_err_set(err, "mock camera: the replayed scan %s has no light frame to preview", m->replay.dir);
	const struct scan_frame *f = scan_light_frame(&m->replay, m->previews++ % n);
	char path[PATH_MAX];
	if (!f || scan_path(&m->replay, f->file, path, sizeof path))
		return sw_err_set(err, "mock camera: no frame to preview");
	char *data;
	size_t len;
	if (sw_read_file(path, (size_t)1 << 30, &data, &len, err))
		return sw_err_prefix(err, "mock camera");
	const char *base = strrchr(f->file, '/');
	snprintf(out->name, sizeof out->name, "%s", base ? base + 1 : f->file);
	snprintf(out->mime, sizeof out->mime, "%s", mime_of(out->name));
	out->data = (unsigned char *)data;
	out->size = len;
	return 0;
}

/* The replay's first frame: its size, and its file's bytes for each shot. */
static int camera_mock_frame_info(struct camera *c, struct cam_frame_info *fi, struct sw_err *err)
{
	struct camera_mock *m = c->priv;
	if (m->info.w == 0) {
		if (m->replay.nframes == 0)
			return sw_err_set(err, "the replayed scan has no frames");
		char path[PATH_MAX];
		if (scan_path(&m->replay, m->replay.frames[0].file, path, sizeof path))
			return sw_err_set(err, "path too long");
		struct stat st;
		if (stat(path, &st) < 0)
			return sw_err_errno(err, "%s", path);
		struct img first;
		if (img_load(path, &first, NULL, err))
			return -1;
		m->info.w = first.w;
		m->info.h = first.h;
		m->info.file_bytes = (double)st.st_size;
		img_free(&first);
	}
	*fi = m->info;
	return 0;
}

const struct camera_ops camera_mock_ops = {
	.preview = camera_mock_preview,
	.frame_info = camera_mock_frame_info,
	.name = "mock",
	.open = camera_mock_open,
	.capture = camera_mock_capture,
	.reconnect = camera_mock_reconnect,
	.can_shoot = camera_mock_can_shoot,
	.close = camera_mock_close,
};
