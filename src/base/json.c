/* json.c: loading and atomically writing JSON documents. */
#include "base/json.h"

#include <stdlib.h>
#include <string.h>

#include "base/fs.h"

int sw_json_load(const char *path, json_t **out, struct sw_err *err)
{
	char *text;
	size_t len;
	if (sw_read_file(path, 16u << 20, &text, &len, err))
		return -1;
	json_error_t je;
	json_t *j = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
	free(text);
	if (!j)
		return sw_err_set(err, "%s:%d:%d: %s", path, je.line, je.column, je.text);
	*out = j;
	return 0;
}

int sw_json_write_atomic(const char *path, const json_t *j, struct sw_err *err)
{
	char *text = json_dumps(j, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(9));
	if (!text)
		return sw_err_set(err, "%s: cannot encode JSON", path);
	size_t n = strlen(text);
	char *buf = malloc(n + 2);
	if (!buf) {
		free(text);
		return sw_err_set(err, "%s: out of memory", path);
	}
	memcpy(buf, text, n);
	buf[n] = '\n';
	free(text);
	int rc = sw_write_file_atomic(path, buf, n + 1, err);
	free(buf);
	return rc;
}

int sw_json_numbers(const json_t *j, double *out, size_t n)
{
	if (!json_is_array(j) || json_array_size(j) != n)
		return -1;
	for (size_t i = 0; i < n; i++) {
		const json_t *v = json_array_get(j, i);
		if (!json_is_number(v))
			return -1;
		out[i] = json_number_value(v);
	}
	return 0;
}

json_t *sw_json_vec(const double *v, size_t n)
{
	json_t *a = json_array();
	for (size_t i = 0; i < n; i++)
		json_array_append_new(a, json_real(v[i]));
	return a;
}
