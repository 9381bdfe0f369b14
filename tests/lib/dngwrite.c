/* dngwrite.c: tiny uncompressed Bayer DNG files (see dngwrite.h). The layout: the 8-byte
 * TIFF header, IFD 0 with its entries sorted by tag, the values that do not fit an entry
 * (each at an even offset), then the one strip of samples, rows starting on a byte. */
#include "dngwrite.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/fs.h"

enum { T_BYTE = 1, T_ASCII = 2, T_SHORT = 3, T_LONG = 4, T_RATIONAL = 5, T_SRATIONAL = 10 };

#define MAX_ENTRIES 32
#define MAX_VALUE 96

struct entry {
	uint16_t tag, type;
	uint32_t count;
	unsigned char value[MAX_VALUE]; /* in the file's byte order */
	size_t size;
};

struct tiff {
	int be;
	struct entry e[MAX_ENTRIES];
	int n;
};

static void put16(unsigned char *p, int be, unsigned v)
{
	p[be ? 0 : 1] = (unsigned char)(v >> 8);
	p[be ? 1 : 0] = (unsigned char)v;
}

static void put32(unsigned char *p, int be, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[be ? 3 - i : i] = (unsigned char)(v >> (8 * i));
}

static struct entry *add(struct tiff *t, uint16_t tag, uint16_t type, uint32_t count)
{
	struct entry *e = &t->e[t->n++];
	memset(e, 0, sizeof *e);
	e->tag = tag;
	e->type = type;
	e->count = count;
	return e;
}

static void add_short(struct tiff *t, uint16_t tag, int n, const unsigned *v)
{
	struct entry *e = add(t, tag, T_SHORT, (uint32_t)n);
	for (int i = 0; i < n; i++)
		put16(e->value + 2 * i, t->be, v[i]);
	e->size = 2 * (size_t)n;
}

static void add_long(struct tiff *t, uint16_t tag, uint32_t v)
{
	struct entry *e = add(t, tag, T_LONG, 1);
	put32(e->value, t->be, v);
	e->size = 4;
}

static void add_bytes(struct tiff *t, uint16_t tag, int n, const unsigned char *v)
{
	struct entry *e = add(t, tag, T_BYTE, (uint32_t)n);
	memcpy(e->value, v, (size_t)n);
	e->size = (size_t)n;
}

static void add_ascii(struct tiff *t, uint16_t tag, const char *s)
{
	size_t n = strlen(s) + 1;
	struct entry *e = add(t, tag, T_ASCII, (uint32_t)n);
	memcpy(e->value, s, n);
	e->size = n;
}

/* Rationals with denominator den; signed for SRATIONAL. */
static void add_rational(struct tiff *t, uint16_t tag, uint16_t type, int n, const double *v, int den)
{
	struct entry *e = add(t, tag, type, (uint32_t)n);
	for (int i = 0; i < n; i++) {
		long num = lround(v[i] * den);
		put32(e->value + 8 * i, t->be, (uint32_t)num); /* two's complement when negative */
		put32(e->value + 8 * i + 4, t->be, (uint32_t)den);
	}
	e->size = 8 * (size_t)n;
}

static int cmp_entry(const void *a, const void *b)
{
	const struct entry *x = a, *y = b;
	return (int)x->tag - (int)y->tag;
}

void dng_opts_default(struct dng_opts *o)
{
	memset(o, 0, sizeof *o);
	o->w = 64;
	o->h = 48;
	o->bits = 16;
	snprintf(o->cfa, sizeof o->cfa, "RGGB");
	o->level = -1;
	o->focal_mm = 50;
}

/* The scene at (x, y) in channel c (0 R, 1 G, 2 B), in [0, 1]. */
static double scene(const struct dng_opts *o, int x, int y, int c)
{
	if (o->scene)
		return o->scene(o->scene_ctx, x, y, c);
	if (o->level >= 0)
		return o->level;
	static const double tint[3] = { 0.9, 0.7, 0.5 };
	double u = (double)x / o->w, v = (double)y / o->h;
	double weave = 0.5 + 0.5 * sin(x * 1.3) * cos(y * 1.1);
	return 0.05 + 0.85 * tint[c] * (0.35 + 0.35 * u + 0.1 * v + 0.2 * weave);
}

static int cfa_color(char k)
{
	return k == 'R' ? 0 : k == 'G' ? 1 : k == 'B' ? 2 : -1;
}

