/* swatchctl.c: the daemon's command-line client. Not written yet (issue 6): it says so. */
#include <stdio.h>

int main(void)
{
	fprintf(stderr, "swatchctl: not implemented yet\n");
	return 1;
}
