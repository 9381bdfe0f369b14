/* fuzz_image.c: libFuzzer target for the image decoders behind img_decode (PNG, JPEG, TIFF,
 * EXR, ... through OpenCV), then a float conversion of what decoded. */
#include <stddef.h>
#include <stdint.h>

#include "img/img.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct img im, f;
	struct sw_err err;
	if (img_decode(data, size, "fuzz", &im, &err) == 0) {
		if (img_to_float(&im, &f, &err) == 0)
			img_free(&f);
		img_free(&im);
	}
	return 0;
}
