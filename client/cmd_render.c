/* cmd_render.c: `swatch render`. Not written yet (issue 5): it says so and fails. */
#include <stdio.h>

#include "commands.h"

int cmd_render(int argc, char **argv)
{
	(void)argc;
	(void)argv;
	fprintf(stderr, "swatch render: not implemented yet\n");
	return 1;
}
