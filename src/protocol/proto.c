/* proto.c: request parsing and checking, reply construction for the swatchd protocol. */
#include "protocol/proto.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scan/scan.h"

static const char *const cmd_names[CMD__COUNT] = {
	"version", "status", "scan", "calibrate", "cancel", "continue", "lights", "scans", "show",
	"subscribe", "config", "note", "tag", "rm", "resolve", "test_shot", "live",
};

static const char *const errc_names[PE__COUNT] = {
	"bad_json", "bad_request", "bad_version", "unknown_command", "line_too_long",
	"bad_argument", "bad_label", "busy", "not_running", "not_waiting", "not_found", "rig", "io",
	"denied", "too_many_clients", "shutting_down", "internal",
};

/* Arguments each command accepts: "name:T" with T s (string), b (boolean), i (integer >= 0),
 * a (array of strings), n (number >= 0), a trailing '!' for required. */
static const char *const cmd_args[CMD__COUNT][12] = {
	[CMD_SCAN] = { "label:s", "perforated:b", NULL },
	[CMD_CALIBRATE] = { NULL },
	[CMD_LIGHTS] = { "light:i", "off:b", NULL },
	[CMD_SHOW] = { "scan:s!", NULL },
	[CMD_SCANS] = { "label:s", "since:s", "status:s", "tag:s", NULL },
	[CMD_NOTE] = { "scan:s!", "text:s!", NULL },
	[CMD_TAG] = { "scan:s!", "add:a", "remove:a", NULL },
	[CMD_RM] = { "scan:s!", NULL },
	[CMD_TEST_SHOT] = { "light:i", NULL },
	[CMD_LIVE] = { NULL },
	[CMD_RESOLVE] = { "scan:s!", "shadow:n", "saturation:n", "sigma:n", "tile_mm:n", "flatten:b",
			  "flatten_albedo:b", "tile:b", "preview:b", NULL },
};

const char *proto_cmd_name(enum proto_cmd c)
{
	return (unsigned)c < CMD__COUNT ? cmd_names[c] : "?";
}

int proto_cmd_lookup(const char *name)
{
	for (int i = 0; i < CMD__COUNT; i++)
		if (!strcmp(cmd_names[i], name))
			return i;
	return -1;
}

const char *proto_errc_name(enum proto_errc e)
{
	return (unsigned)e < PE__COUNT ? errc_names[e] : "internal";
}

int proto_errc_lookup(const char *name)
{
	for (int i = 0; i < PE__COUNT; i++)
		if (!strcmp(errc_names[i], name))
			return i;
	return -1;
}

int proto_scan_id_ok(const char *id)
{
	size_t n = strlen(id);
	if (n == 0 || n > 127 || id[0] == '.')
		return 0;
	for (size_t i = 0; i < n; i++) {
		char c = id[i];
		if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
		      c == '-' || c == '_' || c == '.'))
			return 0;
	}
	return 1;
}

int proto_since_ok(const char *s)
{
	static const char pat[] = "dddd-dd-ddTdd:dd:ddZ";
	size_t n = strlen(s);
	if (n > sizeof pat - 1)
		return 0;
	for (size_t i = 0; i < n; i++)
		if (pat[i] == 'd' ? !(s[i] >= '0' && s[i] <= '9') : s[i] != pat[i])
			return 0;
	/* ends where a field ends: 4, 7, 10, 13, 16, 19 or 20 characters */
	return n == 4 || n == 7 || n == 10 || n == 13 || n == 16 || n == 19 || n == 20;
}

int proto_scan_status_ok(const char *s)
{
	static const char *const st[] = { "capturing", "solving", "done", "failed", "cancelled", "interrupted" };
	for (size_t i = 0; i < sizeof st / sizeof *st; i++)
		if (!strcmp(s, st[i]))
			return 1;
	return 0;
}

/* 1 when v is an array of strings. */
static int string_array(const json_t *v)
{
	size_t i;
	const json_t *e;
	if (!json_is_array(v))
		return 0;
	json_array_foreach(v, i, e)
		if (!json_is_string(e))
			return 0;
	return 1;
}

static int fail(enum proto_errc *code, enum proto_errc c)
{
	*code = c;
	return -1;
}

