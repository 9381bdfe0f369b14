/* library.c: the scans kept under scan.dir as an operator finds them: `scans` (filtered, with
 * each scan's tile size), `note` and `tag` (kept in scan.json), `rm` (moved to the trash
 * folder scan.dir/.trash, never deleted). docs/PROTOCOL.md documents them. */
#include "library.h"

#include <dirent.h>
#include <errno.h>
#include <fnmatch.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "resolve.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"

int library_busy(const struct swatchd *d, const char *id)
{
	return (d->seq && !strcmp(d->seq->res.id, id)) || resolve_busy(d, id);
}

/* The tile's size in mm from the material's material.json: a new [a, b], or NULL (no
 * material, no tile, no mm_per_px). */
static json_t *tile_mm(const char *root, const char *id)
{
	char path[PATH_MAX];
	json_t *m, *out = NULL;
	struct sw_err err;
	snprintf(path, sizeof path, "%s/%s/material/material.json", root, id);
	if (!sw_exists(path) || sw_json_load(path, &m, &err))
		return NULL;
	json_t *s = json_object_get(json_object_get(m, "tile"), "size_mm");
	double v[2];
	if (s && sw_json_numbers(s, v, 2) == 0)
		out = json_pack("[f, f]", v[0], v[1]);
	json_decref(m);
	return out;
}

static json_t *scan_summary(const char *root, const char *id, const json_t *m)
{
	json_t *s = json_object();
	static const char *const keys[] = { "status", "kind", "label", "started", "finished", "error", "note", "tags" };
	json_object_set_new(s, "scan", json_string(id));
	for (size_t i = 0; i < sizeof keys / sizeof *keys; i++) {
		json_t *v = json_object_get(m, keys[i]);
		if (v)
			json_object_set_new(s, keys[i], json_deep_copy(v));
	}
	if (!json_object_get(s, "status"))
		json_object_set_new(s, "status", json_string("unknown"));
	json_object_set_new(s, "frames", json_integer((json_int_t)json_array_size(json_object_get(m, "frames"))));
	json_t *t = tile_mm(root, id);
	json_object_set_new(s, "tile_mm", t ? t : json_null());
	return s;
}

/* 1 when the array a holds the string s. */
static int in_array(const json_t *a, const char *s)
{
	size_t i;
	const json_t *t;
	json_array_foreach(a, i, t)
		if (json_is_string(t) && !strcmp(json_string_value(t), s))
			return 1;
	return 0;
}

/* 1 when scan.json m passes the request's filters. */
static int wanted(const json_t *req, const json_t *m)
{
	const char *label = json_string_value(json_object_get(req, "label"));
	const char *since = json_string_value(json_object_get(req, "since"));
	const char *status = json_string_value(json_object_get(req, "status"));
	const char *tag = json_string_value(json_object_get(req, "tag"));
	const char *ml = json_string_value(json_object_get(m, "label"));
	const char *ms = json_string_value(json_object_get(m, "status"));
	const char *started = json_string_value(json_object_get(m, "started"));
	if (label && (!ml || fnmatch(label, ml, 0) != 0))
		return 0;
	/* UTC times in one format compare as strings; a prefix ("2026-12") is its earliest time */
	if (since && (!started || strcmp(started, since) < 0))
		return 0;
	if (status && (!ms || strcmp(ms, status)))
		return 0;
	if (tag && !in_array(json_object_get(m, "tags"), tag))
		return 0;
	return 1;
}

static int name_cmp(const void *a, const void *b)
{
	return strcmp(*(char *const *)a, *(char *const *)b);
}

json_t *library_scans(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	const char *root = cfg_str(d->cfg, "scan.dir");
	json_t *list = json_array();
	DIR *dir = opendir(root);
	if (dir) {
		char **names = NULL;
		size_t n = 0, cap = 0;
		struct dirent *de;
		while ((de = readdir(dir))) {
			if (!proto_scan_id_ok(de->d_name))
				continue;
			if (n == cap) {
				char **nn = realloc(names, (cap = cap ? 2 * cap : 64) * sizeof *names);
				if (!nn)
					break;
				names = nn;
			}
			if (!(names[n] = strdup(de->d_name)))
				break;
			n++;
		}
		closedir(dir);
		if (names)
			qsort(names, n, sizeof *names, name_cmp);
		for (size_t i = 0; names && i < n; i++) {
			char path[PATH_MAX];
			json_t *m;
			struct sw_err err;
			snprintf(path, sizeof path, "%s/%s/scan.json", root, names[i]);
			if (sw_exists(path) && sw_json_load(path, &m, &err) == 0) {
				if (wanted(r->root, m))
					json_array_append_new(list, scan_summary(root, names[i], m));
				json_decref(m);
			}
			free(names[i]);
		}
		free(names);
	}
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "dir", json_string(root));
	json_object_set_new(j, "scans", list);
	return j;
}

/* The scan folder of r's "scan" into dir and its manifest into *m; NULL, or the error reply
 * (not found, unreadable, or busy: being captured or re-solved). */
