/* library.h: the protocol's commands on the scans kept under scan.dir: scans, note, tag, rm
 * (docs/PROTOCOL.md). They read and write small files on the loop, as show does. */
#ifndef SWD_LIBRARY_H
#define SWD_LIBRARY_H

#include <jansson.h>

#include "swatchd.h"
#include "protocol/proto.h"

/* The trash folder under scan.dir: `rm` moves scans there (hidden from `scans`, never deleted). */
#define LIBRARY_TRASH ".trash"

/* 1 when scan id is being captured or re-solved (note, tag, rm and resolve are refused). */
int library_busy(const struct swatchd *d, const char *id);

json_t *library_scans(struct swatchd *d, struct client *c, const struct proto_req *r);
json_t *library_note(struct swatchd *d, struct client *c, const struct proto_req *r);
json_t *library_tag(struct swatchd *d, struct client *c, const struct proto_req *r);
json_t *library_rm(struct swatchd *d, struct client *c, const struct proto_req *r);

#endif
