/* shiftframe.c: moves the picture in one image file by whole pixels, as a camera knocked
 * between two frames would (edges replicated), for the integration tests' camera-moved checks.
 * shiftframe FILE DX DY rewrites FILE (any format img_load reads and img_write writes). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "img/img.h"

int main(int argc, char **argv)
{
	char *end1, *end2;
	long dx = argc == 4 ? strtol(argv[2], &end1, 10) : 0, dy = argc == 4 ? strtol(argv[3], &end2, 10) : 0;
	if (argc != 4 || *end1 || *end2 || labs(dx) > 10000 || labs(dy) > 10000) {
		fprintf(stderr, "usage: shiftframe FILE DX DY (whole pixels)\n");
		return 2;
	}
	struct sw_err err = { { 0 }, 0 };
	struct img in, out;
	if (img_load(argv[1], &in, NULL, &err) ||
	    img_alloc(&out, in.w, in.h, in.c, in.type, &err)) {
		fprintf(stderr, "shiftframe: %s\n", err.msg);
		return 1;
	}
	size_t px = img_type_size(in.type) * (size_t)in.c;
	for (int y = 0; y < in.h; y++)
		for (int x = 0; x < in.w; x++) {
			long sx = x - dx, sy = y - dy;
			sx = sx < 0 ? 0 : sx >= in.w ? in.w - 1 : sx;
			sy = sy < 0 ? 0 : sy >= in.h ? in.h - 1 : sy;
			memcpy((char *)out.data + ((size_t)y * (size_t)in.w + (size_t)x) * px,
			       (const char *)in.data + ((size_t)sy * (size_t)in.w + (size_t)sx) * px, px);
		}
	int rc = img_write(argv[1], &out, &err);
	if (rc)
		fprintf(stderr, "shiftframe: %s\n", err.msg);
	img_free(&in);
	img_free(&out);
	return rc ? 1 : 0;
}
