/* mkseeds.c: writes the seed inputs of the image fuzz targets: small real files from the
 * encoders swatch itself uses (OpenCV's PNG, JPEG, TIFF and EXR writers, through img_write,
 * and the maps' stored-deflate PNG writer, mapio) for tests/fuzz/corpus/fuzz_image, and tiny DNGs (tests/lib/dngwrite) for
 * tests/fuzz/corpus/fuzz_raw. mkseeds DIR writes DIR/fuzz_image/seed-* and DIR/fuzz_raw/seed-*. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "dngwrite.h"
#include "base/fs.h"
#include "img/img.h"
#include "maps/mapio.h"

/* A smooth gradient with a weave-like ripple and some noise: compresses like a photograph,
 * not like a flat field. */
static void paint(struct img *im)
{
	for (int y = 0; y < im->h; y++)
		for (int x = 0; x < im->w; x++)
			for (int c = 0; c < im->c; c++) {
				unsigned h = (unsigned)(x * 73856093) ^ (unsigned)(y * 19349663) ^ (unsigned)(c * 83492791);
				double noise = (double)((h * 2654435761u) >> 24) / 255.0;
				double v = c == 3 ? 0.5 + 0.5 * (double)x / im->w
						  : 0.15 + 0.5 * (double)(x + y) / (im->w + im->h) + 0.2 * ((x + y + c) % 3 == 0) +
							    0.1 * noise;
				size_t i = ((size_t)y * im->w + x) * im->c + c;
				if (im->type == IMG_U8)
					((uint8_t *)im->data)[i] = (uint8_t)(v * 255 + 0.5);
				else if (im->type == IMG_U16)
					((uint16_t *)im->data)[i] = (uint16_t)(v * 65535 + 0.5);
				else
					((float *)im->data)[i] = (float)(v * 1.5); /* linear, some above 1 */
			}
}

static int image_seed(const char *dir, const char *name, int w, int h, int c, enum img_type t)
{
	struct img im;
	struct sw_err err;
	char path[4200];
	snprintf(path, sizeof path, "%s/seed-%s", dir, name);
	if (img_alloc(&im, w, h, c, t, &err))
		goto fail;
	paint(&im);
	int rc = img_write(path, &im, &err);
	img_free(&im);
	if (rc == 0)
		return 0;
fail:
	fprintf(stderr, "mkseeds: %s: %s\n", name, err.msg);
	return -1;
}

/* An image whose rows are all the same pattern of runs, big enough that pngdec decodes it in
 * bands on two threads, yet a few KB as a PNG (within the fuzzer's input size). */
static int band_seed(const char *dir, const char *name, int w, int h, int c, enum img_type t)
{
	struct img im;
	struct sw_err err;
	char path[4200];
	snprintf(path, sizeof path, "%s/seed-%s", dir, name);
	if (img_alloc(&im, w, h, c, t, &err))
		goto fail;
	size_t row = (size_t)w * (size_t)c * img_type_size(t);
	for (size_t i = 0; i < row; i++)
		((unsigned char *)im.data)[i] = (unsigned char)((i / 997) * 37 + 11); /* runs: OpenCV writes Z_RLE */
	for (int y = 1; y < h; y++)
		memcpy((unsigned char *)im.data + (size_t)y * row, im.data, row);
	int rc = img_write(path, &im, &err);
	img_free(&im);
	if (rc == 0)
		return 0;
fail:
	fprintf(stderr, "mkseeds: %s: %s\n", name, err.msg);
	return -1;
}

/* A 16-bit PNG from mapio (stored deflate; c 2 is gray+alpha, which OpenCV does not write). */
static int map_seed(const char *dir, const char *name, int w, int h, int c)
{
	struct img im;
	struct sw_err err;
	char path[4200];
	snprintf(path, sizeof path, "%s/seed-%s", dir, name);
	if (img_alloc(&im, w, h, c, IMG_F32, &err))
		goto fail;
	paint(&im);
	int rc = mapio_write_png16(path, &im, MAPIO_PLAIN, 0, 1, 1, &err);
	img_free(&im);
	if (rc == 0)
		return 0;
fail:
	fprintf(stderr, "mkseeds: %s: %s\n", name, err.msg);
	return -1;
}

