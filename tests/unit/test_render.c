/* test_render.c: the preview renderer and the flat relight: mip pyramids keep the mean and
 * wrap, mesh frames are orthonormal and agree with uv, relight and render of a flat
 * Lambertian material match a synthetic capture within its noise, the Ward highlight is
 * elongated along its direction (round when isotropic), the sheen is the lobe fit's
 * (maps/lobe.h) on a flat plane from overhead to grazing, alpha holes show the backdrop,
 * mipmaps stop the weave aliasing from afar, a weave on a plane at a grazing angle matches
 * its supersampled render (anisotropic footprints), threads do not change the image, material
 * folders load (tile/ first, EXR or PNG). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "render/render.h"
#include "render_fixture.h"
#include "maps/lobe.h"
#include "maps/material.h"
#include "testutil.h"
#include "base/fs.h"

#define PI 3.14159265358979323846

/* Deterministic normal deviates (Box-Muller over an LCG). */
static double gauss(unsigned long long *s)
{
	*s = *s * 6364136223846793005ull + 1442695040888963407ull;
	double u1 = ((*s >> 11) + 1.0) / 9007199254740993.0;
	*s = *s * 6364136223846793005ull + 1442695040888963407ull;
	double u2 = (*s >> 11) / 9007199254740992.0;
	return sqrt(-2 * log(u1)) * cos(2 * PI * u2);
}

static void must(int rc, const struct sw_err *err)
{
	if (rc)
		fail_msg("%s", err->msg);
}

/* A smooth Lambertian material: a gentle albedo gradient and gently tilted normals, so
 * filtering changes it far less than the noise of a capture. */
static void smooth_maps(int w, int h, struct img *albedo, struct img *normal)
{
	struct sw_err err;
	must(img_alloc(albedo, w, h, 3, IMG_F32, &err), &err);
	must(img_alloc(normal, w, h, 3, IMG_F32, &err), &err);
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			float *a = img_f32(albedo, x, y), *n = img_f32(normal, x, y);
			double fx = (double)x / w, fy = (double)y / h;
			a[0] = (float)(0.35 + 0.25 * fx);
			a[1] = (float)(0.30 + 0.20 * fy);
			a[2] = (float)(0.25 + 0.1 * sin(2 * PI * fx));
			double nx = 0.15 * sin(2 * PI * fx), ny = 0.12 * cos(2 * PI * fy);
			double l = sqrt(nx * nx + ny * ny + 1);
			n[0] = (float)(nx / l);
			n[1] = (float)(ny / l);
			n[2] = (float)(1 / l);
		}
}

static const double lights6[6][3] = {
	{ 0.62, 0.10, 0.78 }, { 0.25, 0.58, 0.77 }, { -0.40, 0.45, 0.80 },
	{ -0.64, -0.12, 0.76 }, { -0.20, -0.60, 0.77 }, { 0.38, -0.46, 0.80 },
};

/* Capture of light k: albedo * n.l + N(0, sigma). */
static void capture(const struct img *albedo, const struct img *normal, const double l[3],
		    double sigma, unsigned long long seed, struct img *out)
{
	struct sw_err err;
	must(img_alloc(out, albedo->w, albedo->h, 3, IMG_F32, &err), &err);
	double len = sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]);
	for (int y = 0; y < albedo->h; y++)
		for (int x = 0; x < albedo->w; x++) {
			const float *a = img_f32(albedo, x, y), *n = img_f32(normal, x, y);
			double d = (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]) / len;
			d = d > 0 ? d : 0;
			for (int c = 0; c < 3; c++)
				img_f32(out, x, y)[c] = (float)(a[c] * d + sigma * gauss(&seed));
		}
}

/* ---- textures ---- */

static void test_mips_keep_mean_and_wrap(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n;
	const int w = 37, h = 23;  /* odd sizes: fractional box weights */
	must(img_alloc(&a, w, h, 3, IMG_F32, &err), &err);
	must(img_alloc(&n, w, h, 3, IMG_F32, &err), &err);
	unsigned long long s = 7;
	double mean = 0;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			float v = (float)(0.5 + 0.2 * gauss(&s));
			v = v < 0 ? 0 : v > 1 ? 1 : v;
			float *p = img_f32(&a, x, y);
			p[0] = p[1] = p[2] = v;
			mean += v;
			img_f32(&n, x, y)[2] = 1;
		}
	mean /= w * h;
	struct rtex t;
	must(rtex_build(&t, &a, &n, NULL, &err), &err);
	assert_int_equal(t.lv[1].w, 18);
	assert_int_equal(t.lv[1].h, 11);
	assert_int_equal(t.lv[t.nlevels - 1].w, 1);
	assert_int_equal(t.lv[t.nlevels - 1].h, 1);
	for (int l = 0; l < t.nlevels; l++) {
		double m = 0;
		for (int i = 0; i < t.lv[l].w * t.lv[l].h; i++)
			m += t.lv[l].texels[i * RTEX_CH] / 65535.0;
		m /= t.lv[l].w * t.lv[l].h;
		assert_true(fabs(m - mean) < 1e-3);
	}
	/* level 0 at a texel centre is that texel; the tile repeats in u and v */
	float o[RTEX_CH], o2[RTEX_CH];
	rtex_sample(&t, (5 + 0.5f) / w, 1 - (3 + 0.5f) / h, 0, o);
	assert_true(fabsf(o[0] - img_f32(&a, 5, 3)[0]) < 1e-4f);
	assert_true(fabsf(o[3] - 1.0f) < 1e-6f);  /* opaque */
	assert_true(fabsf(o[6] - 1.0f) < 1e-4f);  /* n = +z */
	rtex_sample(&t, (5 + 0.5f) / w + 3, 1 - (3 + 0.5f) / h - 2, 0, o2);
	assert_true(fabsf(o[0] - o2[0]) < 1e-4f);
	/* across the border: halfway between the last and the first column */
	rtex_sample(&t, 0, 1 - (3 + 0.5f) / h, 0, o);
	float want = 0.5f * (img_f32(&a, w - 1, 3)[0] + img_f32(&a, 0, 3)[0]);
	assert_true(fabsf(o[0] - want) < 1e-4f);
	/* the coarsest level is the mean */
	rtex_sample(&t, 0.3f, 0.7f, 40, o);
	assert_true(fabs(o[0] - mean) < 1e-3);
	/* the lod of a footprint of 4 texels is 2 */
	assert_true(fabsf(rtex_lod(&t, 4.0f / w, 0, 0, 1.0f / h) - 2.0f) < 1e-4f);
	rtex_free(&t);
	img_free(&a);
	img_free(&n);
}

