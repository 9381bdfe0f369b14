/* cmd_check.c: `swatch check`: the leave-one-light-out relighting check of a scan folder,
 * writing check.json and the contact sheet check.png. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <limits.h>
#include <string.h>

#include "commands.h"
#include "base/fs.h"
#include "pipeline/page.h"
#include "render/check.h"
#include "scan/scan.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch check SCANDIR [-o DIR] [--calib calib.json] [--flag-db DB] [--thumb PX]\n"
		"\n"
		"Leave one light out: for each light k, solves normals and albedo from the other\n"
		"lights (highlights rejected and, on a shiny swatch, normals and albedo from the\n"
		"colour's part orthogonal to white, as the solver does), renders frame k from them\n"
		"(Lambert, with --lobe plus the specular or sheen lobe fitted from those lights,\n"
		"albedo and normals solved again with its share out where they came from the\n"
		"luminance; the lights as calibrated) and compares it with the captured frame k\n"
		"inside the swatch (the scan's mask; without one, where the swatch's relief says it\n"
		"is, as the solver finds it for the tile): RMSE and PSNR (-20 log10 of the RMS error\n"
		"over full scale; higher is better) per light. The worst light also spoils the\n"
		"others' solves, so they are predicted again without it; a light is flagged when it\n"
		"is more than --flag-db below that re-check's median. Prints what was measured, the\n"
		"figures and the flags; writes DIR/check.json (the figures) and DIR/check.png (a row per\n"
		"light of captured | predicted | difference x 4, labelled with the light and its PSNR,\n"
		"the worst in amber, flagged rows in red). DIR defaults to SCANDIR/check; then a\n"
		"SCANDIR/material/index.html (the results page) is written again with the check.\n"
		"\n"
		"  -o DIR          output folder\n"
		"  --calib FILE    light directions from a calib.json (when scan.json has no lights;\n"
		"                  default: the scan's calibration, else SCANDIR/calib.json, else\n"
		"                  the chrome sphere)\n"
		"  --threads N     solver threads (default: every core)\n"
		"  --no-highlights solve without highlight rejection\n"
		"  --lobe          fit the lobe from the other lights and relight with it too\n"
		"  --no-lobe       relight with Lambert alone (the default, as solve.lobe's)\n"
		"  --flag-db DB    flag a light this many dB below the median (default %.0f)\n"
		"  --thumb PX      contact sheet thumbnail width (default 320)\n"
		"  --strict        exit 1 when a light is flagged\n"
		"  -q, --quiet     print nothing on success\n"
		"\n"
		"Exit status: 0 when the check ran (flags are in check.json), 1 on failure (or a\n"
		"flagged light with --strict), 2 usage.\n",
		CHECK_FLAG_DB);
}

/* What the check measured, each light's figures, the worst light and the re-check without
 * it, the flags and what they mean. */
static void print_report(const char *dir, const char *out, const struct check_result *res,
			 json_t *report, double flag_db)
{
	const char *from = json_string_value(json_object_get(report, "lights_from"));
	json_t *cmp = json_object_get(report, "compared");
	const struct check_light *w = &res->lights[res->worst];
	printf("Leave-one-light-out relighting check of %s (light directions from %s).\n"
	       "For each light, normals and albedo are solved from the other %d lights, that light's\n"
	       "frame is predicted from them (Lambert) and compared with its captured frame inside the\n"
	       "swatch%s (%ld pixels; %lld saturated pixels and %lld pixels of the chrome sphere left\n"
	       "out). PSNR = -20 log10(RMS error / full scale), higher is better: 40 dB is an RMS error\n"
	       "of 1%% of full scale, 30 dB 3.2%%, 20 dB 10%%. How high depends on the fabric and the\n"
	       "noise; what matters is a light far below the others.\n\n",
	       dir, from ? from : "?", res->n - 1,
	       json_is_string(json_object_get(cmp, "mask")) ? " mask"
	       : json_object_get(cmp, "swatch_region") ? " its relief shows" : "", res->lights[0].pixels,
	       (long long)json_integer_value(json_object_get(cmp, "excluded_saturated")),
	       (long long)json_integer_value(json_object_get(cmp, "excluded_sphere")));
	int re = res->n >= 5;
	if (re)
		printf("                                    without light %d\n", w->index);
	for (int k = 0; k < res->n; k++) {
		const struct check_light *cl = &res->lights[k];
		printf("light %2d  rmse %.5f  psnr %6.2f dB", cl->index, cl->rmse, cl->psnr);
		if (re && k != res->worst)
			printf("  %6.2f dB", cl->recheck_psnr);
		else if (re)
			printf("         -");
		printf("%s\n", cl->flagged ? "  FLAGGED" : k == res->worst ? "  worst" : "");
	}
	printf("\nmedian %.2f dB over the %d lights; the worst is light %d at %.2f dB (%.2f dB below).\n",
	       res->median_psnr, res->n, w->index, w->psnr, res->median_psnr - w->psnr);
	if (res->n >= 5)
		printf("A bad frame also spoils every other light's solve, so each other light was predicted\n"
		       "again without light %d (from %d lights): median %.2f dB. A light is flagged when it\n"
		       "is more than %.1f dB below that, under %.2f dB (light %d by its first figure, the\n"
		       "others by their figure without it).\n",
		       w->index, res->n - 2, res->recheck_psnr, flag_db, res->recheck_psnr - flag_db,
		       w->index);
	else
		printf("A light is flagged when it is more than %.1f dB below the median, under %.2f dB\n"
		       "(with %d lights there is no re-check without the worst).\n",
		       flag_db, res->recheck_psnr - flag_db, res->n);
	if (!res->nflagged) {
		printf("No light flagged: every light's frame agrees with what the others predict.\n");
	} else {
		printf("%d flagged:", res->nflagged);
		for (int k = 0; k < res->n; k++)
			if (res->lights[k].flagged)
				printf(" light %d (%.2f dB)", res->lights[k].index, res->lights[k].psnr);
		printf(".\nA flagged light's frame disagrees with the others: the swatch moved, the light's\n"
		       "direction or intensity in the calibration is wrong, the frame is another light's,\n"
		       "or the fabric is shiny (Lambert does not predict highlights).\n");
	}
	json_t *warn = json_object_get(report, "warnings");
	for (size_t i = 0; i < json_array_size(warn); i++)
		printf("warning: %s\n", json_string_value(json_array_get(warn, i)));
	printf("Wrote %s/check.json and %s/check.png\n"
	       "(a row per light: captured | predicted | difference x 4) in %.2f s.\n", out, out,
	       res->seconds);
}

