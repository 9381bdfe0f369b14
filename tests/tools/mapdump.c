/* mapdump.c: a material's maps for readers outside swatch (tests/tools/blender_maps.py):
 * mapdump DIR writes a noisy woven material (tests/lib/fabgen, perforated, its height
 * integrated) through export_maps_as with PNG (export.png_bits' default) and EXR, and beside each map NAME.f32, the
 * array written: int32 width, height, channels, then the float samples row by row (top row
 * first, channels interleaved). Exit 0, or 1 with a message. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fabgen.h"
#include "maps/material.h"
#include "solve/height.h"

static int dump(const char *dir, const char *name, const struct img *im)
{
	char p[4096];
	snprintf(p, sizeof p, "%s/%s.f32", dir, name);
	FILE *f = fopen(p, "wb");
	if (!f)
		return -1;
	int32_t hdr[3] = { im->w, im->h, im->c };
	size_t n = (size_t)im->w * im->h * im->c;
	int ok = fwrite(hdr, sizeof hdr, 1, f) == 1 && fwrite(im->data, sizeof(float), n, f) == n;
	return fclose(f) == 0 && ok ? 0 : -1;
}

int main(int argc, char **argv)
{
	if (argc != 2) {
		fprintf(stderr, "usage: mapdump DIR\n");
		return 2;
	}
	struct fab_spec s = { .w = 200, .h = 150, .period = 9, .weave = FAB_TWILL, .amp = 3.0, .noise = 0.01,
			      .holes = 1, .seed = 11 };
	struct material m;
	memset(&m, 0, sizeof m);
	struct sw_err err;
	struct export_opts eo;
	export_opts_default(&eo);
	eo.formats = EXPORT_PNG | EXPORT_EXR;
	if (fab_make(&s, &m, NULL, NULL) || height_from_normals_threads(&m.normal, 1, &m.height, &err) ||
	    export_maps_as(argv[1], &m, &eo, NULL, &err)) {
		fprintf(stderr, "mapdump: %s\n", err.msg);
		return 1;
	}
	const char *names[] = { "albedo", "normal", "height", "confidence", "alpha" };
	const struct img *ims[] = { &m.albedo, &m.normal, &m.height, &m.confidence, &m.alpha };
	for (int i = 0; i < 5; i++)
		if (dump(argv[1], names[i], ims[i])) {
			fprintf(stderr, "mapdump: cannot write %s/%s.f32\n", argv[1], names[i]);
			return 1;
		}
	material_free(&m);
	return 0;
}
