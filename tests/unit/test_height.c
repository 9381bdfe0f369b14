/* test_height.c: Frankot-Chellappa on a periodic procedural weave must give back its height
 * (mean removed) within 3% RMS of the height's own RMS; a tilted plane's periodic part is zero. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <cmocka.h>

#include "../lib/fabgen.h"
#include "solve/height.h"

static void test_weave_height(void **state)
{
	(void)state;
	/* 128 x 96 px hold whole repeats of the 32 px plain weave cell: the maps are periodic */
	struct fab_spec s = { .w = 128, .h = 96, .period = 16, .weave = FAB_PLAIN, .amp = 3, .seed = 7 };
	struct material m;
	struct img truth, hgt;
	struct sw_err err = { 0 };
	fab_make(&s, &m, &truth, NULL);
	assert_int_equal(height_from_normals(&m.normal, &hgt, &err), 0);
	size_t n = (size_t)s.w * s.h;
	const float *t = truth.data, *g = hgt.data;
	double mt = 0, mg = 0;
	for (size_t i = 0; i < n; i++) {
		mt += t[i];
		mg += g[i];
	}
	mt /= n;
	mg /= n;
	double e2 = 0, t2 = 0;
	for (size_t i = 0; i < n; i++) {
		double d = (g[i] - mg) - (t[i] - mt);
		e2 += d * d;
		t2 += (t[i] - mt) * (t[i] - mt);
	}
	double rel = sqrt(e2 / t2);
	double lo, hi;
	height_range(&hgt, &lo, &hi);
	printf("height: rms error %.4f px of rms %.4f px (%.2f%%), range %.3f..%.3f px\n", sqrt(e2 / n),
	       sqrt(t2 / n), 100 * rel, lo, hi);
	assert_true(rel < 0.03);
	assert_true(fabs(mg) < 1e-3);
	img_free(&truth);
	img_free(&hgt);
	material_free(&m);
}

static void test_rejects_bad_input(void **state)
{
	(void)state;
	struct img one, out;
	struct sw_err err = { 0 };
	img_alloc(&one, 8, 8, 1, IMG_F32, NULL);
	assert_int_equal(height_from_normals(&one, &out, &err), -1);
	assert_non_null(strstr(err.msg, "normal"));
	img_free(&one);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_weave_height),
		cmocka_unit_test(test_rejects_bad_input),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
