/* config.c: loading and validating INI configuration against the schema in config_keys.c. */
#include "base/config.h"

#include <errno.h>
#include <ini.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include "base/alloc.h"

struct cfg_val {
	char *str;
	long i;
	double d;
	char origin[96];
};

struct sw_config {
	int n;
	struct cfg_val *v;
};

static int key_index(const char *name)
{
	for (int i = 0; cfg_keys[i].name; i++)
		if (strcmp(cfg_keys[i].name, name) == 0)
			return i;
	return -1;
}

static int known_section(const char *section)
{
	size_t n = strlen(section);
	for (int i = 0; cfg_keys[i].name; i++)
		if (strncmp(cfg_keys[i].name, section, n) == 0 && cfg_keys[i].name[n] == '.')
			return 1;
	return 0;
}

static int parse_bool(const char *s, long *out)
{
	static const char *const t[] = { "true", "yes", "on", "1" };
	static const char *const f[] = { "false", "no", "off", "0" };
	for (int i = 0; i < 4; i++) {
		if (strcasecmp(s, t[i]) == 0) {
			*out = 1;
			return 0;
		}
		if (strcasecmp(s, f[i]) == 0) {
			*out = 0;
			return 0;
		}
	}
	return -1;
}

/* 1 when value is one of the '|'-separated choices. */
static int in_choices(const char *choices, const char *value)
{
	size_t n = strlen(value);
	for (const char *p = choices; *p;) {
		const char *bar = strchr(p, '|');
		size_t len = bar ? (size_t)(bar - p) : strlen(p);
		if (len == n && strncmp(p, value, n) == 0)
			return 1;
		if (!bar)
			break;
		p = bar + 1;
	}
	return 0;
}

/* Checks and stores one value. `where` prefixes errors ("swatchd.conf:12"). */
static int set_value(struct sw_config *cfg, int k, const char *value, const char *where,
		     struct sw_err *err)
{
	const struct cfg_key *key = &cfg_keys[k];
	struct cfg_val nv = { 0 };
	char *end;
	switch (key->type) {
	case CFG_STR:
		if (key->choices && !in_choices(key->choices, value))
			return sw_err_set(err, "%s: %s: '%s' is not one of %s", where, key->name, value,
					  key->choices);
		break;
	case CFG_INT:
	case CFG_MODE:
		errno = 0;
		nv.i = strtol(value, &end, key->type == CFG_MODE ? 8 : 10);
		if (errno || end == value || *end)
			return sw_err_set(err, "%s: %s: '%s' is not %s", where, key->name, value,
					  key->type == CFG_MODE ? "an octal file mode" : "an integer");
		if (key->type == CFG_MODE && (nv.i < 0 || nv.i > 07777))
			return sw_err_set(err, "%s: %s: '%s' is not a file mode (0000..7777)", where,
					  key->name, value);
		if (key->min < key->max && (nv.i < key->min || nv.i > key->max))
			return sw_err_set(err, "%s: %s: %ld is out of range [%g, %g]", where, key->name,
					  nv.i, key->min, key->max);
		nv.d = (double)nv.i;
		break;
	case CFG_DBL:
		errno = 0;
		nv.d = strtod(value, &end);
		if (errno || end == value || *end || !isfinite(nv.d))
			return sw_err_set(err, "%s: %s: '%s' is not a number", where, key->name, value);
		if (key->min < key->max && (nv.d < key->min || nv.d > key->max))
			return sw_err_set(err, "%s: %s: %g is out of range [%g, %g]", where, key->name,
					  nv.d, key->min, key->max);
		break;
	case CFG_BOOL:
		if (parse_bool(value, &nv.i))
			return sw_err_set(err, "%s: %s: '%s' is not a boolean (true/false, yes/no, on/off, 1/0)",
					  where, key->name, value);
		nv.d = (double)nv.i;
		break;
	}
	if (key->path && value[0] && value[0] != '/') {
		char cwd[PATH_MAX];
		if (!getcwd(cwd, sizeof cwd))
			return sw_err_errno(err, "%s: %s: '%s' is relative and the working directory is unknown",
					    where, key->name, value);
		const char *rel = value;
		while (rel[0] == '.' && rel[1] == '/')
			rel += 2;
		size_t len = strlen(cwd) + 1 + strlen(rel) + 1;
		nv.str = sw_xmalloc(len);
		snprintf(nv.str, len, "%s%s%s", cwd, strcmp(cwd, "/") ? "/" : "", rel);
	} else {
		nv.str = sw_xstrdup(value);
	}
	snprintf(nv.origin, sizeof nv.origin, "%s", where);
	free(cfg->v[k].str);
	cfg->v[k] = nv;
	return 0;
}


