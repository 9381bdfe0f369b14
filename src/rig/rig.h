/* rig.h: the rig's hardware behind small ops structs: lights, camera and scan button. One
 * file per backend (lights_mock.c, camera_gphoto2.c, ...), chosen by name from the config.
 * A backend that is not built in still exists and says so. Each instance is a context struct:
 * two rigs can live in one process (tests do). */
#ifndef SW_RIG_H
#define SW_RIG_H

#include <stddef.h>
#include <stdint.h>

#include "base/config.h"
#include "base/err.h"

/* ---- trace: one line per event, for tests (rig.trace=PATH) ---------------------------- */

struct rig_trace;
/* Opens PATH for appending; NULL path or "" gives NULL (no trace). */
struct rig_trace *rig_trace_open(const char *path, struct sw_err *err);
void rig_trace_close(struct rig_trace *t);
/* rig.trace_times: each line ends in " t=SECONDS" (CLOCK_MONOTONIC), and each capture that
 * returned adds a line "downloaded ROLE ..." (for the daemon's overhead per shot). Off by
 * default: the plain lines are what tests compare. */
void rig_trace_times(struct rig_trace *t, int on);
/* Appends one line (a newline is added) and flushes. t may be NULL. */
void rig_trace(struct rig_trace *t, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* ---- lights --------------------------------------------------------------------------- */

#define LIGHTS_MAX 32

struct lights;

struct lights_ops {
	const char *name;
	/* Opens the controller described by cfg (lights.*). Sets l->priv. */
	int (*open)(struct lights *l, const struct sw_config *cfg, struct sw_err *err);
	/* Switches exactly the channels in mask on and every other off, in one step: two lights
	 * are never on together, not even for a moment. */
	int (*set)(struct lights *l, uint32_t mask, struct sw_err *err);
	/* Optional (NULL): tells the controller the host is alive; called while a scan runs. */
	int (*heartbeat)(struct lights *l, struct sw_err *err);
	/* Switches everything off (best effort) and releases the device. */
	void (*close)(struct lights *l);
};

struct lights {
	const struct lights_ops *ops;
	void *priv;
	int count;             /* lights, channels 0..count-1 */
	int backlight;         /* channel of the backdrop backlight, or -1 */
	uint32_t state;        /* mask last set successfully */
	struct rig_trace *trace;
};

/* Chooses the backend named by lights.backend and opens it. Returns 0, or -1 with err
 * ("lights backend 'x' is not compiled in", or the backend's own message). */
int lights_open(struct lights *l, const struct sw_config *cfg, struct rig_trace *trace,
		struct sw_err *err);
/* Sets the mask through the backend and traces "lights MASK". */
int lights_set(struct lights *l, uint32_t mask, struct sw_err *err);
/* Exactly light k on (the mask 1<<k). */
int lights_only(struct lights *l, int k, struct sw_err *err);
int lights_all_off(struct lights *l, struct sw_err *err);
int lights_heartbeat(struct lights *l, struct sw_err *err);
/* All off, then the backend's close. Safe on a lights that failed to open. */
void lights_close(struct lights *l);

/* ---- camera --------------------------------------------------------------------------- */

struct cam_sink;
struct sw_flow;

/* What the sequencer is shooting: the mock camera replays the matching frame, and traces
 * name it ("capture light 3", "capture backdrop white", "capture dark"). */
struct cam_shot {
	const char *role;      /* "light", "dark", "backdrop", "clean" */
	int light;             /* for role "light"; -1 otherwise */
	const char *backdrop;  /* "black" or "white" for backdrop/clean; NULL otherwise */
	int index;             /* position of this capture in the scan, from 0 */
	struct cam_sink *sink; /* optional: reads the files as they download (below) */
};

/* A reader of a capture's files while they download, so that decoding and writing a frame
 * overlap its transfer. A backend that knows a file's size before its bytes come asks
 * begin() (on the capturing thread) for a flow of that size, `file` being the file's index in
 * the capture; NULL means download as usual. Otherwise it fills the flow's buffer in order,
 * telling each step (sw_flow_arrived), and ends it (sw_flow_end) before capture returns, also
 * on failure. On success the cam_file's data is the flow's buffer, lent (cam_file.flow names
 * the flow), and its size what arrived. Flow and buffer stay the sink's: cam_capture_free
 * leaves them, also when the capture fails after the file came, so that the sink's readers
 * can finish before the sink frees them (sw_flow_destroy, or sw_flow_take to keep the bytes). */
struct cam_sink {
	struct sw_flow *(*begin)(struct cam_sink *s, int file, const char *name, const char *mime, size_t size);
};

struct cam_file {
	char name[128];        /* the camera's file name, e.g. IMG_0001.CR2 */
	char mime[64];         /* e.g. image/x-canon-cr2, image/jpeg, image/png */
	unsigned char *data;   /* malloc'd; owned by the cam_capture, unless lent by flow */
	size_t size;
	struct sw_flow *flow;  /* NULL, or the sink's flow whose buffer data is (see cam_sink) */
};

#define CAM_FILES_MAX 4

struct cam_capture {
	struct cam_file files[CAM_FILES_MAX];
	int nfiles;
	double focal_mm;       /* from EXIF, 0 when unknown */
	double exposure_s;     /* 0 when unknown */
	double focal_px;       /* focal length in pixels (EXIF mm / camera.sensor_width_mm *
	                        * width), 0 when unknown */
	char color[8];         /* the scan's color as the files tell: "linear" (RAW, 16-bit) or
	                        * "srgb" (JPEG, 8-bit); "" when the backend cannot tell */
};

void cam_capture_free(struct cam_capture *c);

enum cam_state { CAM_ABSENT, CAM_READY, CAM_BUSY };

struct camera;

struct cam_frame_info {
	int w, h;              /* pixels */
	double file_bytes;     /* one shot's files; 0 unknown */
};

struct camera_ops {
	const char *name;
	int (*open)(struct camera *c, const struct sw_config *cfg, struct sw_err *err);
	/* Before a scan's first light: checks the camera is usable for a scan (manual exposure,
	 * settings applied and read back). Optional (NULL). */
	int (*prepare)(struct camera *c, struct sw_err *err);
	/* Fires the shutter and downloads every file of the shot into out (filled on success;
	 * empty on failure). Blocking: the daemon calls it from a worker thread. */
	int (*capture)(struct camera *c, const struct cam_shot *shot, struct cam_capture *out,
		       struct sw_err *err);
	/* Optional: tries to reconnect an absent camera. Returns 0 when it is back. */
	int (*reconnect)(struct camera *c, struct sw_err *err);
	/* Optional (NULL: any): before a scan, whether the backend can take this shot (shot->sink
	 * NULL; nothing is fired). The mock camera: its replay has the shot's frame. Returns 0,
	 * or -1 with err naming the shot. */
	int (*can_shoot)(struct camera *c, const struct cam_shot *shot, struct sw_err *err);
	void (*close)(struct camera *c);
	/* Optional (NULL: no live view): one viewfinder frame into out (data malloc'd), nothing
	 * stored on the camera and no shutter fired: libgphoto2's capture preview (usually a small
	 * JPEG); the mock camera gives its replay's light frames in turn. */
	int (*preview)(struct camera *c, struct cam_file *out, struct sw_err *err);
	/* Optional (NULL: unknown): the frames a shot brings, for the free-space pre-flight:
	 * their size in pixels and the bytes of one shot's files (0 when only the size is
	 * known). Returns 0, or -1 with err when the camera cannot tell. */
	int (*frame_info)(struct camera *c, struct cam_frame_info *fi, struct sw_err *err);
};

struct camera {
	const struct camera_ops *ops;
	void *priv;
	enum cam_state state;
	char model[128];        /* what the backend found, for status */
	struct rig_trace *trace;
	/* Optional (NULL): scan.json keys the backend knows about the scene, copied into each
	 * new scan (the mock camera gives the replayed scan's color, mm_per_px, camera, sphere
	 * and lights). Owned by the backend; read only while no capture runs. */
	json_t *scene;
};

int camera_open(struct camera *c, const struct sw_config *cfg, struct rig_trace *trace,
		struct sw_err *err);
int camera_prepare(struct camera *c, struct sw_err *err);
/* Traces "capture ROLE [INDEX|BACKDROP]" then calls the backend. On failure the camera's
 * state tells whether it is still there (CAM_READY) or gone (CAM_ABSENT). */
int camera_capture(struct camera *c, const struct cam_shot *shot, struct cam_capture *out,
		   struct sw_err *err);
int camera_reconnect(struct camera *c, struct sw_err *err);
/* The backend's preview (an error naming the backend when it has none); out's data is the
 * caller's to free. */
int camera_preview(struct camera *c, struct cam_file *out, struct sw_err *err);
/* The backend's frame_info: 0 with fi, or -1 with err (also when the backend has none). */
int camera_frame_info(struct camera *c, struct cam_frame_info *fi, struct sw_err *err);
/* The backend's can_shoot (0 when it has none). */
int camera_can_shoot(struct camera *c, const struct cam_shot *shot, struct sw_err *err);
void camera_close(struct camera *c);

/* ---- scan button ---------------------------------------------------------------------- */

struct button;

struct button_ops {
	const char *name;
	int (*open)(struct button *b, const struct sw_config *cfg, struct sw_err *err);
	/* A file descriptor the event loop polls for input, or -1. */
	int (*fd)(struct button *b);
	/* Called when fd is readable: consumes the input and returns 1 for a (debounced)
	 * press, 0 for none, -1 with err on failure. */
	int (*read)(struct button *b, struct sw_err *err);
	void (*close)(struct button *b);
};

struct button {
	const struct button_ops *ops;
	void *priv;
};

/* button.backend=none gives a button whose fd is -1. */
int button_open(struct button *b, const struct sw_config *cfg, struct sw_err *err);
int button_fd(struct button *b);
int button_read(struct button *b, struct sw_err *err);
void button_close(struct button *b);

/* ---- backends (one file each) --------------------------------------------------------- */

extern const struct lights_ops lights_mock_ops, lights_gpiod_ops, lights_hidrelay_ops,
	lights_rigfw_ops;
extern const struct camera_ops camera_mock_ops, camera_gphoto2_ops;
extern const struct button_ops button_mock_ops, button_gpiod_ops;

#endif
