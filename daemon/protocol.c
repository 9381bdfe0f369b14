/* protocol.c: the command handlers of the socket protocol (docs/PROTOCOL.md). */
#include "protocol.h"

#include <limits.h>
#include <pwd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "control.h"
#include "library.h"
#include "resolve.h"
#include "swatchd.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"
#include "protocol/proto.h"

typedef json_t *(*cmd_fn)(struct swatchd *d, struct client *c, const struct proto_req *r);

static json_t *err_reply(const struct proto_req *r, enum proto_errc code, const struct sw_err *e)
{
	return proto_reply_error(r->id, code, "%s", e->msg);
}

static json_t *cmd_version(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)d;
	(void)c;
	json_t *j = proto_reply_ok(r->id), *cmds = json_array();
	json_object_set_new(j, "protocol", json_integer(PROTO_VERSION));
	json_object_set_new(j, "daemon", json_string("swatchd " SWATCHD_VERSION));
	for (int i = 0; i < CMD__COUNT; i++)
		json_array_append_new(cmds, json_string(proto_cmd_name((enum proto_cmd)i)));
	json_object_set_new(j, "commands", cmds);
	return j;
}

static json_t *cmd_status(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "state", json_string(seq_state_name(d->state)));
	if (d->seq) {
		json_t *s = json_object();
		json_object_set_new(s, "scan", json_string(d->seq->res.id));
		json_object_set_new(s, "kind", json_string(d->seq->o.kind == SEQ_CALIBRATE ? "calibration" : "scan"));
		json_object_set_new(s, "dir", json_string(d->seq->res.dir));
		json_object_set_new(s, "stage", json_string(d->stage));
		json_object_set_new(s, "step", json_integer(d->step));
		json_object_set_new(s, "steps", json_integer(d->steps));
		if (d->state == SEQ_WAITING)
			json_object_set_new(s, "prompt", json_string(d->prompt));
		json_object_set_new(j, "current", s);
	} else {
		json_object_set_new(j, "current", json_null());
	}
	if (d->have_last) {
		json_t *l = json_object();
		json_object_set_new(l, "scan", json_string(d->last.id));
		json_object_set_new(l, "status", json_string(d->last.status));
		if (d->last.code[0]) {
			json_t *e = json_object();
			json_object_set_new(e, "code", json_string(d->last.code));
			json_object_set_new(e, "message", json_string(d->last.err.msg));
			json_object_set_new(l, "error", e);
		}
		json_object_set_new(j, "last", l);
	}
	json_t *rs = resolve_status(d);
	if (rs)
		json_object_set_new(j, "resolving", rs);
	json_object_set_new(j, "rig", control_rig_json(d));
	json_object_set_new(j, "clients", json_integer(server_clients(d->srv)));
	json_object_set_new(j, "uptime_s", json_integer((json_int_t)(time(NULL) - d->started)));
	return j;
}

/* scan, calibrate and lights need the rig: answered now, or later when the rig is free
 * (NULL: control.c replies). */
static json_t *cmd_rig(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	return control_request(d, c, r);
}

/* Who a client is, for people: its program (when /proc shows it), pid and user. */
static void peer_name(const struct client *c, char *buf, size_t n)
{
	char path[64], comm[64] = "", pwbuf[1024], uid[32];
	snprintf(path, sizeof path, "/proc/%d/comm", (int)c->pid);
	FILE *f = c->pid > 0 ? fopen(path, "re") : NULL;
	if (f) {
		if (!fgets(comm, sizeof comm, f))
			comm[0] = '\0';
		comm[strcspn(comm, "\n")] = '\0';
		fclose(f);
	}
	struct passwd pw, *p = NULL;
	if (getpwuid_r(c->uid, &pw, pwbuf, sizeof pwbuf, &p))
		p = NULL;
	snprintf(uid, sizeof uid, "uid %u", (unsigned)c->uid);
	snprintf(buf, n, "%s, pid %d, user %s", *comm ? comm : "a client", (int)c->pid, p ? p->pw_name : uid);
}

static json_t *cmd_cancel(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	if (!d->seq)
		return proto_reply_error(r->id, PE_NOT_RUNNING, "no scan is running");
	char who[160];
	peer_name(c, who, sizeof who);
	seq_cancel_by(d->seq, who);
	LOG_I("scan %s: cancel requested by %s", d->seq->res.id, who);
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "scan", json_string(d->seq->res.id));
	return j;
}

static json_t *cmd_continue(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	if (!d->seq || seq_continue(d->seq))
		return proto_reply_error(r->id, PE_NOT_WAITING, "no scan is waiting for the operator");
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "scan", json_string(d->seq->res.id));
	return j;
}

