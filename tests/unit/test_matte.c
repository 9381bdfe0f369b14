/* test_matte.c: triangulation matting of a perforated procedural swatch over two uneven
 * backdrops with noise: alpha within 0.03 mean absolute error of its truth, with clean frames
 * and with the backdrops estimated; the fill under the holes; the matte from a scan folder;
 * the solid part a perforated swatch's lamps are placed from (matte_solid) against a brute
 * force erosion. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>
#include <string.h>
#include <cmocka.h>

#include "../lib/fabgen.h"
#include "solve/matte.h"

#define W 256
#define H 224
#define EDGE 16 /* bare backdrop around the swatch, as in a real frame */

struct frames {
	struct img truth, iw, ib, bw, bb, cw, cb; /* cw, cb: clean frames (backdrop + noise) */
	struct material m;
};

static void backdrop(int x, int y, int white, float out[3])
{
	double u = 2.0 * x / W - 1, v = 2.0 * y / H - 1;
	if (white) {
		double g = 0.85 * (1 - 0.15 * (u * u + v * v)) * (1 + 0.05 * u);
		out[0] = (float)g;
		out[1] = (float)(0.97 * g);
		out[2] = (float)(0.93 * g);
	} else {
		out[0] = (float)(0.03 + 0.015 * u);
		out[1] = (float)(0.025 + 0.01 * v);
		out[2] = (float)(0.035);
	}
}

static void make_frames(struct frames *f, double noise)
{
	struct fab_spec s = { .w = W, .h = H, .period = 10, .weave = FAB_PLAIN, .amp = 3, .holes = 1, .seed = 11 };
	fab_make(&s, &f->m, NULL, NULL);
	img_alloc(&f->truth, W, H, 1, IMG_F32, NULL);
	struct img *all[6] = { &f->iw, &f->ib, &f->bw, &f->bb, &f->cw, &f->cb };
	for (int i = 0; i < 6; i++)
		img_alloc(all[i], W, H, 3, IMG_F32, NULL);
	unsigned st = 99;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			int inside = x >= EDGE && y >= EDGE && x < W - EDGE && y < H - EDGE;
			float a = inside ? *img_f32(&f->m.alpha, x, y) : 0.0f;
			*img_f32(&f->truth, x, y) = a;
			float bw[3], bb[3];
			backdrop(x, y, 1, bw);
			backdrop(x, y, 0, bb);
			const float *fg = img_f32(&f->m.albedo, x, y);
			for (int k = 0; k < 3; k++) {
				img_f32(&f->bw, x, y)[k] = bw[k];
				img_f32(&f->bb, x, y)[k] = bb[k];
				img_f32(&f->iw, x, y)[k] = (float)(a * fg[k] + (1 - a) * bw[k] + noise * fab_gauss(&st));
				img_f32(&f->ib, x, y)[k] = (float)(a * fg[k] + (1 - a) * bb[k] + noise * fab_gauss(&st));
				img_f32(&f->cw, x, y)[k] = (float)(bw[k] + noise * fab_gauss(&st));
				img_f32(&f->cb, x, y)[k] = (float)(bb[k] + noise * fab_gauss(&st));
			}
		}
	/* the maps the solver hands over: the fabric's albedo inside, its holes solved as dark */
	img_free(&f->m.alpha);
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			float a = *img_f32(&f->truth, x, y);
			float *al = img_f32(&f->m.albedo, x, y);
			for (int k = 0; k < 3; k++)
				al[k] *= a;
		}
}

static void free_frames(struct frames *f)
{
	struct img *all[7] = { &f->truth, &f->iw, &f->ib, &f->bw, &f->bb, &f->cw, &f->cb };
	for (int i = 0; i < 7; i++)
		img_free(all[i]);
	material_free(&f->m);
}

static double mae(const struct img *a, const struct img *b)
{
	double s = 0;
	size_t n = (size_t)a->w * a->h;
	for (size_t i = 0; i < n; i++)
		s += fabs(((float *)a->data)[i] - ((float *)b->data)[i]);
	return s / (double)n;
}

static void test_clean_frames(void **state)
{
	(void)state;
	struct frames f;
	struct img a;
	struct sw_err err = { 0 };
	make_frames(&f, 0.004);
	assert_int_equal(matte_triangulate(&f.iw, &f.ib, &f.cw, &f.cb, &a, &err), 0);
	double e = mae(&a, &f.truth);
	printf("alpha from clean frames: MAE %.4f\n", e);
	assert_true(e <= 0.03);
	img_free(&a);
	free_frames(&f);
}

