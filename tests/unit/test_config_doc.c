/* test_config_doc.c: config/swatchd.conf documents every key of the schema (config_keys.c),
 * in its section, with the schema's default, and nothing that is not in the schema; every
 * file under config/rigs/ loads. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <ctype.h>
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/config.h"

static char src[4096];

static void test_every_key_documented(void **state)
{
	(void)state;
	char path[4200];
	snprintf(path, sizeof path, "%s/config/swatchd.conf", src);
	FILE *f = fopen(path, "r");
	if (!f)
		fail_msg("cannot open %s", path);
	int nkeys = 0;
	while (cfg_keys[nkeys].name)
		nkeys++;
	int *seen = calloc((size_t)nkeys, sizeof *seen);
	char line[1024], section[64] = "";
	int lineno = 0, errors = 0;
	while (fgets(line, sizeof line, f)) {
		lineno++;
		line[strcspn(line, "\r\n")] = '\0';
		if (line[0] == '[') {
			char *end = strchr(line, ']');
			assert_non_null(end);
			snprintf(section, sizeof section, "%.*s", (int)(end - line - 1), line + 1);
			continue;
		}
		/* A key line: "#key = value" (documented default) or "key = value". */
		const char *p = line[0] == '#' ? line + 1 : line;
		size_t n = 0;
		while (islower((unsigned char)p[n]) || isdigit((unsigned char)p[n]) || p[n] == '_')
			n++;
		if (n == 0 || p[n] != ' ' || p[n + 1] != '=')
			continue;
		char name[160];
		snprintf(name, sizeof name, "%s.%.*s", section, (int)n, p);
		const char *value = p + n + 2;
		while (*value == ' ')
			value++;
		int k = 0;
		while (cfg_keys[k].name && strcmp(cfg_keys[k].name, name))
			k++;
		if (!cfg_keys[k].name) {
			fprintf(stderr, "swatchd.conf:%d: '%s' is not in the schema\n", lineno, name);
			errors++;
			continue;
		}
		if (seen[k]++) {
			fprintf(stderr, "swatchd.conf:%d: '%s' documented twice\n", lineno, name);
			errors++;
		}
		if (line[0] == '#' && strcmp(value, cfg_keys[k].def)) {
			fprintf(stderr, "swatchd.conf:%d: '%s' shows default '%s', the schema says '%s'\n",
				lineno, name, value, cfg_keys[k].def);
			errors++;
		}
	}
	fclose(f);
	for (int k = 0; k < nkeys; k++)
		if (!seen[k]) {
			fprintf(stderr, "swatchd.conf: '%s' (%s) is not documented\n", cfg_keys[k].name,
				cfg_keys[k].help);
			errors++;
		}
	free(seen);
	assert_int_equal(errors, 0);
	/* And the file itself loads. */
	struct sw_config *cfg = cfg_new();
	struct sw_err err;
	if (cfg_load_file(cfg, path, &err))
		fail_msg("%s", err.msg);
	cfg_free(cfg);
}

static void test_rig_files_load(void **state)
{
	(void)state;
	char dir[4200];
	snprintf(dir, sizeof dir, "%s/config/rigs", src);
	DIR *d = opendir(dir);
	assert_non_null(d);
	struct dirent *de;
	int n = 0;
	while ((de = readdir(d))) {
		size_t len = strlen(de->d_name);
		if (len < 6 || strcmp(de->d_name + len - 5, ".conf"))
			continue;
		char path[4500];
		snprintf(path, sizeof path, "%s/%s", dir, de->d_name);
		struct sw_config *cfg = cfg_new();
		struct sw_err err;
		if (cfg_load_file(cfg, path, &err))
			fail_msg("%s", err.msg);
		cfg_free(cfg);
		n++;
	}
	closedir(d);
	assert_true(n >= 1);
}

int main(void)
{
	const char *s = getenv("SWATCH_SRC");
	snprintf(src, sizeof src, "%s", s && *s ? s : ".");
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_every_key_documented),
		cmocka_unit_test(test_rig_files_load),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
