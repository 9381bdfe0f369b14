/* scan.h: the scan folder (`swatch-scan/1`, docs/SCAN-FORMAT.md): scan.json and its frames.
 * Loading validates the manifest (roles, light indices, optional keys) and, on request, that
 * every frame exists, decodes and has the same size. Saving is atomic and keeps every key it
 * does not know. */
#ifndef SW_SCAN_H
#define SW_SCAN_H

#include <jansson.h>
#include <limits.h>

#include "base/err.h"
#include "img/img.h"

#define SCAN_FORMAT "swatch-scan/1"
#define SCAN_MAX_LIGHTS 64
#define SCAN_LABEL_MAX 64

enum frame_role { ROLE_LIGHT, ROLE_DARK, ROLE_BACKDROP, ROLE_CLEAN };
enum backdrop { BACKDROP_NONE, BACKDROP_BLACK, BACKDROP_WHITE };

struct scan_frame {
	enum frame_role role;
	int light;                 /* role light: its index; else -1 */
	enum backdrop backdrop;    /* roles backdrop and clean */
	char file[PATH_MAX];       /* relative to the scan folder, as in scan.json */
	json_t *extra;             /* the frame's other keys ("also", unknown ones), kept on
	                            * save; owned, NULL when none */
};

struct scan {
	char dir[PATH_MAX];        /* the scan folder */
	json_t *root;              /* the manifest as read, unknown keys included; owned */
	char id[128];
	int srgb;                  /* color: 1 "srgb", 0 "linear" */
	struct scan_frame *frames;
	int nframes;
	int nlights;               /* light frames: indices 0..nlights-1 */
	double focal_px;           /* camera.focal_px, 0 unknown */
	double mm_per_px;          /* 0 unknown */
	char mask[PATH_MAX];       /* "" none */
	int has_sphere;
	double sphere_center[2], sphere_radius;
	int has_lights;            /* lights: known unit directions, nlights of them */
	double lights[SCAN_MAX_LIGHTS][3];
	char calibration[PATH_MAX];  /* "" none */
	char flatfield[PATH_MAX];    /* "" none */
	char status[32];           /* "" when absent; capturing, solving, done, failed, ... */
	json_t *warnings;          /* what loading found doubtful (an unknown key that looks like
	                            * a typo of a known one: "scan.json: unknown key 'msk': did
	                            * you mean 'mask'?"): an array of strings; owned, NULL none */
};

/* Flags for scan_load. */
#define SCAN_CHECK_FRAMES 1u   /* every frame exists, decodes and all have one size */
#define SCAN_PARTIAL      2u   /* accept fewer than three lights (a scan still capturing) */

/* Loads DIR/scan.json. Returns 0, or -1 with err naming the file, the frame or the key. */
int scan_load(const char *dir, struct scan *s, unsigned flags, struct sw_err *err);
/* The same from the manifest's text (len bytes), as if read from dir/scan.json. */
int scan_load_text(const char *dir, const char *text, size_t len, struct scan *s, unsigned flags,
		   struct sw_err *err);
void scan_free(struct scan *s);
/* The checks of scan_load on an already-filled struct (after edits). */
int scan_validate(const struct scan *s, unsigned flags, struct sw_err *err);

/* A new empty scan (status "capturing") to be written to dir. */
void scan_init(struct scan *s, const char *dir, const char *id);
/* Appends a frame. Returns 0, or -1 when the frame repeats a light or backdrop. */
int scan_add_frame(struct scan *s, enum frame_role role, int light, enum backdrop bd,
		   const char *file, struct sw_err *err);
/* Sets a key of frame i's object in scan.json (kept on save); steals the reference. */
void scan_frame_set(struct scan *s, int i, const char *key, json_t *value);
/* Sets a top-level key of the manifest (kept on save); steals the reference. */
void scan_set(struct scan *s, const char *key, json_t *value);
/* Writes DIR/scan.json atomically from the struct, keeping unknown keys of root. */
int scan_save(struct scan *s, struct sw_err *err);

/* The absolute (or dir-relative) path of a file named in the manifest. */
int scan_path(const struct scan *s, const char *file, char *out, size_t size);
/* The frame for light k, or for a role/backdrop; NULL when absent. */
const struct scan_frame *scan_light_frame(const struct scan *s, int k);
const struct scan_frame *scan_role_frame(const struct scan *s, enum frame_role role, enum backdrop bd);

const char *scan_role_name(enum frame_role r);
const char *scan_backdrop_name(enum backdrop b);

/* 1 when label is acceptable in a scan id: 1..SCAN_LABEL_MAX letters, digits, '-', '_' and
 * '.', the first not a '.'. Such a label can never name a path outside the scan folder. */
int scan_label_ok(const char *label);

#endif
