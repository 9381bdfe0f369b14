/* test_proto.c: request parsing and checking (protocol/proto.h): malformed JSON, missing id,
 * unknown commands, versions, argument types, labels, replies and encoding. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdlib.h>
#include <string.h>

#include "protocol/proto.h"

static enum proto_errc parse_fails(const char *line)
{
	struct proto_req r;
	enum proto_errc code = PE__COUNT;
	struct sw_err err = { 0 };
	if (proto_parse(line, strlen(line), &r, &code, &err) == 0)
		fail_msg("'%s' was accepted", line);
	assert_true(err.msg[0] != '\0');
	proto_req_free(&r);
	return code;
}

static void parse_ok(const char *line, enum proto_cmd cmd)
{
	struct proto_req r;
	enum proto_errc code;
	struct sw_err err = { 0 };
	if (proto_parse(line, strlen(line), &r, &code, &err))
		fail_msg("'%s' refused: %s: %s", line, proto_errc_name(code), err.msg);
	assert_int_equal(r.cmd, cmd);
	assert_non_null(r.id);
	proto_req_free(&r);
}

static void test_malformed(void **state)
{
	(void)state;
	assert_int_equal(parse_fails("nonsense"), PE_BAD_JSON);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"status\""), PE_BAD_JSON);
	assert_int_equal(parse_fails("{\"id\": 1, \"id\": 2, \"cmd\": \"status\"}"), PE_BAD_JSON);
	assert_int_equal(parse_fails(""), PE_BAD_JSON);
	assert_int_equal(parse_fails("[1, 2]"), PE_BAD_REQUEST);
	assert_int_equal(parse_fails("\"status\""), PE_BAD_JSON); /* a bare value is not a document */
}

static void test_id(void **state)
{
	(void)state;
	assert_int_equal(parse_fails("{\"cmd\": \"status\"}"), PE_BAD_REQUEST);
	assert_int_equal(parse_fails("{\"id\": [1], \"cmd\": \"status\"}"), PE_BAD_REQUEST);
	assert_int_equal(parse_fails("{\"id\": 1.5, \"cmd\": \"status\"}"), PE_BAD_REQUEST);
	parse_ok("{\"id\": 7, \"cmd\": \"status\"}", CMD_STATUS);
	parse_ok("{\"id\": \"abc\", \"cmd\": \"status\"}", CMD_STATUS);
	/* The id survives a failure for the error reply. */
	struct proto_req r;
	enum proto_errc code;
	struct sw_err err;
	const char *l = "{\"id\": 9, \"cmd\": \"frobnicate\"}";
	assert_int_equal(proto_parse(l, strlen(l), &r, &code, &err), -1);
	assert_int_equal(code, PE_UNKNOWN_COMMAND);
	assert_int_equal(json_integer_value(r.id), 9);
	json_t *reply = proto_reply_error(r.id, code, "%s", err.msg);
	assert_int_equal(json_integer_value(json_object_get(reply, "id")), 9);
	assert_true(json_is_false(json_object_get(reply, "ok")));
	assert_string_equal(json_string_value(json_object_get(json_object_get(reply, "error"), "code")),
			    "unknown_command");
	json_decref(reply);
	proto_req_free(&r);
}

static void test_commands(void **state)
{
	(void)state;
	assert_int_equal(parse_fails("{\"id\": 1}"), PE_BAD_REQUEST);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": 3}"), PE_BAD_REQUEST);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"nope\"}"), PE_UNKNOWN_COMMAND);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"STATUS\"}"), PE_UNKNOWN_COMMAND);
	for (int i = 0; i < CMD__COUNT; i++) {
		assert_int_equal(proto_cmd_lookup(proto_cmd_name((enum proto_cmd)i)), i);
		if (i == CMD_SHOW || i == CMD_LIGHTS || i == CMD_NOTE || i == CMD_TAG || i == CMD_RM || i == CMD_RESOLVE)
			continue; /* required arguments */
		char line[128];
		snprintf(line, sizeof line, "{\"id\": 1, \"cmd\": \"%s\"}", proto_cmd_name((enum proto_cmd)i));
		parse_ok(line, (enum proto_cmd)i);
	}
	for (int i = 0; i < PE__COUNT; i++)
		assert_int_equal(proto_errc_lookup(proto_errc_name((enum proto_errc)i)), i);
}

static void test_version(void **state)
{
	(void)state;
	parse_ok("{\"id\": 1, \"v\": 1, \"cmd\": \"status\"}", CMD_STATUS);
	assert_int_equal(parse_fails("{\"id\": 1, \"v\": 2, \"cmd\": \"status\"}"), PE_BAD_VERSION);
	assert_int_equal(parse_fails("{\"id\": 1, \"v\": \"1\", \"cmd\": \"status\"}"), PE_BAD_VERSION);
}

static void test_arguments(void **state)
{
	(void)state;
	parse_ok("{\"id\": 1, \"cmd\": \"scan\", \"label\": \"linen-2.b_x\", \"perforated\": true}", CMD_SCAN);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"scan\", \"colour\": \"red\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"scan\", \"perforated\": 1}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"scan\", \"label\": 5}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"status\", \"label\": \"x\"}"), PE_BAD_ARGUMENT);
	parse_ok("{\"id\": 1, \"cmd\": \"lights\", \"light\": 3}", CMD_LIGHTS);
	parse_ok("{\"id\": 1, \"cmd\": \"lights\", \"off\": true}", CMD_LIGHTS);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"lights\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"lights\", \"light\": -1}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"lights\", \"light\": 1, \"off\": true}"), PE_BAD_ARGUMENT);
	parse_ok("{\"id\": 1, \"cmd\": \"show\", \"scan\": \"2026-12-13T19-40-00-linen\"}", CMD_SHOW);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"show\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"show\", \"scan\": \"../etc\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"show\", \"scan\": \"a/b\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"show\", \"scan\": \"..\"}"), PE_BAD_ARGUMENT);
}