/* ---- meshes ---- */

static void test_mesh_frames(void **state)
{
	(void)state;
	struct sw_err err;
	for (int s = 0; s < 3; s++) {
		struct mesh m;
		must(mesh_make(&m, (enum render_shape)s, &err), &err);
		assert_true(m.nt > 0);
		for (int i = 0; i < m.nv; i++) {
			const float *n = m.nrm + 3 * i, *t = m.tan + 4 * i;
			assert_true(fabsf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] - 1) < 1e-4f);
			assert_true(fabsf(t[0] * t[0] + t[1] * t[1] + t[2] * t[2] - 1) < 1e-4f);
			assert_true(fabsf(n[0] * t[0] + n[1] * t[1] + n[2] * t[2]) < 1e-4f);
			assert_true(t[3] == 1.0f || t[3] == -1.0f);
		}
		/* Each triangle: its winding agrees with the normals, and the direction of +u and
		 * +v on it agrees with the tangent and bitangent. On the drape, uv is mm. */
		int bad_wind = 0, bad_u = 0, bad_v = 0, checked = 0;
		double worst_u = 0;
		for (int k = 0; k < m.nt; k++) {
			const int *ix = m.tri + 3 * k;
			const float *p0 = m.pos + 3 * ix[0], *p1 = m.pos + 3 * ix[1], *p2 = m.pos + 3 * ix[2];
			const float *uv0 = m.uv + 2 * ix[0], *uv1 = m.uv + 2 * ix[1], *uv2 = m.uv + 2 * ix[2];
			double e1[3], e2[3], g[3];
			for (int c = 0; c < 3; c++) {
				e1[c] = p1[c] - p0[c];
				e2[c] = p2[c] - p0[c];
			}
			g[0] = e1[1] * e2[2] - e1[2] * e2[1];
			g[1] = e1[2] * e2[0] - e1[0] * e2[2];
			g[2] = e1[0] * e2[1] - e1[1] * e2[0];
			double gl = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
			if (gl < 1e-9)
				continue;  /* the sphere's poles */
			const float *n = m.nrm + 3 * ix[0], *t = m.tan + 4 * ix[0];
			if ((g[0] * n[0] + g[1] * n[1] + g[2] * n[2]) / gl < 0.5)
				bad_wind++;
			/* dP/du and dP/dv from the uv edges */
			double du1 = uv1[0] - uv0[0], dv1 = uv1[1] - uv0[1], du2 = uv2[0] - uv0[0],
			       dv2 = uv2[1] - uv0[1];
			double det = du1 * dv2 - du2 * dv1;
			if (fabs(det) < 1e-12)
				continue;
			double Pu[3], Pv[3], B[3];
			for (int c = 0; c < 3; c++) {
				Pu[c] = (e1[c] * dv2 - e2[c] * dv1) / det;
				Pv[c] = (e2[c] * du1 - e1[c] * du2) / det;
			}
			B[0] = t[3] * (n[1] * t[2] - n[2] * t[1]);
			B[1] = t[3] * (n[2] * t[0] - n[0] * t[2]);
			B[2] = t[3] * (n[0] * t[1] - n[1] * t[0]);
			double lu = sqrt(Pu[0] * Pu[0] + Pu[1] * Pu[1] + Pu[2] * Pu[2]);
			double lv = sqrt(Pv[0] * Pv[0] + Pv[1] * Pv[1] + Pv[2] * Pv[2]);
			if ((Pu[0] * t[0] + Pu[1] * t[1] + Pu[2] * t[2]) / lu < 0.8)
				bad_u++;
			if ((Pv[0] * B[0] + Pv[1] * B[1] + Pv[2] * B[2]) / lv < 0.8)
				bad_v++;
			if (s == RENDER_DRAPE && fabs(lu - 1) > worst_u)
				worst_u = fabs(lu - 1);
			checked++;
		}
		print_message("%s: %d triangles, %d checked; bad winding %d, bad +u %d, bad +v %d%s\n",
			      render_shape_name((enum render_shape)s), m.nt, checked, bad_wind, bad_u,
			      bad_v, s == RENDER_DRAPE ? "" : "");
		if (s == RENDER_DRAPE)
			print_message("drape: |dP/du| within %.2f%% of 1 mm/mm\n", 100 * worst_u);
		/* the sphere's pole rows have skewed uv; allow them */
		assert_true(bad_wind == 0);
		assert_true(bad_u <= m.nt / 100);
		assert_true(bad_v <= m.nt / 100);
		if (s == RENDER_DRAPE)
			assert_true(worst_u < 0.02);
		mesh_free(&m);
	}
}