static void test_estimated_backdrops(void **state)
{
	(void)state;
	struct frames f;
	struct img a, bw, bb;
	struct sw_err err = { 0 };
	double bare;
	make_frames(&f, 0.004);
	assert_int_equal(matte_estimate_backdrops(&f.iw, &f.ib, &bw, &bb, &bare, &err), 0);
	assert_non_null(bw.data);
	assert_int_equal(matte_triangulate(&f.iw, &f.ib, &bw, &bb, &a, &err), 0);
	double e = mae(&a, &f.truth), eb = mae(&bw, &f.bw);
	printf("alpha from estimated backdrops: MAE %.4f (bare %.3f, white backdrop error %.4f)\n", e, bare, eb);
	assert_true(e <= 0.03);
	img_free(&a);
	img_free(&bw);
	img_free(&bb);
	free_frames(&f);
}

static void test_wrong_backdrop_fails_bound(void **state)
{
	(void)state;
	/* a white backdrop taken 25% too bright gives an alpha outside the bound: the test can fail */
	struct frames f;
	struct img a;
	struct sw_err err = { 0 };
	make_frames(&f, 0.004);
	float *d = f.cw.data;
	for (size_t i = 0; i < (size_t)W * H * 3; i++)
		d[i] *= 1.25f;
	assert_int_equal(matte_triangulate(&f.iw, &f.ib, &f.cw, &f.cb, &a, &err), 0);
	double e = mae(&a, &f.truth);
	printf("alpha with a white backdrop 25%% too bright: MAE %.4f\n", e);
	assert_true(e > 0.03);
	img_free(&a);
	free_frames(&f);
}

static void test_opaque(void **state)
{
	(void)state;
	/* an opaque swatch filling the frame shows no backdrop: no matte */
	struct img iw, ib, bw, bb;
	struct sw_err err = { 0 };
	double bare;
	img_alloc(&iw, 64, 64, 3, IMG_F32, NULL);
	img_alloc(&ib, 64, 64, 3, IMG_F32, NULL);
	unsigned st = 5;
	for (size_t i = 0; i < 64 * 64 * 3; i++) {
		float v = 0.4f + 0.1f * (float)((i / 3) % 7) / 7.0f;
		((float *)iw.data)[i] = v + 0.003f * (float)fab_gauss(&st);
		((float *)ib.data)[i] = v + 0.003f * (float)fab_gauss(&st);
	}
	assert_int_equal(matte_estimate_backdrops(&iw, &ib, &bw, &bb, &bare, &err), 0);
	assert_null(bw.data);
	img_free(&iw);
	img_free(&ib);
}

static void test_fill(void **state)
{
	(void)state;
	struct frames f;
	struct sw_err err = { 0 };
	make_frames(&f, 0.004);
	img_copy(&f.truth, &f.m.alpha, NULL);
	double fab = 0, hole = 0;
	size_t nf = 0, nh = 0;
	assert_int_equal(matte_fill(&f.m, &err), 0);
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			float a = *img_f32(&f.truth, x, y);
			const float *al = img_f32(&f.m.albedo, x, y), *n = img_f32(&f.m.normal, x, y);
			double lum = (al[0] + al[1] + al[2]) / 3;
			assert_true(fabs(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] - 1) < 1e-3);
			if (a >= 0.9f) {
				fab += lum;
				nf++;
			} else if (a < 0.05f) {
				hole += lum;
				nh++;
			}
		}
	fab /= nf;
	hole /= nh;
	printf("albedo: fabric %.4f, filled holes %.4f\n", fab, hole);
	assert_true(nh > 100);
	/* the holes take the fabric's colour, not the black they were solved as */
	assert_true(hole > 0.8 * fab && hole < 1.2 * fab);
	free_frames(&f);
}

/* Where the yarn covers part of a pixel the solve's albedo is the yarn's times alpha plus the
 * black card's (as the light frames saw it) times 1 - alpha; the fill gives the yarn's own
 * colour back there (unpremultiplied, the card taken out), not a darker, card-tinted edge. */
