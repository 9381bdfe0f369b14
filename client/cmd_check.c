/* cmd_check.c: `swatch check`: the leave-one-light-out relighting check of a scan folder,
 * writing check.json and the contact sheet check.png. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <limits.h>
#include <string.h>

#include "commands.h"
#include "render/check.h"
#include "scan/scan.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch check SCANDIR [-o DIR] [--calib calib.json] [--flag-db DB] [--thumb PX]\n"
		"\n"
		"Leave one light out: for each light k, solves normals and albedo from the other\n"
		"lights, renders frame k from them (Lambert, the lights as calibrated) and compares\n"
		"it with the captured frame k inside the swatch. Writes DIR/check.json (RMSE and PSNR\n"
		"per light, flagged lights) and DIR/check.png (captured | predicted | difference x 4\n"
		"per light, flagged rows framed in red). DIR defaults to SCANDIR/check.\n"
		"\n"
		"  -o DIR          output folder\n"
		"  --calib FILE    light directions from a calib.json (when scan.json has no lights;\n"
		"                  default: the scan's calibration, else SCANDIR/calib.json, else\n"
		"                  the chrome sphere)\n"
		"  --threads N     solver threads (default: every core)\n"
		"  --flag-db DB    flag a light this many dB below the median (default %.0f)\n"
		"  --thumb PX      contact sheet thumbnail width (default 320)\n"
		"  --strict        exit 1 when a light is flagged\n"
		"  -q, --quiet     print nothing on success\n"
		"\n"
		"Exit status: 0 when the check ran (flags are in check.json), 1 on failure (or a\n"
		"flagged light with --strict), 2 usage.\n",
		CHECK_FLAG_DB);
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
	if (check_scan(dir, out, &o, &res, NULL, &err)) {
		fprintf(stderr, "swatch check: %s\n", err.msg);
		return 1;
	}
	if (!quiet) {
		for (int k = 0; k < res.n; k++)
			printf("light %2d  rmse %.5f  psnr %6.2f dB%s\n", res.lights[k].index,
			       res.lights[k].rmse, res.lights[k].psnr,
			       res.lights[k].flagged ? "  FLAGGED" : "");
		printf("median %.2f dB (%.2f dB without light %d); %d flagged; wrote %s/check.json "
		       "and check.png (%.2f s)\n", res.median_psnr, res.recheck_psnr,
		       res.lights[res.worst].index, res.nflagged, out, res.seconds);
	}
	if (res.nflagged && strict) {
		fprintf(stderr, "swatch check: %d light(s) flagged\n", res.nflagged);
		return 1;
	}
	return 0;
}