/* Checks the arguments of cmd against its table. */
static int check_args(struct proto_req *req, enum proto_errc *code, struct sw_err *err)
{
	const char *const *spec = cmd_args[req->cmd];
	const char *key;
	json_t *v;
	json_object_foreach(req->root, key, v) {
		if (!strcmp(key, "id") || !strcmp(key, "cmd") || !strcmp(key, "v"))
			continue;
		const char *s = NULL;
		for (int i = 0; spec[i]; i++) {
			size_t n = strchr(spec[i], ':') - spec[i];
			if (strlen(key) == n && !strncmp(spec[i], key, n))
				s = spec[i];
		}
		if (!s) {
			sw_err_set(err, "%s: unknown argument '%s'", cmd_names[req->cmd], key);
			return fail(code, PE_BAD_ARGUMENT);
		}
		char t = strchr(s, ':')[1];
		int ok = (t == 's' && json_is_string(v)) || (t == 'b' && json_is_boolean(v)) ||
			 (t == 'i' && json_is_integer(v) && json_integer_value(v) >= 0) ||
			 (t == 'a' && string_array(v)) || (t == 'n' && json_is_number(v) && json_number_value(v) >= 0);
		if (!ok) {
			sw_err_set(err, "%s: '%s' must be %s", cmd_names[req->cmd], key,
				   t == 's' ? "a string" : t == 'b' ? "true or false" :
				   t == 'a' ? "an array of strings" : t == 'n' ? "a number >= 0" : "an integer >= 0");
			return fail(code, PE_BAD_ARGUMENT);
		}
	}
	for (int i = 0; spec[i]; i++) {
		size_t n = strchr(spec[i], ':') - spec[i];
		if (spec[i][strlen(spec[i]) - 1] != '!')
			continue;
		char name[32];
		snprintf(name, sizeof name, "%.*s", (int)n, spec[i]);
		if (!json_object_get(req->root, name)) {
			sw_err_set(err, "%s: missing argument '%s'", cmd_names[req->cmd], name);
			return fail(code, PE_BAD_ARGUMENT);
		}
	}
	/* Per-command rules beyond types. */
	if (req->cmd == CMD_SCAN) {
		json_t *l = json_object_get(req->root, "label");
		if (l && !scan_label_ok(json_string_value(l))) {
			sw_err_set(err, "scan: label '%.80s' refused: 1 to %d letters, digits, '-', '_' and "
				   "'.', not starting with '.'", json_string_value(l), SCAN_LABEL_MAX);
			return fail(code, PE_BAD_LABEL);
		}
	}
	if (req->cmd == CMD_LIGHTS) {
		json_t *k = json_object_get(req->root, "light"), *off = json_object_get(req->root, "off");
		if (!!k == !!(off && json_is_true(off))) {
			sw_err_set(err, "lights: give either \"light\": K (that light alone on) or \"off\": true");
			return fail(code, PE_BAD_ARGUMENT);
		}
	}
	const char *scan = json_string_value(json_object_get(req->root, "scan"));
	if ((req->cmd == CMD_SHOW || req->cmd == CMD_NOTE || req->cmd == CMD_TAG || req->cmd == CMD_RM ||
	     req->cmd == CMD_RESOLVE) &&
	    !proto_scan_id_ok(scan)) {
		sw_err_set(err, "%s: '%.80s' is not a scan id", cmd_names[req->cmd], scan);
		return fail(code, PE_BAD_ARGUMENT);
	}
	if (req->cmd == CMD_SCANS) {
		const char *since = json_string_value(json_object_get(req->root, "since"));
		const char *st = json_string_value(json_object_get(req->root, "status"));
		if (since && !proto_since_ok(since)) {
			sw_err_set(err, "scans: since '%.80s' is not a UTC time: YYYY-MM-DD, optionally "
				   "THH:MM:SS (or a shorter prefix of one, ending at a field)", since);
			return fail(code, PE_BAD_ARGUMENT);
		}
		if (st && !proto_scan_status_ok(st)) {
			sw_err_set(err, "scans: status '%.80s' is none of capturing, solving, done, failed, "
				   "cancelled, interrupted", st);
			return fail(code, PE_BAD_ARGUMENT);
		}
	}
	if (req->cmd == CMD_NOTE && strlen(json_string_value(json_object_get(req->root, "text"))) > PROTO_NOTE_MAX) {
		sw_err_set(err, "note: the text is longer than %d bytes", PROTO_NOTE_MAX);
		return fail(code, PE_BAD_ARGUMENT);
	}
	if (req->cmd == CMD_RESOLVE) {
		static const char *const unit[] = { "shadow", "saturation" };
		for (int i = 0; i < 2; i++) {
			json_t *v = json_object_get(req->root, unit[i]);
			if (v && json_number_value(v) > 1) {
				sw_err_set(err, "resolve: '%s' must be between 0 and 1", unit[i]);
				return fail(code, PE_BAD_ARGUMENT);
			}
		}
	}
	if (req->cmd == CMD_TAG) {
		static const char *const which[] = { "add", "remove" };
		for (int w = 0; w < 2; w++) {
			size_t i;
			json_t *t;
			json_array_foreach(json_object_get(req->root, which[w]), i, t)
				if (!scan_label_ok(json_string_value(t))) {
					sw_err_set(err, "tag: tag '%.80s' refused: 1 to %d letters, digits, '-', '_' "
						   "and '.', not starting with '.'", json_string_value(t), SCAN_LABEL_MAX);
					return fail(code, PE_BAD_ARGUMENT);
				}
		}
	}
	return 0;
}

