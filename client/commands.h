/* commands.h: the subcommands of the offline tool `swatch`, one file each (cmd_NAME.c).
 * Each takes the arguments after its name (argv[0] is the subcommand) and returns the
 * process exit status: 0 success, 1 failure, 2 usage error. */
#ifndef SW_COMMANDS_H
#define SW_COMMANDS_H

int cmd_solve(int argc, char **argv);
int cmd_calibrate(int argc, char **argv);
int cmd_render(int argc, char **argv);
int cmd_check(int argc, char **argv);
int cmd_synth(int argc, char **argv);
int cmd_export(int argc, char **argv);

#endif
