/* gpiod_chip.h: opening a GPIO chip the way an operator names it, shared by the gpiod lights
 * and button backends. */
#ifndef SW_GPIOD_CHIP_H
#define SW_GPIOD_CHIP_H

#include <gpiod.h>

#include "base/err.h"

/* Opens a chip given by path ("/dev/gpiochip0"), name ("gpiochip0") or label
 * ("pinctrl-bcm2711"); key names the config key in errors ("lights.chip"). Returns the chip,
 * or NULL with err naming it. */
struct gpiod_chip *rig_gpiod_chip_open(const char *desc, const char *key, struct sw_err *err);

#endif
