/* cmd_solve.c: `swatch solve SCANDIR [-o DIR] [--calib calib.json] [options]`: the whole solve
 * of a scan folder into its material folder (solve_scan); `swatch solve --all DIR [--failed]
 * [--jobs N]`: every scan folder in DIR (solve_all.h). */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "args.h"
#include "commands.h"
#include "solve_all.h"
#include "maps/material.h"
#include "pipeline/pipeline.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch solve SCANDIR [-o DIR] [--calib calib.json] [options]\n"
		"       swatch solve --all DIR [--failed] [--jobs N] [options]\n"
		"  --all                  DIR holds scan folders: solve each (hidden ones skipped),\n"
		"                         its new material replacing the old once whole; a progress\n"
		"                         bar on a terminal, then a summary of what failed and why\n"
		"  --failed               with --all: only scans without a whole material (none,\n"
		"                         or no material.json: a solve that failed or never ran)\n"
		"  --jobs N               with --all: N scans at a time (default 1); the cores are\n"
		"                         shared among them unless --threads is given\n"
		"  -o, --out DIR          material folder (default SCANDIR/material)\n"
		"  --calib FILE           a calib.json to use when scan.json has no 'lights'\n"
		"                         (default: scan.json's 'calibration', else SCANDIR/calib.json\n"
		"                         as swatch calibrate writes it, else the chrome sphere)\n"
		"  --shadow F             reject samples below F * the pixel's brightest (0.1)\n"
		"  --saturation F         reject samples at or above F of full scale (0.98)\n"
		"  --no-flatten           keep the normals' low frequencies\n"
		"  --no-flatten-albedo    keep the albedo's low frequencies\n"
		"  --sigma PX             flattening Gaussian sigma in pixels (default: from image and weave)\n"
		"  --focal PX             focal length in pixels when scan.json has none\n"
		"  --threads N            solver threads (0: every core)\n"
		"  --no-highlights        keep every sample a pixel can use (no glint rejection, no\n"
		"                         normals from the colour on a shiny swatch)\n"
		"  --lobe                 fit a specular or sheen lobe (material.json 'reflectance',\n"
		"                         the glTF's and MaterialX's specular, anisotropy and sheen,\n"
		"                         specular.png: the specular weight per pixel)\n"
		"  --no-lobe              fit none (the default, solve.lobe)\n"
		"  --no-preview           do not render preview.png\n"
		"  --no-tile              do not make seamless tiles\n"
		"  --tile-size PX         the tile's side in pixels (overrides solve.tile_px and the\n"
		"                         repeat found; the border match still adjusts it a little)\n"
		"  --formats LIST         files of each full-frame map: png (default) or png,exr\n"
		"  --raw-half             develop RAW frames at half size (solve.raw_half): a pixel\n"
		"                         a 2x2 Bayer quad, maps half as wide and high, mm_per_px\n"
		"                         doubled; --sigma, --focal, --tile-size stay full-frame px\n"
		"  --png-bits N           significant bits of the 16-bit PNG maps, 8 to 16 (default 12,\n"
		"                         export.png_bits: within 1/4095 of each map's range)\n"
		"  -q, --quiet            print nothing on success\n");
}

/* The tile's size, the repeat it holds, and its seam and detail kept on every map. */
static void print_tile(json_t *t)
{
	json_t *sz = json_object_get(t, "size_px");
	if (!json_is_array(sz))
		return;
	const char *ch = json_string_value(json_object_get(t, "chosen"));
	const char *holds = !ch ? "?" : !strcmp(ch, "common") ? "the common repeat" : !strcmp(ch, "colour") ? "the colour's repeat"
			    : !strcmp(ch, "size") ? "the size asked for" : "no repeat";
	printf("tile: %lldx%lld px, %s (%s)\n", (long long)json_integer_value(json_array_get(sz, 0)),
	       (long long)json_integer_value(json_array_get(sz, 1)), holds, json_string_value(json_object_get(t, "why")));
	const char *maps[4] = { "albedo", "normal", "alpha", "height" };
	for (int i = 0; i < 4; i++) {
		json_t *s = json_object_get(json_object_get(t, "seam"), maps[i]);
		json_t *d = json_object_get(json_object_get(json_object_get(t, "detail"), maps[i]), "ratio");
		if (!s)
			continue;
		printf("  %-6s seam %.3f, detail kept %.3f\n", maps[i], json_number_value(s), json_number_value(d));
	}
}

