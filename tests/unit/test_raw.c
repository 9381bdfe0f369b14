/* test_raw.c: RAW through LibRaw (src/img/raw.c) against LibRaw's own dcraw_emu developing the
 * same files with the options swatch documents (-4 -w -o 1 -q 0 -t 0: linear 16-bit, camera
 * white balance, sRGB primaries, bilinear demosaic, no flip): DNGs from tests/lib/dngwrite at
 * 12 bits packed, 14 bits in 16-bit samples (as cameras write them), 16 bits, both byte
 * orders, black levels and CFA layouts. Truncated files give an error naming the file. LibRaw's
 * OpenMP threads as the caller says, the image the same. Half size (LibRaw's half_size, for
 * solve.raw_half) against `dcraw_emu -h`. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>
#include <omp.h>

#include "base/fs.h"
#include "dngwrite.h"
#include "img/img.h"
#include "testutil.h"

static int have_dcraw_emu(void)
{
	return system("command -v dcraw_emu >/dev/null 2>&1") == 0;
}

static void test_against_dcraw_emu(void **state)
{
	(void)state;
	if (!have_dcraw_emu()) {
		printf("  skipped: dcraw_emu (Debian's libraw-bin, scripts/deps.sh) is not installed\n");
		skip();
	}
	const char *dir = tu_tmpdir("raw-emu");
	static const struct {
		const char *what;
		int bits, be;
		unsigned black, white;
		const char *cfa;
	} cases[] = {
		{ "12-bit packed RGGB", 12, 0, 0, 0, "RGGB" },
		{ "12-bit big-endian black 256", 12, 1, 256, 0, "BGGR" },
		{ "14-bit in 16 (white 16383) GRBG", 16, 0, 512, 16383, "GRBG" },
		{ "14-bit in 16 big-endian GBRG", 16, 1, 0, 16383, "GBRG" },
		{ "16-bit RGGB black 2048", 16, 0, 2048, 0, "RGGB" },
	};
	for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
		struct dng_opts o;
		dng_opts_default(&o);
		o.w = 320;
		o.h = 240;
		o.bits = cases[i].bits;
		o.big_endian = cases[i].be;
		o.black = cases[i].black;
		if (cases[i].white)
			o.white = cases[i].white;
		snprintf(o.cfa, sizeof o.cfa, "%s", cases[i].cfa);
		char path[4200], cmd[9000], tif[4300];
		snprintf(path, sizeof path, "%s/f%zu.dng", dir, i);
		struct sw_err err = { 0 };
		assert_int_equal(dng_write(path, &o, &err), 0);
		snprintf(cmd, sizeof cmd, "dcraw_emu -4 -w -o 1 -q 0 -t 0 -T '%s' >/dev/null 2>&1", path);
		assert_int_equal(system(cmd), 0);
		snprintf(tif, sizeof tif, "%s.tiff", path);
		struct img ours, theirs;
		struct img_meta meta;
		if (img_load(path, &ours, &meta, &err))
			fail_msg("%s", err.msg);
		if (img_load(tif, &theirs, NULL, &err))
			fail_msg("%s", err.msg);
		assert_true(meta.raw);
		assert_int_equal(ours.w, theirs.w);
		assert_int_equal(ours.h, theirs.h);
		assert_int_equal(ours.c, theirs.c);
		assert_int_equal(theirs.type, IMG_U16);
		const uint16_t *a = ours.data, *b = theirs.data;
		int worst = 0;
		double mean = 0;
		for (size_t j = 0; j < (size_t)ours.w * ours.h * ours.c; j++) {
			int d = abs((int)a[j] - (int)b[j]);
			worst = d > worst ? d : worst;
			mean += a[j];
		}
		mean /= (double)ours.w * ours.h * ours.c;
		printf("  %-34s %dx%d: largest difference from dcraw_emu %d (mean %.0f of 65535)\n", cases[i].what,
		       ours.w, ours.h, worst, mean);
		assert_int_equal(worst, 0);
		assert_true(mean > 1000); /* a scene, not black */
		img_free(&ours);
		img_free(&theirs);
	}
}