static json_t *open_scan(struct swatchd *d, const struct proto_req *r, char *dir, size_t n, json_t **m)
{
	const char *id = json_string_value(json_object_get(r->root, "scan"));
	char root[PATH_MAX], path[PATH_MAX];
	struct sw_err err = { 0 };
	*m = NULL;
	if (!realpath(cfg_str(d->cfg, "scan.dir"), root))
		return proto_reply_error(r->id, PE_NOT_FOUND, "no scan '%s' (scan.dir is absent)", id);
	/* id passed proto_scan_id_ok: a plain name, so dir stays inside scan.dir */
	snprintf(dir, n, "%s/%s", root, id);
	snprintf(path, sizeof path, "%s/scan.json", dir);
	if (!sw_exists(path))
		return proto_reply_error(r->id, PE_NOT_FOUND, "no scan '%s' in %s", id, root);
	if (library_busy(d, id))
		return proto_reply_error(r->id, PE_BUSY, "scan %s is %s: try when it has ended", id,
					 d->seq && !strcmp(d->seq->res.id, id) ? seq_state_name(d->state) : "being re-solved");
	if (sw_json_load(path, m, &err))
		return proto_reply_error(r->id, PE_IO, "%s", err.msg);
	if (!json_is_object(*m)) {
		json_decref(*m);
		*m = NULL;
		return proto_reply_error(r->id, PE_IO, "%s: not a JSON object", path);
	}
	return NULL;
}

static json_t *save_scan(const struct proto_req *r, const char *dir, json_t *m)
{
	char path[PATH_MAX];
	struct sw_err err = { 0 };
	snprintf(path, sizeof path, "%s/scan.json", dir);
	if (sw_json_write_atomic(path, m, &err))
		return proto_reply_error(r->id, PE_IO, "%s", err.msg);
	return NULL;
}

json_t *library_note(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	char dir[PATH_MAX];
	json_t *m, *e;
	if ((e = open_scan(d, r, dir, sizeof dir, &m)))
		return e;
	const char *text = json_string_value(json_object_get(r->root, "text"));
	if (*text)
		json_object_set_new(m, "note", json_string(text));
	else
		json_object_del(m, "note");
	e = save_scan(r, dir, m);
	json_decref(m);
	if (e)
		return e;
	LOG_I("scan %s: note %s", json_string_value(json_object_get(r->root, "scan")), *text ? "set" : "removed");
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "scan", json_deep_copy(json_object_get(r->root, "scan")));
	json_object_set_new(j, "note", *text ? json_string(text) : json_null());
	return j;
}

json_t *library_tag(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	char dir[PATH_MAX];
	json_t *m, *e;
	if ((e = open_scan(d, r, dir, sizeof dir, &m)))
		return e;
	json_t *tags = json_array(), *old = json_object_get(m, "tags"), *rm = json_object_get(r->root, "remove");
	size_t i;
	json_t *t;
	/* the tags kept (not removed), then the new ones, each once */
	json_array_foreach(old, i, t)
		if (json_is_string(t) && !in_array(rm, json_string_value(t)) && !in_array(tags, json_string_value(t)))
			json_array_append(tags, t);
	json_array_foreach(json_object_get(r->root, "add"), i, t)
		if (!in_array(tags, json_string_value(t)))
			json_array_append(tags, t);
	if (json_array_size(tags))
		json_object_set(m, "tags", tags);
	else
		json_object_del(m, "tags");
	e = save_scan(r, dir, m);
	json_decref(m);
	if (e) {
		json_decref(tags);
		return e;
	}
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "scan", json_deep_copy(json_object_get(r->root, "scan")));
	json_object_set_new(j, "tags", tags);
	return j;
}

json_t *library_rm(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	char dir[PATH_MAX], trash[PATH_MAX], to[PATH_MAX];
	json_t *m, *e;
	struct sw_err err = { 0 };
	if ((e = open_scan(d, r, dir, sizeof dir, &m)))
		return e;
	json_decref(m);
	const char *id = json_string_value(json_object_get(r->root, "scan"));
	snprintf(trash, sizeof trash, "%s", dir);
	*strrchr(trash, '/') = '\0';
	strncat(trash, "/" LIBRARY_TRASH, sizeof trash - strlen(trash) - 1);
	if (sw_mkdir_p(trash, 0755, &err))
		return proto_reply_error(r->id, PE_IO, "%s", err.msg);
	/* a scan of the same id already in the trash (removed, then the id made again) stays */
	snprintf(to, sizeof to, "%s/%s", trash, id);
	for (int k = 2; sw_exists(to) && k < 1000; k++)
		snprintf(to, sizeof to, "%s/%s.%d", trash, id, k);
	if (sw_exists(to))
		return proto_reply_error(r->id, PE_IO, "%s: 1000 removed scans of id %s already", trash, id);
	if (rename(dir, to))
		return proto_reply_error(r->id, PE_IO, "moving %s to %s: %s", dir, to, strerror(errno));
	LOG_I("scan %s: moved to %s", id, to);
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "scan", json_string(id));
	json_object_set_new(j, "trash", json_string(to));
	return j;
}
