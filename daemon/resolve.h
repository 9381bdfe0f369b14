/* resolve.h: `resolve`: solving a kept scan again on a worker, with the config's solve
 * options and the request's overrides, its material replaced atomically once the new one is
 * whole (pipeline/replace.h). One at a time; the daemon serves every other request meanwhile,
 * and scans may run beside it (not of the scan being re-solved). */
#ifndef SWD_RESOLVE_H
#define SWD_RESOLVE_H

#include <jansson.h>

#include "swatchd.h"
#include "protocol/proto.h"

json_t *resolve_request(struct swatchd *d, struct client *c, const struct proto_req *r);
/* 1 when scan id is being re-solved. */
int resolve_busy(const struct swatchd *d, const char *id);
/* {"scan", "stage", "step", "steps"} of the running re-solve, or NULL. */
json_t *resolve_status(const struct swatchd *d);
/* At shutdown: the re-solve stops at its next stage (its old material stays). */
void resolve_shutdown(struct swatchd *d);

#endif
