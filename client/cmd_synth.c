/* cmd_synth.c: `swatch synth -o SCANDIR [options]`: a synthetic scan folder with its truth
 * (synth_scan), for tests and the demo. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "args.h"
#include "commands.h"
#include "synth/synth.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch synth -o SCANDIR [options]\n"
		"  -o, --out DIR          the scan folder to write (created)\n"
		"  --weave KIND           plain | twill | knit | burlap (default plain)\n"
		"  --size WxH             frame size (default 768x512)\n"
		"  --lights N             number of lights (default 6)\n"
		"  --seed S               light layout jitter and noise (default 1)\n"
		"  --jpeg                 8-bit sRGB JPEG frames (default 16-bit linear PNG)\n"
		"  --holes                perforated: gaps, backdrop and clean frames (burlap always)\n"
		"  --sphere-corner        the chrome sphere in the top-right corner\n"
		"  --sphere-hint          write the sphere's image circle into scan.json\n"
		"  --no-sphere            leave the chrome sphere out\n"
		"  --white-card           the same rig over a flat white card (a flatfield scan)\n"
		"  --no-mask              no swatch mask in scan.json\n"
		"  --no-dark              no black level and no dark frame\n"
		"  --focal PX             focal length in pixels (default: the width)\n"
		"  --noise SIGMA          sensor noise, fraction of full scale (default 0.002)\n"
		"  --plaid                a plaid colour pattern repeating over 12 threads\n"
		"  --twill-angle DEG      angle of the twill diagonal from the horizontal (default 45)\n"
		"  --pitch PX             thread pitch in pixels\n"
		"  --light-distance MM    distance of the lights from the swatch centre\n"
		"  --mm-per-px MM         scale on the swatch plane (default 0.2)\n");
}

int cmd_synth(int argc, char **argv)
{
	static const struct option lo[] = {
		{ "out", required_argument, 0, 'o' }, { "weave", required_argument, 0, 'W' },
		{ "size", required_argument, 0, 'z' }, { "lights", required_argument, 0, 'n' },
		{ "seed", required_argument, 0, 'S' }, { "jpeg", no_argument, 0, 'j' },
		{ "holes", no_argument, 0, 'H' }, { "sphere-corner", no_argument, 0, 'c' },
		{ "sphere-hint", no_argument, 0, 'i' }, { "no-mask", no_argument, 0, 'm' },
		{ "no-dark", no_argument, 0, 'd' }, { "focal", required_argument, 0, 'f' },
		{ "noise", required_argument, 0, 'N' }, { "plaid", no_argument, 0, 'p' },
		{ "twill-angle", required_argument, 0, 'a' }, { "pitch", required_argument, 0, 'P' },
		{ "light-distance", required_argument, 0, 'D' }, { "mm-per-px", required_argument, 0, 'M' },
		{ "no-sphere", no_argument, 0, 'X' }, { "white-card", no_argument, 0, 'C' }, { "help", no_argument, 0, 'h' }, { 0, 0, 0, 0 }
	};
	struct synth_opts o;
	synth_opts_default(&o);
	const char *out = NULL;
	int c;
	double v;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
		switch (c) {
		case 'o': out = optarg; break;
		case 'W':
			if (synth_weave_parse(optarg, &o.weave)) {
				fprintf(stderr, "swatch synth: unknown weave '%s' (plain, twill, knit or burlap)\n", optarg);
				return 2;
			}
			break;
		case 'z':
			if (sscanf(optarg, "%dx%d", &o.w, &o.h) != 2 || o.w < 64 || o.h < 64) {
				fprintf(stderr, "swatch synth: --size needs WxH, each at least 64 (got '%s')\n", optarg);
				return 2;
			}
			break;
		case 'n':
			if (arg_number(optarg, 1, 64, &v))
				goto bad;
			o.lights = (int)v;
			break;
		case 'S':
			if (arg_number(optarg, 0, 4294967295.0, &v))
				goto bad;
			o.seed = (unsigned)v;
			break;
		case 'j': o.jpeg = 1; break;
		case 'H': o.holes = 1; break;
		case 'c': o.sphere_corner = 1; break;
		case 'i': o.sphere_hint = 1; break;
		case 'X': o.no_sphere = 1; break;
		case 'C': o.white_card = 1; break;
		case 'm': o.mask = 0; break;
		case 'd': o.dark = 0; break;
		case 'f':
			if (arg_number(optarg, 1, 1e6, &o.focal_px))
				goto bad;
			break;
		case 'N':
			if (arg_number(optarg, 0, 0.5, &o.noise))
				goto bad;
			break;
		case 'p': o.plaid = 1; break;
		case 'a':
			if (arg_number(optarg, 5, 85, &o.twill_angle))
				goto bad;
			break;
		case 'P':
			if (arg_number(optarg, 3, 1000, &o.pitch_px))
				goto bad;
			break;
		case 'D':
			if (arg_number(optarg, 1, 1e6, &o.light_distance))
				goto bad;
			break;
		case 'M':
			if (arg_number(optarg, 1e-4, 1e3, &o.mm_per_px))
				goto bad;
			break;
		case 'h': usage(stdout); return 0;
		default: usage(stderr); return 2;
		}
	}
	if (!out || optind != argc) {
		fprintf(stderr, "swatch synth: -o SCANDIR is required (and nothing else positional)\n");
		usage(stderr);
		return 2;
	}
	struct sw_err err = { { 0 }, 0 };
	if (synth_scan(out, &o, &err)) {
		fprintf(stderr, "swatch synth: %s\n", err.msg);
		return 1;
	}
	printf("%s: %s %dx%d, %d lights%s%s\n", out, synth_weave_name(o.weave), o.w, o.h, o.lights,
	       o.jpeg ? ", sRGB JPEG" : "", o.sphere_corner ? ", sphere in the corner" : "");
	return 0;
bad:
	fprintf(stderr, "swatch synth: bad value '%s' (see --help)\n", optarg);
	return 2;
}
