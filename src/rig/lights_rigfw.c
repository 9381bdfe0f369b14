/* lights_rigfw.c: the rigfw lights backend. Not written yet (issue 8): opening it says so. */
#include "rig/rig.h"

static int lights_rigfw_open(struct lights *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the rigfw lights backend is not implemented yet");
}

const struct lights_ops lights_rigfw_ops = {
	.name = "rigfw",
	.open = lights_rigfw_open,
};
