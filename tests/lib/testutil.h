/* testutil.h: helpers shared by the unit tests: scratch folders, writing small files, the
 * environment the runner gives (SWATCH_BUILD, SWATCH_SRC, SWATCH_SHARED, SWATCH_TMP). */
#ifndef SW_TESTUTIL_H
#define SW_TESTUTIL_H

#include <stddef.h>

/* A fresh directory under $SWATCH_TMP (or /tmp) named after tag; the path is static
 * storage, valid until the next call. */
const char *tu_tmpdir(const char *tag);
/* Writes text to dir/name (creating sub-folders). Aborts the test on failure. */
void tu_write(const char *dir, const char *name, const void *data, size_t len);
void tu_write_str(const char *dir, const char *name, const char *text);
/* $SWATCH_SHARED/data/uw-psm/<sub>, or NULL (and prints why) when absent. */
const char *tu_uwpsm(const char *sub);
/* Angle in degrees between two 3-vectors. */
double tu_angle_deg(const double a[3], const double b[3]);

#endif
