/* zip.c: ZIP archives written member by member, each compressed as it is read. */
#include "maps/zip.h"

#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zlib.h>

#define ZIP_MAX_MEMBERS 65535u

struct member {
	char *name;
	uint32_t crc, csize, usize, offset;
	uint16_t method;
};

struct zip {
	FILE *f;
	char *path;
	struct member *m;
	size_t n, cap;
	uint16_t dos_time, dos_date;
};

static void put16(unsigned char *p, uint16_t v)
{
	p[0] = (unsigned char)v;
	p[1] = (unsigned char)(v >> 8);
}

static void put32(unsigned char *p, uint32_t v)
{
	put16(p, (uint16_t)v);
	put16(p + 2, (uint16_t)(v >> 16));
}

struct zip *zip_create(const char *path, struct sw_err *err)
{
	struct zip *z = calloc(1, sizeof *z);
	if (!z || !(z->path = strdup(path))) {
		free(z);
		sw_err_set(err, "%s: out of memory", path);
		return NULL;
	}
	z->f = fopen(path, "wb");
	if (!z->f) {
		sw_err_errno(err, "%s", path);
		free(z->path);
		free(z);
		return NULL;
	}
	time_t t = time(NULL);
	struct tm tm;
	localtime_r(&t, &tm);
	z->dos_time = (uint16_t)(tm.tm_hour << 11 | tm.tm_min << 5 | tm.tm_sec / 2);
	z->dos_date = (uint16_t)((tm.tm_year - 80) << 9 | (tm.tm_mon + 1) << 5 | tm.tm_mday);
	return z;
}

void zip_abort(struct zip *z)
{
	if (!z)
		return;
	if (z->f)
		fclose(z->f);
	remove(z->path);
	for (size_t i = 0; i < z->n; i++)
		free(z->m[i].name);
	free(z->m);
	free(z->path);
	free(z);
}

/* The local header of m (sizes and CRC as known so far) at the current position. */
static int local_header(struct zip *z, const struct member *m)
{
	unsigned char h[30];
	size_t nl = strlen(m->name);
	put32(h, 0x04034b50);
	put16(h + 4, 20);
	put16(h + 6, 1u << 11); /* names are UTF-8 */
	put16(h + 8, m->method);
	put16(h + 10, z->dos_time);
	put16(h + 12, z->dos_date);
	put32(h + 14, m->crc);
	put32(h + 18, m->csize);
	put32(h + 22, m->usize);
	put16(h + 26, (uint16_t)nl);
	put16(h + 28, 0);
	return fwrite(h, 1, 30, z->f) == 30 && fwrite(m->name, 1, nl, z->f) == nl ? 0 : -1;
}

/* One member from a reader: read(ctx, buf, cap) returns bytes read, 0 at the end, -1 failing. */
typedef long (*zip_read_fn)(void *ctx, unsigned char *buf, size_t cap);

