/* fuzz_raw.c: libFuzzer target for RAW decoding through LibRaw (the input is written to a
 * scratch .dng, since img_load_raw reads files). */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "img/img.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char path[64];
	snprintf(path, sizeof path, "/tmp/swatch-fuzz-raw-%d.dng", (int)getpid());
	FILE *f = fopen(path, "wb");
	if (!f)
		return 0;
	fwrite(data, 1, size, f);
	fclose(f);
	struct img im;
	struct img_meta meta;
	struct sw_err err;
	if (img_load_raw(path, &im, &meta, &err) == 0)
		img_free(&im);
	unlink(path);
	return 0;
}
