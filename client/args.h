/* args.h: command-line argument helpers shared by the swatch subcommands. */
#ifndef SW_ARGS_H
#define SW_ARGS_H

/* Parses a whole string as a number within [lo, hi]. Returns 0, or -1 when it is not one. */
int arg_number(const char *s, double lo, double hi, double *out);

#endif
