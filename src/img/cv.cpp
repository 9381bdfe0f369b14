/* cv.cpp: the OpenCV border. Everything OpenCV is touched here and nowhere else; every entry
 * point catches every exception and reports it through struct sw_err. */
#include "img/cv.h"

#include <cstdlib>
#include <cstring>
#include <exception>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

extern "C" {
#include "base/alloc.h"
}

namespace {

/* OpenCV reads EXR only when asked to (a security default since 4.2). Set before the
 * first codec call; the variable is read lazily by imgcodecs. */
struct EnableExr {
	EnableExr() { setenv("OPENCV_IO_ENABLE_OPENEXR", "1", 0); }
} enable_exr;

int cv_depth(enum img_type t)
{
	switch (t) {
	case IMG_U8: return CV_8U;
	case IMG_U16: return CV_16U;
	default: return CV_32F;
	}
}

/* A Mat header over an img's buffer (no copy). */
cv::Mat wrap(const struct img *im)
{
	return cv::Mat(im->h, im->w, CV_MAKETYPE(cv_depth(im->type), im->c), im->data);
}

void swap_rb(cv::Mat &m)
{
	if (m.channels() == 3)
		cv::cvtColor(m, m, cv::COLOR_BGR2RGB);
	else if (m.channels() == 4)
		cv::cvtColor(m, m, cv::COLOR_BGRA2RGBA);
}

/* Copies a Mat into a new img (RGB order in, as given). */
int from_mat(const cv::Mat &m, struct img *out, struct sw_err *err)
{
	enum img_type t;
	switch (m.depth()) {
	case CV_8U: t = IMG_U8; break;
	case CV_16U: t = IMG_U16; break;
	case CV_32F: t = IMG_F32; break;
	default: return sw_err_set(err, "unsupported sample depth %d", m.depth());
	}
	if (m.channels() < 1 || m.channels() > 4)
		return sw_err_set(err, "unsupported channel count %d", m.channels());
	if (img_alloc(out, m.cols, m.rows, m.channels(), t, err))
		return -1;
	cv::Mat dst = wrap(out);
	m.copyTo(dst);
	return 0;
}

int check_f32(const struct img *im, const char *what, struct sw_err *err)
{
	if (im->type != IMG_F32)
		return sw_err_set(err, "%s: needs a float image", what);
	return 0;
}

} // namespace

namespace {

/* Hands OpenCV a caller's buffer for the one Mat it decodes into, when it fits; anything
 * bigger (or a second allocation) comes from the heap as usual. The Mat starts empty, so a
 * failed decode leaves it empty: a header over the old buffer would look like success. */
class ReuseAllocator : public cv::MatAllocator {
public:
	ReuseAllocator(void *buf, size_t cap) : buf_(buf), cap_(cap) {}
	cv::UMatData *allocate(int dims, const int *sizes, int type, void *data0, size_t *step,
			       cv::AccessFlag, cv::UMatUsageFlags) const override
	{
		size_t total = CV_ELEM_SIZE(type);
		for (int i = dims - 1; i >= 0; i--) {
			if (step) {
				if (data0 && step[i] != cv::Mat::AUTO_STEP)
					total = step[i];
				else
					step[i] = total;
			}
			total *= (size_t)sizes[i];
		}
		uchar *data = (uchar *)data0;
		if (!data) {
			if (buf_ && !given_ && total <= cap_) {
				data = (uchar *)buf_;
				given_ = true;
			} else {
				data = (uchar *)cv::fastMalloc(total);
			}
		}
		cv::UMatData *u = new cv::UMatData(this);
		u->data = u->origdata = data;
		u->size = total;
		if (data0)
			u->flags |= cv::UMatData::USER_ALLOCATED;
		return u;
	}
	bool allocate(cv::UMatData *u, cv::AccessFlag, cv::UMatUsageFlags) const override
	{
		return u != nullptr;
	}
	void deallocate(cv::UMatData *u) const override
	{
		if (!u)
			return;
		if (!(u->flags & cv::UMatData::USER_ALLOCATED) && u->origdata != buf_)
			cv::fastFree(u->origdata);
		delete u;
	}

private:
	void *buf_;
	size_t cap_;
	mutable bool given_ = false;
};

} // namespace

