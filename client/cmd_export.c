/* cmd_export.c: `swatch export MATERIAL -o NAME.glb|NAME.zip`: a material folder packed into
 * one file to send (maps/pack.h): a binary glTF with every texture embedded, or a ZIP of the
 * glTF, the MaterialX document, material.json and their textures. */
#include <getopt.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "args.h"
#include "commands.h"
#include "maps/pack.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch export MATERIAL -o NAME.glb|NAME.zip [--level N]\n"
		"  MATERIAL               a material folder (swatch solve's, with material.gltf)\n"
		"  -o, --out FILE         NAME.glb: one binary glTF, its buffer and every texture\n"
		"                         embedded; NAME.zip: material.gltf, material.mtlx,\n"
		"                         material.json and the textures they name, as in the folder\n"
		"  --level N              the zip's deflate level, 0 (stored) to 9 (default 1)\n"
		"  -q, --quiet            print nothing on success\n");
}

static int ends_with(const char *s, const char *tail)
{
	size_t n = strlen(s), t = strlen(tail);
	return n > t && !strcasecmp(s + n - t, tail);
}

int cmd_export(int argc, char **argv)
{
	static const struct option lo[] = {
		{ "out", required_argument, 0, 'o' }, { "level", required_argument, 0, 'l' },
		{ "quiet", no_argument, 0, 'q' }, { "help", no_argument, 0, 'h' }, { 0, 0, 0, 0 }
	};
	const char *out = NULL;
	int quiet = 0, level = 1, c;
	double v;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:qh", lo, NULL)) != -1) {
		switch (c) {
		case 'o': out = optarg; break;
		case 'l':
			if (arg_number(optarg, 0, 9, &v) || v != (int)v) {
				fprintf(stderr, "swatch export: --level '%s': an integer 0 to 9\n", optarg);
				return 2;
			}
			level = (int)v;
			break;
		case 'q': quiet = 1; break;
		case 'h': usage(stdout); return 0;
		default: usage(stderr); return 2;
		}
	}
	if (optind != argc - 1 || !out) {
		fprintf(stderr, "swatch export: expected one MATERIAL folder and -o FILE\n");
		usage(stderr);
		return 2;
	}
	int glb = ends_with(out, ".glb"), zip = ends_with(out, ".zip");
	if (!glb && !zip) {
		fprintf(stderr, "swatch export: -o %s: the name must end in .glb or .zip (what to write)\n", out);
		return 2;
	}
	struct sw_err err = { { 0 }, 0 };
	if (glb ? pack_glb(argv[optind], out, &err) : pack_zip(argv[optind], out, level, &err)) {
		fprintf(stderr, "swatch export: %s\n", err.msg);
		return 1;
	}
	if (!quiet)
		printf("%s\n", out);
	return 0;
}