static json_t *cmd_show(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	const char *id = json_string_value(json_object_get(r->root, "scan"));
	char root[PATH_MAX], dir[PATH_MAX], path[PATH_MAX];
	if (!realpath(cfg_str(d->cfg, "scan.dir"), root))
		return proto_reply_error(r->id, PE_NOT_FOUND, "no scan '%s' (scan.dir is absent)", id);
	/* id passed proto_scan_id_ok: a plain name, so dir stays inside scan.dir. */
	snprintf(dir, sizeof dir, "%s/%s", root, id);
	snprintf(path, sizeof path, "%s/scan.json", dir);
	if (!sw_exists(path))
		return proto_reply_error(r->id, PE_NOT_FOUND, "no scan '%s' in %s", id, root);
	json_t *m;
	struct sw_err err;
	if (sw_json_load(path, &m, &err))
		return err_reply(r, PE_IO, &err);
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "scan", json_string(id));
	json_object_set_new(j, "dir", json_string(dir));
	json_object_set_new(j, "manifest", m);
	char mat[PATH_MAX];
	snprintf(mat, sizeof mat, "%s/material", dir);
	if (sw_exists(mat)) {
		json_object_set_new(j, "material", json_string(mat));
		json_t *files = json_object();
		static const char *const names[] = { "albedo.png", "normal.png", "height.png", "confidence.png",
						     "alpha.png", "albedo.exr", "normal.exr", "height.exr",
						     "material.json", "material.gltf", "material.mtlx", "preview.png", "tile",
						     "index.html" };
		for (size_t i = 0; i < sizeof names / sizeof *names; i++) {
			char f[PATH_MAX];
			snprintf(f, sizeof f, "%s/%s", mat, names[i]);
			if (sw_exists(f))
				json_object_set_new(files, names[i], json_string(f));
		}
		json_object_set_new(j, "files", files);
	} else {
		json_object_set_new(j, "material", json_null());
	}
	return j;
}

static json_t *cmd_subscribe(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	c->subscribed = 1;
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "state", json_string(seq_state_name(d->state)));
	json_object_set_new(j, "scan", d->seq ? json_string(d->seq->res.id) : json_null());
	return j;
}

static json_t *cmd_config(struct swatchd *d, struct client *c, const struct proto_req *r)
{
	(void)c;
	json_t *j = proto_reply_ok(r->id);
	json_object_set_new(j, "file", d->cfg_path ? json_string(d->cfg_path) : json_null());
	json_object_set_new(j, "config", cfg_to_json(d->cfg));
	return j;
}

static const cmd_fn handlers[CMD__COUNT] = {
	[CMD_VERSION] = cmd_version, [CMD_STATUS] = cmd_status, [CMD_SCAN] = cmd_rig,
	[CMD_CALIBRATE] = cmd_rig, [CMD_CANCEL] = cmd_cancel, [CMD_CONTINUE] = cmd_continue,
	[CMD_LIGHTS] = cmd_rig, [CMD_SCANS] = library_scans, [CMD_SHOW] = cmd_show,
	[CMD_SUBSCRIBE] = cmd_subscribe, [CMD_CONFIG] = cmd_config,
	[CMD_NOTE] = library_note, [CMD_TAG] = library_tag, [CMD_RM] = library_rm,
	[CMD_RESOLVE] = resolve_request, [CMD_TEST_SHOT] = cmd_rig, [CMD_LIVE] = cmd_rig,
};

void protocol_line(void *user, struct client *c, const char *line, size_t len)
{
	struct swatchd *d = user;
	struct proto_req req;
	enum proto_errc code;
	struct sw_err err = { 0 };
	json_t *reply;
	if (proto_parse(line, len, &req, &code, &err)) {
		LOG_D("client #%lu: %s: %s", c->serial, proto_errc_name(code), err.msg);
		reply = proto_reply_error(req.id, code, "%s", err.msg);
	} else {
		LOG_D("client #%lu: %s", c->serial, proto_cmd_name(req.cmd));
		reply = handlers[req.cmd](d, c, &req);
	}
	if (reply) {
		server_send(c, reply);
		/* A started job announces its state after the reply, so the requester reads the
		 * reply (with the scan id) first. */
		if ((req.cmd == CMD_SCAN || req.cmd == CMD_CALIBRATE) &&
		    json_is_true(json_object_get(reply, "ok")))
			control_state_event(d);
		json_decref(reply);
	}
	proto_req_free(&req);
}
