/* camera_mock.c: the mock camera backend. Not written yet (issue 6): opening it says so. */
#include "rig/rig.h"

static int camera_mock_open(struct camera *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the mock camera backend is not implemented yet");
}

const struct camera_ops camera_mock_ops = {
	.name = "mock",
	.open = camera_mock_open,
};
