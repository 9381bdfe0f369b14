/* swatch.c: the offline tool's entry point: dispatches to the subcommands in cmd_*.c. */
#include <stdio.h>
#include <string.h>

#include "commands.h"
#include "base/log.h"

static const struct {
	const char *name;
	int (*run)(int argc, char **argv);
	const char *usage;
} commands[] = {
	{ "solve", cmd_solve, "solve SCANDIR [-o DIR] [--calib calib.json] [options]  normals, albedo, tiles, material files" },
	{ "solve", cmd_solve, "solve --all DIR [--failed] [--jobs N] [options]   every scan folder in DIR, with a summary" },
	{ "calibrate", cmd_calibrate, "calibrate SCANDIR [-o calib.json]              the lights (directions, lamp positions) from the bead" },
	{ "render", cmd_render, "render MATERIAL [-o preview.png] [options]       preview of the material on cloth" },
	{ "check", cmd_check, "check SCANDIR [-o DIR]                          leave-one-light-out relighting check" },
	{ "export", cmd_export, "export MATERIAL -o NAME.glb|NAME.zip              one file to send: GLB, or glTF+MaterialX zip" },
	{ "synth", cmd_synth, "synth -o SCANDIR [--weave KIND] [options]       a synthetic scan with its truth" },
};

static void usage(FILE *f)
{
	fprintf(f, "usage: swatch COMMAND [ARGS]\n\ncommands:\n");
	for (size_t i = 0; i < sizeof commands / sizeof *commands; i++)
		fprintf(f, "  swatch %s\n", commands[i].usage);
	fprintf(f, "\n'swatch COMMAND --help' shows a command's options.\n");
}

int main(int argc, char **argv)
{
	sw_log_init(SW_LOG_STDERR, SW_LOG_WARN, "swatch");
	if (argc < 2) {
		usage(stderr);
		return 2;
	}
	if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "help") == 0) {
		usage(stdout);
		return 0;
	}
	for (size_t i = 0; i < sizeof commands / sizeof *commands; i++)
		if (strcmp(argv[1], commands[i].name) == 0)
			return commands[i].run(argc - 1, argv + 1);
	fprintf(stderr, "swatch: unknown command '%s'\n", argv[1]);
	usage(stderr);
	return 2;
}
