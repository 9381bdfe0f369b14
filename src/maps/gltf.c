/* gltf.c: glTF 2.0 export of the material (gltf.h). The mesh is a quad in the XY plane facing
 * +Z, centred on the origin; UV (0, 0) is the texture's top-left corner, as glTF defines. */
#include "maps/gltf.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/json.h"

static char *base64(const unsigned char *d, size_t n)
{
	static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
	char *o = malloc(4 * ((n + 2) / 3) + 1), *p = o;
	if (!o)
		return NULL;
	for (size_t i = 0; i < n; i += 3) {
		uint32_t v = (uint32_t)d[i] << 16;
		if (i + 1 < n)
			v |= (uint32_t)d[i + 1] << 8;
		if (i + 2 < n)
			v |= d[i + 2];
		*p++ = tab[(v >> 18) & 63];
		*p++ = tab[(v >> 12) & 63];
		*p++ = i + 1 < n ? tab[(v >> 6) & 63] : '=';
		*p++ = i + 2 < n ? tab[v & 63] : '=';
	}
	*p = 0;
	return o;
}

static json_t *view(size_t off, size_t len, int target)
{
	return json_pack("{s:i, s:I, s:I, s:i}", "buffer", 0, "byteOffset", (json_int_t)off, "byteLength",
			 (json_int_t)len, "target", target);
}

static json_t *accessor(int view_i, int ctype, int count, const char *type)
{
	return json_pack("{s:i, s:i, s:i, s:s}", "bufferView", view_i, "componentType", ctype, "count", count,
			 "type", type);
}

static void lobe_extensions(json_t *root, json_t *mat, const struct lobe *l, const char *specular);