/* ---- relight and render against a synthetic capture ---- */

static void test_relight_matches_capture(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n;
	smooth_maps(96, 80, &a, &n);
	const double sigma = 0.01;
	for (int k = 0; k < 6; k++) {
		struct img cap, rel;
		capture(&a, &n, lights6[k], sigma, 100 + k, &cap);
		must(render_relight(&a, &n, lights6[k], 1.0, &rel, &err), &err);
		double rmse, psnr;
		long px = render_compare(&rel, &cap, NULL, &rmse, &psnr);
		assert_int_equal(px, 96 * 80);
		assert_true(rmse > 0.9 * sigma && rmse < 1.1 * sigma);
		assert_true(psnr > 38.0);
		/* a wrong light is far off */
		struct img wrong;
		must(render_relight(&a, &n, lights6[(k + 3) % 6], 1.0, &wrong, &err), &err);
		double rmse2, psnr2;
		render_compare(&wrong, &cap, NULL, &rmse2, &psnr2);
		assert_true(rmse2 > 3 * sigma);
		if (k == 0)
			print_message("relight light 0: rmse %.5f (noise %.3f), psnr %.2f dB; "
				      "the opposite light: psnr %.2f dB\n", rmse, sigma, psnr, psnr2);
		img_free(&cap);
		img_free(&rel);
		img_free(&wrong);
	}
	/* a mask restricts the comparison */
	struct img mask, cap, rel;
	must(img_alloc(&mask, 96, 80, 1, IMG_F32, &err), &err);
	for (int x = 0; x < 10; x++)
		img_f32(&mask, x, 5)[0] = 1;
	capture(&a, &n, lights6[0], 0, 1, &cap);
	must(render_relight(&a, &n, lights6[0], 1.0, &rel, &err), &err);
	double rmse, psnr;
	assert_int_equal(render_compare(&rel, &cap, &mask, &rmse, &psnr), 10);
	assert_true(rmse < 1e-6 && psnr == 99.0);
	img_free(&mask);
	img_free(&cap);
	img_free(&rel);
	img_free(&a);
	img_free(&n);
}

/* An orthographic camera straight above the plane that maps one 300 mm repeat onto a
 * w x h image, pixel for texel: image x = world x, image up = world -z. */
static void plane_ortho(struct render_opts *o, int w, int h)
{
	render_opts_default(o);
	o->shape = RENDER_PLANE;
	o->width = w;
	o->height = h;
	o->has_camera = 1;
	struct render_camera *c = &o->camera;
	c->eye[1] = 500;
	c->up[2] = -1;
	c->ortho = 1;
	c->ortho_height = 300.0 * h / w;
}

/* The camera frame of the maps (x right, y up, z to the camera) in the world of plane_ortho. */
static void cam_to_world(const double l[3], double out[3])
{
	out[0] = l[0];
	out[1] = l[2];
	out[2] = -l[1];
}

static void test_render_flat_lambert_matches_capture(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n;
	const int W = 96;
	smooth_maps(W, W, &a, &n);
	struct render_material m;
	must(render_material_from_maps(&m, &a, &n, NULL, 300, 300, &err), &err);
	struct render_shading sh;
	render_shading_default(&sh);
	sh.model = RENDER_LAMBERT;
	sh.ambient = 0;
	const double sigma = 0.01;
	for (int k = 0; k < 6; k += 2) {
		struct render_opts o;
		plane_ortho(&o, W, W);
		o.nlights = 1;
		cam_to_world(lights6[k], o.lights[0].dir);
		o.lights[0].intensity = 1;
		struct img out, cap;
		must(render_image(&m, &sh, &o, &out, NULL, &err), &err);
		capture(&a, &n, lights6[k], sigma, 200 + k, &cap);
		double rmse, psnr;
		render_compare(&out, &cap, NULL, &rmse, &psnr);
		print_message("render light %d on the plane: rmse %.5f (noise %.3f), psnr %.2f dB\n",
			      k, rmse, sigma, psnr);
		assert_true(rmse < 1.15 * sigma);
		img_free(&out);
		img_free(&cap);
	}
	render_material_free(&m);
	img_free(&a);
	img_free(&n);
}

/* ---- the anisotropic highlight ---- */

/* Second moments of the luminance of img (above 5% of its peak) along direction deg
 * (image x right, y up) and across it. */
static void moments(const struct img *im, double deg, double *along, double *across)
{
	double peak = 0;
	for (int y = 0; y < im->h; y++)
		for (int x = 0; x < im->w; x++)
			peak = fmax(peak, img_f32(im, x, y)[1]);
	double sw = 0, sx = 0, sy = 0;
	for (int pass = 0; pass < 2; pass++) {
		double cxx = 0, cyy = 0, cxy = 0, mx = sw ? sx / sw : 0, my = sw ? sy / sw : 0;
		if (pass == 0)
			sw = sx = sy = 0;
		for (int y = 0; y < im->h; y++)
			for (int x = 0; x < im->w; x++) {
				double v = img_f32(im, x, y)[1];
				if (v < 0.05 * peak)
					continue;
				double X = x + 0.5, Y = im->h - y - 0.5;
				if (pass == 0) {
					sw += v;
					sx += v * X;
					sy += v * Y;
				} else {
					cxx += v * (X - mx) * (X - mx);
					cyy += v * (Y - my) * (Y - my);
					cxy += v * (X - mx) * (Y - my);
				}
			}
		if (pass == 1) {
			double c = cos(deg * PI / 180), s = sin(deg * PI / 180);
			*along = (c * c * cxx + 2 * c * s * cxy + s * s * cyy) / sw;
			*across = (s * s * cxx - 2 * c * s * cxy + c * c * cyy) / sw;
		}
	}
}

