/* lights_hidrelay.c: the hidrelay lights backend. Not written yet (issue 7): opening it says so. */
#include "rig/rig.h"

static int lights_hidrelay_open(struct lights *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the hidrelay lights backend is not implemented yet");
}

const struct lights_ops lights_hidrelay_ops = {
	.name = "hidrelay",
	.open = lights_hidrelay_open,
};