static void test_unpremultiplied(void **state)
{
	(void)state;
	struct frames f;
	struct sw_err err = { 0 };
	make_frames(&f, 0.004);
	img_copy(&f.truth, &f.m.alpha, NULL);
	const float rho[3] = { 0.6f, 0.4f, 0.2f }, K[3] = { 0.03f, 0.05f, 0.02f };
	size_t edge = 0;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			float a = *img_f32(&f.truth, x, y), *al = img_f32(&f.m.albedo, x, y);
			for (int k = 0; k < 3; k++)
				al[k] = a * rho[k] + (1 - a) * K[k];
			edge += a >= 0.25f && a < 0.99f;
		}
	assert_true(edge > 100);
	assert_int_equal(matte_fill(&f.m, &err), 0);
	double worst = 0;
	for (int y = 0; y < H; y++)
		for (int x = 0; x < W; x++) {
			float a = *img_f32(&f.truth, x, y);
			if (!(a >= 0.5f))
				continue;
			const float *al = img_f32(&f.m.albedo, x, y);
			for (int k = 0; k < 3; k++)
				worst = fmax(worst, fabs(al[k] - rho[k]));
		}
	printf("albedo where alpha >= 0.5 (%zu partly covered pixels): worst %.5f off the yarn's\n", edge, worst);
	assert_true(worst < 1e-3);
	free_frames(&f);
}

/* The shadow model on a lattice of holes over a card the swatch shadows: through each hole
 * the card is lit from 0.9 at the swatch's edge down to 0.35 in its middle. hole_px: the holes'
 * side; shadow: 0 for an unshadowed card. Returns the MAE of matte_shadow's alpha inside the
 * swatch, and in *plain that of 1 - t. */
static double shadow_case(int hole_px, int period, int shadow, double *plain)
{
	const int w = W, h = H;
	const size_t n = (size_t)w * h;
	float *t = malloc(n * sizeof *t), *g = malloc(n * sizeof *g), *a = malloc(n * sizeof *a),
	      *tr = malloc(n * sizeof *tr);
	assert_non_null(t && g && a && tr);
	unsigned st = 7;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			size_t i = (size_t)y * w + x;
			int inside = x >= EDGE && y >= EDGE && x < w - EDGE && y < h - EDGE;
			int hole = (x % period) < hole_px && (y % period) < hole_px;
			float al = inside && !hole ? 1.0f : 0.0f;
			double u = (x - w / 2.0) / (w / 2.0 - EDGE), v = (y - h / 2.0) / (h / 2.0 - EDGE);
			double S = inside && shadow ? 0.35 + 0.55 * fmin(1, fmax(fabs(u), fabs(v)) * fmax(fabs(u), fabs(v))) : 1.0;
			st = st * 1103515245u + 12345u;
			double nz = ((st >> 16) & 0x7fff) / 32768.0 - 0.5;
			tr[i] = al;
			t[i] = (float)((1 - al) * S + 0.02 * nz);
			g[i] = (float)(al * 0.3 + (1 - al) * 0.02 + 0.01 * nz);
		}
	struct sw_err err = { 0 };
	double e = 0, ep = 0;
	size_t cnt = 0;
	for (size_t i = 0; i < n; i++) {
		int x = (int)(i % (size_t)w), y = (int)(i / (size_t)w);
		if (x >= EDGE && y >= EDGE && x < w - EDGE && y < h - EDGE)
			ep += fabs(fmin(1, fmax(0, 1 - t[i])) - tr[i]);
	}
	assert_int_equal(matte_shadow(t, g, w, h, a, 0, &err), 0);
	for (size_t i = 0; i < n; i++) {
		int x = (int)(i % (size_t)w), y = (int)(i / (size_t)w);
		assert_true(a[i] >= 0 && a[i] <= 1);
		if (x >= EDGE && y >= EDGE && x < w - EDGE && y < h - EDGE) {
			e += fabs(a[i] - tr[i]);
			cnt++;
		}
	}
	free(t);
	free(g);
	free(a);
	free(tr);
	*plain = ep / (double)cnt;
	return e / (double)cnt;
}

static void test_shadow_model(void **state)
{
	(void)state;
	double plain, e = shadow_case(5, 12, 1, &plain);
	printf("shadowed card, 5 px holes: alpha MAE %.4f (1 - t: %.4f)\n", e, plain);
	assert_true(e < 0.01);
	assert_true(plain > 0.05);
	/* holes under 2 px have no core to measure the shadow from: the nearest cores (the bare
	 * backdrop around the swatch) give it; on an unshadowed card that is right */
	e = shadow_case(1, 6, 0, &plain);
	printf("unshadowed card, 1 px holes: alpha MAE %.4f (1 - t: %.4f)\n", e, plain);
	assert_true(e < 0.02);
}

