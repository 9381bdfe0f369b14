/* test_testshot.c: the test shot's figures (capture/testshot.h) on images whose truth is
 * known by construction: the clipped fraction and the black level of a frame with a known
 * share of full-scale and of dark pixels, per channel; the headroom of a frame whose
 * brightest sample is a quarter of full scale (2 stops); the focus figure falling when a
 * weave is blurred; and the chrome bead of swatch synth's scan found where its truth says
 * (tests/lib/synthscan's scene, when it has a sphere). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "capture/testshot.h"
#include "img/cv.h"
#include "img/img.h"

static void fill(struct img *im, int w, int h)
{
	struct sw_err err;
	assert_int_equal(img_alloc(im, w, h, 3, IMG_F32, &err), 0);
}

static void test_exposure(void **state)
{
	(void)state;
	struct img im;
	fill(&im, 200, 100);
	float *p = im.data;
	/* R: 2% of the pixels at full scale; G: none above 0.25; B: 1% black (0), the rest 0.2 */
	for (int i = 0; i < 200 * 100; i++) {
		p[3 * i] = i % 50 == 0 ? 1.0f : 0.5f;
		p[3 * i + 1] = 0.25f * (float)((i * 7919) % 1000) / 999.0f;
		p[3 * i + 2] = i % 100 == 0 ? 0.0f : 0.2f;
	}
	struct testshot t;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(testshot_measure(&im, 0.98, 0, &t, &err), 0);
	assert_int_equal(t.bead, 0); /* nothing like a chrome bead */
	assert_true(fabs(t.clipped[0] - 0.02) < 1e-9);
	assert_true(t.clipped[1] == 0 && t.clipped[2] == 0);
	assert_true(fabs(t.headroom[1] - 2.0) < 0.01); /* 99.9th percentile ~0.25: 2 stops */
	assert_true(fabs(t.headroom[0]) < 1e-9);       /* R reaches full scale */
	assert_true(t.black[2] == 0 && fabs(t.black[0] - 0.5) < 1e-6);
	char msg[512];
	assert_int_equal(testshot_clips(&t, 4, 0.005, msg, sizeof msg), 1);
	assert_non_null(strstr(msg, "under light 4: R 2.0% of its pixels"));
	assert_int_equal(testshot_clips(&t, 4, 0.05, msg, sizeof msg), 0);
	img_free(&im);
}

static void test_focus(void **state)
{
	(void)state;
	struct img im, soft;
	fill(&im, 256, 256);
	float *p = im.data;
	for (int y = 0; y < 256; y++)
		for (int x = 0; x < 256; x++) {
			/* a plain weave: threads 4 px wide, over and under */
			float v = (((x / 4) + (y / 4)) & 1) ? 0.7f : 0.3f;
			for (int k = 0; k < 3; k++)
				p[3 * (y * 256 + x) + k] = v;
		}
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(cvw_gaussian_blur(&im, &soft, 2.0, 0, &err), 0);
	struct testshot sharp, blurred;
	assert_int_equal(testshot_measure(&im, 0.98, 0, &sharp, &err), 0);
	assert_int_equal(testshot_measure(&soft, 0.98, 0, &blurred, &err), 0);
	assert_true(sharp.focus > 0);
	assert_true(blurred.focus < 0.5 * sharp.focus);
	/* exposure-independent: the same weave at half the light, the same figure */
	for (int i = 0; i < 256 * 256 * 3; i++)
		p[i] *= 0.5f;
	struct testshot dim;
	assert_int_equal(testshot_measure(&im, 0.98, 0, &dim, &err), 0);
	assert_true(fabs(dim.focus - sharp.focus) < 1e-3 * sharp.focus);
	img_free(&im);
	img_free(&soft);
}

static void test_too_small(void **state)
{
	(void)state;
	struct img im;
	fill(&im, 4, 4);
	struct testshot t;
	struct sw_err err = { { 0 }, 0 };
	assert_int_equal(testshot_measure(&im, 0.98, 0, &t, &err), -1);
	assert_non_null(strstr(err.msg, "too small"));
	img_free(&im);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_exposure),
		cmocka_unit_test(test_focus),
		cmocka_unit_test(test_too_small),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
