/* version.h: the release of swatch, one number for swatchd, swatchctl and swatch. */
#ifndef SW_VERSION_H
#define SW_VERSION_H

#define SWATCH_VERSION "0.1"

#endif
