/* control.h: what swatchd does with its rig: opening and closing the backends (a missing
 * device is a state, reported and retried, never an exit), starting scan and calibration
 * jobs on a worker, turning their callbacks into protocol events on the loop, the scan
 * button, shutdown and reload. */
#ifndef SWD_CONTROL_H
#define SWD_CONTROL_H

#include <jansson.h>

#include "swatchd.h"
#include "util/proto.h"

/* Opens the button, and lights and camera from d->cfg on a worker (they can block);
 * failures are kept in d->*_st and logged, and retried at the next request that needs them.
 * Switches every light off. */
void control_rig_open(struct swatchd *d);
/* All lights off, then closes every backend. At exit only, once no worker runs. */
void control_rig_close(struct swatchd *d);

/* Starts a scan (kind SEQ_SCAN; label may be NULL; perforated -1 takes scan.perforated) or a
 * calibration. Returns 0 with *scan_json = {"scan": ID, "dir": DIR} (new reference), or -1
 * with *code and err. */
int control_start(struct swatchd *d, enum seq_kind kind, const char *label, int perforated,
		  json_t **scan_json, enum proto_errc *code, struct sw_err *err);
/* scan, calibrate and lights requests: returns the reply, or NULL when the request waits
 * for the rig (a device being opened on a worker, lights being switched) and will be
 * answered to its client when that is done. Never blocks on the rig. */
json_t *control_request(struct swatchd *d, struct client *c, const struct proto_req *r);
/* The rig's health, for status: {"name", "lights": {...}, "camera": {...}, "button": {...}}. */
json_t *control_rig_json(struct swatchd *d);
/* Broadcasts a "state" event with the current state. */
void control_state_event(struct swatchd *d);

/* Signals, from main. */
void control_shutdown(struct swatchd *d);
void control_reload(struct swatchd *d);

#endif