/* Half size (solve.raw_half): what `dcraw_emu -h` writes with the same options, sample for
 * sample, half as wide and high; each pixel the quad's own samples (a flat grey develops to
 * the same level as at full size), meta->half set. */
static void test_half_against_dcraw_emu(void **state)
{
	(void)state;
	if (!have_dcraw_emu()) {
		printf("  skipped: dcraw_emu (Debian's libraw-bin, scripts/deps.sh) is not installed\n");
		skip();
	}
	const char *dir = tu_tmpdir("raw-half");
	static const char *const cfa[] = { "RGGB", "GBRG" };
	for (int i = 0; i < 2; i++) {
		struct dng_opts o;
		dng_opts_default(&o);
		o.w = 320;
		o.h = 240;
		o.bits = 16;
		o.white = 16383;
		o.black = 512;
		snprintf(o.cfa, sizeof o.cfa, "%s", cfa[i]);
		char path[4200], cmd[9000], tif[4300];
		snprintf(path, sizeof path, "%s/h%d.dng", dir, i);
		struct sw_err err = { 0 };
		assert_int_equal(dng_write(path, &o, &err), 0);
		snprintf(cmd, sizeof cmd, "dcraw_emu -4 -w -o 1 -h -t 0 -T '%s' >/dev/null 2>&1", path);
		assert_int_equal(system(cmd), 0);
		snprintf(tif, sizeof tif, "%s.tiff", path);
		struct img ours = { 0 }, theirs;
		struct img_meta meta;
		if (img_load_raw_opts(path, &ours, &meta, 0, 1, &err))
			fail_msg("%s", err.msg);
		if (img_load(tif, &theirs, NULL, &err))
			fail_msg("%s", err.msg);
		assert_true(meta.raw);
		assert_true(meta.half);
		assert_int_equal(ours.w, 160);
		assert_int_equal(ours.h, 120);
		assert_int_equal(theirs.w, ours.w);
		assert_int_equal(theirs.h, ours.h);
		assert_int_equal(ours.c, theirs.c);
		const uint16_t *a = ours.data, *b = theirs.data;
		int worst = 0;
		for (size_t j = 0; j < (size_t)ours.w * ours.h * ours.c; j++) {
			int d = abs((int)a[j] - (int)b[j]);
			worst = d > worst ? d : worst;
		}
		printf("  half size %s %dx%d: largest difference from dcraw_emu -h %d\n", cfa[i], ours.w, ours.h, worst);
		assert_int_equal(worst, 0);
		img_free(&ours);
		img_free(&theirs);
	}
	/* a flat grey: the same level at half and at full size */
	struct dng_opts o;
	dng_opts_default(&o);
	o.w = 64;
	o.h = 48;
	o.level = 0.25;
	char path[4200];
	snprintf(path, sizeof path, "%s/grey.dng", dir);
	struct sw_err err = { 0 };
	assert_int_equal(dng_write(path, &o, &err), 0);
	struct img full, half = { 0 };
	struct img_meta meta;
	if (img_load_raw(path, &full, &meta, &err) || img_load_raw_opts(path, &half, NULL, 0, 1, &err))
		fail_msg("%s", err.msg);
	assert_false(meta.half);
	assert_int_equal(half.w, 32);
	assert_int_equal(half.h, 24);
	const uint16_t *f = full.data, *h = half.data;
	for (int c = 0; c < 3; c++) {
		size_t cx = (size_t)(24 * 64 + 32) * 3 + (size_t)c, hx = (size_t)(12 * 32 + 16) * 3 + (size_t)c;
		printf("  grey 0.25, channel %d: full %u, half %u\n", c, f[cx], h[hx]);
		assert_true(abs((int)f[cx] - (int)h[hx]) <= 2 + f[cx] / 500);
	}
	img_free(&full);
	img_free(&half);
}