static void specular_only(struct render_material *m)
{
	struct sw_err err;
	struct img a, n;
	must(img_alloc(&a, 8, 8, 3, IMG_F32, &err), &err);  /* black: no diffuse */
	must(img_alloc(&n, 8, 8, 3, IMG_F32, &err), &err);
	for (int i = 0; i < 64; i++)
		((float *)n.data)[3 * i + 2] = 1;
	must(render_material_from_maps(m, &a, &n, NULL, 20, 20, &err), &err);
	img_free(&a);
	img_free(&n);
}

static double highlight_ratio(const struct render_material *m, double along, double across,
			      double deg, double *a_out, double *c_out)
{
	struct sw_err err;
	struct render_shading sh;
	render_shading_default(&sh);
	sh.model = RENDER_WARD;
	sh.specular = 0.2;
	sh.ambient = 0;
	sh.ward_along = along;
	sh.ward_across = across;
	sh.aniso_deg = deg;
	struct render_opts o;
	render_opts_default(&o);
	o.shape = RENDER_PLANE;
	o.width = o.height = 200;
	o.has_camera = 1;
	o.camera.eye[1] = 180;  /* straight above the 300 mm plane: it fills the view */
	o.camera.up[2] = -1;
	o.camera.fov_deg = 70;
	o.nlights = 1;
	o.lights[0].dir[1] = 1;
	o.lights[0].intensity = 1;
	memset(o.backdrop_top, 0, sizeof o.backdrop_top);
	memset(o.backdrop_bottom, 0, sizeof o.backdrop_bottom);
	struct img out;
	must(render_image(m, &sh, &o, &out, NULL, &err), &err);
	moments(&out, deg, a_out, c_out);
	img_free(&out);
	return sqrt(*a_out / *c_out);
}

static void test_anisotropic_highlight_elongation(void **state)
{
	(void)state;
	struct render_material m;
	specular_only(&m);
	double a, c;
	double iso = highlight_ratio(&m, 0.12, 0.12, 0, &a, &c);
	print_message("isotropic Ward 0.12: extent ratio %.3f (sd %.1f / %.1f px)\n", iso, sqrt(a), sqrt(c));
	assert_true(iso > 0.9 && iso < 1.1);
	static const double dirs[] = { 0, 30, 90, 135 };
	for (size_t i = 0; i < sizeof dirs / sizeof *dirs; i++) {
		double r = highlight_ratio(&m, 0.15, 0.05, dirs[i], &a, &c);
		print_message("Ward 0.15 / 0.05 at %3.0f deg: extent along / across %.3f (sd %.1f / %.1f px)\n",
			      dirs[i], r, sqrt(a), sqrt(c));
		assert_true(r > 2.0);
	}
	render_material_free(&m);
}

/* The sheen lobe on a flat black plane seen straight down, under lights from overhead to
 * grazing: every pixel is the fit's lobe_sheen (maps/lobe.h) times the weight, brighter
 * toward grazing, and none without it. */
static void test_sheen_matches_lobe(void **state)
{
	(void)state;
	struct sw_err err;
	struct render_material m;
	specular_only(&m);
	struct render_shading sh;
	render_shading_default(&sh);
	sh.model = RENDER_LAMBERT;
	sh.ambient = 0;
	sh.sheen = 0.8;
	sh.sheen_roughness = 0.4;
	static const double els[] = { 80, 50, 25 };
	double last = 0;
	for (size_t e = 0; e < sizeof els / sizeof *els; e++) {
		double el = els[e] * PI / 180, l[3] = { cos(el), 0, sin(el) }, n0[3] = { 0, 0, 1 }, v[3] = { 0, 0, 1 };
		double want = sh.sheen * lobe_sheen(n0, l, v, sh.sheen_roughness);
		struct render_opts o;
		plane_ortho(&o, 32, 32);
		o.nlights = 1;
		cam_to_world(l, o.lights[0].dir);
		o.lights[0].intensity = 1;
		struct img out;
		must(render_image(&m, &sh, &o, &out, NULL, &err), &err);
		double worst = 0;
		for (int y = 4; y < 28; y++)
			for (int x = 4; x < 28; x++)
				for (int c = 0; c < 3; c++)
					worst = fmax(worst, fabs(img_f32(&out, x, y)[c] - want));
		print_message("sheen 0.8 (roughness 0.4), light at %2.0f deg: %.5f (lobe_sheen %.5f), off by %.2g at most\n",
			      els[e], img_f32(&out, 16, 16)[1], want, worst);
		assert_true(want > last);
		assert_true(worst < 1e-3 * want + 1e-6);
		last = want;
		img_free(&out);
	}
	/* no sheen: black */
	sh.sheen = 0;
	struct render_opts o;
	plane_ortho(&o, 32, 32);
	o.nlights = 1;
	double l[3] = { cos(0.4), 0, sin(0.4) };
	cam_to_world(l, o.lights[0].dir);
	o.lights[0].intensity = 1;
	struct img out;
	must(render_image(&m, &sh, &o, &out, NULL, &err), &err);
	assert_true(img_f32(&out, 16, 16)[1] == 0);
	img_free(&out);
	render_material_free(&m);
}

