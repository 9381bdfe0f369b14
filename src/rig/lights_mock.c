/* lights_mock.c: the mock lights backend. Not written yet (issue 6): opening it says so. */
#include "rig/rig.h"

static int lights_mock_open(struct lights *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the mock lights backend is not implemented yet");
}

const struct lights_ops lights_mock_ops = {
	.name = "mock",
	.open = lights_mock_open,
};