static void test_from_scan(void **state)
{
	(void)state;
	char dir[] = "/tmp/swatch-matte-XXXXXX";
	assert_non_null(mkdtemp(dir));
	char path[512];
	struct frames f;
	struct sw_err err = { 0 };
	make_frames(&f, 0.004);
	struct scan s;
	scan_init(&s, dir, "matte-test");
	const char *names[4] = { "bw.png", "bb.png", "cw.png", "cb.png" };
	struct img *ims[4] = { &f.iw, &f.ib, &f.cw, &f.cb };
	for (int i = 0; i < 4; i++) {
		snprintf(path, sizeof path, "%s/%s", dir, names[i]);
		assert_int_equal(img_write_png(path, ims[i], 1, &err), 0);
	}
	assert_int_equal(scan_add_frame(&s, ROLE_BACKDROP, -1, BACKDROP_WHITE, "bw.png", &err), 0);
	assert_int_equal(scan_add_frame(&s, ROLE_BACKDROP, -1, BACKDROP_BLACK, "bb.png", &err), 0);
	json_t *info = json_object();
	assert_int_equal(matte_from_scan(&s, &f.m, info, &err), 1);
	double e1 = mae(&f.m.alpha, &f.truth);
	assert_int_equal(scan_add_frame(&s, ROLE_CLEAN, -1, BACKDROP_WHITE, "cw.png", &err), 0);
	assert_int_equal(scan_add_frame(&s, ROLE_CLEAN, -1, BACKDROP_BLACK, "cb.png", &err), 0);
	assert_int_equal(matte_from_scan(&s, &f.m, info, &err), 1);
	double e2 = mae(&f.m.alpha, &f.truth);
	printf("alpha from a scan folder: MAE %.4f estimated, %.4f with clean frames (%s)\n", e1, e2,
	       json_string_value(json_object_get(info, "backdrops")));
	assert_true(e1 <= 0.03 && e2 <= 0.03);
	json_decref(info);
	scan_free(&s);
	for (int i = 0; i < 4; i++) {
		snprintf(path, sizeof path, "%s/%s", dir, names[i]);
		unlink(path);
	}
	rmdir(dir);
	free_frames(&f);
}

/* matte_solid against the definition: every pixel within r (clipped at the frame) has
 * alpha >= 0.95; a swatch with square holes, a rim of partial alpha and an edge */
static void test_solid(void **state)
{
	(void)state;
	enum { w = 61, h = 47 };
	float *a = malloc(sizeof(float) * w * h), *got = malloc(sizeof(float) * w * h);
	assert_non_null(a);
	assert_non_null(got);
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			float v = x < 3 || y > h - 4 ? 0.0f : 1.0f;             /* off the swatch */
			int cx = x % 11, cy = y % 12;
			if (cx >= 4 && cx < 8 && cy >= 3 && cy < 6)
				v = 0.0f;                                         /* a hole */
			else if (cx == 3 && cy >= 3 && cy < 6)
				v = 0.9f;                                         /* its rim, partly backdrop */
			a[(size_t)y * w + x] = v;
		}
	for (int r = 0; r <= 3; r++) {
		size_t n = matte_solid(a, w, h, r, got), want_n = 0;
		for (int y = 0; y < h; y++)
			for (int x = 0; x < w; x++) {
				int want = 1;
				for (int dy = -r; dy <= r && want; dy++)
					for (int dx = -r; dx <= r && want; dx++) {
						int xx = x + dx, yy = y + dy;
						if (xx >= 0 && xx < w && yy >= 0 && yy < h)
							want = a[(size_t)yy * w + xx] >= 0.95f;
					}
				want_n += (size_t)want;
				assert_true(got[(size_t)y * w + x] == (want ? 1.0f : 0.0f));
			}
		assert_int_equal(n, want_n);
		printf("solid, r %d: %zu of %d px\n", r, n, w * h);
		assert_true(n > 0);
	}
	free(a);
	free(got);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_clean_frames),
		cmocka_unit_test(test_estimated_backdrops),
		cmocka_unit_test(test_wrong_backdrop_fails_bound),
		cmocka_unit_test(test_opaque),
		cmocka_unit_test(test_fill),
		cmocka_unit_test(test_unpremultiplied),
		cmocka_unit_test(test_shadow_model),
		cmocka_unit_test(test_from_scan),
		cmocka_unit_test(test_solid),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
