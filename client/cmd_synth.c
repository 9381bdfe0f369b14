/* cmd_synth.c: `swatch synth`. Not written yet (issue 3): it says so and fails. */
#include <stdio.h>

#include "commands.h"

int cmd_synth(int argc, char **argv)
{
	(void)argc;
	(void)argv;
	fprintf(stderr, "swatch synth: not implemented yet\n");
	return 1;
}
