/* swatch-lights-off: switches every light off and exits; for swatchd.service's ExecStopPost,
 * so the lights are off however the daemon ended. Reads the same config as swatchd
 * (-c FILE, -o section.key=value). Exit status 0 when the lights are off. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>

#include "base/config.h"
#include "base/log.h"
#include "rig/rig.h"

static void usage(FILE *f)
{
	fprintf(f, "usage: swatch-lights-off [-c FILE] [-o section.key=value]...\n"
		   "Switches every light of the rig described by FILE (swatchd's config) off.\n");
}

int main(int argc, char **argv)
{
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	const char *file = NULL;
	int c;
	sw_log_init(SW_LOG_AUTO, SW_LOG_WARN, "swatch-lights-off");
	/* overrides apply after the file, whatever their order on the command line */
	while ((c = getopt(argc, argv, "c:o:h")) != -1) {
		if (c == 'c') {
			file = optarg;
		} else if (c == 'h') {
			usage(stdout);
			cfg_free(cfg);
			return 0;
		} else if (c != 'o') {
			usage(stderr);
			cfg_free(cfg);
			return 2;
		}
	}
	if (optind != argc) {
		usage(stderr);
		cfg_free(cfg);
		return 2;
	}
	if (file && cfg_load_file(cfg, file, &err))
		goto fail;
	optind = 1;
	while ((c = getopt(argc, argv, "c:o:h")) != -1)
		if (c == 'o' && cfg_override(cfg, optarg, &err))
			goto fail;

	struct lights l;
	if (lights_open(&l, cfg, NULL, &err))
		goto fail;
	if (lights_all_off(&l, &err)) {
		lights_close(&l);
		goto fail;
	}
	lights_close(&l);
	cfg_free(cfg);
	return 0;
fail:
	fprintf(stderr, "swatch-lights-off: %s\n", err.msg);
	cfg_free(cfg);
	return 1;
}