int main(int argc, char **argv)
{
	if (argc != 2) {
		fprintf(stderr, "usage: mkseeds DIR\n");
		return 2;
	}
	char img_dir[4200], raw_dir[4200];
	struct sw_err err;
	snprintf(img_dir, sizeof img_dir, "%s/fuzz_image", argv[1]);
	snprintf(raw_dir, sizeof raw_dir, "%s/fuzz_raw", argv[1]);
	if (sw_mkdir_p(img_dir, 0755, &err) || sw_mkdir_p(raw_dir, 0755, &err)) {
		fprintf(stderr, "mkseeds: %s\n", err.msg);
		return 1;
	}
	static const struct { const char *name; int w, h, c; enum img_type t; } seeds[] = {
		{ "gray8.png", 16, 12, 1, IMG_U8 },   { "gray16.png", 16, 12, 1, IMG_U16 },
		{ "rgb8.png", 16, 12, 3, IMG_U8 },    { "rgb16.png", 16, 12, 3, IMG_U16 },
		{ "rgba8.png", 16, 12, 4, IMG_U8 },   { "rgba16.png", 16, 12, 4, IMG_U16 },
		{ "gray8.jpg", 16, 16, 1, IMG_U8 },   { "rgb8.jpg", 16, 16, 3, IMG_U8 },
		{ "gray8.tif", 16, 12, 1, IMG_U8 },   { "rgb8.tif", 16, 12, 3, IMG_U8 },
		{ "gray16.tif", 16, 12, 1, IMG_U16 }, { "rgba16.tif", 16, 12, 4, IMG_U16 },
		{ "grayf.tif", 16, 12, 1, IMG_F32 },  { "rgbf.tif", 16, 12, 3, IMG_F32 },
		{ "grayf.exr", 16, 12, 1, IMG_F32 },  { "rgbf.exr", 16, 12, 3, IMG_F32 },
		{ "rgbaf.exr", 16, 12, 4, IMG_F32 },
	};
	int rc = 0;
	for (size_t i = 0; i < sizeof seeds / sizeof *seeds; i++)
		rc |= image_seed(img_dir, seeds[i].name, seeds[i].w, seeds[i].h, seeds[i].c, seeds[i].t);
	rc |= band_seed(img_dir, "wide-rgb16.png", 20000, 9, 3, IMG_U16);
	rc |= map_seed(img_dir, "graya16-stored.png", 7, 5, 2);
	rc |= map_seed(img_dir, "rgb16-stored.png", 9, 4, 3);
	static const struct { const char *name; int bits, be; const char *cfa; unsigned black; } dngs[] = {
		{ "rggb16.dng", 16, 0, "RGGB", 0 },    { "bggr16-be.dng", 16, 1, "BGGR", 1024 },
		{ "grbg12.dng", 12, 0, "GRBG", 64 },   { "gbrg12-be.dng", 12, 1, "GBRG", 0 },
		{ "rggb8.dng", 8, 0, "RGGB", 4 },
	};
	for (size_t i = 0; i < sizeof dngs / sizeof *dngs; i++) {
		struct dng_opts o;
		dng_opts_default(&o);
		o.w = 32;
		o.h = 24;
		o.bits = dngs[i].bits;
		o.big_endian = dngs[i].be;
		o.black = dngs[i].black;
		snprintf(o.cfa, sizeof o.cfa, "%s", dngs[i].cfa);
		char path[4300];
		snprintf(path, sizeof path, "%s/seed-%s", raw_dir, dngs[i].name);
		if (dng_write(path, &o, &err)) {
			fprintf(stderr, "mkseeds: %s\n", err.msg);
			rc = 1;
		}
	}
	return rc ? 1 : 0;
}