int cmd_check(int argc, char **argv)
{
	static const struct option longopts[] = {
		{ "help", no_argument, NULL, 'h' },
		{ "quiet", no_argument, NULL, 'q' },
		{ "flag-db", required_argument, NULL, 'f' },
		{ "thumb", required_argument, NULL, 't' },
		{ "strict", no_argument, NULL, 's' },
		{ "calib", required_argument, NULL, 'c' },
		{ "threads", required_argument, NULL, 'j' },
		{ "no-highlights", no_argument, NULL, 'H' },
		{ "no-lobe", no_argument, NULL, 'L' },
		{ "lobe", no_argument, NULL, 'l' },
		{ NULL, 0, NULL, 0 },
	};
	const char *outdir = NULL;
	struct check_scan_opts o;
	memset(&o, 0, sizeof o);
	double flag_db = CHECK_FLAG_DB;
	int thumb = 320, quiet = 0, strict = 0, c;
	char *end;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, "ho:q", longopts, NULL)) != -1) {
		switch (c) {
		case 'h':
			usage(stdout);
			return 0;
		case 'o':
			outdir = optarg;
			break;
		case 'q':
			quiet = 1;
			break;
		case 's':
			strict = 1;
			break;
		case 'c':
			o.calib = optarg;
			break;
		case 'H':
			o.no_highlights = 1;
			break;
		case 'L':
			o.no_lobe = 1;
			break;
		case 'l':
			o.lobe = 1;
			break;
		case 'j':
			o.threads = (int)strtol(optarg, &end, 10);
			if (*end || o.threads < 0 || o.threads > 256) {
				fprintf(stderr, "swatch check: --threads wants 0..256, not '%s'\n", optarg);
				return 2;
			}
			break;
		case 'f':
			flag_db = strtod(optarg, &end);
			if (*end || !(flag_db > 0)) {
				fprintf(stderr, "swatch check: --flag-db wants a number > 0, not '%s'\n", optarg);
				return 2;
			}
			break;
		case 't':
			thumb = (int)strtol(optarg, &end, 10);
			if (*end || thumb < 16 || thumb > 4096) {
				fprintf(stderr, "swatch check: --thumb wants 16..4096, not '%s'\n", optarg);
				return 2;
			}
			break;
		default:
			fprintf(stderr, "swatch check: unknown or incomplete option '%s'\n", argv[optind - 1]);
			usage(stderr);
			return 2;
		}
	}
	if (optind != argc - 1) {
		fprintf(stderr, "swatch check: give one SCANDIR\n");
		usage(stderr);
		return 2;
	}
	const char *dir = argv[optind];
	char out[PATH_MAX];
	snprintf(out, sizeof out, outdir ? "%s" : "%s/check", outdir ? outdir : dir);
	o.flag_db = flag_db;
	o.thumb = thumb;
	struct sw_err err = { 0 };
	struct check_result res;
	json_t *report = NULL;
	if (check_scan(dir, out, &o, &res, quiet ? NULL : &report, &err)) {
		fprintf(stderr, "swatch check: %s\n", err.msg);
		return 1;
	}
	if (!quiet) {
		print_report(dir, out, &res, report, flag_db);
		json_decref(report);
	}
	/* the scan's results page shows the check: written again (the default folder only) */
	char mat[PATH_MAX], mj[PATH_MAX];
	snprintf(mat, sizeof mat, "%s/material", dir);
	snprintf(mj, sizeof mj, "%s/material.json", mat);
	if (!outdir && sw_exists(mj)) {
		if (page_write(mat, NULL, dir, &err))
			fprintf(stderr, "swatch check: the results page: %s\n", err.msg);
		else if (!quiet)
			printf("results page: %s/index.html\n", mat);
	}
	if (res.nflagged && strict) {
		fprintf(stderr, "swatch check: %d light(s) flagged\n", res.nflagged);
		return 1;
	}
	return 0;
}
