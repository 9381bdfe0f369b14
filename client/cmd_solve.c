/* cmd_solve.c: `swatch solve`. Not written yet (issue 3): it says so and fails. */
#include <stdio.h>

#include "commands.h"

int cmd_solve(int argc, char **argv)
{
	(void)argc;
	(void)argv;
	fprintf(stderr, "swatch solve: not implemented yet\n");
	return 1;
}
