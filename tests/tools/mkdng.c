/* mkdng.c: writes a tiny DNG (tests/lib/dngwrite): one uncompressed Bayer image LibRaw reads.
 * mkdng -o FILE [-w W] [-h H] [-b 8|12|16] [--big-endian] [--cfa RGGB|BGGR|GRBG|GBRG]
 *       [--black N] [--white N] [--level L (a flat grey, 0..1; default a textured scene)] */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dngwrite.h"

int main(int argc, char **argv)
{
	struct dng_opts o;
	dng_opts_default(&o);
	const char *out = NULL;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (!strcmp(a, "-o") && v)
			out = argv[++i];
		else if (!strcmp(a, "-w") && v)
			o.w = atoi(argv[++i]);
		else if (!strcmp(a, "-h") && v)
			o.h = atoi(argv[++i]);
		else if (!strcmp(a, "-b") && v)
			o.bits = atoi(argv[++i]);
		else if (!strcmp(a, "--big-endian"))
			o.big_endian = 1;
		else if (!strcmp(a, "--cfa") && v && strlen(v) == 4)
			snprintf(o.cfa, sizeof o.cfa, "%s", argv[++i]);
		else if (!strcmp(a, "--black") && v)
			o.black = (unsigned)strtoul(argv[++i], NULL, 10);
		else if (!strcmp(a, "--white") && v)
			o.white = (unsigned)strtoul(argv[++i], NULL, 10);
		else if (!strcmp(a, "--level") && v)
			o.level = atof(argv[++i]);
		else {
			fprintf(stderr, "usage: mkdng -o FILE [-w W] [-h H] [-b 8|12|16] [--big-endian] [--cfa RGGB]\n"
					"             [--black N] [--white N] [--level L]\n");
			return 2;
		}
	}
	if (!out) {
		fprintf(stderr, "mkdng: -o FILE is required\n");
		return 2;
	}
	struct sw_err err;
	if (dng_write(out, &o, &err)) {
		fprintf(stderr, "mkdng: %s\n", err.msg);
		return 1;
	}
	return 0;
}
