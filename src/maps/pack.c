/* pack.c: GLB and ZIP exports of a material folder. */
#include "maps/pack.h"

#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "base/fs.h"
#include "base/json.h"
#include "maps/zip.h"

#define GLTF_MAX (64u << 20)

static int b64_value(int c)
{
	if (c >= 'A' && c <= 'Z')
		return c - 'A';
	if (c >= 'a' && c <= 'z')
		return c - 'a' + 26;
	if (c >= '0' && c <= '9')
		return c - '0' + 52;
	return c == '+' ? 62 : c == '/' ? 63 : -1;
}

/* Decodes base64 s into a new buffer. Returns it with *len, or NULL (not base64). */
static unsigned char *b64_decode(const char *s, size_t *len)
{
	size_t n = strlen(s);
	unsigned char *out = malloc(n / 4 * 3 + 3);
	if (!out)
		return NULL;
	size_t o = 0;
	uint32_t acc = 0;
	int bits = 0;
	for (size_t i = 0; i < n; i++) {
		if (s[i] == '=')
			break;
		int v = b64_value((unsigned char)s[i]);
		if (v < 0) {
			free(out);
			return NULL;
		}
		acc = acc << 6 | (uint32_t)v;
		bits += 6;
		if (bits >= 8) {
			bits -= 8;
			out[o++] = (unsigned char)(acc >> bits);
		}
	}
	*len = o;
	return out;
}

/* A reference of the glTF or MaterialX document: a relative path that stays inside dir. */
static int ref_path(const char *dir, const char *uri, char *out, size_t n, struct sw_err *err)
{
	if (!uri || !*uri || !sw_path_is_contained(uri) || strstr(uri, "://")) {
		sw_err_set(err, "%s: the reference '%.120s' is not a file inside the material folder", dir, uri ? uri : "");
		return -1;
	}
	if (sw_path_join(out, n, dir, uri)) {
		sw_err_set(err, "%s/%s: path too long", dir, uri);
		return -1;
	}
	return 0;
}

static const char *mime_of(const char *uri)
{
	const char *dot = strrchr(uri, '.');
	if (dot && !strcasecmp(dot, ".png"))
		return "image/png";
	if (dot && (!strcasecmp(dot, ".jpg") || !strcasecmp(dot, ".jpeg")))
		return "image/jpeg";
	return NULL;
}

static json_t *load_gltf(const char *dir, char *path, size_t n, struct sw_err *err)
{
	json_t *g;
	if (sw_path_join(path, n, dir, "material.gltf")) {
		sw_err_set(err, "%s: path too long", dir);
		return NULL;
	}
	if (!sw_exists(path)) {
		sw_err_set(err, "%s: no material.gltf: not a material folder (swatch solve writes one)", dir);
		return NULL;
	}
	if (sw_json_load(path, &g, err))
		return NULL;
	if (!json_is_object(g) || !json_is_array(json_object_get(g, "buffers"))) {
		sw_err_set(err, "%s: not a glTF document with buffers", path);
		json_decref(g);
		return NULL;
	}
	return g;
}

/* One piece of the BIN chunk: bytes in memory, or a file of size bytes. */
struct piece {
	unsigned char *data;
	char path[PATH_MAX];
	size_t size;
	size_t offset;
};

static size_t pad4(size_t n)
{
	return (n + 3) & ~(size_t)3;
}

static int copy_file(FILE *out, const char *src, size_t size, struct sw_err *err)
{
	FILE *f = fopen(src, "rb");
	if (!f)
		return sw_err_errno(err, "%s", src), -1;
	char buf[1 << 16];
	size_t total = 0, r;
	while ((r = fread(buf, 1, sizeof buf, f)) > 0) {
		if (fwrite(buf, 1, r, out) != r) {
			fclose(f);
			return sw_err_errno(err, "writing the GLB"), -1;
		}
		total += r;
	}
	int bad = ferror(f);
	fclose(f);
	if (bad || total != size) {
		sw_err_set(err, "%s: %s while packing", src, bad ? "read error" : "changed size");
		return -1;
	}
	return 0;
}

static void put32(unsigned char *p, uint32_t v)
{
	p[0] = (unsigned char)v;
	p[1] = (unsigned char)(v >> 8);
	p[2] = (unsigned char)(v >> 16);
	p[3] = (unsigned char)(v >> 24);
}