static void test_labels(void **state)
{
	(void)state;
	static const char *const bad[] = {
		"a/b", "..", "../x", ".hidden", "", "sp ace", "tab\\t", "nl\\n", "\\u00e9t\\u00e9",
		"semi;colon", "back\\\\slash", "x\\u0000y",
		"01234567890123456789012345678901234567890123456789012345678901234", /* 65 */
	};
	for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
		char line[256];
		snprintf(line, sizeof line, "{\"id\": 1, \"cmd\": \"scan\", \"label\": \"%s\"}", bad[i]);
		enum proto_errc c = parse_fails(line);
		if (c != PE_BAD_LABEL && c != PE_BAD_JSON)
			fail_msg("label '%s': %s", bad[i], proto_errc_name(c));
	}
	parse_ok("{\"id\": 1, \"cmd\": \"scan\", \"label\": "
		 "\"0123456789012345678901234567890123456789012345678901234567890123\"}", CMD_SCAN);
	parse_ok("{\"id\": 1, \"cmd\": \"scan\", \"label\": \"a..b\"}", CMD_SCAN);
	assert_true(proto_scan_id_ok("2026-12-13T19-40-00-linen"));
	assert_false(proto_scan_id_ok("a/b"));
	assert_false(proto_scan_id_ok(".."));
}

/* The scan library's commands: ids, filters, tags as arrays of label-like strings. */
static void test_library(void **state)
{
	(void)state;
	parse_ok("{\"id\": 1, \"cmd\": \"scans\", \"label\": \"lin*\", \"since\": \"2026-12\", \"status\": \"done\"}", CMD_SCANS);
	parse_ok("{\"id\": 1, \"cmd\": \"scans\", \"since\": \"2026-12-13T19:40:00Z\", \"tag\": \"a\"}", CMD_SCANS);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"scans\", \"since\": \"yesterday\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"scans\", \"since\": \"2026-1\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"scans\", \"status\": \"ok\"}"), PE_BAD_ARGUMENT);
	assert_true(proto_since_ok("2026") && proto_since_ok("2026-12-13T19") && !proto_since_ok("2026-12-13T19:4"));
	assert_true(!proto_since_ok("2026-12-13T19:40:00Z1") && !proto_since_ok(""));
	parse_ok("{\"id\": 1, \"cmd\": \"note\", \"scan\": \"x\", \"text\": \"frayed edge\"}", CMD_NOTE);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"note\", \"scan\": \"x\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"note\", \"scan\": \"../x\", \"text\": \"\"}"), PE_BAD_ARGUMENT);
	parse_ok("{\"id\": 1, \"cmd\": \"tag\", \"scan\": \"x\", \"add\": [\"a\", \"b-2\"], \"remove\": []}", CMD_TAG);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"tag\", \"scan\": \"x\", \"add\": \"a\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"tag\", \"scan\": \"x\", \"add\": [1]}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"tag\", \"scan\": \"x\", \"remove\": [\"a b\"]}"), PE_BAD_ARGUMENT);
	parse_ok("{\"id\": 1, \"cmd\": \"rm\", \"scan\": \"2026-12-13T19-40-00-linen\"}", CMD_RM);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"rm\", \"scan\": \".trash\"}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"rm\"}"), PE_BAD_ARGUMENT);
	parse_ok("{\"id\": 1, \"cmd\": \"test_shot\", \"light\": 2}", CMD_TEST_SHOT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"test_shot\", \"light\": -1}"), PE_BAD_ARGUMENT);
	parse_ok("{\"id\": 1, \"cmd\": \"resolve\", \"scan\": \"x\", \"shadow\": 0.2, \"tile\": false, \"sigma\": 12}", CMD_RESOLVE);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"resolve\", \"scan\": \"x\", \"shadow\": 2}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"resolve\", \"scan\": \"x\", \"sigma\": -1}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"resolve\", \"scan\": \"x\", \"tile\": 1}"), PE_BAD_ARGUMENT);
	assert_int_equal(parse_fails("{\"id\": 1, \"cmd\": \"resolve\", \"scan\": \"x\", \"threads\": 1}"), PE_BAD_ARGUMENT);
}

static void test_encode(void **state)
{
	(void)state;
	json_t *j = proto_reply_ok(NULL);
	json_object_set_new(j, "text", json_string("two\nlines"));
	size_t len;
	char *s = proto_encode(j, &len);
	assert_non_null(s);
	assert_int_equal(len, strlen(s));
	assert_int_equal(s[len - 1], '\n');
	assert_null(memchr(s, '\n', len - 1)); /* one line, whatever the content */
	assert_non_null(strstr(s, "\"id\":null"));
	free(s);
	json_decref(j);
	json_t *e = proto_event("progress");
	assert_string_equal(json_string_value(json_object_get(e, "event")), "progress");
	json_decref(e);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_malformed), cmocka_unit_test(test_id),
		cmocka_unit_test(test_commands),  cmocka_unit_test(test_version),
		cmocka_unit_test(test_arguments), cmocka_unit_test(test_labels),
		cmocka_unit_test(test_encode),    cmocka_unit_test(test_library),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
