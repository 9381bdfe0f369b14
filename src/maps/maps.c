/* maps.c: writing a material's maps in the encodings of docs/MAPS.md: each map as a compressed
 * PNG of the depth that holds it (mapio.c) and, when asked, as a half- or float EXR (exrio.c). */
#include <dirent.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "base/fs.h"
#include "maps/exrio.h"
#include "maps/mapio.h"
#include "maps/material.h"

void material_free(struct material *m)
{
	img_free(&m->albedo);
	img_free(&m->normal);
	img_free(&m->confidence);
	img_free(&m->alpha);
	img_free(&m->height);
	img_free(&m->mask);
	img_free(&m->specular);
}

/* Each map's files: PNG depth, encoding and filter, EXR sample type. Precision (docs/MAPS.md):
 * a 16-bit PNG holds export.png_bits significant bits (readers ignoring sBIT within a step of
 * them), an 8-bit one is within half a code, an EXR half within 2^-11 relatively. The PNGs go
 * through our deflate coder (literals and runs, mapio.h); the filters are
 * bench/solve_export_bench.c's pick: on 16-bit maps with noise Paeth leaves the fewest bits
 * (at 12 bits the bench's normals 63% of raw, albedo 54%, against 66% with Up for the albedo),
 * on the 8-bit confidence no filter (about 1/4). */
static const struct map_spec {
	const char *name;
	int png_bits;
	enum mapio_enc enc;
	enum mapio_filter filter;
	int exr_half;
} map_specs[] = {
	{ "albedo", 16, MAPIO_SRGB, MAPIO_FILTER_PAETH, 1 },
	{ "normal", 16, MAPIO_SIGNED, MAPIO_FILTER_PAETH, 1 },
	/* heights in pixels can be hundreds: half floats would lose them */
	{ "height", 16, MAPIO_RANGE, MAPIO_FILTER_PAETH, 0 },
	{ "confidence", 8, MAPIO_PLAIN, MAPIO_FILTER_NONE, 1 },
	{ "alpha", 16, MAPIO_PLAIN, MAPIO_FILTER_PAETH, 1 },
	/* PNG: grey and alpha both the map (export_maps_as); EXR: the map alone */
	{ "specular", 16, MAPIO_PLAIN, MAPIO_FILTER_PAETH, 1 },
};

const char *export_formats_name(unsigned formats)
{
	return (formats & EXPORT_EXR) ? "png,exr" : "png";
}

int export_formats_parse(const char *s, unsigned *formats, struct sw_err *err)
{
	if (strcmp(s, "png") == 0)
		*formats = EXPORT_PNG;
	else if (strcmp(s, "png,exr") == 0 || strcmp(s, "exr,png") == 0)
		*formats = EXPORT_PNG | EXPORT_EXR;
	else
		return sw_err_set(err, "export formats '%s': expected png or png,exr", s);
	return 0;
}

static json_t *file_entry(const char *dir, const char *rel, const char *format, int bits, int sig,
			  const char *sample, const char *compression)
{
	char path[4096];
	snprintf(path, sizeof path, "%s/%s", dir, rel);
	struct stat st;
	json_t *f = json_object();
	json_object_set_new(f, "file", json_string(rel));
	json_object_set_new(f, "format", json_string(format));
	json_object_set_new(f, "bits", json_integer(bits));
	json_object_set_new(f, "significant_bits", json_integer(sig));
	json_object_set_new(f, "sample", json_string(sample));
	json_object_set_new(f, "compression", json_string(compression));
	json_object_set_new(f, "bytes", json_integer(stat(path, &st) == 0 ? (json_int_t)st.st_size : -1));
	return f;
}

static void spec_png(const struct map_spec *sp, const struct img *im, const struct export_opts *o, int threads,
		     struct mapio_png *po)
{
	mapio_png_default(po);
	po->bits = sp->png_bits;
	po->enc = sp->enc;
	po->filter = sp->filter;
	po->sig = po->bits == 16 ? o->png_bits : 0;
	po->threads = threads;
	if (sp->enc == MAPIO_RANGE)
		mapio_range(im, threads, &po->lo, &po->scale); /* material.json's png_min_px, png_max_px */
}

static const struct img *spec_map(const struct material *m, size_t i)
{
	/* in map_specs' order; the specular PNG is made from its map in export_maps_as */
	const struct img *ims[] = { &m->albedo, &m->normal, &m->height, &m->confidence, &m->alpha, &m->specular };
	_Static_assert(sizeof ims / sizeof ims[0] == sizeof map_specs / sizeof map_specs[0], "a map per spec");
	return ims[i];
}