struct sw_config *cfg_new(void)
{
	struct sw_config *cfg = SW_NEW(struct sw_config);
	while (cfg_keys[cfg->n].name)
		cfg->n++;
	cfg->v = sw_xcalloc((size_t)cfg->n, sizeof *cfg->v);
	for (int k = 0; k < cfg->n; k++) {
		struct sw_err err;
		if (set_value(cfg, k, cfg_keys[k].def, "default", &err)) {
			fprintf(stderr, "swatch: bad built-in default: %s\n", err.msg);
			abort();
		}
	}
	return cfg;
}

void cfg_free(struct sw_config *cfg)
{
	if (!cfg)
		return;
	for (int k = 0; k < cfg->n; k++)
		free(cfg->v[k].str);
	free(cfg->v);
	free(cfg);
}

struct load_ctx {
	struct sw_config *cfg;
	const char *origin;
	int line;           /* lines read so far: the reader below counts them */
	struct sw_err *err;
	int err_line;       /* line of the first error the handler found, 0 none */
	FILE *f;            /* file source, or */
	const char *text;   /* string source */
};

/* inih's reader callback: one line per call, so ctx->line is the line the handler sees. */
static char *cfg_line_reader(char *buf, int size, void *stream)
{
	struct load_ctx *c = stream;
	if (c->f) {
		if (!fgets(buf, size, c->f))
			return NULL;
	} else {
		if (!*c->text)
			return NULL;
		const char *nl = strchr(c->text, '\n');
		size_t n = nl ? (size_t)(nl - c->text) + 1 : strlen(c->text);
		if (n > (size_t)size - 1)
			n = (size_t)size - 1;
		memcpy(buf, c->text, n);
		buf[n] = '\0';
		c->text += n;
	}
	c->line++;
	return buf;
}

static int cfg_handler(void *user, const char *section, const char *name, const char *value)
{
	struct load_ctx *c = user;
	if (c->err_line)
		return 1; /* keep the first error's message */
	c->err_line = c->line;
	if (!*section)
		return sw_err_set(c->err, "%s:%d: key '%s' is outside a [section]", c->origin, c->line, name), 0;
	if (!known_section(section))
		return sw_err_set(c->err, "%s:%d: unknown section [%s]", c->origin, c->line, section), 0;
	char full[160];
	snprintf(full, sizeof full, "%s.%s", section, name);
	int k = key_index(full);
	if (k < 0)
		return sw_err_set(c->err, "%s:%d: unknown key '%s' in [%s]", c->origin, c->line, name, section), 0;
	char where[96];
	snprintf(where, sizeof where, "%s:%d", c->origin, c->line);
	if (set_value(c->cfg, k, value, where, c->err))
		return 0;
	c->err_line = 0;
	return 1;
}

static int run_parse(struct load_ctx *c)
{
	int rc = ini_parse_stream(cfg_line_reader, c, cfg_handler, c);
	if (rc == -2)
		return sw_err_set(c->err, "%s: out of memory while parsing", c->origin);
	/* inih reports the first bad line, whether its syntax or the handler refused it. */
	if (rc > 0 && (c->err_line == 0 || rc < c->err_line))
		return sw_err_set(c->err, "%s:%d: syntax error: expected '[section]' or 'key = value'",
				  c->origin, rc);
	return rc ? -1 : 0;
}

int cfg_load_file(struct sw_config *cfg, const char *path, struct sw_err *err)
{
	struct sw_err tmp;
	struct load_ctx c = { .cfg = cfg, .origin = path, .err = err ? err : &tmp };
	c.f = fopen(path, "r");
	if (!c.f)
		return sw_err_errno(err, "config %s", path);
	int rc = run_parse(&c);
	fclose(c.f);
	return rc;
}

