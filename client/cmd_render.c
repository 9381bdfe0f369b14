/* cmd_render.c: `swatch render`: the material folder's tile on a drape, sphere or plane,
 * written as an sRGB PNG. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <limits.h>
#include <sys/stat.h>

#include "commands.h"
#include "base/fs.h"
#include "render/render.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch render MATERIAL [-o preview.png] [--shape drape|sphere|plane]\n"
		"                     [--size WxH] [--light az,el[,intensity]]... [options]\n"
		"\n"
		"Renders the material folder's tile (tile/ maps, else the full-frame maps) repeated at\n"
		"its physical size over a shape, and writes an 8-bit sRGB PNG (default preview.png).\n"
		"Given a scan folder (scan.json in it), renders its material/ folder.\n"
		"\n"
		"  -o FILE               output PNG (default preview.png)\n"
		"  --shape NAME          drape (default), sphere or plane\n"
		"  --size WxH            image size (default 1280x720)\n"
		"  --spp N               samples per pixel, 1 or 4 (default 4)\n"
		"  --light AZ,EL[,I]     a distant light: azimuth (0 = from the right, 90 = from the\n"
		"                        viewer), elevation in degrees, intensity (default 1);\n"
		"                        repeat for up to %d lights (default: a key and a fill)\n"
		"  --model NAME          lambert, blinn or ward (default: material.json, else blinn)\n"
		"  --specular KS         specular weight\n"
		"  --shininess E         Blinn-Phong exponent\n"
		"  --ward ALONG,ACROSS   Ward roughness along and across the anisotropy direction\n"
		"  --aniso-deg DEG       anisotropy direction in the tile, ccw from +u (default 90: the warp)\n"
		"  --ambient A           ambient light (default 0.06)\n"
		"  --tile-mm W[,H]       size of one repeat in mm (default: material.json)\n"
		"  --backdrop R,G,B      backdrop colour, sRGB 0..1 (default a grey gradient)\n"
		"  --exposure X          scale the shaded light (default 1)\n"
		"  --threads N           threads (default: all cores)\n"
		"  -q, --quiet           print nothing on success\n",
		RENDER_MAX_LIGHTS);
}

/* Parses min..max comma-separated numbers into v. Returns how many, or -1. */
static int parse_list(const char *s, double *v, int min, int max)
{
	int n = 0;
	const char *p = s;
	for (;;) {
		char *end;
		if (n == max)
			return -1;
		v[n++] = strtod(p, &end);
		if (end == p)
			return -1;
		if (*end == '\0')
			break;
		if (*end != ',')
			return -1;
		p = end + 1;
	}
	return n >= min ? n : -1;
}

enum { O_SHAPE = 256, O_SIZE, O_SPP, O_LIGHT, O_MODEL, O_SPEC, O_SHIN, O_WARD, O_ANISO,
       O_AMBIENT, O_TILE, O_BACKDROP, O_EXPOSURE, O_THREADS };

