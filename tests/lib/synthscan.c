/* synthscan.c: synthetic scan folders for tests (see synthscan.h). */
#include "synthscan.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "base/fs.h"
#include "base/json.h"
#include "img/img.h"

void tscan_opts_default(struct tscan_opts *o)
{
	memset(o, 0, sizeof *o);
	o->w = 96;
	o->h = 80;
	o->nlights = 6;
	o->dark = 1;
	o->bits = 16;
	o->dead_light = -1;
	o->saturate_light = -1;
	o->shift_light = -1;
}

static void light_dir(int k, int n, double l[3])
{
	double az = 2 * M_PI * k / n, el = M_PI / 4;
	l[0] = cos(el) * cos(az);
	l[1] = cos(el) * sin(az);
	l[2] = sin(el);
}

/* Deterministic per-pixel noise in [0, 1). */
static double hash01(int x, int y)
{
	unsigned h = (unsigned)x * 374761393u + (unsigned)y * 668265263u;
	h = (h ^ (h >> 13)) * 1274126177u;
	return (double)((h ^ (h >> 16)) & 0xffff) / 65536.0;
}

/* The scene at (x, y): albedo, normal, whether it is a hole, whether it is the sphere. */
struct px {
	double albedo, n[3];
	int hole, sphere;
};

static void scene(const struct tscan_opts *o, int x, int y, struct px *p)
{
	memset(p, 0, sizeof *p);
	double r = o->h / 6.0, cx = o->w - r - 3, cy = r + 3;
	double dx = (x - cx) / r, dy = -(y - cy) / r;
	if (dx * dx + dy * dy < 1) {
		p->sphere = 1;
		p->n[0] = dx;
		p->n[1] = dy;
		p->n[2] = sqrt(1 - dx * dx - dy * dy);
		return;
	}
	/* A plain weave: threads every 8 px, over/under. */
	double u = 2 * M_PI * x / 8.0, v = 2 * M_PI * y / 8.0;
	double hx = 0.6 * cos(u) * sin(v), hy = 0.6 * sin(u) * cos(v);
	double len = sqrt(hx * hx + hy * hy + 1);
	p->n[0] = -hx / len;
	p->n[1] = -hy / len;
	p->n[2] = 1 / len;
	p->albedo = 0.45 + 0.25 * ((x / 8 + y / 8) % 2) + 0.1 * hash01(x, y);
	p->hole = o->perforated && (x % 8) < 2 && (y % 8) < 2;
}

/* Radiance of (x, y) under the lights in mask, over backdrop bd (0 none, 1 black, 2 white),
 * with or without the swatch. */
static double shade(const struct tscan_opts *o, int x, int y, unsigned mask, int bd, int swatch)
{
	struct px p;
	scene(o, x, y, &p);
	double v = 0.004;
	if (!swatch || p.hole) {
		double b = bd == 2 ? 0.85 : 0.03;
		int any = mask != 0;
		return v + (any ? b * (bd == 2 ? 1.0 : 0.5) : 0);
	}
	for (int k = 0; k < o->nlights; k++) {
		if (!(mask & (1u << k)))
			continue;
		double l[3];
		light_dir(k, o->nlights, l);
		if (p.sphere) {
			/* Mirror: a highlight where the normal halves the light and the view. */
			double h[3] = { l[0], l[1], l[2] + 1 };
			double hl = sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
			double c = (p.n[0] * h[0] + p.n[1] * h[1] + p.n[2] * h[2]) / hl;
			v += c > 0.995 ? 1.0 : 0.02;
		} else {
			double d = p.n[0] * l[0] + p.n[1] * l[1] + p.n[2] * l[2];
			v += d > 0 ? 0.8 * p.albedo * d : 0;
		}
	}
	return v;
}

static int write_frame(const char *dir, const char *name, const struct tscan_opts *o,
		       unsigned mask, int bd, int swatch, int shift, double gain, struct sw_err *err)
{
	struct img im;
	if (img_alloc(&im, o->w, o->h, 3, o->bits == 8 ? IMG_U8 : IMG_U16, err))
		return -1;
	for (int y = 0; y < o->h; y++)
		for (int x = 0; x < o->w; x++) {
			double v = shade(o, x - shift, y - shift / 2, mask, bd, swatch) * gain;
			if (v > 1)
				v = 1;
			if (o->bits == 8)
				v = linear_to_srgb((float)v);
			for (int c = 0; c < 3; c++) {
				size_t i = ((size_t)y * (size_t)o->w + (size_t)x) * 3 + (size_t)c;
				if (o->bits == 8)
					((unsigned char *)im.data)[i] = (unsigned char)lround(v * 255);
				else
					((unsigned short *)im.data)[i] = (unsigned short)lround(v * 65535);
			}
		}
	char path[4096];
	snprintf(path, sizeof path, "%s/%s", dir, name);
	int rc = o->jpeg ? img_write(path, &im, err) : img_write_png(path, &im, 1, err);
	img_free(&im);
	return rc;
}

