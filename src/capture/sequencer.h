/* sequencer.h: the scan sequencer: shoots one scan (or a calibration) on a rig and solves it.
 * seq_begin creates the scan folder and its first scan.json (written with fsync, so swatchd
 * calls it on a worker too); seq_run is the blocking part (lights, settle, capture, download,
 * checks: each frame's on a thread of its own while the next is shot, solver) and runs on a
 * worker thread; seq_cancel and seq_continue may be called from any thread while it runs.
 * Events (state changes, progress) are reported through callbacks on the worker's thread. On
 * every end all lights are off, the frames taken so far are kept and scan.json records the
 * status and, on failure, the error. The canonical shooting order: dark (scan.dark_frame),
 * light 0..n-1, then for perforated scans backdrop black, backdrop white, then clean black,
 * clean white (scan.clean_frames). */
#ifndef SW_SEQUENCER_H
#define SW_SEQUENCER_H

#include <limits.h>
#include <pthread.h>
#include <sys/types.h>
#include <stdint.h>

#include "base/config.h"
#include "base/err.h"
#include "capture/framecheck.h"
#include "pipeline/pipeline.h"
#include "pipeline/stream.h"
#include "rig/rig.h"
#include "scan/scan.h"

enum seq_kind { SEQ_SCAN, SEQ_CALIBRATE };
enum seq_state { SEQ_IDLE, SEQ_CAPTURING, SEQ_WAITING, SEQ_SOLVING };
enum seq_stop { SEQ_RUN, SEQ_STOP_CANCEL, SEQ_STOP_SHUTDOWN };

const char *seq_state_name(enum seq_state s);

struct seq_opts {
	enum seq_kind kind;
	char scan_root[PATH_MAX];     /* scan.dir */
	char label[SCAN_LABEL_MAX + 1]; /* "" none */
	int perforated;
	int dark_frame;               /* scan.dark_frame */
	int clean_frames;             /* scan.clean_frames */
	int backlight;                /* scan.backdrop=backlight: the relay swaps backdrops */
	int settle_ms;
	int heartbeat_ms;             /* lights heartbeat while capturing (backends that have one) */
	int check;                    /* scan.check_frames */
	int preflight_shot;           /* scan.preflight: a test shot before the scan (testshot.h) */
	double preflight_max_clipped; /* scan.preflight_max_clipped */
	int check_space;              /* scan.check_space */
	struct fc_opts fc;
	int solve;                    /* scan.solve */
	struct solve_opts solve_opts; /* progress, user and cancel are set by the sequencer */
	char calibration[PATH_MAX];   /* the rig's current calibration file */
	int use_sphere;               /* scan.sphere: do not record the stored calibration */
	int white_card;               /* calibration.white_card */
	char rig_name[64];
	double focal_px;              /* camera.focal_px, 0 unknown */
};

/* Fills opts from a config (scan.*, calibration.*, solve.*, rig.name, lights.heartbeat_ms,
 * camera.focal_px); kind, label and perforated keep their defaults (scan, "", scan.perforated). */
void seq_opts_from_config(struct seq_opts *o, const struct sw_config *cfg);

/* One planned capture. */
struct seq_shot {
	enum frame_role role;
	int light;                    /* ROLE_LIGHT: index; else -1 */
	enum backdrop bd;
	uint32_t mask;                /* lights on for this shot */
	const char *prompt;           /* non-NULL: wait for the operator first (state waiting) */
	int white_card;               /* 1: a shot of the white card (calibration) */
	char name[32];                /* file stem: light-0, dark, backdrop-black, ... */
};

#define SEQ_SHOTS_MAX (2 * LIGHTS_MAX + 8)

/* The shots of a scan on lights l, in the canonical order. Returns the count, or -1 with err
 * (a backlight scan on a rig without a backlight channel). */
int seq_plan(const struct seq_opts *o, const struct lights *l, struct seq_shot *out, int max,
	     struct sw_err *err);

struct seq_events {
	/* prompt: what the operator must do (state waiting), else NULL. */
	void (*state)(void *user, enum seq_state st, const char *scan, const char *prompt);
	void (*progress)(void *user, const char *scan, const char *stage, int step, int steps);
	void *user;
};

