/* proto.h: the swatchd socket protocol, shared by the daemon and swatchctl: the version,
 * command names, error codes, line limit, and the parsing and checking of one request line
 * (JSON Lines: one object per line). docs/PROTOCOL.md is its documentation; a change here
 * changes that document, and PROTO_VERSION when it breaks what an older client relies on (new
 * commands and fields do not: clients learn the commands from `version`). */
#ifndef SW_PROTO_H
#define SW_PROTO_H

#include <jansson.h>
#include <stddef.h>

#include "base/err.h"

#define PROTO_VERSION 1
#define PROTO_MAX_LINE 65536      /* default longest line, in bytes, newline excluded */
#define PROTO_NOTE_MAX 4096       /* longest `note` text, in bytes */
#define PROTO_DEFAULT_SOCKET "/run/swatchd/swatchd.sock"

enum proto_cmd {
	CMD_VERSION, CMD_STATUS, CMD_SCAN, CMD_CALIBRATE, CMD_CANCEL, CMD_CONTINUE, CMD_LIGHTS,
	CMD_SCANS, CMD_SHOW, CMD_SUBSCRIBE, CMD_CONFIG,
	CMD_NOTE, CMD_TAG, CMD_RM, CMD_RESOLVE, CMD_TEST_SHOT, CMD_LIVE,
	CMD__COUNT
};

enum proto_errc {
	PE_BAD_JSON,        /* the line is not JSON */
	PE_BAD_REQUEST,     /* not an object, no id, no cmd, or a field of the wrong type */
	PE_BAD_VERSION,     /* "v" is not PROTO_VERSION */
	PE_UNKNOWN_COMMAND, /* cmd names no command */
	PE_LINE_TOO_LONG,   /* the line exceeded socket.max_line and was discarded */
	PE_BAD_ARGUMENT,    /* an argument is unknown, missing or out of range */
	PE_BAD_LABEL,       /* a scan label with characters other than [A-Za-z0-9._-] etc. */
	PE_BUSY,            /* a scan or calibration is running */
	PE_NOT_RUNNING,     /* cancel with nothing running */
	PE_NOT_WAITING,     /* continue while no scan waits for the operator */
	PE_NOT_FOUND,       /* show: no such scan */
	PE_RIG,             /* the rig (lights, camera) is unavailable or failed */
	PE_IO,              /* the daemon could not create or read a scan folder */
	PE_DENIED,          /* the peer is not in socket.allow_users / socket.allow_groups */
	PE_TOO_MANY_CLIENTS,/* socket.max_clients are connected */
	PE_SHUTTING_DOWN,   /* the daemon is stopping */
	PE_INTERNAL,
	PE__COUNT
};

const char *proto_cmd_name(enum proto_cmd c);
/* The command named name, or -1. */
int proto_cmd_lookup(const char *name);
const char *proto_errc_name(enum proto_errc e);
/* The code named name, or -1. */
int proto_errc_lookup(const char *name);

/* A parsed request. root and id are owned (id is NULL when the request had none usable). */
struct proto_req {
	json_t *root;
	json_t *id;
	enum proto_cmd cmd;
};

/* Parses and checks one request line (no newline): JSON object, "id" (integer or string),
 * "cmd" (a known command), optional "v" (must be PROTO_VERSION), and the command's arguments
 * (names, types, ranges; labels through scan_label_ok). Returns 0 with req filled, or -1 with
 * *code and err set; req->id then holds the id if one was readable, for the error reply (the
 * caller calls proto_req_free either way). */
int proto_parse(const char *line, size_t len, struct proto_req *req, enum proto_errc *code,
		struct sw_err *err);
void proto_req_free(struct proto_req *req);

/* 1 when id names a scan folder: 1..127 of [A-Za-z0-9._-], not starting with '.'. */
int proto_scan_id_ok(const char *id);
/* 1 when s is a UTC time or a prefix of one at a field boundary, as `scans` "since" takes it:
 * YYYY, YYYY-MM, YYYY-MM-DD, YYYY-MM-DDTHH, ...:MM, ...:SS, ...Z. */
int proto_since_ok(const char *s);
/* 1 when s is a status a scan.json records (docs/SCAN-FORMAT.md). */
int proto_scan_status_ok(const char *s);

/* {"id": id, "ok": true} (id may be NULL: JSON null). New reference. */
json_t *proto_reply_ok(const json_t *id);
/* {"id": id, "ok": false, "error": {"code": ..., "message": ...}}. */
json_t *proto_reply_error(const json_t *id, enum proto_errc code, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
/* {"event": name}. */
json_t *proto_event(const char *name);
/* Compact JSON plus "\n", malloc'd; *len its length. NULL when j cannot be encoded. */
char *proto_encode(const json_t *j, size_t *len);

#endif