/* ---- alpha cut-out ---- */

static void test_alpha_holes_show_backdrop(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n, al;
	const int W = 64;
	smooth_maps(W, W, &a, &n);
	must(img_alloc(&al, W, W, 1, IMG_F32, &err), &err);
	for (int y = 0; y < W; y++)
		for (int x = 0; x < W; x++)
			img_f32(&al, x, y)[0] = (x >= 16 && x < 40 && y >= 20 && y < 44) ? 0.0f : 1.0f;
	struct render_material m;
	must(render_material_from_maps(&m, &a, &n, &al, 300, 300, &err), &err);
	struct render_opts o;
	plane_ortho(&o, W, W);
	const float bd[3] = { 0.2f, 0.7f, 0.1f };
	memcpy(o.backdrop_top, bd, sizeof bd);
	memcpy(o.backdrop_bottom, bd, sizeof bd);
	struct img out;
	must(render_image(&m, NULL, &o, &out, NULL, &err), &err);
	int holes = 0, cloth = 0;
	for (int y = 0; y < W; y++)
		for (int x = 0; x < W; x++) {
			const float *p = img_f32(&out, x, y);
			int is_bd = fabsf(p[0] - bd[0]) < 1e-4f && fabsf(p[1] - bd[1]) < 1e-4f &&
				    fabsf(p[2] - bd[2]) < 1e-4f;
			if (x >= 17 && x < 39 && y >= 21 && y < 43) {
				assert_true(is_bd);
				holes++;
			} else if (x < 15 || x >= 41 || y < 19 || y >= 45) {
				assert_false(is_bd);
				cloth++;
			}
		}
	print_message("alpha 0: %d pixels show the backdrop exactly; %d cloth pixels do not\n", holes, cloth);
	img_free(&out);
	render_material_free(&m);
	img_free(&a);
	img_free(&n);
	img_free(&al);
}

/* ---- mipmaps from afar ---- */

static void test_mipmaps_stop_aliasing(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n;
	const int W = 64;
	must(img_alloc(&a, W, W, 3, IMG_F32, &err), &err);
	must(img_alloc(&n, W, W, 3, IMG_F32, &err), &err);
	for (int y = 0; y < W; y++)
		for (int x = 0; x < W; x++) {
			float v = ((x + y) & 1) ? 0.8f : 0.1f;  /* a one-texel checker */
			float *p = img_f32(&a, x, y);
			p[0] = p[1] = p[2] = v;
			img_f32(&n, x, y)[2] = 1;
		}
	struct render_material m;
	must(render_material_from_maps(&m, &a, &n, NULL, 2.0, 2.0, &err), &err);  /* 32 texels/mm */
	struct render_shading sh;
	render_shading_default(&sh);
	sh.model = RENDER_LAMBERT;
	sh.ambient = 0;
	struct render_opts o;
	render_opts_default(&o);
	o.shape = RENDER_PLANE;
	o.width = 320;
	o.height = 180;
	o.spp = 1;
	o.nlights = 1;
	o.lights[0].dir[1] = 1;
	o.lights[0].intensity = 1;
	double sd[2];
	int levels = m.tex.nlevels;
	for (int pass = 0; pass < 2; pass++) {
		m.tex.nlevels = pass == 0 ? levels : 1;  /* pass 1: no mipmaps */
		struct img out;
		must(render_image(&m, &sh, &o, &out, NULL, &err), &err);
		/* the middle of the plane, far from the edges */
		double s = 0, s2 = 0;
		int cnt = 0;
		for (int y = 110; y < 160; y++)
			for (int x = 110; x < 210; x++) {
				double v = img_f32(&out, x, y)[1];
				s += v;
				s2 += v * v;
				cnt++;
			}
		sd[pass] = sqrt(fmax(0, s2 / cnt - (s / cnt) * (s / cnt)));
		if (pass == 0)
			assert_true(fabs(s / cnt - 0.45) < 0.03);  /* the mean of the checker */
		img_free(&out);
	}
	m.tex.nlevels = levels;
	print_message("1-texel checker from afar: pixel sd %.4f with mipmaps, %.4f without\n", sd[0], sd[1]);
	assert_true(sd[0] < 0.01);
	assert_true(sd[1] > 5 * sd[0]);
	render_material_free(&m);
	img_free(&a);
	img_free(&n);
}

/* ---- a fine weave on a plane at a grazing angle ---- */

/* A plain weave of threads 8 texels wide: warp blocks curved across u, weft blocks across v
 * (a cosine profile, tilting the normal up to 0.6 either way), warp lighter than weft. */
static void weave_maps(int w, struct img *albedo, struct img *normal)
{
	struct sw_err err;
	must(img_alloc(albedo, w, w, 3, IMG_F32, &err), &err);
	must(img_alloc(normal, w, w, 3, IMG_F32, &err), &err);
	for (int y = 0; y < w; y++)
		for (int x = 0; x < w; x++) {
			int warp = ((x / 8) + (y / 8)) & 1;
			float t = 0.6f * sinf((float)(2 * PI * ((x % 8) + 0.5) / 8));
			float s = 0.6f * sinf((float)(2 * PI * ((y % 8) + 0.5) / 8));
			float n[3] = { warp ? t : 0.0f, warp ? 0.0f : s, 1.0f };
			float l = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
			float *a = img_f32(albedo, x, y), *p = img_f32(normal, x, y);
			a[0] = a[1] = a[2] = warp ? 0.75f : 0.4f;
			for (int c = 0; c < 3; c++)
				p[c] = n[c] / l;
		}
}