extern "C" int cvw_decode_into(const void *buf, size_t len, const char *name, struct img *out,
			       int *bgr, struct sw_err *err)
{
	*bgr = 0;
	try {
		if (len == 0)
			return sw_err_set(err, "%s: empty file", name);
		cv::Mat raw(1, (int)len, CV_8U, const_cast<void *>(buf));
		/* the decoder writes its rows straight into out's buffer when the image fits it */
		ReuseAllocator reuse(out->data, out->data ? img_bytes(out) : 0);
		cv::Mat m;
		m.allocator = &reuse;
		cv::imdecode(raw, cv::IMREAD_UNCHANGED, &m);
		if (m.empty())
			return sw_err_set(err, "%s: not a decodable image (corrupt, truncated or unsupported format)", name);
		if (m.depth() != CV_8U && m.depth() != CV_16U && m.depth() != CV_32F) {
			cv::Mat f;
			m.convertTo(f, CV_32F);
			m = f;
		}
		if ((size_t)m.rows * (size_t)m.cols > IMG_MAX_PIXELS)
			return sw_err_set(err, "%s: image too large (%dx%d)", name, m.cols, m.rows);
		if (m.data == out->data && m.isContinuous()) {
			/* in place: the same bytes, perhaps another shape */
			out->w = m.cols;
			out->h = m.rows;
			out->c = m.channels();
			out->type = m.depth() == CV_8U ? IMG_U8 : m.depth() == CV_16U ? IMG_U16 : IMG_F32;
		} else {
			struct img fresh;
			if (from_mat(m, &fresh, err))
				return sw_err_prefix(err, "%s", name);
			img_free(out);
			*out = fresh;
		}
		*bgr = m.channels() >= 3;
		return 0;
	} catch (const std::exception &e) {
		return sw_err_set(err, "%s: cannot decode: %s", name, e.what());
	} catch (...) {
		return sw_err_set(err, "%s: cannot decode", name);
	}
}

extern "C" int cvw_decode(const void *buf, size_t len, const char *name, struct img *out,
			  struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	int bgr;
	if (cvw_decode_into(buf, len, name, out, &bgr, err)) {
		img_free(out);
		return -1;
	}
	if (bgr) {
		try {
			cv::Mat m = wrap(out);
			swap_rb(m);
		} catch (const std::exception &e) {
			img_free(out);
			return sw_err_set(err, "%s: cannot decode: %s", name, e.what());
		}
	}
	return 0;
}

extern "C" int cvw_encode(const struct img *im, const char *ext, int png_level,
			  unsigned char **out, size_t *len, struct sw_err *err)
{
	*out = NULL;
	*len = 0;
	try {
		cv::Mat m = wrap(im).clone();
		swap_rb(m);
		std::vector<int> params;
		if (strcmp(ext, ".png") == 0 && png_level >= 0) {
			params.push_back(cv::IMWRITE_PNG_COMPRESSION);
			params.push_back(png_level);
		}
		if (strcmp(ext, ".exr") == 0) {
			params.push_back(cv::IMWRITE_EXR_TYPE);
			params.push_back(cv::IMWRITE_EXR_TYPE_FLOAT);
		}
		std::vector<unsigned char> buf;
		if (!cv::imencode(ext, m, buf, params) || buf.empty())
			return sw_err_set(err, "cannot encode %s", ext);
		*out = (unsigned char *)malloc(buf.size());
		if (!*out)
			return sw_err_set(err, "out of memory encoding %s", ext);
		memcpy(*out, buf.data(), buf.size());
		*len = buf.size();
		return 0;
	} catch (const std::exception &e) {
		return sw_err_set(err, "cannot encode %s: %s", ext, e.what());
	} catch (...) {
		return sw_err_set(err, "cannot encode %s", ext);
	}
}

