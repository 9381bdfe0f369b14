/* cmd_check.c: `swatch check`. Not written yet (issue 5): it says so and fails. */
#include <stdio.h>

#include "commands.h"

int cmd_check(int argc, char **argv)
{
	(void)argc;
	(void)argv;
	fprintf(stderr, "swatch check: not implemented yet\n");
	return 1;
}
