/* test_uwpsm.c: the solver on real captures (../shared/data/uw-psm): light calibration from
 * the chrome sphere against lights.txt, and buddha's normals against buddha.normals.dat.
 * Skips (77) when the shared data is absent. Prints the figures. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "base/fs.h"
#include "base/json.h"
#include "img/img.h"
#include "maps/material.h"
#include "pipeline/pipeline.h"
#include "testutil.h"

static char data[4096], tmp[4096];

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

static void test_chrome_calibration(void **state)
{
	(void)state;
	char dir[4200], out[4200], ref[4200];
	snprintf(dir, sizeof dir, "%s/chrome", data);
	snprintf(out, sizeof out, "%s/uwpsm-calib.json", tmp);
	snprintf(ref, sizeof ref, "%s/lights.txt", data);
	json_t *j = NULL;
	struct sw_err err = { { 0 }, 0 };
	int rc = calibrate_scan(dir, out, &j, &err);
	if (rc)
		fprintf(stderr, "calibrate: %s\n", err.msg);
	assert_int_equal(rc, 0);
	assert_true(sw_exists(out));
	FILE *f = fopen(ref, "r");
	assert_non_null(f);
	int n;
	assert_int_equal(fscanf(f, "%d", &n), 1);
	json_t *ls = json_object_get(j, "lights");
	assert_int_equal((int)json_array_size(ls), n);
	double sum = 0, worst = 0;
	for (int k = 0; k < n; k++) {
		double r[3], d[3];
		assert_int_equal(fscanf(f, "%lf %lf %lf", &r[0], &r[1], &r[2]), 3);
		assert_int_equal(sw_json_numbers(json_object_get(json_array_get(ls, (size_t)k), "direction"), d, 3), 0);
		double e = tu_angle_deg(r, d);
		printf("uw-psm chrome light %2d: calibrated [%.4f %.4f %.4f] reference [%.4f %.4f %.4f] error %.2f deg\n",
		       k, d[0], d[1], d[2], r[0], r[1], r[2], e);
		sum += e;
		worst = e > worst ? e : worst;
	}
	fclose(f);
	printf("uw-psm chrome: mean angular error %.2f deg, worst %.2f deg (%s projection)\n", sum / n, worst,
	       json_string_value(json_object_get(j, "projection")));
	/* the reference is not exact (its implied sphere is larger than the mask): a few degrees */
	assert_true(sum / n < 4.0);
	assert_true(worst < 10.0);
	json_decref(j);
}

static void test_buddha_normals(void **state)
{
	(void)state;
	char dir[4200], out[4200], path[4300];
	snprintf(dir, sizeof dir, "%s/buddha", data);
	snprintf(out, sizeof out, "%s/uwpsm-buddha", tmp);
	struct solve_opts o;
	solve_opts_default(&o);
	o.outdir = out;
	o.flatten = 0;        /* a statue is not a flat swatch */
	o.flatten_albedo = 0;
	o.preview = 0;
	o.formats = EXPORT_PNG | EXPORT_EXR; /* normal.exr read back below (half floats) */
	o.tile = 0;
	struct solve_result res;
	struct sw_err err = { { 0 }, 0 };
	int rc = solve_scan(dir, &o, &res, &err);
	if (rc)
		fprintf(stderr, "solve: %s\n", err.msg);
	assert_int_equal(rc, 0);
	json_t *t = json_object_get(res.material, "timings");
	printf("buddha timings: load %.3f solve %.3f total %.3f s\n", json_number_value(json_object_get(t, "load")),
	       json_number_value(json_object_get(t, "solve")), json_number_value(json_object_get(t, "total")));
	solve_result_free(&res);

	snprintf(path, sizeof path, "%s/normal.exr", out);
	struct img nm, mask;
	assert_int_equal(img_load(path, &nm, NULL, &err), 0);
	snprintf(path, sizeof path, "%s/buddha.mask.png", dir);
	assert_int_equal(img_load(path, &mask, NULL, &err), 0);
	snprintf(path, sizeof path, "%s/buddha.normals.dat", dir);
	FILE *f = fopen(path, "rb");
	assert_non_null(f);
	int32_t wh[2];
	assert_int_equal(fread(wh, 4, 2, f), 2);
	assert_int_equal(wh[0], nm.w);
	assert_int_equal(wh[1], nm.h);
	size_t np = (size_t)wh[0] * (size_t)wh[1];
	float *ref = malloc(np * 3 * sizeof(float));
	assert_int_equal(fread(ref, sizeof(float), np * 3, f), np * 3);
	fclose(f);
	double *errs = malloc(np * sizeof(double));
	size_t ne = 0;
	double sum = 0;
	for (int y = 0; y < nm.h; y++)
		for (int x = 0; x < nm.w; x++) {
			const uint8_t *mp = (const uint8_t *)mask.data + ((size_t)y * (size_t)mask.w + (size_t)x) * (size_t)mask.c;
			if (mp[0] < 128)
				continue;
			const float *r = ref + ((size_t)(nm.h - 1 - y) * (size_t)nm.w + (size_t)x) * 3; /* bottom-up */
			if (r[0] == 0 && r[1] == 0 && r[2] == 0)
				continue;
			const float *n = img_f32(&nm, x, y);
			double a[3] = { n[0], n[1], n[2] }, b[3] = { r[0], r[1], r[2] };
			errs[ne] = tu_angle_deg(a, b);
			sum += errs[ne++];
		}
	qsort(errs, ne, sizeof *errs, cmp_double);
	double med = errs[ne / 2], p90 = errs[(size_t)(ne * 0.9)];
	printf("uw-psm buddha: %zu pixels in the mask; angular error to buddha.normals.dat: median %.2f deg, "
	       "mean %.2f deg, 90th percentile %.2f deg\n", ne, med, sum / (double)ne, p90);
	assert_true(ne > 10000);
	assert_true(med <= 2.0);
	free(errs);
	free(ref);
	img_free(&nm);
	img_free(&mask);
}

int main(void)
{
	const char *shared = getenv("SWATCH_SHARED");
	const char *t = getenv("SWATCH_TMP");
	snprintf(data, sizeof data, "%s/data/uw-psm", shared ? shared : "../shared");
	snprintf(tmp, sizeof tmp, "%s", t ? t : "/tmp");
	char probe[4200];
	snprintf(probe, sizeof probe, "%s/chrome/scan.json", data);
	if (!sw_exists(probe)) {
		printf("skip: %s is absent (SWATCH_SHARED unset or data not shipped)\n", data);
		return 77;
	}
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_chrome_calibration),
		cmocka_unit_test(test_buddha_normals),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
