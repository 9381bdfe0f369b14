/* raw.c: camera RAW files through LibRaw, as linear 16-bit RGB: no gamma curve, no
 * auto-brightness, the camera's white balance, the sensor's full pixel grid, demosaiced by
 * bilinear interpolation (LibRaw's quality 0: linear in the samples, and the fastest; AHD's
 * edge-directed choices add nothing the solve uses and cost most of a develop). A file whose
 * data ends short or is corrupt (LibRaw's data error, which it would only print) is an
 * error naming it. */
#include <libraw/libraw.h>
#include <stdio.h>
#include <string.h>

#include "img/img.h"

/* LibRaw's data error: the first one's offset (-1: end of file). */
struct raw_trouble {
	int seen, offset;
};

static void on_data_error(void *data, const char *file, const int offset)
{
	(void)file;
	struct raw_trouble *t = data;
	if (!t->seen)
		t->offset = offset;
	t->seen = 1;
}

int img_load_raw(const char *path, struct img *out, struct img_meta *meta, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	libraw_data_t *lr = libraw_init(0);
	if (!lr)
		return sw_err_set(err, "%s: cannot initialise LibRaw", path);
	struct raw_trouble trouble = { 0, 0 };
	libraw_set_dataerror_handler(lr, on_data_error, &trouble);
	int rc = libraw_open_file(lr, path);
	if (rc != LIBRAW_SUCCESS) {
		sw_err_set(err, "%s: not a readable RAW file: %s", path, libraw_strerror(rc));
		goto fail;
	}
	lr->params.output_bps = 16;
	lr->params.gamm[0] = 1.0;        /* linear: no gamma */
	lr->params.gamm[1] = 1.0;
	lr->params.no_auto_bright = 1;
	lr->params.use_camera_wb = 1;
	lr->params.output_color = 1;     /* sRGB primaries, linear */
	lr->params.user_flip = 0;        /* keep the sensor's orientation: frames must align */
	lr->params.user_qual = 0;        /* bilinear demosaic */
	if ((rc = libraw_unpack(lr)) != LIBRAW_SUCCESS) {
		sw_err_set(err, "%s: cannot unpack RAW data: %s", path, libraw_strerror(rc));
		goto fail;
	}
	if (trouble.seen) {
		if (trouble.offset < 0)
			sw_err_set(err, "%s: truncated RAW file (its image data ends short)", path);
		else
			sw_err_set(err, "%s: corrupt RAW data (at byte %d)", path, trouble.offset);
		goto fail;
	}
	if ((rc = libraw_dcraw_process(lr)) != LIBRAW_SUCCESS) {
		sw_err_set(err, "%s: cannot develop RAW data: %s", path, libraw_strerror(rc));
		goto fail;
	}
	int ec = 0;
	libraw_processed_image_t *pi = libraw_dcraw_make_mem_image(lr, &ec);
	if (!pi || pi->type != LIBRAW_IMAGE_BITMAP || pi->bits != 16 || pi->colors < 1 || pi->colors > 4) {
		sw_err_set(err, "%s: unexpected developed RAW image", path);
		if (pi)
			libraw_dcraw_clear_mem(pi);
		goto fail;
	}
	if (img_alloc(out, pi->width, pi->height, pi->colors, IMG_U16, err)) {
		libraw_dcraw_clear_mem(pi);
		sw_err_prefix(err, "%s", path);
		goto fail;
	}
	memcpy(out->data, pi->data, img_bytes(out));
	libraw_dcraw_clear_mem(pi);
	if (meta) {
		meta->raw = 1;
		meta->bits = 16;
		meta->focal_mm = lr->other.focal_len;
		meta->exposure_s = lr->other.shutter;
		meta->iso = lr->other.iso_speed;
		snprintf(meta->camera, sizeof meta->camera, "%s %s", lr->idata.make, lr->idata.model);
	}
	libraw_close(lr);
	return 0;
fail:
	libraw_close(lr);
	return -1;
}
