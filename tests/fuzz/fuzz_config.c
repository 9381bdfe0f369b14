/* fuzz_config.c: libFuzzer target for the configuration parser (INI text + -o overrides). */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "base/config.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char *text = malloc(size + 1);
	if (!text)
		return 0;
	memcpy(text, data, size);
	text[size] = '\0';
	struct sw_config *cfg = cfg_new();
	struct sw_err err;
	cfg_load_string(cfg, text, "fuzz.conf", &err);
	/* Every line again as an override. */
	for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n"))
		cfg_override(cfg, line, &err);
	json_decref(cfg_to_json(cfg));
	cfg_free(cfg);
	free(text);
	return 0;
}
