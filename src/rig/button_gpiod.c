/* button_gpiod.c: the gpiod button backend. Not written yet (issue 7): opening it says so. */
#include "rig/rig.h"

static int button_gpiod_open(struct button *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the gpiod button backend is not implemented yet");
}

const struct button_ops button_gpiod_ops = {
	.name = "gpiod",
	.open = button_gpiod_open,
};