/* Renders m at w x h times ss, each ss x ss block averaged into one pixel of out. */
static void render_box(const struct render_material *m, const struct render_shading *sh,
		       const struct render_opts *o0, int ss, struct img *out)
{
	struct sw_err err;
	struct render_opts o = *o0;
	o.width *= ss;
	o.height *= ss;
	struct img big;
	must(render_image(m, sh, &o, &big, NULL, &err), &err);
	must(img_alloc(out, o0->width, o0->height, 3, IMG_F32, &err), &err);
	for (int y = 0; y < o0->height; y++)
		for (int x = 0; x < o0->width; x++)
			for (int c = 0; c < 3; c++) {
				double acc = 0;
				for (int j = 0; j < ss; j++)
					for (int i = 0; i < ss; i++)
						acc += img_f32(&big, x * ss + i, y * ss + j)[c];
				img_f32(out, x, y)[c] = (float)(acc / (ss * ss));
			}
	img_free(&big);
}

/* In the middle of the plane: the RMS of a - ref, and of its high frequencies (a - ref less
 * its 9x9 mean): the detail a render lost (blur) or made up (aliasing, moire). */
static void error_vs(const struct img *a, const struct img *ref, double *rmse, double *hf)
{
	int x0 = a->w * 35 / 100, x1 = a->w * 65 / 100, y0 = a->h * 45 / 100, y1 = a->h * 90 / 100;
	double e = 0, h = 0;
	long n = 0;
	for (int y = y0; y < y1; y++)
		for (int x = x0; x < x1; x++) {
			double d = img_f32(a, x, y)[1] - img_f32(ref, x, y)[1], lm = 0;
			for (int j = -4; j <= 4; j++)
				for (int i = -4; i <= 4; i++)
					lm += img_f32(a, x + i, y + j)[1] - img_f32(ref, x + i, y + j)[1];
			lm /= 81;
			e += d * d;
			h += (d - lm) * (d - lm);
			n++;
		}
	*rmse = sqrt(e / n);
	*hf = sqrt(h / n);
}

/* `swatch render MATERIAL --shape plane --light 0,10,2` on a fine weave: the footprint of a
 * pixel is long across the view and short along it. Compared with the same view supersampled
 * 8 x 8 (and 4 spp) without mipmaps, the box-filtered truth: the render without mipmaps at
 * 1 spp aliases (moire); a square footprint as wide as the long axis (the renderer before
 * anisotropic footprints: high-frequency error 0.09) blurs the threads away across the view;
 * the anisotropic footprint keeps the threads and makes no moire. */
static void test_grazing_plane_matches_supersampled(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n;
	weave_maps(64, &a, &n);
	struct render_material m;
	/* a thread 5 mm wide: 2 to 4 pixels across the view, many fewer along it */
	must(render_material_from_maps(&m, &a, &n, NULL, 40.0, 40.0, &err), &err);
	struct render_shading sh;
	render_shading_default(&sh);
	sh.model = RENDER_LAMBERT;
	sh.ambient = 0;
	struct render_opts o;
	render_opts_default(&o);
	o.shape = RENDER_PLANE;
	o.width = 320;
	o.height = 180;
	o.nlights = 1;
	render_light_azel(&o.lights[0], 0, 10, 2);
	int levels = m.tex.nlevels;
	struct img ref, img, raw;
	m.tex.nlevels = 1;
	render_box(&m, &sh, &o, 8, &ref);
	o.spp = 1;
	must(render_image(&m, &sh, &o, &raw, NULL, &err), &err);  /* no mipmaps, 1 spp */
	m.tex.nlevels = levels;
	o.spp = 4;
	must(render_image(&m, &sh, &o, &img, NULL, &err), &err);
	double e_raw, hf_raw, e, hf;
	error_vs(&raw, &ref, &e_raw, &hf_raw);
	error_vs(&img, &ref, &e, &hf);
	print_message("weave plane, light at 10 deg: vs 8x8 supersampled: unfiltered 1 spp rmse %.4f "
		      "(high frequencies %.4f); filtered 4 spp rmse %.4f (%.4f)\n", e_raw, hf_raw, e, hf);
	assert_true(hf_raw > 0.05);     /* the view does alias without mipmaps at 1 spp */
	assert_true(hf < 0.035);        /* no moire made up, no threads blurred away */
	assert_true(e < 0.04);
	assert_true(hf < 0.4 * hf_raw);
	img_free(&ref);
	img_free(&img);
	img_free(&raw);
	render_material_free(&m);
	img_free(&a);
	img_free(&n);
}

