/* resolve.c: a kept scan solved again on a worker (docs/PROTOCOL.md, `resolve`). */
#include "resolve.h"

#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "library.h"
#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"
#include "pipeline/replace.h"

struct resolve_job {
	struct swatchd *d;
	char id[128];
	char dir[PATH_MAX];
	struct solve_opts o;
	volatile int cancel;
	char stage[32];
	int step, steps;
	/* the result, read on the loop once the worker has ended */
	int rc;
	struct sw_err err;
	char material[PATH_MAX];
	json_t *warnings;
};

int resolve_busy(const struct swatchd *d, const char *id)
{
	return d->resolve && !strcmp(d->resolve->id, id);
}

json_t *resolve_status(const struct swatchd *d)
{
	const struct resolve_job *j = d->resolve;
	if (!j)
		return NULL;
	return json_pack("{s:s, s:s, s:i, s:i}", "scan", j->id, "stage", j->stage, "step", j->step, "steps", j->steps);
}

void resolve_shutdown(struct swatchd *d)
{
	if (d->resolve) {
		LOG_I("stopping: the re-solve of %s stops at its next stage, its old material kept", d->resolve->id);
		d->resolve->cancel = 1;
	}
}

/* Loop side of a progress message. */
static void on_progress(void *ctx, json_t *msg)
{
	struct resolve_job *j = ctx;
	snprintf(j->stage, sizeof j->stage, "%s", json_string_value(json_object_get(msg, "stage")));
	j->step = (int)json_integer_value(json_object_get(msg, "step"));
	j->steps = (int)json_integer_value(json_object_get(msg, "steps"));
	server_broadcast(j->d->srv, msg);
	json_decref(msg);
}

static void progress(void *user, const char *stage, int step, int steps)
{
	struct resolve_job *j = user;
	json_t *e = proto_event("progress");
	json_object_set_new(e, "scan", json_string(j->id));
	json_object_set_new(e, "kind", json_string("resolve"));
	json_object_set_new(e, "stage", json_string(stage));
	json_object_set_new(e, "step", json_integer(step));
	json_object_set_new(e, "steps", json_integer(steps));
	jobs_post(j->d->jobs, on_progress, j, e);
}

static void utc_now(char *buf, size_t n)
{
	time_t t = time(NULL);
	struct tm tm;
	gmtime_r(&t, &tm);
	strftime(buf, n, "%Y-%m-%dT%H:%M:%SZ", &tm);
}

/* On the worker: the solve, the swap, then scan.json (nothing else writes it meanwhile:
 * note, tag and rm of this scan are refused while it runs). */
static void run(void *arg)
{
	struct resolve_job *j = arg;
	struct solve_result res;
	char path[PATH_MAX], now[32];
	j->o.progress = progress;
	j->o.user = j;
	j->o.cancel = &j->cancel;
	if (solve_scan_replace(j->dir, &j->o, &res, &j->err)) {
		j->rc = -1;
		return;
	}
	snprintf(j->material, sizeof j->material, "%s", res.material_dir);
	j->warnings = json_deep_copy(json_object_get(res.material, "warnings"));
	solve_result_free(&res);
	json_t *m;
	struct sw_err e = { 0 };
	snprintf(path, sizeof path, "%s/scan.json", j->dir);
	if (sw_json_load(path, &m, &e) == 0 && json_is_object(m)) {
		json_object_set_new(m, "material", json_string("material"));
		utc_now(now, sizeof now);
		json_object_set_new(m, "resolved", json_string(now));
		/* a scan whose solve had failed is done now that it solved */
		const char *code = json_string_value(json_object_get(json_object_get(m, "error"), "code"));
		if (code && !strcmp(code, "solve")) {
			json_object_set_new(m, "status", json_string("done"));
			json_object_del(m, "error");
		}
		if (sw_json_write_atomic(path, m, &e))
			json_array_append_new(j->warnings, json_sprintf("scan.json not updated: %s", e.msg));
	} else {
		json_array_append_new(j->warnings, json_sprintf("scan.json not updated: %s", e.msg));
	}
	json_decref(m);
}