static int frame(const char *dir, json_t *frames, const struct tscan_opts *o, const char *role,
		 int light, const char *bd, unsigned mask, int shift, double gain, struct sw_err *err)
{
	char name[64];
	const char *ext = o->jpeg ? "jpg" : "png";
	if (light >= 0)
		snprintf(name, sizeof name, "frames/light-%d.%s", light, ext);
	else if (bd)
		snprintf(name, sizeof name, "frames/%s-%s.%s", role, bd, ext);
	else
		snprintf(name, sizeof name, "frames/%s.%s", role, ext);
	int bdi = !bd ? 0 : !strcmp(bd, "white") ? 2 : 1;
	if (write_frame(dir, name, o, mask, bdi, strcmp(role, "clean") != 0, shift, gain, err))
		return -1;
	json_t *f = json_object();
	json_object_set_new(f, "role", json_string(role));
	if (light >= 0)
		json_object_set_new(f, "light", json_integer(light));
	if (bd)
		json_object_set_new(f, "backdrop", json_string(bd));
	json_object_set_new(f, "file", json_string(name));
	json_array_append_new(frames, f);
	return 0;
}

int tscan_write(const char *dir, const struct tscan_opts *o, struct sw_err *err)
{
	char fdir[4096];
	snprintf(fdir, sizeof fdir, "%s/frames", dir);
	if (sw_mkdir_p(fdir, 0755, err))
		return -1;
	json_t *root = json_object(), *frames = json_array(), *lights = json_array();
	json_object_set_new(root, "format", json_string("swatch-scan/1"));
	json_object_set_new(root, "id", json_string("synthetic"));
	json_object_set_new(root, "color", json_string(o->bits == 8 ? "srgb" : "linear"));
	json_object_set_new(root, "frames", frames);
	int rc = 0;
	unsigned all = (1u << o->nlights) - 1;
	if (o->dark)
		rc |= frame(dir, frames, o, "dark", -1, NULL, 0, 0, 1, err);
	for (int k = 0; k < o->nlights && !rc; k++) {
		int shift = o->shift_light >= 0 && k >= o->shift_light ? o->shift_px : 0;
		unsigned mask = k == o->dead_light ? 0 : 1u << k;
		double gain = k == o->saturate_light ? 50 : 1;
		rc |= frame(dir, frames, o, "light", k, NULL, mask, shift, gain, err);
		double l[3];
		light_dir(k, o->nlights, l);
		json_array_append_new(lights, sw_json_vec(l, 3));
	}
	if (o->perforated && !rc) {
		rc |= frame(dir, frames, o, "backdrop", -1, "black", all, 0, 0.3, err);
		rc |= rc ? 0 : frame(dir, frames, o, "backdrop", -1, "white", all, 0, 0.3, err);
	}
	if (o->clean && !rc) {
		rc |= frame(dir, frames, o, "clean", -1, "black", all, 0, 0.3, err);
		rc |= rc ? 0 : frame(dir, frames, o, "clean", -1, "white", all, 0, 0.3, err);
	}
	if (o->no_lights)
		json_decref(lights);
	else
		json_object_set_new(root, "lights", lights);
	double r = o->h / 6.0;
	json_t *sp = json_object();
	double c[2] = { o->w - r - 3, r + 3 };
	json_object_set_new(sp, "center", sw_json_vec(c, 2));
	json_object_set_new(sp, "radius", json_real(r));
	json_object_set_new(root, "sphere", sp);
	json_object_set_new(root, "mm_per_px", json_real(0.5));
	if (!rc) {
		char path[4096];
		snprintf(path, sizeof path, "%s/scan.json", dir);
		rc = sw_json_write_atomic(path, root, err);
	}
	json_decref(root);
	return rc ? -1 : 0;
}