int pack_glb(const char *dir, const char *out, struct sw_err *err)
{
	char gpath[PATH_MAX];
	json_t *g = load_gltf(dir, gpath, sizeof gpath, err);
	if (!g)
		return -1;
	json_t *buffers = json_object_get(g, "buffers"), *images = json_object_get(g, "images");
	json_t *views = json_object_get(g, "bufferViews");
	size_t nb = json_array_size(buffers), ni = json_array_size(images), np = nb + ni;
	struct piece *p = calloc(np ? np : 1, sizeof *p);
	size_t *base = calloc(nb ? nb : 1, sizeof *base);
	char *js = NULL;
	FILE *f = NULL;
	int rc = -1;
	if (!p || !base) {
		sw_err_set(err, "out of memory");
		goto out;
	}
	if (!json_is_array(views)) {
		views = json_array();
		json_object_set_new(g, "bufferViews", views);
	}
	size_t at = 0;
	/* the buffers first, each from its data: URI or file */
	for (size_t i = 0; i < nb; i++) {
		json_t *b = json_array_get(buffers, i);
		const char *uri = json_string_value(json_object_get(b, "uri"));
		json_int_t want = json_integer_value(json_object_get(b, "byteLength"));
		const char *comma = uri && !strncmp(uri, "data:", 5) ? strchr(uri, ',') : NULL;
		if (comma) {
			if (!strstr(uri, ";base64,") || !(p[i].data = b64_decode(comma + 1, &p[i].size))) {
				sw_err_set(err, "%s: buffer %zu: a data: URI that is not base64", gpath, i);
				goto out;
			}
		} else {
			struct stat st;
			if (ref_path(dir, uri, p[i].path, sizeof p[i].path, err))
				goto out;
			if (stat(p[i].path, &st)) {
				sw_err_errno(err, "%s: buffer %zu: %s", gpath, i, p[i].path);
				goto out;
			}
			p[i].size = (size_t)st.st_size;
		}
		if (want < 0 || (size_t)want > p[i].size) {
			sw_err_set(err, "%s: buffer %zu: byteLength %lld but %zu bytes", gpath, i, (long long)want, p[i].size);
			goto out;
		}
		p[i].offset = base[i] = at;
		at += pad4(p[i].size);
	}
	/* the views of those buffers now point into the one */
	size_t k;
	json_t *v;
	json_array_foreach(views, k, v) {
		json_int_t bi = json_integer_value(json_object_get(v, "buffer"));
		if (bi < 0 || (size_t)bi >= nb) {
			sw_err_set(err, "%s: bufferView %zu: no buffer %lld", gpath, k, (long long)bi);
			goto out;
		}
		json_int_t off = json_integer_value(json_object_get(v, "byteOffset"));
		json_object_set_new(v, "buffer", json_integer(0));
		json_object_set_new(v, "byteOffset", json_integer((json_int_t)base[bi] + off));
	}
	/* then every image, in a view of its own */
	for (size_t i = 0; i < ni; i++) {
		json_t *im = json_array_get(images, i);
		struct piece *q = &p[nb + i];
		const char *uri = json_string_value(json_object_get(im, "uri"));
		if (!uri && json_object_get(im, "bufferView"))
			continue; /* already in a buffer */
		const char *mime = uri ? mime_of(uri) : NULL;
		struct stat st;
		if (ref_path(dir, uri, q->path, sizeof q->path, err))
			goto out;
		if (!mime) {
			sw_err_set(err, "%s: image %zu: '%s' is neither PNG nor JPEG (all glTF embeds)", gpath, i, uri);
			goto out;
		}
		if (stat(q->path, &st)) {
			sw_err_errno(err, "%s: image %zu: %s", gpath, i, q->path);
			goto out;
		}
		q->size = (size_t)st.st_size;
		q->offset = at;
		at += pad4(q->size);
		json_array_append_new(views, json_pack("{s:i, s:I, s:I}", "buffer", 0, "byteOffset", (json_int_t)q->offset,
						       "byteLength", (json_int_t)q->size));
		json_object_del(im, "uri");
		json_object_set_new(im, "bufferView", json_integer((json_int_t)json_array_size(views) - 1));
		json_object_set_new(im, "mimeType", json_string(mime));
	}
	json_t *one = json_pack("[{s:I}]", "byteLength", (json_int_t)at);
	json_object_set_new(g, "buffers", one);
	js = json_dumps(g, JSON_COMPACT | JSON_PRESERVE_ORDER);
	if (!js) {
		sw_err_set(err, "encoding the glTF JSON");
		goto out;
	}
	size_t jl = strlen(js), jpad = pad4(jl);
	uint64_t total = 12 + 8 + jpad + 8 + at;
	if (total > 0xffffffffu) {
		sw_err_set(err, "%s: the GLB would be %llu bytes, over the format's 4 GiB", out, (unsigned long long)total);
		goto out;
	}
	f = fopen(out, "wb");
	if (!f) {
		sw_err_errno(err, "%s", out);
		goto out;
	}
	unsigned char h[20];
	memcpy(h, "glTF", 4);
	put32(h + 4, 2);
	put32(h + 8, (uint32_t)total);
	put32(h + 12, (uint32_t)jpad);
	memcpy(h + 16, "JSON", 4);
	static const char spaces[4] = "   ", zeros[4] = { 0 };
	int ok = fwrite(h, 1, 20, f) == 20 && fwrite(js, 1, jl, f) == jl && fwrite(spaces, 1, jpad - jl, f) == jpad - jl;
	put32(h, (uint32_t)at);
	memcpy(h + 4, "BIN", 4);
	ok = ok && fwrite(h, 1, 8, f) == 8;
	for (size_t i = 0; ok && i < np; i++) {
		if (!p[i].data && !p[i].path[0])
			continue;
		if (p[i].data)
			ok = fwrite(p[i].data, 1, p[i].size, f) == p[i].size;
		else if (copy_file(f, p[i].path, p[i].size, err))
			goto out;
		ok = ok && fwrite(zeros, 1, pad4(p[i].size) - p[i].size, f) == pad4(p[i].size) - p[i].size;
	}
	if (!ok || fclose(f)) {
		f = NULL;
		sw_err_errno(err, "%s: writing", out);
		goto out;
	}
	f = NULL;
	rc = 0;
out:
	if (f)
		fclose(f);
	if (rc && out)
		remove(out);
	for (size_t i = 0; p && i < np; i++)
		free(p[i].data);
	free(p);
	free(base);
	free(js);
	json_decref(g);
	return rc;
}