int dng_encode(const struct dng_opts *o, unsigned char **out, size_t *len, struct sw_err *err)
{
	*out = NULL;
	*len = 0;
	if (o->w < 2 || o->h < 2 || o->w % 2 || o->h % 2 || o->w > 8192 || o->h > 8192)
		return sw_err_set(err, "dng: size %dx%d: even, 2..8192", o->w, o->h);
	if (o->bits != 8 && o->bits != 12 && o->bits != 16)
		return sw_err_set(err, "dng: %d bits: 8, 12 or 16", o->bits);
	int color[4];
	for (int i = 0; i < 4; i++)
		if ((color[i] = cfa_color(o->cfa[i])) < 0)
			return sw_err_set(err, "dng: CFA pattern '%s': four of R, G, B", o->cfa);
	unsigned maxv = (1u << o->bits) - 1;
	unsigned white = o->white ? o->white : maxv;
	if (white > maxv || o->black >= white)
		return sw_err_set(err, "dng: black %u and white %u for %d bits", o->black, white, o->bits);

	struct tiff t = { .be = o->big_endian };
	size_t row_bytes = ((size_t)o->w * (size_t)o->bits + 7) / 8;
	size_t data_len = row_bytes * (size_t)o->h;
	unsigned one = 1;
	unsigned bits = (unsigned)o->bits, photometric = 32803, orientation = 1;
	unsigned compression = 1, planar = 1, repeat[2] = { 2, 2 }, illuminant = 21;
	add_long(&t, 254, 0);                        /* NewSubfileType: the main image */
	add_long(&t, 256, (uint32_t)o->w);
	add_long(&t, 257, (uint32_t)o->h);
	add_short(&t, 258, 1, &bits);
	add_short(&t, 259, 1, &compression);
	add_short(&t, 262, 1, &photometric);         /* CFA */
	add_ascii(&t, 271, "swatch");
	add_ascii(&t, 272, "mkdng");
	add_long(&t, 273, 0);                        /* StripOffsets: set below */
	add_short(&t, 274, 1, &orientation);
	add_short(&t, 277, 1, &one);
	add_long(&t, 278, (uint32_t)o->h);
	add_long(&t, 279, (uint32_t)data_len);
	add_short(&t, 284, 1, &planar);
	double exposure = 1.0 / 125, focal = o->focal_mm;
	add_rational(&t, 33434, T_RATIONAL, 1, &exposure, 1000000);
	add_short(&t, 33421, 2, repeat);
	unsigned char pattern[4] = { (unsigned char)color[0], (unsigned char)color[1],
				     (unsigned char)color[2], (unsigned char)color[3] };
	add_bytes(&t, 33422, 4, pattern);
	unsigned iso = 100;
	add_short(&t, 34855, 1, &iso);
	add_rational(&t, 37386, T_RATIONAL, 1, &focal, 1000);
	static const unsigned char version[4] = { 1, 4, 0, 0 }, backward[4] = { 1, 1, 0, 0 };
	add_bytes(&t, 50706, 4, version);
	add_bytes(&t, 50707, 4, backward);
	add_ascii(&t, 50708, "swatch mkdng");
	unsigned black = o->black;
	add_short(&t, 50714, 1, &black);
	add_long(&t, 50717, white);
	/* XYZ (D65) to linear sRGB: the camera's RGB is linear sRGB. */
	static const double xyz_to_srgb[9] = { 3.2404542, -1.5371385, -0.4985314, -0.9692660, 1.8760108,
					       0.0415560, 0.0556434, -0.2040259, 1.0572252 };
	add_rational(&t, 50721, T_SRATIONAL, 9, xyz_to_srgb, 10000000);
	static const double neutral[3] = { 1, 1, 1 };
	add_rational(&t, 50728, T_RATIONAL, 3, neutral, 1);
	add_short(&t, 50778, 1, &illuminant);
	qsort(t.e, (size_t)t.n, sizeof *t.e, cmp_entry);

	size_t ifd_len = 2 + 12 * (size_t)t.n + 4, pos = 8 + ifd_len, extra = 0;
	for (int i = 0; i < t.n; i++)
		if (t.e[i].size > 4)
			extra += (t.e[i].size + 1) & ~(size_t)1;
	size_t data_at = (pos + extra + 3) & ~(size_t)3;
	size_t total = data_at + data_len;
	unsigned char *b = sw_xcalloc(total, 1);
	memcpy(b, o->big_endian ? "MM" : "II", 2);
	put16(b + 2, t.be, 42);
	put32(b + 4, t.be, 8);
	unsigned char *p = b + 8;
	put16(p, t.be, (unsigned)t.n);
	p += 2;
	for (int i = 0; i < t.n; i++) {
		struct entry *e = &t.e[i];
		if (e->tag == 273)
			put32(e->value, t.be, (uint32_t)data_at);
		put16(p, t.be, e->tag);
		put16(p + 2, t.be, e->type);
		put32(p + 4, t.be, e->count);
		if (e->size <= 4) {
			memcpy(p + 8, e->value, e->size);
		} else {
			put32(p + 8, t.be, (uint32_t)pos);
			memcpy(b + pos, e->value, e->size);
			pos += (e->size + 1) & ~(size_t)1;
		}
		p += 12;
	}
	put32(p, t.be, 0); /* no next IFD */

	for (int y = 0; y < o->h; y++) {
		unsigned char *row = b + data_at + (size_t)y * row_bytes;
		uint32_t acc = 0;
		int nacc = 0;
		size_t k = 0;
		for (int x = 0; x < o->w; x++) {
			int c = color[(y & 1) * 2 + (x & 1)];
			double v = o->black + scene(o, x, y, c) * (white - o->black);
			unsigned s = v >= white ? white : (unsigned)lround(v);
			if (o->bits == 16) {
				put16(row + 2 * (size_t)x, t.be, s);
			} else if (o->bits == 8) {
				row[x] = (unsigned char)s;
			} else { /* 12: most significant bits first */
				acc = (acc << 12) | s;
				nacc += 12;
				while (nacc >= 8) {
					row[k++] = (unsigned char)(acc >> (nacc - 8));
					nacc -= 8;
				}
			}
		}
		if (nacc > 0)
			row[k] = (unsigned char)(acc << (8 - nacc));
	}
	*out = b;
	*len = total;
	return 0;
}

int dng_write(const char *path, const struct dng_opts *o, struct sw_err *err)
{
	unsigned char *b;
	size_t len;
	if (dng_encode(o, &b, &len, err))
		return -1;
	int rc = sw_write_file_atomic(path, b, len, err);
	free(b);
	return rc;
}
