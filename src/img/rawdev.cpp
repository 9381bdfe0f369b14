/* rawdev.cpp: camera RAW files through LibRaw, as linear 16-bit RGB: no gamma curve, no
 * auto-brightness, the camera's white balance, the sensor's full pixel grid, demosaiced by
 * bilinear interpolation (LibRaw's quality 0: linear in the samples, and the fastest; AHD's
 * edge-directed choices add nothing the solve uses and cost most of a develop). The developed
 * image is copied once, by LibRaw's own conversion (copy_mem_image, what make_mem_image and
 * dcraw_emu use), straight into the caller's image: into its buffer when it already holds a
 * frame of this size (a scan's frames), so a frame costs no fresh pages there. A file whose
 * data ends short or is corrupt (LibRaw's data error, which it would only print) is an error
 * naming it. LibRaw's OpenMP parts run on as many threads as the caller says (frames that
 * develop side by side: one each). On request (solve.raw_half) the develop is LibRaw's half
 * size: one RGB pixel for each 2x2 Bayer quad, its own samples scaled, no demosaic at all (the
 * image half as wide and half as high, a quarter of the pixels). C++ only for LibRaw's class
 * (its C API has no copy into a given buffer); every exception stops at this border. */
#include <libraw/libraw.h>
#include <omp.h>

#include <cstdio>
#include <cstring>
#include <new>

#include "img/img.h"

namespace {

/* LibRaw's data error: the first one's offset (-1: end of file). */
struct raw_trouble {
	int seen, offset;
};

void on_data_error(void *data, const char *file, const int offset)
{
	(void)file;
	raw_trouble *t = static_cast<raw_trouble *>(data);
	if (!t->seen)
		t->offset = offset;
	t->seen = 1;
}

int develop(LibRaw &lr, const char *path, struct img *out, struct img_meta *meta, int half, struct sw_err *err)
{
	raw_trouble trouble = { 0, 0 };
	lr.set_dataerror_handler(on_data_error, &trouble);
	int rc = lr.open_file(path);
	if (rc != LIBRAW_SUCCESS)
		return sw_err_set(err, "%s: not a readable RAW file: %s", path, libraw_strerror(rc));
	libraw_output_params_t &p = lr.imgdata.params;
	p.output_bps = 16;
	p.gamm[0] = 1.0;        /* linear: no gamma */
	p.gamm[1] = 1.0;
	p.no_auto_bright = 1;
	p.use_camera_wb = 1;
	p.output_color = 1;     /* sRGB primaries, linear */
	p.user_flip = 0;        /* keep the sensor's orientation: frames must align */
	p.user_qual = 0;        /* bilinear demosaic */
	p.half_size = half ? 1 : 0; /* one pixel a Bayer quad: no demosaic */
	if ((rc = lr.unpack()) != LIBRAW_SUCCESS)
		return sw_err_set(err, "%s: cannot unpack RAW data: %s", path, libraw_strerror(rc));
	if (trouble.seen) {
		if (trouble.offset < 0)
			return sw_err_set(err, "%s: truncated RAW file (its image data ends short)", path);
		return sw_err_set(err, "%s: corrupt RAW data (at byte %d)", path, trouble.offset);
	}
	if ((rc = lr.dcraw_process()) != LIBRAW_SUCCESS)
		return sw_err_set(err, "%s: cannot develop RAW data: %s", path, libraw_strerror(rc));
	int w = 0, h = 0, colors = 0, bps = 0;
	lr.get_mem_image_format(&w, &h, &colors, &bps);
	if (bps != 16 || colors < 1 || colors > 4 || w <= 0 || h <= 0)
		return sw_err_set(err, "%s: unexpected developed RAW image (%dx%d, %d colours, %d bits)", path, w, h,
				  colors, bps);
	struct img fresh = {};
	struct img *dst = out;
	if (!(out->data && out->w == w && out->h == h && out->c == colors && out->type == IMG_U16)) {
		if (img_alloc(&fresh, w, h, colors, IMG_U16, err))
			return sw_err_prefix(err, "%s", path);
		dst = &fresh;
	}
	if ((rc = lr.copy_mem_image(dst->data, w * colors * 2, 0)) != LIBRAW_SUCCESS) {
		img_free(&fresh);
		return sw_err_set(err, "%s: cannot copy the developed RAW image: %s", path, libraw_strerror(rc));
	}
	if (dst == &fresh) {
		img_free(out);
		*out = fresh;
	}
	if (meta) {
		meta->raw = 1;
		meta->half = half ? 1 : 0;
		meta->bits = 16;
		meta->focal_mm = lr.imgdata.other.focal_len;
		meta->exposure_s = lr.imgdata.other.shutter;
		meta->iso = lr.imgdata.other.iso_speed;
		snprintf(meta->camera, sizeof meta->camera, "%s %s", lr.imgdata.idata.make, lr.imgdata.idata.model);
	}
	return 0;
}

/* LibRaw's OpenMP threads for this thread's parallel regions while it lives (n > 0), then as
 * they were: two frames developing side by side on two cores would otherwise each start a
 * team of every core's size. */
struct omp_threads {
	int prev;
	explicit omp_threads(int n) : prev(n > 0 ? omp_get_max_threads() : 0)
	{
		if (n > 0)
			omp_set_num_threads(n);
	}
	~omp_threads()
	{
		if (prev > 0)
			omp_set_num_threads(prev);
	}
	omp_threads(const omp_threads &) = delete;
	omp_threads &operator=(const omp_threads &) = delete;
};

} // namespace

extern "C" int img_load_raw_opts(const char *path, struct img *out, struct img_meta *meta, int threads, int half,
				 struct sw_err *err)
{
	try {
		omp_threads team(threads);
		LibRaw *lr = new (std::nothrow) LibRaw(0);
		if (!lr)
			return sw_err_set(err, "%s: cannot initialise LibRaw", path);
		int rc = develop(*lr, path, out, meta, half, err);
		delete lr;
		return rc ? -1 : 0;
	} catch (const std::bad_alloc &) {
		return sw_err_set(err, "%s: out of memory developing the RAW file", path);
	} catch (...) {
		return sw_err_set(err, "%s: LibRaw failed on the file", path);
	}
}

extern "C" int img_load_raw_into_threads(const char *path, struct img *out, struct img_meta *meta, int threads,
					 struct sw_err *err)
{
	return img_load_raw_opts(path, out, meta, threads, 0, err);
}

extern "C" int img_load_raw_into(const char *path, struct img *out, struct img_meta *meta, struct sw_err *err)
{
	return img_load_raw_into_threads(path, out, meta, 0, err);
}

extern "C" int img_load_raw(const char *path, struct img *out, struct img_meta *meta, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	return img_load_raw_into(path, out, meta, err);
}