struct seq_result {
	char id[128];
	char dir[PATH_MAX];           /* absolute scan folder */
	char material[PATH_MAX];      /* done: the material folder (calibration: calib file) */
	char status[16];              /* done, failed, cancelled, interrupted */
	char code[24];                /* "" on success; else camera, lights, frame, check, io,
	                               * solve, cancelled, interrupted */
	struct sw_err err;
	int frames;                   /* frames recorded in scan.json */
	int steps;                    /* captures planned */
	int streamed;                 /* the solve began from the frames decoded during the capture */
	int arriving;                 /* frames written (PNGs and JPEGs also decoded) while they downloaded */
};

struct seq {
	struct seq_opts o;
	struct lights *lights;
	struct camera *camera;
	struct seq_events ev;
	struct scan scan;
	struct scan white;            /* calibration with a white card: its sub-scan */
	struct fc_state fc;
	struct seq_result res;
	pthread_mutex_t lock;
	pthread_cond_t cond;
	volatile int stop;            /* enum seq_stop; also the solver's cancel flag */
	char stop_by[160];            /* who asked for the cancel ("" unknown), under lock */
	int waiting, resume;
	pthread_t hb;                 /* the lights heartbeat while capturing */
	pthread_cond_t hb_cond;
	int hb_running, hb_stop;
	int hb_failed;                /* a heartbeat failed: the lights may be off */
	struct sw_err hb_err;
	int begun;
	dev_t dir_dev;                /* the scan folder seq_begin made: a folder removed or */
	ino_t dir_ino;                /* replaced mid-scan is an error, never re-created */
	int nlights;                  /* light frames planned */
	struct ps_stream *stream;     /* the solve fed frame by frame (NULL until the first) */
	int stream_off, stream_srgb;
	json_t *warnings;             /* done: the solve's warnings (material.json's, or the
	                               * calibration's), strings; owned, NULL when none */
};

/* Checks first what can be checked before the first shutter: the label (scan_label_ok),
 * scan.dir (seq_check_scan_dir), the plan, that the rig's calibration the scan would use has
 * lights.count lights, the camera (camera_prepare: there and usable) and that it can take
 * every planned shot (camera_can_shoot: the mock's replay has the frames); then creates the
 * scan folder SCAN_ROOT/ID (ID = UTC time "YYYY-MM-DDTHH-MM-SS" plus "-LABEL", and "-2",
 * "-3"... when taken) and its scan.json (status capturing). q->res.id and .dir are set.
 * Returns 0, or -1 with err and q->res.code: "label", "rig" (a pre-flight check: nothing was
 * created, no light switched) or "io" (scan.dir, the folder); seq_end is still to be called. */
int seq_begin(struct seq *q, const struct seq_opts *o, struct lights *l, struct camera *c,
	      const struct seq_events *ev, struct sw_err *err);
/* Shoots and solves; blocking. Returns 0 when the scan is done, -1 otherwise with q->res
 * telling status, code and error. */
int seq_run(struct seq *q);
/* Asks the running scan to stop (cancelled, or interrupted for a shutdown). Any thread. */
void seq_cancel(struct seq *q, enum seq_stop why);
/* seq_cancel(q, SEQ_STOP_CANCEL), saying who asked: the scan's error message is then
 * "cancel requested by WHO" rather than "cancelled". Any thread. */
void seq_cancel_by(struct seq *q, const char *who);
/* Resumes a scan waiting for the operator. Returns 0, or -1 when it is not waiting. */
int seq_continue(struct seq *q);
/* 1 while the scan waits for the operator. */
int seq_is_waiting(struct seq *q);
void seq_end(struct seq *q);

/* 0 when dir (scan.dir) is a directory, made when missing, in which a file can be created;
 * else -1 with err naming scan.dir, the folder and why. */
int seq_check_scan_dir(const char *dir, struct sw_err *err);

/* Marks every scan under root left capturing, waiting or solving (a crash, a SIGKILL) as
 * interrupted. Returns the number marked, or -1 with err. */
int seq_mark_interrupted(const char *root, struct sw_err *err);

/* The UTC time as "YYYY-MM-DDTHH:MM:SSZ" (for scan.json). */
void seq_iso_time(char *out, size_t size);

#endif
