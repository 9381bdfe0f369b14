/* cmd_calibrate.c: `swatch calibrate SCANDIR [-o calib.json]`: light directions from the
 * chrome sphere in a scan's frames (calibrate_scan_opts). */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "pipeline/pipeline.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch calibrate SCANDIR [-o calib.json] [--focal PX] [--bead-diameter MM]\n"
		"                   [--light-distance MM]\n"
		"  -o, --out FILE   where to write (default SCANDIR/calib.json)\n"
		"  --focal PX       focal length in pixels when scan.json has none (else orthographic)\n"
		"  --bead-diameter MM  the chrome bead's diameter, both beads' when two are in view\n"
		"                   (default: each rests on the swatch's plane)\n"
		"  --light-distance MM each lamp's distance from the swatch centre (default: where its rays\n"
		"                   from two beads meet, else from the shading of the scan's white card,\n"
		"                   else of the swatch, a perforated one's yarns alone; two beads in\n"
		"                   view take precedence over it)\n"
		"  -q, --quiet      print nothing on success\n");
}

int cmd_calibrate(int argc, char **argv)
{
	static const struct option lo[] = {
		{ "out", required_argument, 0, 'o' }, { "focal", required_argument, 0, 'f' },
		{ "bead-diameter", required_argument, 0, 'b' }, { "light-distance", required_argument, 0, 'd' },
		{ "quiet", no_argument, 0, 'q' }, { "help", no_argument, 0, 'h' }, { 0, 0, 0, 0 }
	};
	struct solve_opts o;
	solve_opts_default(&o);
	const char *out = NULL;
	int quiet = 0, c;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:qh", lo, NULL)) != -1) {
		switch (c) {
		case 'o': out = optarg; break;
		case 'f': {
			char *end;
			o.focal_px = strtod(optarg, &end);
			if (end == optarg || *end || !(o.focal_px > 0)) {
				fprintf(stderr, "swatch calibrate: --focal needs a positive number of pixels\n");
				return 2;
			}
			break;
		}
		case 'b':
		case 'd': {
			char *end;
			double v = strtod(optarg, &end);
			if (end == optarg || *end || !(v > 0)) {
				fprintf(stderr, "swatch calibrate: --%s needs a positive number of millimetres\n",
					c == 'b' ? "bead-diameter" : "light-distance");
				return 2;
			}
			*(c == 'b' ? &o.bead_diameter_mm : &o.light_distance_mm) = v;
			break;
		}
		case 'q': quiet = 1; break;
		case 'h': usage(stdout); return 0;
		default: usage(stderr); return 2;
		}
	}
	if (optind != argc - 1) {
		fprintf(stderr, "swatch calibrate: expected one SCANDIR\n");
		usage(stderr);
		return 2;
	}
	json_t *j;
	struct sw_err err = { { 0 }, 0 };
	if (calibrate_scan_opts(argv[optind], out, &o, &j, &err)) {
		fprintf(stderr, "swatch calibrate: %s\n", err.msg);
		return 1;
	}
	if (!quiet) {
		json_t *sp = json_object_get(j, "sphere");
		json_t *cc = json_object_get(sp, "center");
		printf("sphere (%.2f, %.2f) r %.2f (%s), %s\n", json_number_value(json_array_get(cc, 0)),
		       json_number_value(json_array_get(cc, 1)), json_number_value(json_object_get(sp, "radius")),
		       json_string_value(json_object_get(sp, "from")),
		       json_string_value(json_object_get(j, "projection")));
		json_t *ls = json_object_get(j, "lights");
		for (size_t i = 0; i < json_array_size(ls); i++) {
			json_t *l = json_array_get(ls, i), *d = json_object_get(l, "direction"),
			       *h = json_object_get(l, "highlight");
			printf("light %zu: [%.4f, %.4f, %.4f] highlight (%.2f, %.2f)\n", i,
			       json_number_value(json_array_get(d, 0)), json_number_value(json_array_get(d, 1)),
			       json_number_value(json_array_get(d, 2)), json_number_value(json_array_get(h, 0)),
			       json_number_value(json_array_get(h, 1)));
		}
		json_t *b2 = json_object_get(j, "bead_2");
		if (b2) {
			json_t *c2 = json_object_get(b2, "center");
			printf("second bead (%.2f, %.2f) r %.2f: each lamp where its rays from the two beads meet\n",
			       json_number_value(json_array_get(c2, 0)), json_number_value(json_array_get(c2, 1)),
			       json_number_value(json_object_get(b2, "radius")));
		}
		if (json_object_get(j, "beads_note"))
			printf("beads: %s\n", json_string_value(json_object_get(j, "beads_note")));
		const char *model = json_string_value(json_object_get(j, "model"));
		if (model && !strcmp(model, "point")) {
			printf("point lights (positions from %s, powers from %s), mm in the camera frame:\n",
			       json_string_value(json_object_get(j, "position_from")),
			       json_string_value(json_object_get(j, "power_from")));
			for (size_t i = 0; i < json_array_size(ls); i++) {
				json_t *l = json_array_get(ls, i), *p = json_object_get(l, "position");
				printf("light %zu: at [%.1f, %.1f, %.1f] +- %.1f, power %.3f, irradiance %.3f\n", i,
				       json_number_value(json_array_get(p, 0)), json_number_value(json_array_get(p, 1)),
				       json_number_value(json_array_get(p, 2)),
				       json_number_value(json_object_get(l, "position_sigma_mm")),
				       json_number_value(json_object_get(l, "power")),
				       json_number_value(json_object_get(l, "intensity")));
			}
		}
		if (json_object_get(j, "power_note"))
			printf("powers: %s\n", json_string_value(json_object_get(j, "power_note")));
		if (json_object_get(j, "model_note"))
			printf("note: %s\n", json_string_value(json_object_get(j, "model_note")));
		if (json_object_get(j, "note"))
			printf("note: %s\n", json_string_value(json_object_get(j, "note")));
	}
	json_decref(j);
	return 0;
}
