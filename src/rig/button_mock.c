/* button_mock.c: the mock button backend. Not written yet (issue 6): opening it says so. */
#include "rig/rig.h"

static int button_mock_open(struct button *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the mock button backend is not implemented yet");
}

const struct button_ops button_mock_ops = {
	.name = "mock",
	.open = button_mock_open,
};
