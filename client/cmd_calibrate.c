/* cmd_calibrate.c: `swatch calibrate`. Not written yet (issue 3): it says so and fails. */
#include <stdio.h>

#include "commands.h"

int cmd_calibrate(int argc, char **argv)
{
	(void)argc;
	(void)argv;
	fprintf(stderr, "swatch calibrate: not implemented yet\n");
	return 1;
}