int cmd_render(int argc, char **argv)
{
	static const struct option longopts[] = {
		{ "help", no_argument, NULL, 'h' },      { "quiet", no_argument, NULL, 'q' },
		{ "shape", required_argument, NULL, O_SHAPE }, { "size", required_argument, NULL, O_SIZE },
		{ "spp", required_argument, NULL, O_SPP }, { "light", required_argument, NULL, O_LIGHT },
		{ "model", required_argument, NULL, O_MODEL }, { "specular", required_argument, NULL, O_SPEC },
		{ "shininess", required_argument, NULL, O_SHIN }, { "ward", required_argument, NULL, O_WARD },
		{ "aniso-deg", required_argument, NULL, O_ANISO },
		{ "ambient", required_argument, NULL, O_AMBIENT },
		{ "tile-mm", required_argument, NULL, O_TILE },
		{ "backdrop", required_argument, NULL, O_BACKDROP },
		{ "exposure", required_argument, NULL, O_EXPOSURE },
		{ "threads", required_argument, NULL, O_THREADS }, { NULL, 0, NULL, 0 },
	};
	struct render_opts o;
	render_opts_default(&o);
	const char *out = "preview.png";
	int quiet = 0, have_model = 0;
	enum render_model model = RENDER_BLINN;
	double spec = -1, shin = -1, ward[2] = { -1, -1 }, aniso = -1e9, ambient = -1;
	double tile[2] = { 0, 0 };
	double v[3];
	int c, n;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, "ho:q", longopts, NULL)) != -1) {
		switch (c) {
		case 'h':
			usage(stdout);
			return 0;
		case 'o':
			out = optarg;
			break;
		case 'q':
			quiet = 1;
			break;
		case O_SHAPE:
			if (render_shape_parse(optarg, &o.shape)) {
				fprintf(stderr, "swatch render: unknown shape '%s' (drape, sphere, plane)\n", optarg);
				return 2;
			}
			break;
		case O_SIZE:
			if (sscanf(optarg, "%dx%d", &o.width, &o.height) != 2 || o.width < 1 ||
			    o.height < 1 || o.width > 16384 || o.height > 16384) {
				fprintf(stderr, "swatch render: --size wants WxH (1..16384), not '%s'\n", optarg);
				return 2;
			}
			break;
		case O_SPP:
			o.spp = atoi(optarg);
			if (o.spp != 1 && o.spp != 4) {
				fprintf(stderr, "swatch render: --spp is 1 or 4, not '%s'\n", optarg);
				return 2;
			}
			break;
		case O_LIGHT:
			n = parse_list(optarg, v, 2, 3);
			if (n < 0 || v[1] < -90 || v[1] > 90 || (n == 3 && v[2] < 0)) {
				fprintf(stderr, "swatch render: --light wants AZ,EL[,I] in degrees, not '%s'\n", optarg);
				return 2;
			}
			if (o.nlights == RENDER_MAX_LIGHTS) {
				fprintf(stderr, "swatch render: at most %d lights\n", RENDER_MAX_LIGHTS);
				return 2;
			}
			render_light_azel(&o.lights[o.nlights++], v[0], v[1], n == 3 ? v[2] : 1.0);
			break;
		case O_MODEL:
			if (render_model_parse(optarg, &model)) {
				fprintf(stderr, "swatch render: unknown model '%s' (lambert, blinn, ward)\n", optarg);
				return 2;
			}
			have_model = 1;
			break;
		case O_SPEC:
		case O_SHIN:
		case O_ANISO:
		case O_AMBIENT:
		case O_EXPOSURE:
		case O_THREADS:
			if (parse_list(optarg, v, 1, 1) != 1 || (c != O_ANISO && v[0] < 0)) {
				fprintf(stderr, "swatch render: bad number '%s'\n", optarg);
				return 2;
			}
			if (c == O_SPEC)
				spec = v[0];
			else if (c == O_SHIN)
				shin = v[0];
			else if (c == O_ANISO)
				aniso = v[0];
			else if (c == O_AMBIENT)
				ambient = v[0];
			else if (c == O_EXPOSURE)
				o.exposure = v[0];
			else
				o.threads = (int)v[0];
			break;
		case O_WARD:
			if (parse_list(optarg, ward, 2, 2) != 2 || !(ward[0] > 0) || !(ward[1] > 0)) {
				fprintf(stderr, "swatch render: --ward wants ALONG,ACROSS > 0, not '%s'\n", optarg);
				return 2;
			}
			break;
		case O_TILE:
			n = parse_list(optarg, tile, 1, 2);
			if (n < 0 || !(tile[0] > 0) || (n == 2 && !(tile[1] > 0))) {
				fprintf(stderr, "swatch render: --tile-mm wants W[,H] > 0, not '%s'\n", optarg);
				return 2;
			}
			if (n == 1)
				tile[1] = -1;
			break;
		case O_BACKDROP:
			if (parse_list(optarg, v, 3, 3) != 3) {
				fprintf(stderr, "swatch render: --backdrop wants R,G,B, not '%s'\n", optarg);
				return 2;
			}
			for (int k = 0; k < 3; k++) {
				float x = (float)(v[k] < 0 ? 0 : v[k] > 1 ? 1 : v[k]);
				o.backdrop_top[k] = o.backdrop_bottom[k] = srgb_to_linear(x);
			}
			break;
		default:
			fprintf(stderr, "swatch render: unknown or incomplete option '%s'\n", argv[optind - 1]);
			usage(stderr);
			return 2;
		}
	}
	if (optind != argc - 1) {
		fprintf(stderr, "swatch render: give one MATERIAL folder\n");
		usage(stderr);
		return 2;
	}
	const char *dir = argv[optind];
	/* a scan folder given for its material folder: take DIR/material */
	char scanjson[PATH_MAX + 16], matdir[PATH_MAX + 16];
	snprintf(scanjson, sizeof scanjson, "%s/scan.json", dir);
	snprintf(matdir, sizeof matdir, "%s/material", dir);
	if (sw_exists(scanjson)) {
		struct stat st;
		if (stat(matdir, &st) || !S_ISDIR(st.st_mode)) {
			fprintf(stderr, "swatch render: %s is a scan folder; its material is in %s "
				"(run swatch solve %s first)\n", dir, matdir, dir);
			return 1;
		}
		if (!quiet)
			fprintf(stderr, "swatch render: %s is a scan folder: rendering its material %s\n",
				dir, matdir);
		dir = matdir;
	}
	struct sw_err err = { 0 };
	struct render_material m;
	if (render_material_load(dir, &m, &err)) {
		fprintf(stderr, "swatch render: %s\n", err.msg);
		return 1;
	}
	struct render_shading sh = m.shading;
	if (have_model)
		sh.model = model;
	if (spec >= 0)
		sh.specular = spec;
	if (shin >= 0)
		sh.shininess = shin;
	if (ward[0] > 0) {
		sh.ward_along = ward[0];
		sh.ward_across = ward[1];
	}
	if (aniso > -1e9)
		sh.aniso_deg = aniso;
	if (ambient >= 0)
		sh.ambient = ambient;
	if (tile[0] > 0) {
		double aspect = m.size_mm[1] / m.size_mm[0];
		m.size_mm[0] = tile[0];
		m.size_mm[1] = tile[1] > 0 ? tile[1] : tile[0] * aspect;
		m.scale_known = 1;
	}
	struct img im;
	struct render_stats st;
	int rc = render_image(&m, &sh, &o, &im, &st, &err);
	if (rc == 0) {
		rc = render_write_png(out, &im, &err);
		img_free(&im);
	}
	if (rc) {
		fprintf(stderr, "swatch render: %s\n", err.msg);
		render_material_free(&m);
		return 1;
	}
	if (!quiet) {
		printf("wrote %s: %s, %dx%d, %d spp, %s, repeat %.1f x %.1f mm%s (%s maps), %.3f s on %d threads\n",
		       out, render_shape_name(o.shape), o.width, o.height, o.spp,
		       render_model_name(sh.model), m.size_mm[0], m.size_mm[1],
		       m.scale_known ? "" : " (assumed: no scale in material.json)",
		       m.from_tile ? "tile" : "full-frame", st.seconds, st.threads);
		if (!m.scale_known)
			fprintf(stderr, "swatch render: note: the material has no mm_per_px or tile size; "
				"assumed %.0f mm across (--tile-mm sets it)\n", RENDER_DEFAULT_TILE_MM);
	}
	render_material_free(&m);
	return 0;
}
