/* camera_gphoto2.c: the gphoto2 camera backend. Not written yet (issue 7): opening it says so. */
#include "rig/rig.h"

static int camera_gphoto2_open(struct camera *x, const struct sw_config *cfg, struct sw_err *err)
{
	(void)x;
	(void)cfg;
	return sw_err_set(err, "the gphoto2 camera backend is not implemented yet");
}

const struct camera_ops camera_gphoto2_ops = {
	.name = "gphoto2",
	.open = camera_gphoto2_open,
};
