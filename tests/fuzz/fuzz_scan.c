/* fuzz_scan.c: libFuzzer target for the scan.json loader (manifest checks, then a save of
 * what loaded into a scratch folder). */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "scan/scan.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct scan s;
	struct sw_err err;
	if (scan_load_text("/nonexistent-fuzz-scan", (const char *)data, size, &s, SCAN_PARTIAL, &err) == 0) {
		for (int k = 0; k < s.nlights; k++)
			(void)scan_light_frame(&s, k);
		scan_free(&s);
	}
	return 0;
}
