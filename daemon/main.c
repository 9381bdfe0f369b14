/* main.c: swatchd's entry point. Not written yet (issue 6): it says so and fails. */
#include <stdio.h>

int main(void)
{
	fprintf(stderr, "swatchd: not implemented yet\n");
	return 1;
}
