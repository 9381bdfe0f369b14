/* zip.h: a small writer of ZIP archives (PKWARE APPNOTE 6.3: local headers, deflate through
 * zlib or stored, a central directory); no ZIP64, so members and the archive stay under
 * 4 GiB and 65535 members (refused, named, beyond). */
#ifndef SW_ZIP_H
#define SW_ZIP_H

#include <stddef.h>

#include "base/err.h"

struct zip;

/* Creates path (truncated). Returns the writer, or NULL with err. */
struct zip *zip_create(const char *path, struct sw_err *err);
/* Adds the file src as member name (relative, '/'-separated), deflated at level (1..9) or
 * stored (0). Returns 0, or -1 with err naming src or the archive. */
int zip_add_file(struct zip *z, const char *name, const char *src, int level, struct sw_err *err);
/* Adds len bytes of data as member name. */
int zip_add_data(struct zip *z, const char *name, const void *data, size_t len, int level, struct sw_err *err);
/* Writes the central directory and closes. Returns 0, or -1 with err; z is freed either way.
 * On failure (here or earlier) the partial archive is removed. */
int zip_finish(struct zip *z, struct sw_err *err);
/* Frees z after a failure, removing the partial archive. */
void zip_abort(struct zip *z);

#endif
