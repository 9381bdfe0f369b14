/* gpiod_chip.c: see gpiod_chip.h. */
#include "rig/gpiod_chip.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>

static void open_error(const char *path, struct sw_err *err)
{
	if (errno == EACCES || errno == EPERM)
		sw_err_errno(err, "GPIO chip %s (is this user in group swatch? see the udev rule in "
			     "docs/HARDWARE.md)", path);
	else
		sw_err_errno(err, "GPIO chip %s", path);
}

struct gpiod_chip *rig_gpiod_chip_open(const char *desc, const char *key, struct sw_err *err)
{
	struct gpiod_chip *chip;
	if (!*desc) {
		sw_err_set(err, "%s is empty: give a chip name, path or label", key);
		return NULL;
	}
	if (strchr(desc, '/')) {
		chip = gpiod_chip_open(desc);
		if (!chip)
			open_error(desc, err);
		return chip;
	}
	chip = gpiod_chip_open_by_name(desc);
	if (chip)
		return chip;
	if (errno != ENOENT) {
		char path[160];
		snprintf(path, sizeof path, "/dev/%s", desc);
		open_error(path, err);
		return NULL;
	}
	chip = gpiod_chip_open_by_label(desc);
	if (!chip) {
		if (errno == ENOENT)
			sw_err_set(err, "GPIO chip '%s' not found (no /dev/%s, and no chip has that label; "
				   "gpiodetect lists the chips)", desc, desc);
		else
			sw_err_errno(err, "GPIO chip with label '%s'", desc);
	}
	return chip;
}