static void test_footprint(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n;
	weave_maps(64, &a, &n);
	struct rtex t;
	must(rtex_build(&t, &a, &n, NULL, &err), &err);
	struct rtex_fp fp;
	/* 2 texels across x, 8 along y: 4 probes a level-1 footprint apart along y */
	rtex_footprint(&t, 2.0f / 64, 0, 0, 8.0f / 64, &fp);
	assert_int_equal(fp.n, 4);
	assert_true(fabsf(fp.lod - 1.0f) < 1e-4f);
	assert_true(fabsf(fp.du) < 1e-7f && fabsf(fp.dv - 2.0f / 64) < 1e-6f);
	/* more than RTEX_MAX_ANISO: the level rises so the probes still cover the long axis */
	rtex_footprint(&t, 1.0f / 64, 0, 0, 32.0f / 64, &fp);
	assert_int_equal(fp.n, RTEX_MAX_ANISO);
	assert_true(fabsf(fp.lod - log2f(32.0f / RTEX_MAX_ANISO)) < 1e-4f);
	/* square: one probe at the lod of rtex_lod */
	rtex_footprint(&t, 4.0f / 64, 0, 0, 4.0f / 64, &fp);
	assert_int_equal(fp.n, 1);
	assert_true(fabsf(fp.lod - rtex_lod(&t, 4.0f / 64, 0, 0, 4.0f / 64)) < 1e-4f);
	/* a footprint's probes average: at level 0, 2 probes 1 texel apart across a warp/weft
	 * border are the mean of the two texels */
	struct rtex_fp two = { 0.0f, 2, 1.0f / 64, 0.0f };
	float o[RTEX_CH];
	rtex_sample_fp(&t, 2.0f / 64, 1 - 0.5f / 64, &two, o);
	float want = 0.5f * (img_f32(&a, 1, 0)[0] + img_f32(&a, 2, 0)[0]);
	assert_true(fabsf(o[0] - want) < 1e-4f);
	rtex_free(&t);
	img_free(&a);
	img_free(&n);
}

/* ---- threads, shapes, folders ---- */

static void test_threads_do_not_change_the_image(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n, al;
	must(rf_weave(64, 4, &a, &n, &al, &err), &err);
	struct render_material m;
	must(render_material_from_maps(&m, &a, &n, &al, 10, 10, &err), &err);
	m.shading.model = RENDER_WARD;
	for (int s = 0; s < 3; s++) {
		struct render_opts o;
		render_opts_default(&o);
		o.shape = (enum render_shape)s;
		o.width = 256;
		o.height = 144;
		struct img one, two;
		struct render_stats st;
		o.threads = 1;
		must(render_image(&m, NULL, &o, &one, &st, &err), &err);
		assert_int_equal(st.threads, 1);
		o.threads = 3;
		must(render_image(&m, NULL, &o, &two, &st, &err), &err);
		assert_int_equal(st.threads, 3);
		assert_memory_equal(one.data, two.data, img_bytes(&one));
		/* the shape covers part of the frame, the backdrop the rest */
		int bgc = 0;
		for (int y = 0; y < o.height; y++) {
			float g = (y + 0.5f) / o.height;
			const float *p = img_f32(&one, 2, y);
			float want = o.backdrop_top[0] + (o.backdrop_bottom[0] - o.backdrop_top[0]) * g;
			bgc += fabsf(p[0] - want) < 1e-5f;
		}
		assert_int_equal(bgc, o.height);  /* the left edge is backdrop */
		const float *c = img_f32(&one, o.width / 2, o.height / 2);
		assert_true(fabsf(c[0] - o.backdrop_top[0]) > 0.01f || fabsf(c[1] - o.backdrop_top[1]) > 0.01f);
		img_free(&one);
		img_free(&two);
	}
	render_material_free(&m);
	img_free(&a);
	img_free(&n);
	img_free(&al);
}

static void test_material_folder_load(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n;
	must(rf_weave(48, 4, &a, &n, NULL, &err), &err);
	const char *d = tu_tmpdir("render-mat");
	char dir[4096], path[4096];
	snprintf(dir, sizeof dir, "%s", d);
	/* full-frame maps (a flat grey) and the tile (the weave) */
	struct img g, f;
	smooth_maps(40, 30, &g, &f);
	must(rf_write_material(dir, &g, &f, NULL, 12.0, 0, &err), &err);
	must(rf_write_material(dir, &a, &n, NULL, 6.0, 1, &err), &err);
	tu_write_str(dir, "material.json", "{\"mm_per_px\": 0.3, \"tile\": {\"size_mm\": 6}}");
	struct render_material m;
	must(render_material_load(dir, &m, &err), &err);
	assert_int_equal(m.from_tile, 1);
	assert_int_equal(m.scale_known, 1);
	assert_int_equal(m.tex.lv[0].w, 48);
	assert_true(fabs(m.size_mm[0] - 6.0) < 1e-9 && fabs(m.size_mm[1] - 6.0) < 1e-9);
	float o[RTEX_CH];
	rtex_sample(&m.tex, 10.5f / 48, 1 - 20.5f / 48, 0, o);
	/* the EXR's half floats: within 2^-11 of the value relatively (the maps are under 1) */
	for (int c = 0; c < 3; c++) {
		assert_true(fabsf(o[c] - img_f32(&a, 10, 20)[c]) < 5e-4f);
		assert_true(fabsf(o[4 + c] * 2 - 1 - img_f32(&n, 10, 20)[c]) < 5e-4f);
	}
	render_material_free(&m);
	/* PNG only: sRGB albedo and (n + 1) / 2 normals decode to the same maps, within the PNGs'
	 * precision (docs/MAPS.md): a step of their 12 significant bits, so the normal within
	 * 2 / 4095 and the linear albedo within the sRGB curve's steepest slope (2.28) of that */
	snprintf(path, sizeof path, "%s/tile/albedo.exr", dir);
	assert_int_equal(unlink(path), 0);
	snprintf(path, sizeof path, "%s/tile/normal.exr", dir);
	assert_int_equal(unlink(path), 0);
	must(render_material_load(dir, &m, &err), &err);
	rtex_sample(&m.tex, 10.5f / 48, 1 - 20.5f / 48, 0, o);
	const float step = 1.0f / ((1 << EXPORT_PNG_BITS) - 1);
	for (int c = 0; c < 3; c++) {
		assert_true(fabsf(o[c] - img_f32(&a, 10, 20)[c]) < 2.28f * step + 1e-5f);
		assert_true(fabsf(o[4 + c] * 2 - 1 - img_f32(&n, 10, 20)[c]) < 2 * step + 1e-5f);
	}
	render_material_free(&m);
	/* no tile/: the full-frame maps at mm_per_px */
	snprintf(path, sizeof path, "%s/tile", dir);
	char cmd[4200];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", path);
	assert_int_equal(system(cmd), 0);
	must(render_material_load(dir, &m, &err), &err);
	assert_int_equal(m.from_tile, 0);
	assert_int_equal(m.tex.lv[0].w, 40);
	assert_true(fabs(m.size_mm[0] - 12.0) < 1e-6 && fabs(m.size_mm[1] - 9.0) < 1e-6);
	render_material_free(&m);
	/* no scale at all: the default, said so */
	snprintf(path, sizeof path, "%s/material.json", dir);
	tu_write_str(dir, "material.json", "{\"shading\": {\"model\": \"ward\", \"aniso_deg\": 30, \"sheen\": 0.3, "
		     "\"sheen_roughness\": 0.4}}");
	must(render_material_load(dir, &m, &err), &err);
	assert_int_equal(m.scale_known, 0);
	assert_true(fabs(m.size_mm[0] - RENDER_DEFAULT_TILE_MM) < 1e-9);
	assert_int_equal(m.shading.model, RENDER_WARD);
	assert_true(fabs(m.shading.aniso_deg - 30) < 1e-9);
	assert_true(fabs(m.shading.sheen - 0.3) < 1e-9 && fabs(m.shading.sheen_roughness - 0.4) < 1e-9);
	render_material_free(&m);
	/* no maps: an error naming the folder */
	snprintf(path, sizeof path, "%s/albedo.exr", dir);
	unlink(path);
	snprintf(path, sizeof path, "%s/albedo.png", dir);
	unlink(path);
	assert_int_equal(render_material_load(dir, &m, &err), -1);
	assert_non_null(strstr(err.msg, "albedo"));
	img_free(&a);
	img_free(&n);
	img_free(&g);
	img_free(&f);
}

