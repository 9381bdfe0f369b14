/* lights_gpiod.c: the gpiod lights backend. Not written yet (issue 7): opening it says so. */
#include "rig/rig.h"

static int lights_gpiod_open(struct lights *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the gpiod lights backend is not implemented yet");
}

const struct lights_ops lights_gpiod_ops = {
	.name = "gpiod",
	.open = lights_gpiod_open,
};