static int add(struct zip *z, const char *name, zip_read_fn rd, void *ctx, const char *what, int level,
	       struct sw_err *err)
{
	size_t nl = strlen(name);
	if (nl == 0 || nl > 65535 || name[0] == '/') {
		sw_err_set(err, "%s: member name '%.80s' refused", z->path, name);
		return -1;
	}
	if (z->n >= ZIP_MAX_MEMBERS) {
		sw_err_set(err, "%s: more than %u members (ZIP64 is not written)", z->path, ZIP_MAX_MEMBERS);
		return -1;
	}
	if (z->n == z->cap) {
		size_t cap = z->cap ? 2 * z->cap : 16;
		struct member *nm = realloc(z->m, cap * sizeof *nm);
		if (!nm)
			return sw_err_set(err, "%s: out of memory", z->path), -1;
		z->m = nm;
		z->cap = cap;
	}
	long start = ftell(z->f);
	if (start < 0 || (unsigned long)start > 0xffffffffu) {
		sw_err_set(err, "%s: the archive passed 4 GiB (ZIP64 is not written)", z->path);
		return -1;
	}
	struct member m = { .name = strdup(name), .offset = (uint32_t)start, .method = level > 0 ? 8 : 0 };
	if (!m.name)
		return sw_err_set(err, "%s: out of memory", z->path), -1;
	if (local_header(z, &m)) {
		sw_err_errno(err, "%s: writing", z->path);
		free(m.name);
		return -1;
	}
	z_stream zs;
	memset(&zs, 0, sizeof zs);
	if (m.method == 8 && deflateInit2(&zs, level, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
		sw_err_set(err, "%s: zlib: deflateInit2 failed", z->path);
		free(m.name);
		return -1;
	}
	enum { CHUNK = 1 << 18 };
	unsigned char *in = malloc(CHUNK), *out = malloc(CHUNK);
	uLong crc = crc32(0, NULL, 0);
	uint64_t usize = 0, csize = 0;
	int rc = -1;
	if (!in || !out) {
		sw_err_set(err, "%s: out of memory", z->path);
		goto done;
	}
	for (;;) {
		long r = rd(ctx, in, CHUNK);
		if (r < 0) {
			sw_err_errno(err, "%s: reading", what);
			goto done;
		}
		crc = crc32(crc, in, (uInt)r);
		usize += (uint64_t)r;
		if (m.method == 0) {
			if (r && fwrite(in, 1, (size_t)r, z->f) != (size_t)r)
				goto write_failed;
			csize += (uint64_t)r;
		} else {
			zs.next_in = in;
			zs.avail_in = (uInt)r;
			int flush = r == 0 ? Z_FINISH : Z_NO_FLUSH, zr;
			do {
				zs.next_out = out;
				zs.avail_out = CHUNK;
				zr = deflate(&zs, flush);
				size_t have = CHUNK - zs.avail_out;
				if (have && fwrite(out, 1, have, z->f) != have)
					goto write_failed;
				csize += have;
			} while (zs.avail_out == 0 || (flush == Z_FINISH && zr != Z_STREAM_END));
		}
		if (r == 0)
			break;
		if (usize > 0xffffffffu) {
			sw_err_set(err, "%s: larger than 4 GiB (ZIP64 is not written)", what);
			goto done;
		}
	}
	if (csize > 0xffffffffu || (uint64_t)start + 30 + nl + csize > 0xffffffffu) {
		sw_err_set(err, "%s: the archive passed 4 GiB with %s (ZIP64 is not written)", z->path, what);
		goto done;
	}
	m.crc = (uint32_t)crc;
	m.usize = (uint32_t)usize;
	m.csize = (uint32_t)csize;
	/* the header again, with the sizes and CRC now known */
	long end = ftell(z->f);
	if (end < 0 || fseek(z->f, start, SEEK_SET) || local_header(z, &m) || fseek(z->f, end, SEEK_SET))
		goto write_failed;
	z->m[z->n++] = m;
	m.name = NULL;
	rc = 0;
	goto done;
write_failed:
	sw_err_errno(err, "%s: writing", z->path);
done:
	if (m.method == 8)
		deflateEnd(&zs);
	free(in);
	free(out);
	free(m.name);
	return rc;
}

static long read_file(void *ctx, unsigned char *buf, size_t cap)
{
	FILE *f = ctx;
	size_t r = fread(buf, 1, cap, f);
	return r == 0 && ferror(f) ? -1 : (long)r;
}

struct membuf {
	const unsigned char *p;
	size_t left;
};

static long read_mem(void *ctx, unsigned char *buf, size_t cap)
{
	struct membuf *b = ctx;
	size_t n = b->left < cap ? b->left : cap;
	memcpy(buf, b->p, n);
	b->p += n;
	b->left -= n;
	return (long)n;
}

int zip_add_file(struct zip *z, const char *name, const char *src, int level, struct sw_err *err)
{
	FILE *f = fopen(src, "rb");
	if (!f)
		return sw_err_errno(err, "%s", src), -1;
	int rc = add(z, name, read_file, f, src, level, err);
	fclose(f);
	return rc;
}

int zip_add_data(struct zip *z, const char *name, const void *data, size_t len, int level, struct sw_err *err)
{
	struct membuf b = { data, len };
	return add(z, name, read_mem, &b, name, level, err);
}

int zip_finish(struct zip *z, struct sw_err *err)
{
	long cd = ftell(z->f);
	int ok = cd >= 0;
	for (size_t i = 0; ok && i < z->n; i++) {
		const struct member *m = &z->m[i];
		unsigned char h[46];
		size_t nl = strlen(m->name);
		put32(h, 0x02014b50);
		put16(h + 4, 3u << 8 | 20); /* made by: Unix, 2.0 */
		put16(h + 6, 20);
		put16(h + 8, 1u << 11);
		put16(h + 10, m->method);
		put16(h + 12, z->dos_time);
		put16(h + 14, z->dos_date);
		put32(h + 16, m->crc);
		put32(h + 20, m->csize);
		put32(h + 24, m->usize);
		put16(h + 28, (uint16_t)nl);
		put16(h + 30, 0);
		put16(h + 32, 0);
		put16(h + 34, 0);
		put16(h + 36, 0);
		put32(h + 38, 0100644u << 16); /* a regular file, rw-r--r-- */
		put32(h + 42, m->offset);
		ok = fwrite(h, 1, 46, z->f) == 46 && fwrite(m->name, 1, nl, z->f) == nl;
	}
	long end = ok ? ftell(z->f) : -1;
	if (ok && (end < 0 || (unsigned long)end > 0xffffffffu)) {
		sw_err_set(err, "%s: the archive passed 4 GiB (ZIP64 is not written)", z->path);
		zip_abort(z);
		return -1;
	}
	if (ok) {
		unsigned char e[22];
		put32(e, 0x06054b50);
		put16(e + 4, 0);
		put16(e + 6, 0);
		put16(e + 8, (uint16_t)z->n);
		put16(e + 10, (uint16_t)z->n);
		put32(e + 12, (uint32_t)(end - cd));
		put32(e + 16, (uint32_t)cd);
		put16(e + 20, 0);
		ok = fwrite(e, 1, 22, z->f) == 22;
	}
	if (ok) {
		ok = fclose(z->f) == 0;
		z->f = NULL;
	}
	if (!ok) {
		sw_err_errno(err, "%s: writing", z->path);
		zip_abort(z);
		return -1;
	}
	for (size_t i = 0; i < z->n; i++)
		free(z->m[i].name);
	free(z->m);
	free(z->path);
	free(z);
	return 0;
}
