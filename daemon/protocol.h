/* protocol.h: swatchd's request dispatch: one parsed line (protocol/proto.h) becomes one reply
 * to its client, through the command handlers here. */
#ifndef SWD_PROTOCOL_H
#define SWD_PROTOCOL_H

#include <stddef.h>

#include "server.h"

/* server_line_fn for struct swatchd (user). */
void protocol_line(void *user, struct client *c, const char *line, size_t len);

#endif
