/* config.h: swatchd's configuration: INI sections loaded with inih, checked against one schema
 * of known keys (config_keys.c). Unknown sections or keys and bad values are errors naming
 * the file, line and key; `-o section.key=value` overrides any key after loading. Keys naming
 * files or folders hold absolute paths: a relative one is resolved against the working
 * directory when it is read, so that what reaches scans, events and replies is absolute. */
#ifndef SW_CONFIG_H
#define SW_CONFIG_H

#include <jansson.h>

#include "base/err.h"

enum cfg_type { CFG_STR, CFG_INT, CFG_DBL, CFG_BOOL, CFG_MODE };

struct cfg_key {
	const char *name;  /* "section.key" */
	enum cfg_type type;
	const char *def;   /* default, as it would be written in the file */
	double min, max;   /* for CFG_INT and CFG_DBL, when min < max */
	const char *choices; /* for CFG_STR: "a|b|c", or NULL for any string */
	const char *help;  /* one line, as in config/swatchd.conf */
	int path;          /* CFG_STR naming a file or folder: a relative value is made absolute
	                    * (against the working directory) when set */
};

/* The schema: every key any module reads. Terminated by a NULL name. */
extern const struct cfg_key cfg_keys[];

struct sw_config;

/* A config holding every key at its default. Never NULL. */
struct sw_config *cfg_new(void);
void cfg_free(struct sw_config *cfg);
/* Loads an INI file over the current values. Returns 0, or -1 with err naming file:line and
 * key. */
int cfg_load_file(struct sw_config *cfg, const char *path, struct sw_err *err);
/* Same for a string (tests, embedded defaults); `origin` names it in errors. */
int cfg_load_string(struct sw_config *cfg, const char *text, const char *origin, struct sw_err *err);
/* Sets "section.key" to value (a `-o` override). Returns 0, or -1 with err. */
int cfg_set(struct sw_config *cfg, const char *name, const char *value, struct sw_err *err);
/* Parses "section.key=value" and sets it. */
int cfg_override(struct sw_config *cfg, const char *assignment, struct sw_err *err);

/* Getters for known keys; asking for a key not in the schema is a programming error and
 * aborts. Strings are never NULL ("" when empty); the pointer lives until the next set. */
const char *cfg_str(const struct sw_config *cfg, const char *name);
long cfg_int(const struct sw_config *cfg, const char *name);
double cfg_dbl(const struct sw_config *cfg, const char *name);
int cfg_bool(const struct sw_config *cfg, const char *name);
/* Where the value came from: "default", "FILE:LINE" or "-o". */
const char *cfg_origin(const struct sw_config *cfg, const char *name);

/* {"section": {"key": value, ...}, ...} with typed values (a new reference). */
json_t *cfg_to_json(const struct sw_config *cfg);

/* Splits a comma-separated list of integers ("17, 27,22") into out[max]. Returns the count,
 * or -1 with err naming the key and the bad item. */
int cfg_int_list(const struct sw_config *cfg, const char *name, long *out, int max, struct sw_err *err);

#endif