int cmd_solve(int argc, char **argv)
{
	static const struct option lo[] = {
		{ "out", required_argument, 0, 'o' }, { "calib", required_argument, 0, 'c' },
		{ "shadow", required_argument, 0, 's' }, { "saturation", required_argument, 0, 'S' },
		{ "no-flatten", no_argument, 0, 'F' }, { "no-flatten-albedo", no_argument, 0, 'A' },
		{ "sigma", required_argument, 0, 'g' }, { "focal", required_argument, 0, 'f' },
		{ "threads", required_argument, 0, 't' }, { "no-preview", no_argument, 0, 'P' },
		{ "no-tile", no_argument, 0, 'T' }, { "quiet", no_argument, 0, 'q' },
		{ "all", no_argument, 0, 'a' }, { "failed", no_argument, 0, 'x' },
		{ "jobs", required_argument, 0, 'j' },
		{ "tile-size", required_argument, 0, 'z' },
		{ "formats", required_argument, 0, 'E' }, { "png-bits", required_argument, 0, 'W' },
		{ "no-highlights", no_argument, 0, 'H' }, { "no-lobe", no_argument, 0, 'L' },
		{ "lobe", no_argument, 0, 'B' }, { "raw-half", no_argument, 0, 'R' },
		{ "help", no_argument, 0, 'h' }, { 0, 0, 0, 0 }
	};
	struct solve_opts o;
	solve_opts_default(&o);
	int quiet = 0, all = 0, failed = 0, jobs = 1, c;
	double v;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:qh", lo, NULL)) != -1) {
		switch (c) {
		case 'o': o.outdir = optarg; break;
		case 'c': o.calib = optarg; break;
		case 's':
			if (arg_number(optarg, 0, 1, &o.shadow))
				goto bad;
			break;
		case 'S':
			if (arg_number(optarg, 0, 1, &o.saturation))
				goto bad;
			break;
		case 'F': o.flatten = 0; break;
		case 'A': o.flatten_albedo = 0; break;
		case 'H': o.highlights = 0; break;
		case 'L': o.lobe = 0; break;
		case 'B': o.lobe = 1; break;
		case 'R': o.raw_half = 1; break;
		case 'g':
			if (arg_number(optarg, 0, 1e5, &o.flatten_sigma))
				goto bad;
			break;
		case 'f':
			if (arg_number(optarg, 0, 1e7, &o.focal_px))
				goto bad;
			break;
		case 't':
			if (arg_number(optarg, 0, 256, &v))
				goto bad;
			o.threads = (int)v;
			break;
		case 'P': o.preview = 0; break;
		case 'T': o.tile = 0; break;
		case 'z':
			if (arg_number(optarg, 4, 100000, &v) || v != (int)v)
				goto bad;
			o.tile_px = (int)v;
			o.tile_mm = 0;
			break;
		case 'E': {
			struct sw_err ferr;
			if (export_formats_parse(optarg, &o.formats, &ferr)) {
				fprintf(stderr, "swatch solve: --formats: %s\n", ferr.msg);
				return 2;
			}
			break;
		}
		case 'W':
			if (arg_number(optarg, 8, 16, &v) || v != (int)v)
				goto bad;
			o.png_bits = (int)v;
			break;
		case 'q': quiet = 1; break;
		case 'a': all = 1; break;
		case 'x': failed = 1; break;
		case 'j':
			if (arg_number(optarg, 1, 64, &v) || v != (int)v)
				goto bad;
			jobs = (int)v;
			break;
		case 'h': usage(stdout); return 0;
		default: usage(stderr); return 2;
		}
	}
	if (optind != argc - 1) {
		fprintf(stderr, "swatch solve: expected one %s\n", all ? "DIR of scan folders" : "SCANDIR");
		usage(stderr);
		return 2;
	}
	if (!all && (failed || jobs != 1)) {
		fprintf(stderr, "swatch solve: --failed and --jobs go with --all\n");
		usage(stderr);
		return 2;
	}
	if (all && o.outdir) {
		fprintf(stderr, "swatch solve: --all writes each scan's own material folder: -o does not apply\n");
		usage(stderr);
		return 2;
	}
	if (all)
		return solve_all(argv[optind], &o, failed, jobs, quiet);
	struct solve_result res;
	struct sw_err err = { { 0 }, 0 };
	if (solve_scan(argv[optind], &o, &res, &err)) {
		fprintf(stderr, "swatch solve: %s\n", err.msg);
		return 1;
	}
	if (!quiet) {
		/* which light directions the solve used, and where they came from */
		const char *from = json_string_value(json_object_get(res.material, "lights_from"));
		json_t *ls = json_object_get(res.material, "lights");
		fprintf(stderr, "swatch solve: light directions from %s%s:\n", from ? from : "?",
			from && strcmp(from, "sphere") == 0 ? " (the chrome sphere in the frames)" : "");
		for (size_t i = 0; i < json_array_size(ls); i++) {
			json_t *d = json_object_get(json_array_get(ls, i), "direction");
			fprintf(stderr, "  light %zu: [%.4f, %.4f, %.4f] intensity %.3f\n", i,
				json_number_value(json_array_get(d, 0)), json_number_value(json_array_get(d, 1)),
				json_number_value(json_array_get(d, 2)),
				json_number_value(json_object_get(json_array_get(ls, i), "intensity")));
		}
		json_t *t = json_object_get(res.material, "timings");
		json_t *r = json_object_get(res.material, "residual");
		printf("%s: scan %s, lights from %s, relative residual median %.4f, %.2f s\n", res.material_dir,
		       json_string_value(json_object_get(res.material, "scan")),
		       json_string_value(json_object_get(res.material, "lights_from")),
		       json_number_value(json_object_get(r, "relative_rms_median")),
		       json_number_value(json_object_get(t, "total")));
		print_tile(json_object_get(res.material, "tile"));
		json_t *w = json_object_get(res.material, "warnings");
		for (size_t i = 0; i < json_array_size(w); i++)
			printf("warning: %s\n", json_string_value(json_array_get(w, i)));
	}
	solve_result_free(&res);
	return 0;
bad:
	fprintf(stderr, "swatch solve: bad value '%s' (see --help)\n", optarg);
	return 2;
}
