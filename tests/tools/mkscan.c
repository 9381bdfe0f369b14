/* mkscan.c: writes a small synthetic scan folder for integration tests (tests/lib/synthscan).
 * mkscan -o DIR [-w W] [-h H] [-n LIGHTS] [--no-dark] [--perforated] [--clean] [--8bit]
 *        [--dead K] [--saturate K] [--shift K:PX] [--no-lights] */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "synthscan.h"

int main(int argc, char **argv)
{
	struct tscan_opts o;
	tscan_opts_default(&o);
	const char *out = NULL;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (!strcmp(a, "-o") && v)
			out = argv[++i];
		else if (!strcmp(a, "-w") && v)
			o.w = atoi(argv[++i]);
		else if (!strcmp(a, "-h") && v)
			o.h = atoi(argv[++i]);
		else if (!strcmp(a, "-n") && v)
			o.nlights = atoi(argv[++i]);
		else if (!strcmp(a, "--no-dark"))
			o.dark = 0;
		else if (!strcmp(a, "--perforated"))
			o.perforated = 1;
		else if (!strcmp(a, "--clean"))
			o.clean = 1;
		else if (!strcmp(a, "--no-lights"))
			o.no_lights = 1;
		else if (!strcmp(a, "--8bit"))
			o.bits = 8;
		else if (!strcmp(a, "--dead") && v)
			o.dead_light = atoi(argv[++i]);
		else if (!strcmp(a, "--saturate") && v)
			o.saturate_light = atoi(argv[++i]);
		else if (!strcmp(a, "--shift") && v && sscanf(argv[i + 1], "%d:%d", &o.shift_light, &o.shift_px) == 2)
			i++;
		else {
			fprintf(stderr, "mkscan: bad argument '%s'\n", a);
			return 2;
		}
	}
	if (!out) {
		fprintf(stderr, "usage: mkscan -o DIR [options]\n");
		return 2;
	}
	struct sw_err err;
	if (tscan_write(out, &o, &err)) {
		fprintf(stderr, "mkscan: %s\n", err.msg);
		return 1;
	}
	return 0;
}
