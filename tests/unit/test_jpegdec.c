/* test_jpegdec.c: JPEG through libjpeg-turbo (src/img/jpegdec.c) against OpenCV's decode of the
 * same files (cv.h): the Blender-rendered scenes' JPEG frames and the same render re-encoded by
 * libjpeg as progressive, with restart markers, 4:2:0, 4:4:4 and gray; CMYK left to OpenCV.
 * The frame stack's linear codes from a JPEG against the sRGB formula applied to OpenCV's
 * samples; a JPEG decoded while it arrives (a flow fed by another thread, its bytes given
 * back) into the same stack as from the file; truncated, corrupt and failed downloads give
 * errors naming the file. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <pthread.h>
#include <stdatomic.h>
#include <unistd.h>
#include <cmocka.h>

#include <jpeglib.h>

#include "base/flow.h"
#include "base/fs.h"
#include "img/cv.h"
#include "img/img.h"
#include "img/jpegdec.h"
#include "solve/frames.h"
#include "testutil.h"

static const char *src_dir(void)
{
	const char *s = getenv("SWATCH_SRC");
	return s && *s ? s : ".";
}

static void read_scene(const char *rel, char **buf, size_t *len)
{
	char path[4096];
	struct sw_err err = { 0 };
	snprintf(path, sizeof path, "%s/tests/scenes/%s", src_dir(), rel);
	if (sw_read_file(path, (size_t)1 << 28, buf, len, &err))
		fail_msg("%s", err.msg);
}

/* The largest sample difference of two images of one shape (fails on different shapes). */
static int max_diff(const struct img *a, const struct img *b)
{
	assert_int_equal(a->w, b->w);
	assert_int_equal(a->h, b->h);
	assert_int_equal(a->c, b->c);
	assert_int_equal(a->type, IMG_U8);
	assert_int_equal(b->type, IMG_U8);
	const uint8_t *p = a->data, *q = b->data;
	int mx = 0;
	for (size_t i = 0; i < img_bytes(a); i++) {
		int d = abs((int)p[i] - (int)q[i]);
		mx = d > mx ? d : mx;
	}
	return mx;
}

/* jpegdec's decode of buf against OpenCV's, whole and band by band. */
struct bands {
	const struct img *whole;
	int next, calls;
};

static int band_cmp(void *ctx, const struct img *band, int y0, int h, struct sw_err *err)
{
	(void)err;
	struct bands *b = ctx;
	assert_int_equal(y0, b->next);
	assert_int_equal(h, b->whole->h);
	assert_int_equal(band->w, b->whole->w);
	assert_int_equal(band->c, b->whole->c);
	size_t row = (size_t)band->w * (size_t)band->c;
	assert_memory_equal((const uint8_t *)b->whole->data + (size_t)y0 * row, band->data, (size_t)band->h * row);
	b->next += band->h;
	b->calls++;
	return 0;
}

