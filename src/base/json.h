/* json.h: jansson helpers with errors that name the file, line and column. */
#ifndef SW_JSON_H
#define SW_JSON_H

#include <jansson.h>

#include "base/err.h"

/* Loads a JSON file (at most 16 MiB). Returns 0 with *out a new reference, or -1 with err
 * "PATH:LINE:COL: message". */
int sw_json_load(const char *path, json_t **out, struct sw_err *err);
/* Writes JSON (indented, keys in insertion order, trailing newline) atomically. */
int sw_json_write_atomic(const char *path, const json_t *j, struct sw_err *err);
/* Reads an array of n numbers (e.g. a 3-vector). Returns 0, or -1 when j is not such an
 * array. */
int sw_json_numbers(const json_t *j, double *out, size_t n);
json_t *sw_json_vec(const double *v, size_t n);

#endif
