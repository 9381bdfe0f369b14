/* camfile.c: a capture's files: kinds, ranking, names, writing and decoding (camfile.h). */
#include "capture/camfile.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"

static const char *ext_of(const char *name)
{
	const char *dot = strrchr(name, '.');
	return dot && dot[1] && strlen(dot) < 8 && !strchr(dot, '/') ? dot : ".bin";
}

int camfile_is_raw(const char *ext)
{
	static const char *const raw[] = { ".cr2", ".cr3", ".nef", ".arw", ".dng", ".raf",
					   ".orf", ".rw2", ".pef", ".srw", ".nrw", ".crw" };
	for (size_t i = 0; i < sizeof raw / sizeof *raw; i++)
		if (!strcasecmp(ext, raw[i]))
			return 1;
	return 0;
}

/* The extension a downloaded file is saved with (lower case, with the dot): from its mime
 * type when that names an image type, else from the camera's file name, else from its first
 * bytes; ".bin" when nothing tells. */
void camfile_ext(const struct cam_file *f, char *ext, size_t size)
{
	static const struct { const char *mime, *ext; } types[] = {
		{ "image/jpeg", ".jpg" }, { "image/png", ".png" }, { "image/tiff", ".tif" },
		{ "image/x-exr", ".exr" }, { "image/x-adobe-dng", ".dng" }, { "image/dng", ".dng" },
		{ "image/x-canon-cr2", ".cr2" }, { "image/x-canon-cr3", ".cr3" },
		{ "image/x-canon-crw", ".crw" }, { "image/x-nikon-nef", ".nef" },
		{ "image/x-nikon-nrw", ".nrw" }, { "image/x-sony-arw", ".arw" },
		{ "image/x-fuji-raf", ".raf" }, { "image/x-olympus-orf", ".orf" },
		{ "image/x-panasonic-rw2", ".rw2" }, { "image/x-panasonic-raw2", ".rw2" },
		{ "image/x-pentax-pef", ".pef" }, { "image/x-samsung-srw", ".srw" },
	};
	const char *e = NULL;
	for (size_t i = 0; i < sizeof types / sizeof *types && !e; i++)
		if (!strcasecmp(f->mime, types[i].mime))
			e = types[i].ext;
	if (!e && strcmp(ext_of(f->name), ".bin") != 0)
		e = ext_of(f->name);
	const unsigned char *p = f->data;
	if (!e && f->size >= 8 && !memcmp(p, "\x89PNG\r\n\x1a\n", 8))
		e = ".png";
	if (!e && f->size >= 3 && p[0] == 0xff && p[1] == 0xd8 && p[2] == 0xff)
		e = ".jpg";
	if (!e && f->size >= 4 && (!memcmp(p, "II*\0", 4) || !memcmp(p, "MM\0*", 4)))
		e = ".tif";
	snprintf(ext, size, "%s", e ? e : ".bin");
	for (char *c = ext; *c; c++)
		if (*c >= 'A' && *c <= 'Z')
			*c = (char)(*c - 'A' + 'a');
}

/* How well a file serves as the frame: RAW 3, a 16-bit PNG or TIFF or an EXR (linear) 2,
 * anything else (JPEG, 8-bit PNG: sRGB) 1. */
int camfile_rank(const struct cam_file *f)
{
	char ext[8];
	camfile_ext(f, ext, sizeof ext);
	if (camfile_is_raw(ext))
		return 3;
	if (!strcmp(ext, ".png"))
		return f->size > 25 && f->data[24] == 16 ? 2 : 1;
	if (!strcmp(ext, ".exr") || !strcmp(ext, ".tif"))
		return 2;
	return 1;
}

/* Picks the frame among a capture's files (RAW+JPEG: the RAW): the best ranked, the first
 * of equals. */
int camfile_primary(const struct cam_capture *c)
{
	int best = 0;
	for (int i = 1; i < c->nfiles; i++)
		if (camfile_rank(&c->files[i]) > camfile_rank(&c->files[best]))
			best = i;
	return best;
}

/* The name capture file i is saved under, relative to the scan folder: frames/STEM.ext for
 * the primary, frames/STEM-2.ext, -3... for the others in their order. */
void camfile_name(const struct seq_shot *shot, const struct cam_capture *c, int i, char *name, size_t size)
{
	int p = camfile_primary(c), n = 2;
	for (int j = 0; j < i; j++)
		n += j != p;
	char ext[8];
	camfile_ext(&c->files[i], ext, sizeof ext);
	if (i == p)
		snprintf(name, size, "frames/%s%s", shot->name, ext);
	else
		snprintf(name, size, "frames/%s-%d%s", shot->name, n, ext);
}

/* Writes the capture's files from index `from` on into dir/frames under their camfile_name
 * (those before are written already); *also gets a new array of the others' names, or NULL. */
int camfile_write(const char *dir, const struct seq_shot *shot, const struct cam_capture *c, int from,
		  json_t **also, struct sw_err *err)
{
	char frames[PATH_MAX];
	*also = NULL;
	if (sw_path_join(frames, sizeof frames, dir, "frames"))
		return sw_err_set(err, "%s: path too long", dir);
	if (sw_mkdir_p(frames, 0755, err))
		return -1;
	int p = camfile_primary(c);
	for (int i = 0; i < c->nfiles; i++) {
		char name[96], path[PATH_MAX];
		camfile_name(shot, c, i, name, sizeof name);
		if (sw_path_join(path, sizeof path, dir, name))
			return sw_err_set(err, "%s: path too long", dir);
		if (i >= from && sw_write_file_atomic_uncached(path, c->files[i].data, c->files[i].size, err)) {
			json_decref(*also);
			*also = NULL;
			return -1;
		}
		if (i != p) {
			if (!*also)
				*also = json_array();
			json_array_append_new(*also, json_string(name));
		}
	}
	return 0;
}

int camfile_decode(const char *dir, const char *rel, const struct cam_file *f, int raw_half, struct img *out,
		   struct img_meta *meta, struct sw_err *err)
{
	char ext[8];
	camfile_ext(f, ext, sizeof ext);
	if (meta)
		memset(meta, 0, sizeof *meta);
	if (camfile_is_raw(ext) || !f->data) { /* RAW, or bytes gone: from the file */
		char path[PATH_MAX];
		if (sw_path_join(path, sizeof path, dir, rel))
			return sw_err_set(err, "path too long");
		if (camfile_is_raw(ext)) {
			memset(out, 0, sizeof *out);
			return img_load_raw_opts(path, out, meta, 0, raw_half, err);
		}
		return img_load(path, out, meta, err);
	}
	return img_decode(f->data, f->size, rel, out, err);
}