int cfg_load_string(struct sw_config *cfg, const char *text, const char *origin, struct sw_err *err)
{
	struct sw_err tmp;
	struct load_ctx c = { .cfg = cfg, .origin = origin, .err = err ? err : &tmp, .text = text };
	return run_parse(&c);
}

int cfg_set(struct sw_config *cfg, const char *name, const char *value, struct sw_err *err)
{
	int k = key_index(name);
	if (k < 0) {
		const char *dot = strchr(name, '.');
		if (!dot)
			return sw_err_set(err, "-o %s: expected section.key=value", name);
		return sw_err_set(err, "-o: unknown key '%s'", name);
	}
	return set_value(cfg, k, value, "-o", err);
}

int cfg_override(struct sw_config *cfg, const char *assignment, struct sw_err *err)
{
	const char *eq = strchr(assignment, '=');
	if (!eq || eq == assignment)
		return sw_err_set(err, "-o '%s': expected section.key=value", assignment);
	char name[160];
	size_t n = (size_t)(eq - assignment);
	if (n >= sizeof name)
		return sw_err_set(err, "-o '%.40s...': key too long", assignment);
	memcpy(name, assignment, n);
	name[n] = '\0';
	while (n && (name[n - 1] == ' ' || name[n - 1] == '\t'))
		name[--n] = '\0';
	const char *value = eq + 1;
	while (*value == ' ' || *value == '\t')
		value++;
	return cfg_set(cfg, name, value, err);
}

static int must_index(const char *name)
{
	int k = key_index(name);
	if (k < 0) {
		fprintf(stderr, "swatch: internal error: config key '%s' is not in the schema\n", name);
		abort();
	}
	return k;
}

const char *cfg_str(const struct sw_config *cfg, const char *name)
{
	return cfg->v[must_index(name)].str;
}

long cfg_int(const struct sw_config *cfg, const char *name)
{
	return cfg->v[must_index(name)].i;
}

double cfg_dbl(const struct sw_config *cfg, const char *name)
{
	return cfg->v[must_index(name)].d;
}

int cfg_bool(const struct sw_config *cfg, const char *name)
{
	return cfg->v[must_index(name)].i != 0;
}

const char *cfg_origin(const struct sw_config *cfg, const char *name)
{
	return cfg->v[must_index(name)].origin;
}

json_t *cfg_to_json(const struct sw_config *cfg)
{
	json_t *root = json_object();
	for (int k = 0; k < cfg->n; k++) {
		const struct cfg_key *key = &cfg_keys[k];
		const char *dot = strchr(key->name, '.');
		char section[64];
		snprintf(section, sizeof section, "%.*s", (int)(dot - key->name), key->name);
		json_t *sec = json_object_get(root, section);
		if (!sec) {
			sec = json_object();
			json_object_set_new(root, section, sec);
		}
		json_t *v;
		switch (key->type) {
		case CFG_INT: v = json_integer(cfg->v[k].i); break;
		case CFG_DBL: v = json_real(cfg->v[k].d); break;
		case CFG_BOOL: v = json_boolean(cfg->v[k].i); break;
		default: v = json_string(cfg->v[k].str); break;
		}
		json_object_set_new(sec, dot + 1, v);
	}
	return root;
}

int cfg_int_list(const struct sw_config *cfg, const char *name, long *out, int max, struct sw_err *err)
{
	const char *s = cfg_str(cfg, name);
	int n = 0;
	while (*s) {
		while (*s == ' ' || *s == '\t' || *s == ',')
			s++;
		if (!*s)
			break;
		char *end;
		errno = 0;
		long v = strtol(s, &end, 10);
		if (errno || end == s || (*end && *end != ',' && *end != ' ' && *end != '\t'))
			return sw_err_set(err, "%s: '%s' is not a list of integers", name, cfg_str(cfg, name));
		if (n == max)
			return sw_err_set(err, "%s: more than %d entries", name, max);
		out[n++] = v;
		s = end;
	}
	return n;
}