int proto_parse(const char *line, size_t len, struct proto_req *req, enum proto_errc *code,
		struct sw_err *err)
{
	memset(req, 0, sizeof *req);
	json_error_t je;
	req->root = json_loadb(line, len, JSON_REJECT_DUPLICATES, &je);
	if (!req->root) {
		sw_err_set(err, "not JSON: %s (column %d)", je.text, je.column);
		return fail(code, PE_BAD_JSON);
	}
	if (!json_is_object(req->root)) {
		sw_err_set(err, "a request is a JSON object");
		return fail(code, PE_BAD_REQUEST);
	}
	json_t *id = json_object_get(req->root, "id");
	if (json_is_integer(id) || json_is_string(id))
		req->id = json_incref(id);
	if (!id) {
		sw_err_set(err, "missing 'id'");
		return fail(code, PE_BAD_REQUEST);
	}
	if (!req->id) {
		sw_err_set(err, "'id' must be an integer or a string");
		return fail(code, PE_BAD_REQUEST);
	}
	json_t *v = json_object_get(req->root, "v");
	if (v && (!json_is_integer(v) || json_integer_value(v) != PROTO_VERSION)) {
		if (json_is_integer(v))
			sw_err_set(err, "protocol version %lld is not supported (this daemon speaks %d)",
				   (long long)json_integer_value(v), PROTO_VERSION);
		else
			sw_err_set(err, "'v' must be an integer (the protocol version, %d)", PROTO_VERSION);
		return fail(code, PE_BAD_VERSION);
	}
	json_t *cmd = json_object_get(req->root, "cmd");
	if (!json_is_string(cmd)) {
		sw_err_set(err, cmd ? "'cmd' must be a string" : "missing 'cmd'");
		return fail(code, PE_BAD_REQUEST);
	}
	int c = proto_cmd_lookup(json_string_value(cmd));
	if (c < 0) {
		sw_err_set(err, "unknown command '%.64s'", json_string_value(cmd));
		return fail(code, PE_UNKNOWN_COMMAND);
	}
	req->cmd = (enum proto_cmd)c;
	return check_args(req, code, err);
}

void proto_req_free(struct proto_req *req)
{
	json_decref(req->root);
	json_decref(req->id);
	memset(req, 0, sizeof *req);
}

static json_t *id_copy(const json_t *id)
{
	return id ? json_deep_copy(id) : json_null();
}

json_t *proto_reply_ok(const json_t *id)
{
	json_t *r = json_object();
	json_object_set_new(r, "id", id_copy(id));
	json_object_set_new(r, "ok", json_true());
	return r;
}

json_t *proto_reply_error(const json_t *id, enum proto_errc code, const char *fmt, ...)
{
	char msg[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	json_t *r = json_object(), *e = json_object();
	json_object_set_new(r, "id", id_copy(id));
	json_object_set_new(r, "ok", json_false());
	json_object_set_new(e, "code", json_string(proto_errc_name(code)));
	json_object_set_new(e, "message", json_string(msg));
	json_object_set_new(r, "error", e);
	return r;
}

json_t *proto_event(const char *name)
{
	json_t *e = json_object();
	json_object_set_new(e, "event", json_string(name));
	return e;
}

char *proto_encode(const json_t *j, size_t *len)
{
	char *s = json_dumps(j, JSON_COMPACT | JSON_PRESERVE_ORDER | JSON_ENSURE_ASCII);
	if (!s)
		return NULL;
	size_t n = strlen(s);
	char *out = realloc(s, n + 2);
	if (!out) {
		free(s);
		return NULL;
	}
	out[n] = '\n';
	out[n + 1] = '\0';
	*len = n + 1;
	return out;
}