/* Full-frame maps are cut to the solved pixels (confidence > 0.05) before they repeat. */
static void test_full_frame_cropped_to_solved(void **state)
{
	(void)state;
	struct sw_err err;
	struct material mt;
	memset(&mt, 0, sizeof mt);
	smooth_maps(60, 50, &mt.albedo, &mt.normal);
	must(img_alloc(&mt.confidence, 60, 50, 1, IMG_F32, &err), &err);
	for (int y = 10; y < 40; y++)
		for (int x = 5; x < 45; x++)
			img_f32(&mt.confidence, x, y)[0] = 1;
	const char *d = tu_tmpdir("render-crop");
	char dir[4096];
	snprintf(dir, sizeof dir, "%s", d);
	must(export_maps(dir, &mt, NULL, &err), &err);
	tu_write_str(dir, "material.json", "{\"inputs\": {\"mm_per_px\": 0.5}}");
	struct render_material m;
	must(render_material_load(dir, &m, &err), &err);
	assert_int_equal(m.from_tile, 0);
	assert_int_equal(m.tex.lv[0].w, 36);  /* 40 solved columns, 2 px inside each side */
	assert_int_equal(m.tex.lv[0].h, 26);
	assert_true(fabs(m.size_mm[0] - 18.0) < 1e-9 && fabs(m.size_mm[1] - 13.0) < 1e-9);
	float o[RTEX_CH];
	rtex_sample(&m.tex, 0.5f / 36, 1 - 0.5f / 26, 0, o);
	assert_true(fabsf(o[0] - img_f32(&mt.albedo, 7, 12)[0]) < 1e-4f);
	render_material_free(&m);
	material_free(&mt);
}

static void test_preview_png(void **state)
{
	(void)state;
	struct sw_err err;
	struct img a, n, al;
	must(rf_weave(128, 8, &a, &n, &al, &err), &err);
	const char *d = tu_tmpdir("render-preview");
	char dir[4096], out[4200];
	snprintf(dir, sizeof dir, "%s", d);
	must(rf_write_material(dir, &a, &n, &al, 5.0, 1, &err), &err);
	snprintf(out, sizeof out, "%s/preview.png", dir);
	must(render_preview(dir, out, &err), &err);
	struct img p;
	must(img_load(out, &p, NULL, &err), &err);
	assert_int_equal(p.w, 1280);
	assert_int_equal(p.h, 720);
	assert_int_equal(p.type, IMG_U8);
	img_free(&p);
	img_free(&a);
	img_free(&n);
	img_free(&al);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_mips_keep_mean_and_wrap),
		cmocka_unit_test(test_mesh_frames),
		cmocka_unit_test(test_relight_matches_capture),
		cmocka_unit_test(test_render_flat_lambert_matches_capture),
		cmocka_unit_test(test_anisotropic_highlight_elongation),
		cmocka_unit_test(test_sheen_matches_lobe),
		cmocka_unit_test(test_alpha_holes_show_backdrop),
		cmocka_unit_test(test_mipmaps_stop_aliasing),
		cmocka_unit_test(test_grazing_plane_matches_supersampled),
		cmocka_unit_test(test_footprint),
		cmocka_unit_test(test_threads_do_not_change_the_image),
		cmocka_unit_test(test_material_folder_load),
		cmocka_unit_test(test_full_frame_cropped_to_solved),
		cmocka_unit_test(test_preview_png),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