extern "C" int cvw_gaussian_blur(const struct img *src, struct img *dst, double sigma, int wrap_border,
				 struct sw_err *err)
{
	memset(dst, 0, sizeof *dst);
	if (check_f32(src, "gaussian blur", err))
		return -1;
	try {
		cv::Mat s = wrap(src);
		int r = (int)(sigma * 3.0 + 0.5);
		if (wrap_border && r > 0) {
			/* OpenCV's filters have no wrap border for blur: pad periodically, blur, crop. */
			int px = r < src->w ? r : src->w - 1, py = r < src->h ? r : src->h - 1;
			cv::Mat padded, blurred;
			cv::copyMakeBorder(s, padded, py, py, px, px, cv::BORDER_WRAP);
			cv::GaussianBlur(padded, blurred, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
			if (img_alloc(dst, src->w, src->h, src->c, IMG_F32, err))
				return -1;
			cv::Mat d = wrap(dst);
			blurred(cv::Rect(px, py, src->w, src->h)).copyTo(d);
		} else {
			if (img_alloc(dst, src->w, src->h, src->c, IMG_F32, err))
				return -1;
			cv::Mat d = wrap(dst);
			if (sigma <= 0)
				s.copyTo(d);
			else
				cv::GaussianBlur(s, d, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
		}
		return 0;
	} catch (const std::exception &e) {
		img_free(dst);
		return sw_err_set(err, "gaussian blur: %s", e.what());
	}
}

extern "C" int cvw_resize(const struct img *src, struct img *dst, int w, int h, struct sw_err *err)
{
	memset(dst, 0, sizeof *dst);
	if (check_f32(src, "resize", err))
		return -1;
	try {
		if (img_alloc(dst, w, h, src->c, IMG_F32, err))
			return -1;
		cv::Mat d = wrap(dst);
		int interp = (w < src->w || h < src->h) ? cv::INTER_AREA : cv::INTER_LINEAR;
		cv::resize(wrap(src), d, cv::Size(w, h), 0, 0, interp);
		return 0;
	} catch (const std::exception &e) {
		img_free(dst);
		return sw_err_set(err, "resize: %s", e.what());
	}
}

extern "C" int cvw_warp_affine(const struct img *src, struct img *dst, const double m[6], int w, int h,
			       int wrap_border, struct sw_err *err)
{
	return cvw_warp_affine_interp(src, dst, m, w, h, wrap_border, CVW_LINEAR, err);
}

extern "C" int cvw_warp_affine_interp(const struct img *src, struct img *dst, const double m[6], int w,
				      int h, int wrap_border, enum cvw_interp interp, struct sw_err *err)
{
	memset(dst, 0, sizeof *dst);
	if (check_f32(src, "warp", err))
		return -1;
	try {
		if (img_alloc(dst, w, h, src->c, IMG_F32, err))
			return -1;
		cv::Mat M = (cv::Mat_<double>(2, 3) << m[0], m[1], m[2], m[3], m[4], m[5]);
		cv::Mat d = wrap(dst);
		int flag = interp == CVW_CUBIC ? cv::INTER_CUBIC : interp == CVW_LANCZOS ? cv::INTER_LANCZOS4
										  : cv::INTER_LINEAR;
		cv::warpAffine(wrap(src), d, M, cv::Size(w, h), flag | cv::WARP_INVERSE_MAP,
			       wrap_border ? cv::BORDER_WRAP : cv::BORDER_REPLICATE);
		return 0;
	} catch (const std::exception &e) {
		img_free(dst);
		return sw_err_set(err, "warp: %s", e.what());
	}
}

extern "C" int cvw_dft(const struct img *src, struct img *dst, int inverse, struct sw_err *err)
{
	memset(dst, 0, sizeof *dst);
	if (check_f32(src, "dft", err))
		return -1;
	if ((inverse && src->c != 2) || (!inverse && src->c != 1))
		return sw_err_set(err, "dft: needs a %s image", inverse ? "2-channel complex" : "1-channel");
	try {
		if (img_alloc(dst, src->w, src->h, inverse ? 1 : 2, IMG_F32, err))
			return -1;
		cv::Mat d = wrap(dst);
		if (inverse)
			cv::dft(wrap(src), d, cv::DFT_INVERSE | cv::DFT_SCALE | cv::DFT_REAL_OUTPUT);
		else
			cv::dft(wrap(src), d, cv::DFT_COMPLEX_OUTPUT);
		return 0;
	} catch (const std::exception &e) {
		img_free(dst);
		return sw_err_set(err, "dft: %s", e.what());
	}
}

extern "C" int cvw_match_template(const struct img *src, const struct img *templ, struct img *dst,
				  struct sw_err *err)
{
	memset(dst, 0, sizeof *dst);
	if (check_f32(src, "match template", err) || check_f32(templ, "match template", err))
		return -1;
	if (src->c != 1 || templ->c != 1 || templ->w > src->w || templ->h > src->h)
		return sw_err_set(err, "match template: needs 1-channel images, template inside source");
	try {
		if (img_alloc(dst, src->w - templ->w + 1, src->h - templ->h + 1, 1, IMG_F32, err))
			return -1;
		cv::Mat d = wrap(dst);
		cv::matchTemplate(wrap(src), wrap(templ), d, cv::TM_CCOEFF_NORMED);
		return 0;
	} catch (const std::exception &e) {
		img_free(dst);
		return sw_err_set(err, "match template: %s", e.what());
	}
}

/* Hershey simplex's cap height is about 22 units of fontScale 1 (getTextSize's height). */
static double text_scale(double px)
{
	int base = 0;
	cv::Size one = cv::getTextSize("H", cv::FONT_HERSHEY_SIMPLEX, 1.0, 1, &base);
	return px / (one.height > 0 ? one.height : 22);
}

extern "C" int cvw_text_size(const char *text, double px, int thickness, int *w, int *h,
			     int *baseline, struct sw_err *err)
{
	try {
		int base = 0;
		cv::Size sz = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, text_scale(px),
					      thickness, &base);
		*w = sz.width;
		*h = sz.height;
		*baseline = base;
		return 0;
	} catch (const std::exception &e) {
		return sw_err_set(err, "text size: %s", e.what());
	}
}

extern "C" int cvw_put_text(struct img *im, const char *text, int x, int y, double px,
			    int thickness, const float rgb[3], struct sw_err *err)
{
	if (check_f32(im, "text", err))
		return -1;
	if (im->c != 3)
		return sw_err_set(err, "text: needs a 3-channel image, not %d", im->c);
	try {
		cv::Mat m = wrap(im);
		cv::putText(m, text, cv::Point(x, y), cv::FONT_HERSHEY_SIMPLEX, text_scale(px),
			    cv::Scalar(rgb[0], rgb[1], rgb[2]), thickness, cv::LINE_AA);
		return 0;
	} catch (const std::exception &e) {
		return sw_err_set(err, "text: %s", e.what());
	}
}