int export_map_png(const struct material *m, const char *file, const struct export_opts *o, int threads,
		   const struct img **im, struct mapio_png *po)
{
	for (size_t i = 0; i < sizeof map_specs / sizeof map_specs[0]; i++) {
		char rel[160];
		snprintf(rel, sizeof rel, "%s.png", map_specs[i].name);
		if (strcmp(rel, file))
			continue;
		const struct img *mi = spec_map(m, i);
		/* the specular PNG is its map twice (grey and alpha): the page reads its file */
		if (mi == &m->specular || !mi->data || mi->type != IMG_F32 || mi->c < 1 || mi->c > 4)
			return 0;
		spec_png(&map_specs[i], mi, o, threads, po);
		*im = mi;
		return 1;
	}
	return 0;
}

/* im as NAME.png and, with EXPORT_EXR, exr_im (NULL: im) as NAME.exr */
static int write_map(const char *dir, const struct map_spec *sp, const struct img *im, const struct img *exr_im,
		     const struct export_opts *o, json_t *files, struct sw_err *err)
{
	if (!im->data)
		return 0;
	char path[4096], rel[160];
	struct mapio_png po;
	spec_png(sp, im, o, 0, &po);
	snprintf(rel, sizeof rel, "%s.png", sp->name);
	snprintf(path, sizeof path, "%s/%s", dir, rel);
	if (mapio_write_png(path, im, &po, err))
		return -1;
	json_t *f = NULL, *list = NULL;
	if (files) {
		f = json_object();
		list = json_array();
		json_object_set_new(f, "png", json_string(rel));
		json_object_set_new(f, "files", list);
		json_object_set_new(files, sp->name, f);
		char comp[96];
		json_array_append_new(list, file_entry(dir, rel, "png", po.bits, po.sig ? po.sig : po.bits, "uint",
						       mapio_png_compression(&po, comp, sizeof comp)));
	}
	if (o->formats & EXPORT_EXR) {
		struct exrio_opts eo;
		exrio_opts_default(&eo);
		eo.half = sp->exr_half;
		snprintf(rel, sizeof rel, "%s.exr", sp->name);
		snprintf(path, sizeof path, "%s/%s", dir, rel);
		if (exrio_write(path, exr_im ? exr_im : im, &eo, err))
			return -1;
		if (f) {
			char comp[64];
			snprintf(comp, sizeof comp, "%s (zlib level %d)", exrio_comp_name(eo.comp), eo.zip_level);
			json_object_set_new(f, "exr", json_string(rel));
			json_array_append_new(list, file_entry(dir, rel, "exr", eo.half ? 16 : 32, eo.half ? 11 : 24,
							       eo.half ? "half" : "float",
							       eo.comp == EXRIO_ZIP ? comp : exrio_comp_name(eo.comp)));
		}
	}
	return 0;
}

void export_opts_default(struct export_opts *o)
{
	o->formats = EXPORT_PNG;
	o->png_bits = EXPORT_PNG_BITS;
}

int export_maps_as(const char *dir, const struct material *m, const struct export_opts *o, json_t *files,
		   struct sw_err *err)
{
	if (o->png_bits < 8 || o->png_bits > 16)
		return sw_err_set(err, "export.png_bits %d: a 16-bit PNG map keeps 8 to 16 significant bits",
				  o->png_bits);
	if (sw_mkdir_p(dir, 0755, err))
		return -1;
	/* the specular map as grey and alpha: glTF's specularTexture reads its alpha, MaterialX's
	 * float image its first channel */
	struct img sa;
	memset(&sa, 0, sizeof sa);
	if (m->specular.data) {
		if (img_alloc(&sa, m->specular.w, m->specular.h, 2, IMG_F32, err))
			return -1;
		const float *s = m->specular.data;
		float *d = sa.data;
		for (size_t i = 0; i < (size_t)sa.w * (size_t)sa.h; i++)
			d[2 * i] = d[2 * i + 1] = s[i];
	}
	const struct img *ims[] = { &m->albedo, &m->normal, &m->height, &m->confidence, &m->alpha, &sa };
	int rc = 0;
	for (size_t i = 0; i < sizeof map_specs / sizeof map_specs[0] && !rc; i++)
		rc = write_map(dir, &map_specs[i], ims[i], ims[i] == &sa ? &m->specular : NULL, o, files, err);
	img_free(&sa);
	return rc;
}

long long export_folder_bytes(const char *dir, const char *skip)
{
	DIR *d = opendir(dir);
	if (!d)
		return 0;
	long long n = 0;
	struct dirent *e;
	while ((e = readdir(d))) {
		if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..") || (skip && !strcmp(e->d_name, skip)))
			continue;
		char p[4096];
		snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
		struct stat st;
		if (lstat(p, &st) < 0)
			continue;
		if (S_ISDIR(st.st_mode))
			n += export_folder_bytes(p, NULL);
		else if (S_ISREG(st.st_mode))
			n += (long long)st.st_size;
	}
	closedir(d);
	return n;
}

int export_maps(const char *dir, const struct material *m, json_t *files, struct sw_err *err)
{
	struct export_opts o;
	export_opts_default(&o);
	return export_maps_as(dir, m, &o, files, err);
}
