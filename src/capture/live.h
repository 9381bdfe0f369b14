/* live.h: one live-view frame for the operator framing and focusing (`swatchctl live`): the
 * camera's preview (camera_preview: libgphoto2's capture preview; the mock camera's replay
 * frames), reduced to at most LIVE_MAX_PX a side, with the swatch outlined in green (the
 * bounding box of the largest region brighter than Otsu's threshold of the luminance) and
 * the chrome bead's image circle in red when it is found in the frame (beadfind.h), as a
 * JPEG. */
#ifndef SW_LIVE_H
#define SW_LIVE_H

#include <stddef.h>

#include "base/err.h"
#include "img/img.h"
#include "rig/rig.h"

#define LIVE_MAX_PX 640

struct live_frame {
	unsigned char *jpeg;      /* malloc'd */
	size_t len;
	int w, h;                 /* of the JPEG */
	int src_w, src_h;         /* of the camera's preview */
	int swatch;               /* 1 when a swatch region was found */
	int box[4];               /* its bounding box in the JPEG: x, y, w, h */
	int bead;                 /* 1 when the bead was found */
	double bead_center[2], bead_radius; /* in the JPEG's pixels */
	char bead_error[256];
};

/* One preview from c, measured and outlined. focal_px: the full frame's focal length in pixels
 * (camera.focal_px, 0 unknown), scaled to the preview by the camera's frame width
 * (camera_frame_info; unknown: the bead's circle found orthographic). Returns 0, or -1 with err. */
int live_frame_take(struct camera *c, double focal_px, struct live_frame *out, struct sw_err *err);
/* The same from a decoded image (tests); focal_px in its pixels, 0 unknown. */
int live_frame_from(const struct img *im, double focal_px, struct live_frame *out, struct sw_err *err);
void live_frame_free(struct live_frame *f);

#endif
