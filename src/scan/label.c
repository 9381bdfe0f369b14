/* label.c: the scan label rule, on its own so that clients (swatchctl, through protocol/proto)
 * can check labels without linking the scan folder and image code. */
#include <ctype.h>
#include <string.h>

#include "scan/scan.h"

int scan_label_ok(const char *label)
{
	size_t n = strlen(label);
	if (n == 0 || n > SCAN_LABEL_MAX || label[0] == '.')
		return 0;
	for (size_t i = 0; i < n; i++) {
		unsigned char c = (unsigned char)label[i];
		if (!(isascii(c) && isalnum(c)) && c != '-' && c != '_' && c != '.')
			return 0;
	}
	return 1;
}