static void against_opencv(const char *what, const void *buf, size_t len, int channels)
{
	struct sw_err err = { 0 };
	struct img ours = { 0 }, cv = { 0 }, viaimg = { 0 };
	if (jpegdec_decode_into(buf, len, what, &ours, 0, &err))
		fail_msg("%s: %s", what, err.msg);
	if (cvw_decode(buf, len, what, &cv, &err))
		fail_msg("%s: %s", what, err.msg);
	assert_int_equal(ours.c, channels);
	int d = max_diff(&ours, &cv);
	printf("  %-34s %dx%dx%d: largest difference from OpenCV %d\n", what, ours.w, ours.h, ours.c, d);
	assert_true(d <= 1); /* the same libjpeg-turbo: in practice 0 */
	/* img_decode goes through jpegdec now: the same samples */
	if (img_decode(buf, len, what, &viaimg, &err))
		fail_msg("%s: %s", what, err.msg);
	assert_memory_equal(viaimg.data, ours.data, img_bytes(&ours));
	/* B, G, R order */
	struct img bgr = { 0 };
	if (jpegdec_decode_into(buf, len, what, &bgr, 1, &err))
		fail_msg("%s: %s", what, err.msg);
	if (channels == 3) {
		const uint8_t *p = ours.data, *q = bgr.data;
		for (size_t i = 0; i < (size_t)ours.w * ours.h; i++)
			assert_true(p[3 * i] == q[3 * i + 2] && p[3 * i + 1] == q[3 * i + 1] && p[3 * i + 2] == q[3 * i]);
	}
	/* in place into the same buffer */
	void *keep = ours.data;
	memset(ours.data, 0x55, img_bytes(&ours));
	if (jpegdec_decode_into(buf, len, what, &ours, 0, &err))
		fail_msg("%s: %s", what, err.msg);
	assert_ptr_equal(ours.data, keep);
	assert_int_equal(max_diff(&ours, &viaimg), 0);
	struct bands b = { &ours, 0, 0 };
	if (jpegdec_decode_rows(buf, len, what, 0, band_cmp, &b, &err))
		fail_msg("%s: %s", what, err.msg);
	assert_int_equal(b.next, ours.h);
	img_free(&ours);
	img_free(&cv);
	img_free(&viaimg);
	img_free(&bgr);
}

/* A JPEG of im (U8, 1 or 3 channels, or 4 as CMYK) by libjpeg with the options given. */
struct enc_opts {
	int quality, progressive, restart_rows, h_samp; /* h_samp, v: luma sampling (2 2: 4:2:0) */
	int v_samp;
};

static unsigned char *encode(const struct img *im, const struct enc_opts *o, unsigned long *len)
{
	struct jpeg_compress_struct c;
	struct jpeg_error_mgr e;
	c.err = jpeg_std_error(&e);
	jpeg_create_compress(&c);
	unsigned char *out = NULL;
	*len = 0;
	jpeg_mem_dest(&c, &out, len);
	c.image_width = (JDIMENSION)im->w;
	c.image_height = (JDIMENSION)im->h;
	c.input_components = im->c;
	c.in_color_space = im->c == 1 ? JCS_GRAYSCALE : im->c == 4 ? JCS_CMYK : JCS_RGB;
	jpeg_set_defaults(&c);
	jpeg_set_quality(&c, o->quality, TRUE);
	if (im->c == 3) {
		c.comp_info[0].h_samp_factor = o->h_samp;
		c.comp_info[0].v_samp_factor = o->v_samp;
	}
	if (o->progressive)
		jpeg_simple_progression(&c);
	c.restart_in_rows = o->restart_rows;
	jpeg_start_compress(&c, TRUE);
	size_t stride = (size_t)im->w * (size_t)im->c;
	while (c.next_scanline < c.image_height) {
		JSAMPROW row = (JSAMPROW)im->data + c.next_scanline * stride;
		jpeg_write_scanlines(&c, &row, 1);
	}
	jpeg_finish_compress(&c);
	jpeg_destroy_compress(&c);
	return out;
}

/* The rendered scenes' JPEG frames (Blender Cycles, written by the scene script) */
static void test_scene_jpegs(void **state)
{
	(void)state;
	static const char *const files[] = { "twill-stripe/frames/light-0.jpg", "twill-stripe/frames/light-3.jpg",
					     "burlap-holes/frames/light-0.jpg", "plain-plaid/frames/light-1.jpg" };
	for (size_t i = 0; i < sizeof files / sizeof *files; i++) {
		char *buf;
		size_t len;
		read_scene(files[i], &buf, &len);
		against_opencv(files[i], buf, len, 3);
		free(buf);
	}
}