static void done(void *arg)
{
	struct resolve_job *j = arg;
	struct swatchd *d = j->d;
	json_t *e;
	if (j->rc == 0) {
		e = proto_event("done");
		json_object_set_new(e, "scan", json_string(j->id));
		json_object_set_new(e, "kind", json_string("resolve"));
		json_object_set_new(e, "dir", json_string(j->dir));
		json_object_set_new(e, "material", json_string(j->material));
		json_object_set_new(e, "warnings", j->warnings ? json_incref(j->warnings) : json_array());
		LOG_I("scan %s: re-solved, material in %s", j->id, j->material);
	} else {
		int cancelled = j->cancel != 0;
		snprintf(j->material, sizeof j->material, "%s/material", j->dir);
		e = proto_event("error");
		json_object_set_new(e, "scan", json_string(j->id));
		json_object_set_new(e, "kind", json_string("resolve"));
		json_object_set_new(e, "status", json_string(cancelled ? "interrupted" : "failed"));
		json_object_set_new(e, "error", json_pack("{s:s, s:s}", "code", cancelled ? "interrupted" : "solve",
							  "message", j->err.msg));
		json_object_set_new(e, "kept", json_pack("{s:s, s:s?}", "dir", j->dir, "material",
							 sw_exists(j->material) ? j->material : NULL));
		LOG_W("scan %s: re-solve %s: %s; the old material (if any) kept", j->id,
		      cancelled ? "interrupted" : "failed", j->err.msg);
	}
	server_broadcast(d->srv, e);
	json_decref(e);
	json_decref(j->warnings);
	d->resolve = NULL;
	free(j);
}

static double num(const json_t *root, const char *k, double def)
{
	const json_t *v = json_object_get(root, k);
	return v ? json_number_value(v) : def;
}

json_t *resolve_request(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	const char *id = json_string_value(json_object_get(r->root, "scan"));
	char root[PATH_MAX], path[PATH_MAX];
	struct sw_err err = { 0 };
	if (d->stopping)
		return proto_reply_error(r->id, PE_SHUTTING_DOWN, "the daemon is stopping");
	if (!realpath(cfg_str(d->cfg, "scan.dir"), root))
		return proto_reply_error(r->id, PE_NOT_FOUND, "no scan '%s' (scan.dir is absent)", id);
	snprintf(path, sizeof path, "%s/%s/scan.json", root, id);
	if (!sw_exists(path))
		return proto_reply_error(r->id, PE_NOT_FOUND, "no scan '%s' in %s", id, root);
	if (d->seq && !strcmp(d->seq->res.id, id))
		return proto_reply_error(r->id, PE_BUSY, "scan %s is %s: it cannot be re-solved until it ends", id,
					 seq_state_name(d->state));
	if (d->resolve)
		return proto_reply_error(r->id, PE_BUSY, "scan %s is being re-solved (%s %d/%d): one at a time",
					 d->resolve->id, d->resolve->stage, d->resolve->step, d->resolve->steps);
	json_t *m;
	if (sw_json_load(path, &m, &err))
		return proto_reply_error(r->id, PE_IO, "%s", err.msg);
	const char *kind = json_string_value(json_object_get(m, "kind"));
	int calib = kind && strcmp(kind, "scan") != 0;
	json_decref(m);
	if (calib)
		return proto_reply_error(r->id, PE_BAD_ARGUMENT, "%s is a %s, not a scan: nothing to re-solve", id, kind);
	struct resolve_job *j = SW_NEW(struct resolve_job);
	j->d = d;
	snprintf(j->id, sizeof j->id, "%s", id);
	snprintf(j->dir, sizeof j->dir, "%s/%s", root, id);
	solve_opts_from_config(&j->o, d->cfg);
	const json_t *a = r->root;
	j->o.shadow = num(a, "shadow", j->o.shadow);
	j->o.saturation = num(a, "saturation", j->o.saturation);
	j->o.flatten_sigma = num(a, "sigma", j->o.flatten_sigma);
	j->o.tile_mm = num(a, "tile_mm", j->o.tile_mm);
	if (json_object_get(a, "flatten"))
		j->o.flatten = json_is_true(json_object_get(a, "flatten"));
	if (json_object_get(a, "flatten_albedo"))
		j->o.flatten_albedo = json_is_true(json_object_get(a, "flatten_albedo"));
	if (json_object_get(a, "tile"))
		j->o.tile = json_is_true(json_object_get(a, "tile"));
	if (json_object_get(a, "preview"))
		j->o.preview = json_is_true(json_object_get(a, "preview"));
	snprintf(j->stage, sizeof j->stage, "load");
	d->resolve = j;
	if (jobs_start(d->jobs, run, done, j, &err)) {
		d->resolve = NULL;
		free(j);
		return proto_reply_error(r->id, PE_INTERNAL, "%s", err.msg);
	}
	LOG_I("scan %s: re-solving", id);
	json_t *out = proto_reply_ok(r->id);
	json_object_set_new(out, "scan", json_string(id));
	json_object_set_new(out, "dir", json_string(j->dir));
	return out;
}