int gltf_write(const char *path, const struct gltf_material *g, struct sw_err *err)
{
	float hw = (float)(g->width_m * 0.5), hh = (float)(g->height_m * 0.5);
	/* top-left, top-right, bottom-right, bottom-left */
	const float pos[12] = { -hw, hh, 0, hw, hh, 0, hw, -hh, 0, -hw, -hh, 0 };
	const float nrm[12] = { 0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1 };
	const float tan[16] = { 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1 };
	const float uv[8] = { 0, 0, 1, 0, 1, 1, 0, 1 };
	const uint16_t idx[6] = { 0, 3, 2, 0, 2, 1 };
	unsigned char buf[sizeof pos + sizeof nrm + sizeof tan + sizeof uv + sizeof idx];
	size_t off[5], len[5] = { sizeof pos, sizeof nrm, sizeof tan, sizeof uv, sizeof idx };
	const void *src[5] = { pos, nrm, tan, uv, idx };
	size_t o = 0;
	for (int i = 0; i < 5; i++) {
		off[i] = o;
		memcpy(buf + o, src[i], len[i]); /* glTF buffers are little-endian, as is every target */
		o += len[i];
	}
	char *b64 = base64(buf, sizeof buf);
	if (!b64)
		return sw_err_set(err, "%s: out of memory", path);
	size_t ulen = strlen(b64) + 64;
	char *uri = malloc(ulen);
	if (!uri) {
		free(b64);
		return sw_err_set(err, "%s: out of memory", path);
	}
	snprintf(uri, ulen, "data:application/octet-stream;base64,%s", b64);
	free(b64);

	json_t *root = json_object();
	json_object_set_new(root, "asset", json_pack("{s:s, s:s}", "version", "2.0", "generator", "swatch"));
	json_object_set_new(root, "scene", json_integer(0));
	json_object_set_new(root, "scenes", json_pack("[{s:s, s:[i]}]", "name", g->name, "nodes", 0));
	json_object_set_new(root, "nodes", json_pack("[{s:s, s:i}]", "name", g->name, "mesh", 0));
	json_t *attrs = json_pack("{s:i, s:i, s:i, s:i}", "POSITION", 0, "NORMAL", 1, "TANGENT", 2, "TEXCOORD_0", 3);
	json_object_set_new(root, "meshes",
			    json_pack("[{s:s, s:[{s:o, s:i, s:i, s:i}]}]", "name", g->name, "primitives", "attributes",
				      attrs, "indices", 4, "material", 0, "mode", 4));
	json_t *acc = json_array();
	json_t *a0 = accessor(0, 5126, 4, "VEC3");
	json_object_set_new(a0, "min", json_pack("[f, f, f]", (double)-hw, (double)-hh, 0.0));
	json_object_set_new(a0, "max", json_pack("[f, f, f]", (double)hw, (double)hh, 0.0));
	json_array_append_new(acc, a0);
	json_array_append_new(acc, accessor(1, 5126, 4, "VEC3"));
	json_array_append_new(acc, accessor(2, 5126, 4, "VEC4"));
	json_array_append_new(acc, accessor(3, 5126, 4, "VEC2"));
	json_array_append_new(acc, accessor(4, 5123, 6, "SCALAR"));
	json_object_set_new(root, "accessors", acc);
	json_t *views = json_array();
	for (int i = 0; i < 5; i++)
		json_array_append_new(views, view(off[i], len[i], i < 4 ? 34962 : 34963));
	json_object_set_new(root, "bufferViews", views);
	json_object_set_new(root, "buffers", json_pack("[{s:I, s:s}]", "byteLength", (json_int_t)sizeof buf, "uri", uri));
	free(uri);
	/* linear magnification, trilinear minification, repeat: the tile repeats */
	json_object_set_new(root, "samplers",
			    json_pack("[{s:i, s:i, s:i, s:i}]", "magFilter", 9729, "minFilter", 9987, "wrapS", 10497,
				      "wrapT", 10497));
	json_object_set_new(root, "images", json_pack("[{s:s}, {s:s}]", "uri", g->basecolor, "uri", g->normal));
	json_object_set_new(root, "textures",
			    json_pack("[{s:i, s:i}, {s:i, s:i}]", "sampler", 0, "source", 0, "sampler", 0, "source", 1));
	json_t *mat = json_pack("{s:s, s:{s:{s:i}, s:f, s:f}, s:{s:i}, s:s, s:b}", "name", g->name,
				"pbrMetallicRoughness", "baseColorTexture", "index", 0, "metallicFactor", 0.0,
				"roughnessFactor", g->roughness, "normalTexture", "index", 1, "alphaMode",
				g->alpha_mode, "doubleSided", 1);
	if (strcmp(g->alpha_mode, "MASK") == 0)
		json_object_set_new(mat, "alphaCutoff", json_real(g->alpha_cutoff));
	if (g->lobe && g->lobe->found)
		lobe_extensions(root, mat, g->lobe, g->specular);
	json_object_set_new(root, "materials", json_pack("[o]", mat));
	int rc = sw_json_write_atomic(path, root, err);
	json_decref(root);
	return rc;
}

void gltf_lobe_params(const struct lobe *l, struct gltf_lobe *o)
{
	memset(o, 0, sizeof *o);
	o->roughness = 1;
	if (!l || !l->found)
		return;
	if (l->specular > 0) {
		double a = l->across > 1e-4 ? l->across : 1e-4, t = l->along > a ? l->along : a;
		a = a > 1 ? 1 : a;
		t = t > 1 ? 1 : t;
		o->specular = 1;
		o->specular_color = l->specular / 0.04;
		o->roughness = sqrt(a);
		if (t > a * 1.0001 && a < 1) {
			o->aniso = 1;
			o->aniso_strength = sqrt((t - a) / (1 - a));
			o->aniso_rotation = l->dir_deg * M_PI / 180.0;
		}
	}
	if (l->sheen > 0) {
		o->sheen = 1;
		o->sheen_color = l->sheen / M_PI > 1 ? 1 : l->sheen / M_PI;
		o->sheen_roughness = sqrt(l->sheen_roughness > 0 ? (l->sheen_roughness > 1 ? 1 : l->sheen_roughness) : 0.5);
	}
}