/* The same render re-encoded by libjpeg in the ways cameras write JPEGs */
static void test_encodings(void **state)
{
	(void)state;
	char *buf;
	size_t len;
	struct sw_err err = { 0 };
	struct img im = { 0 };
	read_scene("twill-stripe/frames/light-2.jpg", &buf, &len);
	if (jpegdec_decode_into(buf, len, "light-2.jpg", &im, 0, &err))
		fail_msg("%s", err.msg);
	free(buf);
	static const struct { const char *what; struct enc_opts o; int gray; } cases[] = {
		{ "baseline 4:4:4 q95", { 95, 0, 0, 1, 1 }, 0 },
		{ "baseline 4:2:2 q90", { 90, 0, 0, 2, 1 }, 0 },
		{ "baseline 4:2:0 q85", { 85, 0, 0, 2, 2 }, 0 },
		{ "progressive 4:2:0 q92", { 92, 1, 0, 2, 2 }, 0 },
		{ "restart every 2 rows 4:2:2", { 90, 0, 2, 2, 1 }, 0 },
		{ "gray q90", { 90, 0, 0, 1, 1 }, 1 },
		{ "gray progressive", { 90, 1, 1, 1, 1 }, 1 },
	};
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		struct img src = im, g = { 0 };
		if (cases[i].gray) {
			assert_int_equal(img_alloc(&g, im.w, im.h, 1, IMG_U8, &err), 0);
			for (size_t p = 0; p < (size_t)im.w * im.h; p++)
				((uint8_t *)g.data)[p] = ((uint8_t *)im.data)[3 * p + 1];
			src = g;
		}
		unsigned long n;
		unsigned char *jpg = encode(&src, &cases[i].o, &n);
		against_opencv(cases[i].what, jpg, n, src.c);
		free(jpg);
		img_free(&g);
	}
	/* CMYK: declined by jpegdec, decoded by OpenCV through img_decode */
	struct img cmyk;
	assert_int_equal(img_alloc(&cmyk, 64, 48, 4, IMG_U8, &err), 0);
	for (size_t p = 0; p < img_bytes(&cmyk); p++)
		((uint8_t *)cmyk.data)[p] = (uint8_t)(p * 7);
	struct enc_opts o = { 90, 0, 0, 1, 1 };
	unsigned long n;
	unsigned char *jpg = encode(&cmyk, &o, &n);
	struct img out = { 0 };
	assert_int_equal(jpegdec_decode_into(jpg, n, "cmyk.jpg", &out, 0, &err), JPEGDEC_DECLINED);
	assert_null(out.data);
	assert_non_null(strstr(err.msg, "CMYK"));
	if (img_decode(jpg, n, "cmyk.jpg", &out, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(out.w, 64);
	img_free(&out);
	free(jpg);
	img_free(&cmyk);
	/* not a JPEG at all */
	assert_int_equal(jpegdec_decode_into("\x89PNG\r\n\x1a\n", 8, "x.png", &out, 0, &err), JPEGDEC_DECLINED);
	img_free(&im);
}

/* The stack's codes from a JPEG against OpenCV's samples through the sRGB formula (in
 * double): a rendered frame, and the same cropped to an odd size (a last block partly past
 * the frame) */
static void stack_vs_formula(const char *path, const char *what)
{
	struct sw_err err = { 0 };
	char *buf;
	size_t len;
	if (sw_read_file(path, (size_t)1 << 28, &buf, &len, &err))
		fail_msg("%s", err.msg);
	struct img cv = { 0 };
	if (cvw_decode(buf, len, what, &cv, &err))
		fail_msg("%s", err.msg);
	for (int srgb = 0; srgb <= 1; srgb++) {
		struct ps_frames f;
		assert_int_equal(frames_begin(&f, 3, 0, srgb, 0.99, &err), 0);
		if (frames_add(&f, NULL, 1, path, what, &err))
			fail_msg("%s", err.msg);
		assert_int_equal(f.w, cv.w);
		assert_int_equal(f.h, cv.h);
		double worst = 0;
		size_t sat = 0;
		const uint8_t *s = cv.data;
		for (size_t i = 0; i < (size_t)cv.w * cv.h; i++) {
			int is_sat = s[3 * i] >= 253 || s[3 * i + 1] >= 253 || s[3 * i + 2] >= 253; /* 0.99 of 255 */
			assert_int_equal(ps_sample_sat(&f, 1, i), is_sat);
			if (is_sat) {
				sat++;
				continue;
			}
			for (int ch = 0; ch < 3; ch++) {
				double v = s[3 * i + ch] / 255.0;
				double lin = srgb ? (v <= 0.04045 ? v / 12.92 : pow((v + 0.055) / 1.055, 2.4)) : v;
				double want = lin * 65535.0;
				want = want > 65534 ? 65534 : want;
				double got = *ps_at(&f, 1, ch, i);
				double d = fabs(got - want);
				worst = d > worst ? d : worst;
			}
		}
		/* the last block's lanes past the frame read as black */
		for (size_t i = (size_t)cv.w * cv.h; i < f.nblocks * PS_LANES; i++)
			for (int ch = 0; ch < 3; ch++)
				assert_int_equal(*ps_at(&f, 1, ch, i), 0);
		printf("  %s %dx%d, %s: stack codes within %.3f of the formula (of 65535), %zu saturated pixels\n"
		       "  marked\n", what, cv.w, cv.h, srgb ? "sRGB" : "linear", worst, sat);
		assert_true(worst <= 0.51);
		frames_free(&f);
	}
	img_free(&cv);
	free(buf);
}

static void test_stack_linear(void **state)
{
	(void)state;
	char path[4096];
	snprintf(path, sizeof path, "%s/tests/scenes/twill-stripe/frames/light-1.jpg", src_dir());
	stack_vs_formula(path, "light-1.jpg");
	/* cropped to 383 x 381 and encoded again */
	struct sw_err err = { 0 };
	struct img im = { 0 }, crop;
	if (img_load(path, &im, NULL, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(img_alloc(&crop, 383, 381, 3, IMG_U8, &err), 0);
	for (int y = 0; y < crop.h; y++)
		memcpy((uint8_t *)crop.data + (size_t)y * crop.w * 3, (uint8_t *)im.data + (size_t)y * im.w * 3,
		       (size_t)crop.w * 3);
	struct enc_opts o = { 90, 0, 0, 2, 2 };
	unsigned long n;
	unsigned char *jpg = encode(&crop, &o, &n);
	const char *dir = tu_tmpdir("jpegodd");
	tu_write(dir, "odd.jpg", jpg, n);
	snprintf(path, sizeof path, "%s/odd.jpg", dir);
	stack_vs_formula(path, "odd.jpg");
	free(jpg);
	img_free(&crop);
	img_free(&im);
}

/* A download: the file's bytes given to a flow in small pieces by another thread. */
struct feeder {
	struct sw_flow *flow;
	const char *buf;
	size_t len, cut; /* stop at cut bytes (a short file) */
	int fail;        /* end the flow as failed */
};

static atomic_int banded; /* the observer has seen a band */

static void *feed(void *arg)
{
	struct feeder *fd = arg;
	size_t at = 0, end = fd->cut < fd->len ? fd->cut : fd->len;
	int paused = 0;
	while (at < end) {
		size_t n = end - at < 7001 ? end - at : 7001;
		memcpy(fd->flow->data + at, fd->buf + at, n);
		at += n;
		sw_flow_arrived(fd->flow, at);
		usleep(200);
		/* half-way, the rest held back until the decode has given a band (5 s at most): a
		 * decode that waited for the whole file would give none */
		for (int t = 0; !paused && at >= fd->len / 2 && t < 5000 && !atomic_load(&banded); t++)
			usleep(1000);
		paused |= at >= fd->len / 2;
	}
	sw_flow_end(fd->flow, !fd->fail);
	return NULL;
}

struct seen {
	int rows, bands;
	int early;               /* bands seen before the download ended */
	struct sw_flow *flow;
};

static void observe(void *ctx, const struct img *band, int y0, int h)
{
	struct seen *s = ctx;
	s->early += atomic_load(&s->flow->state) == SW_FLOW_ARRIVING;
	atomic_store(&banded, 1);
	assert_int_equal(y0, s->rows);
	assert_true(band->h >= 1 && y0 + band->h <= h);
	s->rows += band->h;
	s->bands++;
}

static int add_arriving(struct ps_frames *f, const char *buf, size_t len, size_t cut, int fail, int readers,
			struct seen *seen, struct sw_err *err)
{
	struct sw_flow flow;
	assert_int_equal(sw_flow_init(&flow, len, err), 0);
	if (readers)
		sw_flow_readers(&flow, 1);
	struct feeder fd = { &flow, buf, len, cut, fail };
	seen->flow = &flow;
	atomic_store(&banded, 0);
	pthread_t th;
	assert_int_equal(pthread_create(&th, NULL, feed, &fd), 0);
	int rc = frames_add_arriving(f, 0, &flow, "frames/light-0.jpg", observe, seen, err);
	pthread_join(th, NULL);
	if (rc == 0 && readers)
		assert_true(sw_flow_released(&flow)); /* the bytes read were given back */
	sw_flow_destroy(&flow);
	return rc;
}

static void test_arriving(void **state)
{
	(void)state;
	struct sw_err err = { 0 };
	/* a bigger frame than the scenes': the render tiled 3x3 and encoded 4:2:2 */
	char *buf;
	size_t len;
	struct img im = { 0 }, big;
	read_scene("twill-stripe/frames/light-0.jpg", &buf, &len);
	if (jpegdec_decode_into(buf, len, "light-0.jpg", &im, 0, &err))
		fail_msg("%s", err.msg);
	free(buf);
	assert_int_equal(img_alloc(&big, im.w * 3, im.h * 3, 3, IMG_U8, &err), 0);
	for (int y = 0; y < big.h; y++)
		for (int t = 0; t < 3; t++)
			memcpy((uint8_t *)big.data + ((size_t)y * big.w + (size_t)t * im.w) * 3,
			       (uint8_t *)im.data + (size_t)(y % im.h) * im.w * 3, (size_t)im.w * 3);
	struct enc_opts o = { 92, 0, 0, 2, 1 };
	unsigned long n;
	unsigned char *jpg = encode(&big, &o, &n);
	const char *dir = tu_tmpdir("jpegdec");
	tu_write(dir, "light-0.jpg", jpg, n);
	char path[4096];
	snprintf(path, sizeof path, "%s/light-0.jpg", dir);

	struct ps_frames whole, arr;
	assert_int_equal(frames_begin(&whole, 3, 0, 1, 0.99, &err), 0);
	if (frames_add(&whole, NULL, 0, path, "light-0.jpg", &err))
		fail_msg("%s", err.msg);
	for (int readers = 0; readers <= 1; readers++) {
		assert_int_equal(frames_begin(&arr, 3, 0, 1, 0.99, &err), 0);
		struct seen seen = { 0, 0, 0, NULL };
		if (add_arriving(&arr, (const char *)jpg, n, SIZE_MAX, 0, readers, &seen, &err))
			fail_msg("%s", err.msg);
		assert_int_equal(seen.rows, big.h);
		assert_true(seen.early > 0); /* decoded while it downloaded */
		assert_int_equal(arr.w, whole.w);
		for (size_t b = 0; b < whole.nblocks; b++)
			assert_memory_equal(ps_block(&arr, b, 0), ps_block(&whole, b, 0), 3 * PS_LANES * sizeof(uint16_t));
		printf("  arriving in 7001-byte pieces%s: %d bands, %d before the download ended, the stack\n"
		       "  the file's\n", readers ? ", bytes given back" : "", seen.bands, seen.early);
		frames_free(&arr);
	}
	/* cut short, and a failed download: errors naming the file */
	size_t cuts[] = { 2, 300, n / 2, n - 2 };
	for (size_t i = 0; i < sizeof cuts / sizeof *cuts; i++) {
		assert_int_equal(frames_begin(&arr, 3, 0, 1, 0.99, &err), 0);
		struct seen seen = { 0, 0, 0, NULL };
		memset(&err, 0, sizeof err);
		assert_int_not_equal(add_arriving(&arr, (const char *)jpg, n, cuts[i], 0, 1, &seen, &err), 0);
		printf("  cut at %zu: %s\n", cuts[i], err.msg);
		assert_non_null(strstr(err.msg, "light-0.jpg"));
		frames_free(&arr);
	}
	assert_int_equal(frames_begin(&arr, 3, 0, 1, 0.99, &err), 0);
	struct seen seen = { 0, 0, 0, NULL };
	assert_int_not_equal(add_arriving(&arr, (const char *)jpg, n, n / 3, 1, 0, &seen, &err), 0);
	printf("  failed download: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "download failed"));
	frames_free(&arr);
	frames_free(&whole);
	free(jpg);
	img_free(&big);
	img_free(&im);
}

/* Truncated and corrupt files: errors naming the file, never a crash */
static void test_bad_files(void **state)
{
	(void)state;
	char *buf;
	size_t len;
	struct sw_err err = { 0 };
	read_scene("plain-plaid/frames/light-0.jpg", &buf, &len);
	struct img out = { 0 };
	size_t cuts[] = { 3, 20, 200, len / 3, len - 2 };
	for (size_t i = 0; i < sizeof cuts / sizeof *cuts; i++) {
		assert_int_equal(jpegdec_decode_into(buf, cuts[i], "frames/light-0.jpg", &out, 0, &err), -1);
		assert_non_null(strstr(err.msg, "frames/light-0.jpg"));
		assert_null(out.data);
		assert_int_equal(img_decode(buf, cuts[i], "frames/light-0.jpg", &out, &err), -1);
		assert_non_null(strstr(err.msg, "light-0.jpg"));
	}
	printf("  truncated: %s\n", err.msg);
	/* corrupt entropy-coded data: runs of bytes overwritten, each somewhere else */
	char *bad = malloc(len);
	int failed = 0;
	for (int t = 0; t < 40; t++) {
		memcpy(bad, buf, len);
		size_t at = len / 4 + (size_t)t * (len / 2 / 40);
		for (size_t j = 0; j < 64 && at + j < len - 2; j++)
			bad[at + j] = (char)(bad[at + j] ^ (0x5a + j));
		memset(&err, 0, sizeof err);
		int rc = jpegdec_decode_into(bad, len, "frames/light-0.jpg", &out, 0, &err);
		if (rc) {
			assert_non_null(strstr(err.msg, "frames/light-0.jpg"));
			failed++;
		} else {
			img_free(&out);
		}
	}
	printf("  %d of 40 corrupted files refused (the rest decode to other samples without a\n"
	       "  marker libjpeg can tell), e.g. %s\n", failed, err.msg);
	assert_true(failed > 0);
	/* a frame in a scan: frames_add names it too */
	const char *dir = tu_tmpdir("jpegbad");
	tu_write(dir, "short.jpg", buf, len / 2);
	char path[4096];
	snprintf(path, sizeof path, "%s/short.jpg", dir);
	struct ps_frames f;
	assert_int_equal(frames_begin(&f, 3, 0, 1, 0.99, &err), 0);
	assert_int_equal(frames_add(&f, NULL, 0, path, "frames/short.jpg", &err), -1);
	printf("  frames_add: %s\n", err.msg);
	assert_non_null(strstr(err.msg, "short.jpg"));
	assert_non_null(strstr(err.msg, "truncated"));
	frames_free(&f);
	free(bad);
	free(buf);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_scene_jpegs),
		cmocka_unit_test(test_encodings),
		cmocka_unit_test(test_stack_linear),
		cmocka_unit_test(test_arriving),
		cmocka_unit_test(test_bad_files),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
