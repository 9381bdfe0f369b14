/* control.h: what swatchd does with its rig: opening and closing the backends (a missing
 * device is a state, reported and retried, never an exit), starting scan and calibration
 * jobs on a worker, turning their callbacks into protocol events on the loop, the scan
 * button, shutdown and reload. */
#ifndef SWD_CONTROL_H
#define SWD_CONTROL_H

#include <jansson.h>

#include "swatchd.h"
#include "protocol/proto.h"

/* Opens the button, and lights and camera from d->cfg on a worker (they can block);
 * failures are kept in d->*_st and logged, and retried at the next request that needs them.
 * Switches every light off. */
void control_rig_open(struct swatchd *d);
/* All lights off, then closes every backend. At exit only, once no worker runs. */
void control_rig_close(struct swatchd *d);

/* scan, calibrate and lights requests: returns the reply, or NULL when the request waits
 * for the rig (a device being opened on a worker, lights being switched, a scan's folder
 * and first scan.json being written) and will be answered to its client when that is done.
 * Never blocks on the rig or the disk. */
json_t *control_request(struct swatchd *d, struct client *c, const struct proto_req *r);
/* The rig's health, for status: {"name", "lights": {...}, "camera": {...}, "button": {...}}. */
json_t *control_rig_json(struct swatchd *d);
/* Broadcasts a "state" event with the current state. */
void control_state_event(struct swatchd *d);

/* Signals, from main. */
void control_shutdown(struct swatchd *d);
void control_reload(struct swatchd *d);

#endif