/* The lobe's extensions on material mat, declared in root's extensionsUsed. */
static void lobe_extensions(json_t *root, json_t *mat, const struct lobe *l, const char *specular)
{
	struct gltf_lobe p;
	gltf_lobe_params(l, &p);
	json_t *ext = json_object(), *used = json_array();
	json_t *pbr = json_object_get(mat, "pbrMetallicRoughness");
	if (p.specular) {
		json_object_set_new(pbr, "roughnessFactor", json_real(p.roughness));
		double c = p.specular_color;
		json_t *sx = json_pack("{s:f}", "specularFactor", 1.0);
		if (specular && l->map_scale > 0) {
			/* the weight map: its alpha times the factors, the peak's F0 in the colour */
			json_t *images = json_object_get(root, "images"), *textures = json_object_get(root, "textures");
			json_array_append_new(images, json_pack("{s:s}", "uri", specular));
			json_array_append_new(textures, json_pack("{s:i, s:i}", "sampler", 0, "source",
								  (int)json_array_size(images) - 1));
			json_object_set_new(sx, "specularTexture", json_pack("{s:i}", "index", (int)json_array_size(textures) - 1));
			c *= l->map_scale;
		}
		json_object_set_new(sx, "specularColorFactor", json_pack("[f, f, f]", c, c, c));
		json_object_set_new(ext, "KHR_materials_specular", sx);
		json_array_append_new(used, json_string("KHR_materials_specular"));
	}
	if (p.aniso) {
		json_object_set_new(ext, "KHR_materials_anisotropy",
				    json_pack("{s:f, s:f}", "anisotropyStrength", p.aniso_strength, "anisotropyRotation",
					      p.aniso_rotation));
		json_array_append_new(used, json_string("KHR_materials_anisotropy"));
	}
	if (p.sheen) {
		double c = p.sheen_color;
		json_object_set_new(ext, "KHR_materials_sheen",
				    json_pack("{s:[f, f, f], s:f}", "sheenColorFactor", c, c, c, "sheenRoughnessFactor",
					      p.sheen_roughness));
		json_array_append_new(used, json_string("KHR_materials_sheen"));
	}
	json_object_set_new(mat, "extensions", ext);
	json_object_set_new(root, "extensionsUsed", used);
}

int gltf_write_basecolor(const char *dir, const struct img *albedo, const struct img *alpha, struct sw_err *err)
{
	if (!albedo->data || !alpha->data || albedo->w != alpha->w || albedo->h != alpha->h)
		return sw_err_set(err, "basecolor: albedo and alpha differ in size");
	struct img rgba;
	if (img_alloc(&rgba, albedo->w, albedo->h, 4, IMG_F32, err))
		return -1;
	for (int y = 0; y < albedo->h; y++)
		for (int x = 0; x < albedo->w; x++) {
			const float *a = img_f32(albedo, x, y);
			float *d = img_f32(&rgba, x, y);
			for (int k = 0; k < 3; k++) {
				float v = a[albedo->c >= 3 ? k : 0];
				d[k] = v > 0 ? linear_to_srgb(v > 1 ? 1 : v) : 0;
			}
			d[3] = *img_f32(alpha, x, y);
		}
	char path[4096];
	snprintf(path, sizeof path, "%s/basecolor.png", dir);
	int rc = img_write_png(path, &rgba, 1, err);
	img_free(&rgba);
	return rc;
}

const char *gltf_alpha_mode(const struct img *alpha)
{
	if (!alpha || !alpha->data)
		return "OPAQUE";
	size_t n = (size_t)alpha->w * alpha->h, open = 0, part = 0;
	const float *a = alpha->data;
	double cut = 0;
	for (size_t i = 0; i < n; i++) {
		if (a[i] <= 0.05f)
			open++;
		else if (a[i] < 0.95f)
			part++;
		cut += a[i] < 0.5f ? a[i] : 1.0f - a[i];
	}
	if (open + part < n / 1000 + 1)
		return "OPAQUE";
	/* holes (fully open, soft edges and slightly translucent yarn around them) cut out
	 * well: the cutoff at 0.5 changes the coverage by little on average; a sheer fabric
	 * (mostly in between) needs blending */
	return cut / (double)n <= 0.08 ? "MASK" : "BLEND";
}