/* Adds uri (relative to dir) to the list of members once. */
static int list_add(char ***list, size_t *n, const char *uri)
{
	for (size_t i = 0; i < *n; i++)
		if (!strcmp((*list)[i], uri))
			return 0;
	char **nl = realloc(*list, (*n + 1) * sizeof *nl);
	if (!nl)
		return -1;
	*list = nl;
	if (!(nl[*n] = strdup(uri)))
		return -1;
	(*n)++;
	return 0;
}

/* The value="..." of every <input ... type="filename" ...> of a MaterialX document. */
static int mtlx_files(const char *doc, char ***list, size_t *n)
{
	for (const char *s = doc; (s = strstr(s, "<input")); s++) {
		const char *end = strchr(s, '>');
		if (!end)
			break;
		const char *t = strstr(s, "type=\"filename\"");
		const char *v = strstr(s, "value=\"");
		if (!t || t > end || !v || v > end)
			continue;
		v += 7;
		const char *q = strchr(v, '"');
		if (!q || q > end)
			continue;
		char uri[PATH_MAX];
		snprintf(uri, sizeof uri, "%.*s", (int)(q - v), v);
		if (list_add(list, n, uri))
			return -1;
	}
	return 0;
}

int pack_zip(const char *dir, const char *out, int level, struct sw_err *err)
{
	char gpath[PATH_MAX], path[PATH_MAX];
	char **list = NULL, *mtlx = NULL;
	size_t n = 0, mlen;
	struct zip *z = NULL;
	int rc = -1;
	json_t *g = load_gltf(dir, gpath, sizeof gpath, err);
	if (!g)
		return -1;
	if (list_add(&list, &n, "material.gltf"))
		goto oom;
	if (sw_path_join(path, sizeof path, dir, "material.mtlx") == 0 && sw_exists(path)) {
		if (sw_read_file(path, GLTF_MAX, &mtlx, &mlen, err))
			goto out;
		if (list_add(&list, &n, "material.mtlx") || mtlx_files(mtlx, &list, &n))
			goto oom;
	}
	if (sw_path_join(path, sizeof path, dir, "material.json") == 0 && sw_exists(path) &&
	    list_add(&list, &n, "material.json"))
		goto oom;
	size_t i;
	json_t *v;
	json_array_foreach(json_object_get(g, "images"), i, v)
		if (json_is_string(json_object_get(v, "uri")) && list_add(&list, &n, json_string_value(json_object_get(v, "uri"))))
			goto oom;
	json_array_foreach(json_object_get(g, "buffers"), i, v) {
		const char *uri = json_string_value(json_object_get(v, "uri"));
		if (uri && strncmp(uri, "data:", 5) && list_add(&list, &n, uri))
			goto oom;
	}
	/* every member checked before the archive is made */
	for (size_t k = 0; k < n; k++) {
		if (ref_path(dir, list[k], path, sizeof path, err))
			goto out;
		if (!sw_exists(path)) {
			sw_err_set(err, "%s: %s names %s, which is missing", dir,
				   k < 3 ? "the material" : "a document", list[k]);
			goto out;
		}
	}
	if (!(z = zip_create(out, err)))
		goto out;
	for (size_t k = 0; k < n; k++) {
		ref_path(dir, list[k], path, sizeof path, err);
		if (zip_add_file(z, list[k], path, level, err))
			goto out;
	}
	rc = zip_finish(z, err);
	z = NULL;
	goto out;
oom:
	sw_err_set(err, "out of memory");
out:
	zip_abort(z);
	for (size_t k = 0; k < n; k++)
		free(list[k]);
	free(list);
	free(mtlx);
	json_decref(g);
	return rc;
}