/* A scan's frames one after the other into one buffer: the second develop lands where the
 * first did, with the samples a fresh develop gives */
static void test_into_kept_buffer(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("raw-into");
	struct sw_err err = { 0 };
	char a[4200], b[4200];
	struct dng_opts o;
	dng_opts_default(&o);
	o.w = 160;
	o.h = 120;
	snprintf(a, sizeof a, "%s/a.dng", dir);
	assert_int_equal(dng_write(a, &o, &err), 0);
	o.level = 0.3;
	snprintf(b, sizeof b, "%s/b.dng", dir);
	assert_int_equal(dng_write(b, &o, &err), 0);
	struct img kept = { 0 }, fresh;
	struct img_meta meta;
	if (img_load_raw_into(a, &kept, &meta, &err))
		fail_msg("%s", err.msg);
	void *buf = kept.data;
	if (img_load_raw_into(b, &kept, &meta, &err) || img_load_raw(b, &fresh, NULL, &err))
		fail_msg("%s", err.msg);
	assert_ptr_equal(kept.data, buf);
	assert_true(meta.raw);
	assert_memory_equal(kept.data, fresh.data, img_bytes(&fresh));
	/* a frame of another size replaces the buffer */
	img_free(&fresh);
	o.w = 64;
	o.h = 48;
	assert_int_equal(dng_write(a, &o, &err), 0);
	if (img_load_raw_into(a, &kept, NULL, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(kept.w, 64);
	img_free(&kept);
}

/* LibRaw's OpenMP threads (frames developing side by side take one each): the same image
 * whatever their number, and the caller's own thread count as it was after. */
static void test_threads(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("raw-threads");
	struct sw_err err = { 0 };
	char a[4200];
	struct dng_opts o;
	dng_opts_default(&o);
	o.w = 320;
	o.h = 240;
	snprintf(a, sizeof a, "%s/a.dng", dir);
	assert_int_equal(dng_write(a, &o, &err), 0);
	int before = omp_get_max_threads();
	struct img one = { 0 }, every = { 0 };
	if (img_load_raw_into_threads(a, &one, NULL, 1, &err) || img_load_raw_into_threads(a, &every, NULL, 0, &err))
		fail_msg("%s", err.msg);
	assert_int_equal(omp_get_max_threads(), before);
	assert_int_equal(one.w, every.w);
	assert_int_equal(one.h, every.h);
	assert_memory_equal(one.data, every.data, img_bytes(&every));
	img_free(&one);
	img_free(&every);
}

static void test_truncated(void **state)
{
	(void)state;
	const char *dir = tu_tmpdir("raw-cut");
	struct dng_opts o;
	dng_opts_default(&o);
	o.w = 320;
	o.h = 240;
	o.bits = 12;
	unsigned char *buf;
	size_t len;
	struct sw_err err = { 0 };
	assert_int_equal(dng_encode(&o, &buf, &len, &err), 0);
	size_t cuts[] = { 16, 300, len / 2, len - 100, len - 1 };
	for (size_t i = 0; i < sizeof cuts / sizeof *cuts; i++) {
		char name[64], path[4200];
		snprintf(name, sizeof name, "cut-%zu.dng", cuts[i]);
		tu_write(dir, name, buf, cuts[i]);
		snprintf(path, sizeof path, "%s/%s", dir, name);
		struct img im;
		memset(&err, 0, sizeof err);
		assert_int_equal(img_load(path, &im, NULL, &err), -1);
		printf("  cut at %zu of %zu: %s\n", cuts[i], len, err.msg);
		assert_non_null(strstr(err.msg, name));
		assert_null(im.data);
	}
	free(buf);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_against_dcraw_emu),
		cmocka_unit_test(test_half_against_dcraw_emu),
		cmocka_unit_test(test_into_kept_buffer),
		cmocka_unit_test(test_threads),
		cmocka_unit_test(test_truncated),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
