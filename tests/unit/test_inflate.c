/* test_inflate.c: our DEFLATE decoder (src/img/inflate.c) against zlib's inflate, byte for
 * byte and decision for decision: streams from zlib's deflate over random, text-like, run and
 * 16-bit image-like data at every level, strategy, window size and flush kind; streams from a
 * small encoder here (every match length 3..258, distances 1..32768, and crafted bad block
 * headers and codes); input cut into pieces at every point (each piece its own allocation, so
 * a read past one is an ASan report), output asked for in odd-sized pieces, contiguous and
 * not; and every bit flip and truncation of small streams, where ours must give zlib's output
 * or fail when zlib fails. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>
#include <zlib.h>

#include "img/inflate.h"

static uint32_t rng_next(uint32_t *s)
{
	*s ^= *s << 13;
	*s ^= *s >> 17;
	*s ^= *s << 5;
	return *s;
}

/* ---- input in pieces ----------------------------------------------------------------------- */

/* Gives z[0..n) in pieces of sizes[k % nsizes] bytes (0: an empty piece), each copied into an
 * allocation of its own size, kept until src_free. */
struct src {
	const unsigned char *z;
	size_t n, at;
	const size_t *sizes;
	size_t nsizes, k;
	unsigned char **copies;
	size_t ncopies, cap;
	int fail_at;          /* > 0: the fail_at-th call fails */
	int calls;
};

static int src_next(void *ctx, const unsigned char **p, size_t *n)
{
	struct src *s = ctx;
	if (s->fail_at && ++s->calls == s->fail_at)
		return -1;
	if (s->at >= s->n)
		return 0;
	size_t want = s->nsizes ? s->sizes[s->k++ % s->nsizes] : s->n;
	if (want > s->n - s->at)
		want = s->n - s->at;
	unsigned char *c = malloc(want ? want : 1);
	assert_non_null(c);
	memcpy(c, s->z + s->at, want);
	if (s->ncopies == s->cap) {
		s->cap = s->cap * 2 + 16;
		s->copies = realloc(s->copies, s->cap * sizeof *s->copies);
		assert_non_null(s->copies);
	}
	s->copies[s->ncopies++] = c;
	s->at += want;
	*p = c;
	*n = want;
	return 1;
}

static void src_free(struct src *s)
{
	for (size_t i = 0; i < s->ncopies; i++)
		free(s->copies[i]);
	free(s->copies);
	s->copies = NULL;
	s->ncopies = s->cap = 0;
}

/* ---- decoding both ways -------------------------------------------------------------------- */

struct plan {
	const size_t *in_sizes; /* input pieces (NULL: one piece) */
	size_t n_in;
	size_t out_piece;       /* output asked for this many bytes at a time (0: all at once) */
	int apart;              /* each output piece in a buffer of its own, history in front */
	unsigned wbits;         /* the window declared (0: 15) */
};

struct result {
	int rc;                 /* INFL_END, or the error (0: the output filled cap) */
	int full;               /* the output filled cap before the stream ended */
	unsigned char *out;
	size_t n;
	size_t left;            /* input bytes after the stream's end */
};

/* The output a stream of unknown output is decoded into: 258 bytes a bit at most, but no
 * more than 16 a byte or 64 KB (past that, both decoders' first bytes are compared; big
 * buffers make the bit-flip tests slow under ASan). */
static size_t cap_for(size_t zn)
{
	size_t most = zn * 8 * 258 + 64, room = zn * 16 > 65536 ? zn * 16 : 65536;
	return most < room ? most : room;
}

static struct result run_ours(const unsigned char *z, size_t zn, const struct plan *pl, size_t cap)
{
	struct result r = { 0, 0, NULL, 0, 0 };
	r.out = malloc(cap);
	assert_non_null(r.out);
	struct src s = { z, zn, 0, pl->in_sizes, pl->n_in, 0, NULL, 0, 0, 0, 0 };
	struct infl *st = malloc(sizeof *st);
	assert_non_null(st);
	infl_init(st, pl->wbits ? pl->wbits : 15, src_next, &s);
	unsigned char *prev = NULL; /* the last apart buffer, kept for the history copy */
	size_t piece = pl->out_piece ? pl->out_piece : cap;
	int rc = 0;
	while (rc == 0) {
		size_t want = cap - r.n < piece ? cap - r.n : piece;
		if (want == 0) {
			r.full = 1;
			break;
		}
		size_t got = 0;
		if (pl->apart) {
			unsigned char *b = malloc(INFL_HISTORY + want);
			assert_non_null(b);
			memset(b, 0xee, INFL_HISTORY + want);
			rc = infl_read(st, b + INFL_HISTORY, want, &got);
			memcpy(r.out + r.n, b + INFL_HISTORY, got);
			free(prev);
			prev = b;
		} else {
			rc = infl_read(st, r.out + r.n, want, &got);
		}
		assert_true(got <= want);
		if (rc == 0)
			assert_int_equal(got, want);
		r.n += got;
	}
	free(prev);
	r.rc = rc;
	if (r.full) {
		/* stopped with room for no more: nothing to check after the end */
	} else if (rc == INFL_END) {
		/* the input after the stream: infl_bytes one byte at a time, then nothing */
		unsigned char *after = malloc(zn + 1);
		assert_non_null(after);
		while (infl_bytes(st, after + r.left, 1) == 0)
			r.left++;
		assert_true(r.left <= zn);
		assert_memory_equal(after, z + zn - r.left, r.left);
		free(after);
		assert_int_equal(infl_input_left(st), 0);
		/* and once the stream ended, it stays ended */
		size_t got;
		unsigned char more[4];
		assert_int_equal(infl_read(st, more, 0, &got), INFL_END);
	} else {
		/* a failed stream keeps failing */
		size_t got;
		unsigned char more[INFL_HISTORY + 8];
		assert_int_equal(infl_read(st, more + INFL_HISTORY, 8, &got), rc);
		assert_int_equal(got, 0);
		assert_non_null(st->msg);
	}
	free(st);
	src_free(&s);
	return r;
}

/* zlib's inflate over the whole stream at once: Z_STREAM_END, or its error; r.left as ours. */
static struct result run_zlib(const unsigned char *z, size_t zn, unsigned wbits, size_t cap)
{
	struct result r = { 0, 0, NULL, 0, 0 };
	r.out = malloc(cap);
	assert_non_null(r.out);
	z_stream zs;
	memset(&zs, 0, sizeof zs);
	assert_int_equal(inflateInit2(&zs, -(int)(wbits ? wbits : 15)), Z_OK);
	zs.next_in = (unsigned char *)z;
	zs.avail_in = (uInt)zn;
	zs.next_out = r.out;
	zs.avail_out = (uInt)cap;
	int zr = inflate(&zs, Z_FINISH);
	r.rc = zr;
	r.full = zr == Z_BUF_ERROR && zs.avail_out == 0;
	r.n = zs.total_out;
	r.left = zs.avail_in;
	inflateEnd(&zs);
	return r;
}

static int g_streams;

/* Ours under plan pl equals zlib on z: both end with the same output and the same input
 * left over, or both fail (a prefix of a good stream, `prefix`: as truncated; otherwise what
 * zlib finds truncated we may find corrupt sooner, e.g. a code-length code with no codes,
 * which zlib takes and then runs out of input). Returns 1 when the stream decoded. */
static int agree_as(const unsigned char *z, size_t zn, const struct plan *pl, int prefix, const char *what)
{
	size_t cap = cap_for(zn);
	struct result a = run_ours(z, zn, pl, cap), b = run_zlib(z, zn, pl->wbits, cap);
	int ok = b.rc == Z_STREAM_END;
	if (b.full) {
		if (!a.full)
			fail_msg("%s: zlib fills %zu bytes, ours stops at %zu (%d)", what, cap, a.n, a.rc);
		assert_memory_equal(a.out, b.out, cap);
	} else if (ok) {
		if (a.rc != INFL_END)
			fail_msg("%s: zlib decodes it (%zu bytes), ours fails (%d)", what, b.n, a.rc);
		if (a.n != b.n)
			fail_msg("%s: ours gives %zu bytes, zlib %zu", what, a.n, b.n);
		assert_memory_equal(a.out, b.out, a.n);
		if (a.left != b.left)
			fail_msg("%s: ours leaves %zu input bytes, zlib %zu", what, a.left, b.left);
	} else if (a.rc == INFL_END) {
		fail_msg("%s: zlib refuses it (%d), ours decodes %zu bytes", what, b.rc, a.n);
	} else if (prefix && (b.rc != Z_BUF_ERROR || a.rc != INFL_ETRUNC)) {
		fail_msg("%s: truncated for zlib, ours says %d", what, a.rc);
	}
	free(a.out);
	free(b.out);
	g_streams++;
	return ok;
}

static int agree(const unsigned char *z, size_t zn, const struct plan *pl, const char *what)
{
	return agree_as(z, zn, pl, 0, what);
}

/* ---- data and zlib's streams --------------------------------------------------------------- */

enum { D_RANDOM, D_TEXT, D_RUNS, D_IMAGE16, D_REPEATS, D_KINDS };

static unsigned char *make_data(int kind, size_t n, uint32_t seed)
{
	unsigned char *p = malloc(n ? n : 1);
	assert_non_null(p);
	uint32_t r = seed * 2654435761u | 1;
	static const char *words[] = { "the ", "warp ", "weft ", "of ", "a ", "twill\n", "satin ", "and ",
				       "thread ", "normal ", "map ", "light, " };
	size_t i = 0;
	switch (kind) {
	case D_RANDOM:
		for (; i < n; i++)
			p[i] = (unsigned char)rng_next(&r);
		break;
	case D_TEXT:
		while (i < n) {
			const char *w = words[rng_next(&r) % 12];
			for (; *w && i < n; w++)
				p[i++] = (unsigned char)*w;
		}
		break;
	case D_RUNS:
		while (i < n) {
			unsigned char v = (unsigned char)rng_next(&r);
			size_t run = rng_next(&r) % 8 == 0 ? rng_next(&r) % 3000 : 1 + rng_next(&r) % 300;
			for (size_t k = 0; k < run && i < n; k++)
				p[i++] = v;
		}
		break;
	case D_IMAGE16: /* rows of big-endian 16-bit RGB, smooth with noise, a PNG filter byte */
		for (size_t x = 0; i < n; x++) {
			if (x % 301 == 0) {
				p[i++] = (unsigned char)(x / 301 % 5);
				continue;
			}
			unsigned v = (unsigned)(30000 + 20000 * ((x * 37) % 1000) / 1000) + rng_next(&r) % 200;
			p[i++] = (unsigned char)(v >> 8);
			if (i < n)
				p[i++] = (unsigned char)v;
		}
		break;
	default: /* D_REPEATS: random blocks copied from up to 32 KB back */
		while (i < n) {
			if (i < 40000 || rng_next(&r) % 3 == 0) {
				p[i++] = (unsigned char)rng_next(&r);
				continue;
			}
			size_t d = 1 + rng_next(&r) % 32768, len = 3 + rng_next(&r) % 300;
			for (size_t k = 0; k < len && i < n; k++, i++)
				p[i] = p[i - d];
		}
		break;
	}
	return p;
}

/* deflate (a zlib stream with its header and Adler-32 cut off: raw deflate) of in, fed in
 * slices of `every` bytes each ended with `flush` (Z_NO_FLUSH: one slice). */
static unsigned char *zdeflate(const unsigned char *in, size_t n, int level, int strategy, int wbits,
			       int flush, size_t every, size_t *zn)
{
	z_stream zs;
	memset(&zs, 0, sizeof zs);
	assert_int_equal(deflateInit2(&zs, level, Z_DEFLATED, wbits, 8, strategy), Z_OK);
	size_t cap = deflateBound(&zs, n) + 64 + (every ? n / every * 16 : 0);
	unsigned char *out = malloc(cap);
	assert_non_null(out);
	zs.next_out = out;
	zs.avail_out = (uInt)cap;
	size_t at = 0;
	do {
		size_t k = every && flush != Z_NO_FLUSH ? every : n - at;
		if (k > n - at)
			k = n - at;
		zs.next_in = (unsigned char *)in + at;
		zs.avail_in = (uInt)k;
		at += k;
		int f = at == n ? Z_FINISH : flush;
		int zr;
		do {
			zr = deflate(&zs, f);
			assert_true(zr == Z_OK || zr == Z_STREAM_END || zr == Z_BUF_ERROR);
		} while (zs.avail_in > 0 || (f == Z_FINISH && zr != Z_STREAM_END));
	} while (at < n);
	size_t len = cap - zs.avail_out;
	deflateEnd(&zs);
	assert_true(len >= 6);
	memmove(out, out + 2, len - 6);
	*zn = len - 6;
	return out;
}

static void check_stream(const unsigned char *data, size_t n, const unsigned char *z, size_t zn,
			 const struct plan *pl, const char *what)
{
	struct result a = run_ours(z, zn, pl, n + 1); /* room for a byte too many */
	if (a.rc != INFL_END)
		fail_msg("%s: ours fails (%d)", what, a.rc);
	if (a.n != n)
		fail_msg("%s: %zu bytes, want %zu", what, a.n, n);
	assert_memory_equal(a.out, data, n);
	assert_int_equal(a.left, 0);
	free(a.out);
	g_streams++;
}

/* ---- zlib's streams ------------------------------------------------------------------------ */

static const size_t odd_in[] = { 1, 7, 0, 8, 13, 4093, 9, 65521 };
static const size_t png_in[] = { 8192 };

static void test_zlib_streams(void **state)
{
	(void)state;
	static const size_t sizes[] = { 0, 1, 2, 3, 100, 4097, 70001, 300000 };
	static const int strategies[] = { Z_DEFAULT_STRATEGY, Z_FILTERED, Z_HUFFMAN_ONLY, Z_RLE, Z_FIXED };
	int n = 0;
	for (int kind = 0; kind < D_KINDS; kind++)
		for (size_t si = 0; si < sizeof sizes / sizeof *sizes; si++) {
			unsigned char *data = make_data(kind, sizes[si], (uint32_t)(kind * 31 + si + 1));
			for (int level = 0; level <= 9; level++)
				for (int st = 0; st < 5; st++) {
					if (level == 0 && st > 0)
						continue;
					/* the window sizes go round with the cases; 8..15 all seen */
					int wbits = 8 + (level * 5 + st + kind) % 8;
					size_t zn;
					unsigned char *z = zdeflate(data, sizes[si], level, strategies[st], wbits,
								    Z_NO_FLUSH, 0, &zn);
					char what[96];
					snprintf(what, sizeof what, "kind %d, %zu bytes, level %d, strategy %d, window %d",
						 kind, sizes[si], level, strategies[st], wbits);
					struct plan one = { NULL, 0, 0, 0, (unsigned)wbits };
					check_stream(data, sizes[si], z, zn, &one, what);
					/* in odd input and output pieces, output apart or not */
					struct plan odd = { odd_in, 8, 1 + (size_t)(level * 977 + st * 131) % 5000,
							    (level + st) % 2, (unsigned)wbits };
					check_stream(data, sizes[si], z, zn, &odd, what);
					free(z);
					n++;
				}
			free(data);
		}
	printf("  %d zlib streams (5 kinds of data, 8 sizes, levels 0..9, 5 strategies, windows 8..15) "
	       "decode, whole and in odd pieces\n", n);
}

/* Flushes of every kind every few KB: stored blocks, empty ones, blocks cut anywhere. */
static void test_flushes(void **state)
{
	(void)state;
	static const int flushes[] = { Z_SYNC_FLUSH, Z_FULL_FLUSH, Z_PARTIAL_FLUSH, Z_BLOCK };
	static const size_t every[] = { 1, 17, 1000, 40000 };
	int n = 0;
	for (int kind = 0; kind < D_KINDS; kind++) {
		size_t len = kind == D_RANDOM ? 20000 : 120000;
		unsigned char *data = make_data(kind, len, (uint32_t)kind + 5);
		for (int f = 0; f < 4; f++)
			for (size_t e = 0; e < 4; e++)
				for (int level = 1; level <= 9; level += 4) {
					if (every[e] == 1 && len > 20000)
						continue;
					size_t zn;
					unsigned char *z =
						zdeflate(data, len, level, Z_DEFAULT_STRATEGY, 15, flushes[f], every[e], &zn);
					char what[96];
					snprintf(what, sizeof what, "kind %d, flush %d every %zu, level %d", kind, flushes[f],
						 every[e], level);
					struct plan one = { NULL, 0, 0, 0, 15 };
					check_stream(data, len, z, zn, &one, what);
					struct plan odd = { png_in, 1, 333, 1, 15 };
					check_stream(data, len, z, zn, &odd, what);
					free(z);
					n++;
				}
		free(data);
	}
	/* an empty stream, and one of nothing but empty blocks */
	for (int f = 0; f < 4; f++) {
		size_t zn;
		unsigned char *z = zdeflate((const unsigned char *)"", 0, 6, Z_DEFAULT_STRATEGY, 15, flushes[f], 1, &zn);
		struct plan one = { NULL, 0, 0, 0, 15 };
		check_stream(NULL, 0, z, zn, &one, "empty");
		free(z);
	}
	printf("  %d streams with sync, full, partial and block flushes decode\n", n);
}

/* ---- a small encoder of our own ------------------------------------------------------------ */

struct bw {
	unsigned char *p;
	size_t n, cap;
	uint64_t acc;
	unsigned cnt;
};

static void bw_bits(struct bw *w, uint32_t v, unsigned nbits)
{
	w->acc |= (uint64_t)v << w->cnt;
	w->cnt += nbits;
	while (w->cnt >= 8) {
		if (w->n == w->cap) {
			w->cap = w->cap * 2 + 256;
			w->p = realloc(w->p, w->cap);
			assert_non_null(w->p);
		}
		w->p[w->n++] = (unsigned char)w->acc;
		w->acc >>= 8;
		w->cnt -= 8;
	}
}

/* A Huffman code: its bits go first bit first. */
static void bw_code(struct bw *w, unsigned code, unsigned len)
{
	unsigned r = 0;
	for (unsigned i = 0; i < len; i++)
		r |= ((code >> i) & 1) << (len - 1 - i);
	bw_bits(w, r, len);
}

static void bw_flush(struct bw *w)
{
	if (w->cnt)
		bw_bits(w, 0, 8 - w->cnt);
}

/* Canonical codes of lens[0..n). */
static void canon(const uint8_t *lens, unsigned n, unsigned *codes)
{
	unsigned count[16] = { 0 }, next[16];
	for (unsigned i = 0; i < n; i++)
		count[lens[i]]++;
	count[0] = 0;
	unsigned c = 0;
	for (unsigned l = 1; l < 16; l++) {
		c = (c + count[l - 1]) << 1;
		next[l] = c;
	}
	for (unsigned i = 0; i < n; i++)
		codes[i] = lens[i] ? next[lens[i]]++ : 0;
}

static const uint16_t lbase[29] = { 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59,
				    67, 83, 99, 115, 131, 163, 195, 227, 258 };
static const uint8_t lext[29] = { 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0 };
static const uint16_t dbase[30] = { 1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385,
				    513, 769, 1025, 1537, 2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577 };
static const uint8_t dext[30] = { 0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13 };

/* The codes a block is written with. */
struct codes {
	uint8_t ll_len[288], d_len[32];
	unsigned ll[288], d[32];
};

static void fixed_codes(struct codes *c)
{
	for (int i = 0; i < 288; i++)
		c->ll_len[i] = i < 144 ? 8 : i < 256 ? 9 : i < 280 ? 7 : 8;
	for (int i = 0; i < 32; i++)
		c->d_len[i] = 5;
	canon(c->ll_len, 288, c->ll);
	canon(c->d_len, 32, c->d);
}

static void put_sym(struct bw *w, const struct codes *c, unsigned sym)
{
	bw_code(w, c->ll[sym], c->ll_len[sym]);
}

static void put_match(struct bw *w, const struct codes *c, unsigned len, unsigned dist)
{
	unsigned ls = 28;
	while (lbase[ls] > len)
		ls--;
	put_sym(w, c, 257 + ls);
	bw_bits(w, len - lbase[ls], lext[ls]);
	unsigned ds = 29;
	while (dbase[ds] > dist)
		ds--;
	bw_code(w, c->d[ds], c->d_len[ds]);
	bw_bits(w, dist - dbase[ds], dext[ds]);
}

/* A dynamic block's header for the given lengths, the code lengths sent without repeats
 * through a code-length code of 4 bits for 0..12 and 16..18 (so lengths up to 12). */
static void put_dynamic_header(struct bw *w, int final, const uint8_t *ll, unsigned nlen, const uint8_t *dl,
			       unsigned ndist)
{
	static const uint8_t order[19] = { 16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15 };
	uint8_t cl[19];
	unsigned clc[19];
	for (int i = 0; i < 19; i++)
		cl[i] = (i <= 12 || i >= 16) ? 4 : 0;
	canon(cl, 19, clc);
	bw_bits(w, (unsigned)final, 1);
	bw_bits(w, 2, 2);
	bw_bits(w, nlen - 257, 5);
	bw_bits(w, ndist - 1, 5);
	bw_bits(w, 15, 4);
	for (int i = 0; i < 19; i++)
		bw_bits(w, cl[order[i]], 3);
	for (unsigned i = 0; i < nlen; i++)
		bw_code(w, clc[ll[i]], 4);
	for (unsigned i = 0; i < ndist; i++)
		bw_code(w, clc[dl[i]], 4);
}

/* Every match length 3..258, distances from 1 to 32768, overlapping and not, in fixed blocks
 * and in a dynamic one; the expected output built here byte by byte. */
static void test_lengths_distances(void **state)
{
	(void)state;
	struct codes fc;
	fixed_codes(&fc);
	size_t cap = 8u << 20;
	unsigned char *want = malloc(cap);
	assert_non_null(want);
	for (int dyn = 0; dyn < 2; dyn++) {
		struct bw w = { 0 };
		struct codes c = fc;
		if (dyn) {
			/* all 286 literal/length codes and 30 distance codes in use, lengths 5..12 */
			for (int i = 0; i < 286; i++)
				c.ll_len[i] = 0;
			/* 2^-8 * 226 + 2^-9 * 60 = 1: complete */
			for (int i = 0; i < 286; i++)
				c.ll_len[i] = i < 226 ? 8 : 9;
			for (int i = 0; i < 30; i++)
				c.d_len[i] = i < 2 ? 4 : 5; /* 2/16 + 28/32 = 1 */
			canon(c.ll_len, 286, c.ll);
			canon(c.d_len, 30, c.d);
			put_dynamic_header(&w, 1, c.ll_len, 286, c.d_len, 30);
		} else {
			bw_bits(&w, 0, 1);
			bw_bits(&w, 1, 2);
		}
		uint32_t r = 77;
		size_t n = 0;
		/* 33000 literals of history */
		for (; n < 33000; n++) {
			want[n] = (unsigned char)rng_next(&r);
			put_sym(&w, &c, want[n]);
		}
		static const unsigned dists[] = { 1, 2, 3, 4, 5, 6, 7, 8, 9, 15, 16, 17, 31, 32, 33, 255, 256, 257, 1024,
						  1025, 4096, 4097, 16384, 16385, 24577, 32767, 32768 };
		for (unsigned len = 3; len <= 258; len++)
			for (size_t di = 0; di < sizeof dists / sizeof *dists; di++) {
				unsigned d = dists[di];
				if ((len + di) % 3 && d > 33 && len > 20) /* not every pair: every length, every distance */
					continue;
				put_match(&w, &c, len, d);
				for (unsigned k = 0; k < len; k++, n++)
					want[n] = want[n - d];
				want[n] = (unsigned char)rng_next(&r); /* a literal between */
				put_sym(&w, &c, want[n++]);
			}
		if (!dyn) {
			/* every distance code's extremes */
			for (int ds = 0; ds < 30; ds++) {
				unsigned lo = dbase[ds], hi = dbase[ds] + (1u << dext[ds]) - 1;
				put_match(&w, &c, 258, lo);
				for (unsigned k = 0; k < 258; k++, n++)
					want[n] = want[n - lo];
				put_match(&w, &c, 3, hi);
				for (unsigned k = 0; k < 3; k++, n++)
					want[n] = want[n - hi];
			}
		}
		put_sym(&w, &c, 256);
		if (!dyn) { /* a final empty fixed block */
			bw_bits(&w, 1, 1);
			bw_bits(&w, 1, 2);
			put_sym(&w, &c, 256);
		}
		bw_flush(&w);
		assert_true(n < cap);
		const char *what = dyn ? "every length and distance (dynamic)" : "every length and distance (fixed)";
		struct plan one = { NULL, 0, 0, 0, 15 };
		check_stream(want, n, w.p, w.n, &one, what);
		struct plan odd = { odd_in, 8, 257, 1, 15 };
		check_stream(want, n, w.p, w.n, &odd, what);
		struct plan tiny = { png_in, 1, 1, 0, 15 };
		check_stream(want, n, w.p, w.n, &tiny, what);
		assert_int_equal(agree(w.p, w.n, &one, what), 1);
		free(w.p);
		printf("  %s: %zu bytes, match zlib\n", what, n);
	}
	free(want);
}

/* ---- bad streams --------------------------------------------------------------------------- */

/* A crafted stream zlib decides on, and so must we: `good` says what zlib says. */
static void crafted(struct bw *w, int good, const char *what)
{
	bw_flush(w);
	struct plan one = { NULL, 0, 0, 0, 15 };
	struct result b = run_zlib(w->p, w->n, 15, cap_for(w->n));
	if ((b.rc == Z_STREAM_END) != good)
		fail_msg("%s: zlib says %d", what, b.rc);
	free(b.out);
	assert_int_equal(agree(w->p, w->n, &one, what), good);
	struct plan bytes = { png_in, 1, 1, 1, 15 };
	assert_int_equal(agree(w->p, w->n, &bytes, what), good);
	struct result a = run_ours(w->p, w->n, &one, cap_for(w->n));
	if (!good)
		printf("  %s: refused (%d)\n", what, a.rc);
	free(a.out);
	free(w->p);
	memset(w, 0, sizeof *w);
}

static void test_bad_streams(void **state)
{
	(void)state;
	struct codes fc;
	fixed_codes(&fc);
	struct bw w = { 0 };
	/* block type 3 */
	bw_bits(&w, 1, 1);
	bw_bits(&w, 3, 2);
	crafted(&w, 0, "block type 3");
	/* stored: LEN and NLEN disagree; and a good one */
	bw_bits(&w, 1, 1);
	bw_bits(&w, 0, 2);
	bw_flush(&w);
	bw_bits(&w, 5, 16);
	bw_bits(&w, 0xfffb, 16);
	bw_bits(&w, 0x64636261, 32);
	bw_bits(&w, 0x65, 8);
	crafted(&w, 0, "stored LEN/NLEN mismatch");
	bw_bits(&w, 1, 1);
	bw_bits(&w, 0, 2);
	bw_flush(&w);
	bw_bits(&w, 5, 16);
	bw_bits(&w, 0xfffa, 16);
	bw_bits(&w, 0x64636261, 32);
	bw_bits(&w, 0x65, 8);
	crafted(&w, 1, "stored block");
	/* fixed: literal/length codes 286 and 287, distance codes 30 and 31 */
	for (unsigned sym = 286; sym <= 287; sym++) {
		bw_bits(&w, 1, 1);
		bw_bits(&w, 1, 2);
		put_sym(&w, &fc, 'a');
		put_sym(&w, &fc, sym);
		bw_bits(&w, 0, 12);
		crafted(&w, 0, sym == 286 ? "fixed length code 286" : "fixed length code 287");
	}
	for (unsigned ds = 30; ds <= 31; ds++) {
		bw_bits(&w, 1, 1);
		bw_bits(&w, 1, 2);
		put_sym(&w, &fc, 'a');
		put_sym(&w, &fc, 257);
		bw_code(&w, ds, 5);
		put_sym(&w, &fc, 256);
		crafted(&w, 0, ds == 30 ? "fixed distance code 30" : "fixed distance code 31");
	}
	/* distances too far back: past the output, at the start, and one byte in */
	for (unsigned before = 0; before <= 3; before++) {
		bw_bits(&w, 1, 1);
		bw_bits(&w, 1, 2);
		for (unsigned i = 0; i < before; i++)
			put_sym(&w, &fc, 'x');
		put_match(&w, &fc, 3, before + 1);
		put_sym(&w, &fc, 256);
		crafted(&w, 0, "distance too far back");
		bw_bits(&w, 1, 1);
		bw_bits(&w, 1, 2);
		for (unsigned i = 0; i < before + 1; i++)
			put_sym(&w, &fc, 'x');
		put_match(&w, &fc, 3, before + 1);
		put_sym(&w, &fc, 256);
		crafted(&w, 1, "distance as far back as the output");
	}
	/* a truncated final block (no end of block), and a stream with no final block */
	bw_bits(&w, 1, 1);
	bw_bits(&w, 1, 2);
	put_sym(&w, &fc, 'x');
	crafted(&w, 0, "no end of block");
	bw_bits(&w, 0, 1);
	bw_bits(&w, 1, 2);
	put_sym(&w, &fc, 256);
	crafted(&w, 0, "no final block");
	/* dynamic headers */
	uint8_t ll[288], dl[32];
	memset(ll, 0, sizeof ll);
	memset(dl, 0, sizeof dl);
	for (int i = 0; i < 256; i++)
		ll[i] = 9;
	ll[256] = 1; /* 256/512 + 1/2 = 1 */
	dl[0] = 1;
	dl[1] = 1;
	struct codes c;
	for (int nl = 286; nl <= 288; nl++)
		for (int nd = 30; nd <= 32; nd++) {
			put_dynamic_header(&w, 1, ll, (unsigned)nl, dl, (unsigned)nd);
			memcpy(c.ll_len, ll, 288);
			canon(c.ll_len, 288, c.ll);
			put_sym(&w, &c, 256);
			char what[64];
			snprintf(what, sizeof what, "dynamic with %d length and %d distance codes", nl, nd);
			crafted(&w, nl <= 286 && nd <= 30, what);
		}
	/* literal/length lengths: over-subscribed, incomplete, only end-of-block, none for it */
	struct {
		int ll256, extra9;  /* the end-of-block code's length; 9-bit literals beyond the 256 */
		int good;
		const char *what;
	} lls[] = {
		{ 1, 0, 1, "complete literal/length code" },
		{ 1, 1, 0, "over-subscribed literal/length code" },
		{ 2, 0, 0, "incomplete literal/length code" },
		{ 0, 0, 0, "no end-of-block code" },
	};
	for (size_t k = 0; k < sizeof lls / sizeof *lls; k++) {
		memset(ll, 0, sizeof ll);
		for (int i = 0; i < 256; i++)
			ll[i] = 9;
		ll[256] = (uint8_t)lls[k].ll256;
		if (lls[k].extra9)
			ll[257] = 9;
		if (lls[k].ll256 == 0)
			ll[0] = 1, ll[1] = 1;
		put_dynamic_header(&w, 1, ll, 286, dl, 30);
		memcpy(c.ll_len, ll, 288);
		canon(c.ll_len, 288, c.ll);
		put_sym(&w, &c, 'q');
		if (lls[k].ll256)
			put_sym(&w, &c, 256);
		crafted(&w, lls[k].good, lls[k].what);
	}
	memset(ll, 0, sizeof ll);
	ll[256] = 1;
	put_dynamic_header(&w, 1, ll, 257, dl, 1);
	bw_bits(&w, 0, 1); /* the end-of-block code: 0 */
	crafted(&w, 1, "only an end-of-block code (one code of length 1)");
	/* distance lengths: none (a block of literals), one of length 1, two of length 2 */
	for (int kind = 0; kind < 4; kind++) {
		memset(ll, 0, sizeof ll);
		for (int i = 0; i < 256; i++)
			ll[i] = 9;
		ll[256] = 2;
		ll[257] = 2; /* length 3 */
		memset(dl, 0, sizeof dl);
		if (kind == 1)
			dl[0] = 1;
		if (kind == 2)
			dl[0] = dl[1] = 2;
		if (kind == 3)
			dl[0] = dl[1] = dl[2] = 1;
		put_dynamic_header(&w, 1, ll, 286, dl, 30);
		memcpy(c.ll_len, ll, 288);
		canon(c.ll_len, 288, c.ll);
		memcpy(c.d_len, dl, 32);
		canon(c.d_len, 32, c.d);
		put_sym(&w, &c, 'a');
		put_sym(&w, &c, 'b');
		if (kind == 1) {
			put_sym(&w, &c, 257);
			bw_code(&w, 0, 1); /* distance 1 */
		}
		put_sym(&w, &c, 256);
		static const char *names[] = { "no distance codes", "one distance code of length 1",
					       "incomplete distance code", "over-subscribed distance code" };
		crafted(&w, kind <= 1, names[kind]);
	}
	/* with one distance code of length 1, its missing code decodes as invalid */
	memset(ll, 0, sizeof ll);
	for (int i = 0; i < 256; i++)
		ll[i] = 9;
	ll[256] = 2;
	ll[257] = 2;
	memset(dl, 0, sizeof dl);
	dl[0] = 1;
	put_dynamic_header(&w, 1, ll, 286, dl, 30);
	memcpy(c.ll_len, ll, 288);
	canon(c.ll_len, 288, c.ll);
	put_sym(&w, &c, 'a');
	put_sym(&w, &c, 257);
	bw_bits(&w, 1, 1); /* the code with no symbol */
	put_sym(&w, &c, 256);
	crafted(&w, 0, "the missing code of a one-code distance set");
	/* code-length codes: over-subscribed, incomplete, repeats past the end or with nothing
	 * to repeat */
	static const uint8_t order[19] = { 16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15 };
	for (int kind = 0; kind < 4; kind++) {
		bw_bits(&w, 1, 1);
		bw_bits(&w, 2, 2);
		bw_bits(&w, 29, 5); /* 286 */
		bw_bits(&w, 29, 5); /* 30 */
		bw_bits(&w, 15, 4);
		uint8_t cl[19];
		unsigned clc[19];
		for (int i = 0; i < 19; i++)
			cl[i] = kind == 0 ? 3 : kind == 1 ? (i < 4 ? 3 : 0) : (i <= 12 || i >= 16) ? 4 : 0;
		for (int i = 0; i < 19; i++)
			bw_bits(&w, cl[order[i]], 3);
		canon(cl, 19, clc);
		if (kind == 2) { /* a repeat of the previous length first */
			bw_code(&w, clc[16], 4);
			bw_bits(&w, 0, 2);
		} else if (kind == 3) { /* 316 lengths, then 11 more zeros */
			for (int i = 0; i < 2; i++) {
				bw_code(&w, clc[18], 4);
				bw_bits(&w, 127, 7); /* 138 zeros */
			}
			bw_code(&w, clc[18], 4);
			bw_bits(&w, 40, 7); /* 51 zeros: 327 lengths of 316 */
		}
		bw_bits(&w, 0, 32);
		bw_bits(&w, 0, 32);
		static const char *names[] = { "over-subscribed code-length code", "incomplete code-length code",
					       "a repeat with nothing before it", "repeats past the last length" };
		crafted(&w, 0, names[kind]);
	}
}

/* ---- pieces, history, window --------------------------------------------------------------- */

/* Small streams cut into two and three pieces at every point, and into single bytes; output
 * one byte at a time and in every size up to 300, apart or not. */
static void test_pieces(void **state)
{
	(void)state;
	int n = 0;
	for (int kind = 0; kind < D_KINDS; kind++)
		for (int level = 0; level <= 9; level += 3) {
			size_t len = kind == D_REPEATS ? 41000 : 3000;
			unsigned char *data = make_data(kind, len, (uint32_t)(kind + level * 7));
			size_t zn;
			unsigned char *z = zdeflate(data, len, level, level == 3 ? Z_FIXED : Z_DEFAULT_STRATEGY, 15,
						    level == 6 ? Z_SYNC_FLUSH : Z_NO_FLUSH, 999, &zn);
			size_t step = zn > 3000 ? zn / 500 : 1;
			for (size_t cut = 0; cut <= zn; cut += step) {
				size_t two[2] = { cut, SIZE_MAX };
				struct plan p2 = { two, 2, 0, 0, 15 };
				check_stream(data, len, z, zn, &p2, "two pieces");
				size_t three[3] = { cut / 2, cut - cut / 2, SIZE_MAX };
				struct plan p3 = { three, 3, 4096 + cut % 7, 1, 15 };
				check_stream(data, len, z, zn, &p3, "three pieces");
				n += 2;
			}
			static const size_t ones[] = { 1 };
			struct plan bytes = { ones, 1, 1, 0, 15 };
			check_stream(data, len, z, zn, &bytes, "single bytes in and out");
			for (size_t piece = 1; piece <= 300; piece += level + 1) {
				struct plan o = { NULL, 0, piece, (int)(piece % 2), 15 };
				check_stream(data, len, z, zn, &o, "output pieces");
			}
			free(z);
			free(data);
		}
	printf("  %d decodes of streams cut at every point, output in pieces of 1..300\n", n);
}

/* Matches reaching back across output pieces that lie apart: the history copied in front. */
static void test_history_apart(void **state)
{
	(void)state;
	size_t len = 400000;
	unsigned char *data = make_data(D_REPEATS, len, 3);
	size_t zn;
	unsigned char *z = zdeflate(data, len, 9, Z_DEFAULT_STRATEGY, 15, Z_NO_FLUSH, 0, &zn);
	static const size_t pieces[] = { 1, 100, 32767, 32768, 32769, 65536, 200000 };
	for (size_t i = 0; i < sizeof pieces / sizeof *pieces; i++) {
		struct plan p = { png_in, 1, pieces[i], 1, 15 };
		check_stream(data, len, z, zn, &p, "apart");
	}
	free(z);
	free(data);
}

/* A declared window smaller than a distance: INFL_EWINDOW, not corrupt; within it, fine. */
static void test_window(void **state)
{
	(void)state;
	size_t len = 100000;
	unsigned char *data = make_data(D_REPEATS, len, 9);
	size_t zn;
	unsigned char *z = zdeflate(data, len, 6, Z_DEFAULT_STRATEGY, 15, Z_NO_FLUSH, 0, &zn);
	struct plan small = { NULL, 0, 0, 0, 9 };
	struct result r = run_ours(z, zn, &small, len + 1);
	assert_int_equal(r.rc, INFL_EWINDOW);
	free(r.out);
	free(z);
	z = zdeflate(data, len, 6, Z_DEFAULT_STRATEGY, 9, Z_NO_FLUSH, 0, &zn);
	check_stream(data, len, z, zn, &small, "window 9");
	free(z);
	free(data);
}

/* What follows the stream is left to infl_bytes, wherever the stream ended; a failing input
 * callback fails the decode. */
static void test_after_the_end(void **state)
{
	(void)state;
	unsigned char *data = make_data(D_TEXT, 5000, 4);
	size_t zn;
	unsigned char *z = zdeflate(data, 5000, 6, Z_DEFAULT_STRATEGY, 15, Z_NO_FLUSH, 0, &zn);
	unsigned char *zt = malloc(zn + 4);
	assert_non_null(zt);
	memcpy(zt, z, zn);
	memcpy(zt + zn, "ADLR", 4);
	for (size_t cut = 0; cut <= zn + 4; cut++) {
		size_t two[2] = { cut, SIZE_MAX };
		struct src s = { zt, zn + 4, 0, two, 2, 0, NULL, 0, 0, 0, 0 };
		struct infl st;
		infl_init(&st, 15, src_next, &s);
		unsigned char *out = malloc(5000);
		assert_non_null(out);
		size_t got;
		assert_int_equal(infl_read(&st, out, 5000, &got), 0);
		assert_int_equal(got, 5000);
		assert_memory_equal(out, data, 5000);
		unsigned char spare[INFL_HISTORY + 8];
		assert_int_equal(infl_read(&st, spare + INFL_HISTORY, 8, &got), INFL_END);
		assert_int_equal(got, 0);
		unsigned char t[4];
		assert_int_equal(infl_bytes(&st, t, 4), 0);
		assert_memory_equal(t, "ADLR", 4);
		assert_int_equal(infl_input_left(&st), 0);
		assert_int_equal(infl_bytes(&st, t, 1), INFL_ETRUNC);
		free(out);
		src_free(&s);
	}
	/* the input callback failing, at each call */
	for (int at = 1; at <= 4; at++) {
		static const size_t k[] = { 1000 };
		struct src s = { z, zn, 0, k, 1, 0, NULL, 0, 0, at, 0 };
		struct infl st;
		infl_init(&st, 15, src_next, &s);
		unsigned char *out = malloc(6000);
		assert_non_null(out);
		size_t got;
		int rc = infl_read(&st, out, 6000, &got);
		/* a piece the stream needs: the decode fails; the call after the last piece may
		 * or may not be made */
		if (at <= (int)((zn + 999) / 1000))
			assert_int_equal(rc, INFL_ESOURCE);
		else
			assert_true(rc == INFL_END || rc == INFL_ESOURCE);
		free(out);
		src_free(&s);
	}
	free(zt);
	free(z);
	free(data);
}

/* ---- corruption ---------------------------------------------------------------------------- */

/* Every bit flipped and every truncation of small streams of each kind: ours gives zlib's
 * output or fails where zlib fails, and never reads or writes out of bounds. */
static void test_corruption(void **state)
{
	(void)state;
	int n = 0, decoded = 0;
	struct codes fc;
	fixed_codes(&fc);
	for (int kind = 0; kind < 8; kind++) {
		size_t zn;
		unsigned char *z;
		if (kind < D_KINDS) {
			unsigned char *data = make_data(kind, 700, (uint32_t)kind + 40);
			z = zdeflate(data, 700, kind == 1 ? 9 : 6, Z_DEFAULT_STRATEGY, 15, Z_NO_FLUSH, 0, &zn);
			free(data);
		} else if (kind == 5) {
			unsigned char *data = make_data(D_TEXT, 300, 41);
			z = zdeflate(data, 300, 6, Z_FIXED, 15, Z_NO_FLUSH, 0, &zn);
			free(data);
		} else if (kind == 6) {
			unsigned char *data = make_data(D_RUNS, 200, 42);
			z = zdeflate(data, 200, 0, Z_DEFAULT_STRATEGY, 15, Z_NO_FLUSH, 0, &zn);
			free(data);
		} else {
			unsigned char *data = make_data(D_TEXT, 600, 43);
			z = zdeflate(data, 600, 6, Z_DEFAULT_STRATEGY, 15, Z_FULL_FLUSH, 150, &zn);
			free(data);
		}
		unsigned char *m = malloc(zn);
		assert_non_null(m);
		struct plan one = { NULL, 0, 0, 0, 15 };
		struct plan odd = { odd_in, 8, 97, 1, 15 };
		for (size_t bit = 0; bit < zn * 8; bit++) {
			memcpy(m, z, zn);
			m[bit / 8] ^= (unsigned char)(1u << (bit % 8));
			decoded += agree(m, zn, bit % 5 ? &one : &odd, "a bit flipped");
			n++;
		}
		for (size_t cut = 0; cut < zn; cut++) {
			assert_int_equal(agree_as(z, cut, cut % 3 ? &one : &odd, 1, "truncated"), 0);
			n++;
		}
		/* random bytes over a run of the stream */
		uint32_t r = (uint32_t)kind + 1000;
		for (int k = 0; k < 300; k++) {
			memcpy(m, z, zn);
			size_t at = rng_next(&r) % zn, len = 1 + rng_next(&r) % 16;
			for (size_t i = at; i < at + len && i < zn; i++)
				m[i] = (unsigned char)rng_next(&r);
			decoded += agree(m, zn, &one, "garbage");
			n++;
		}
		free(m);
		free(z);
	}
	/* and pure noise */
	uint32_t r = 5;
	unsigned char noise[512];
	for (int k = 0; k < 3000; k++) {
		size_t len = 1 + rng_next(&r) % sizeof noise;
		for (size_t i = 0; i < len; i++)
			noise[i] = (unsigned char)rng_next(&r);
		struct plan one = { NULL, 0, 0, 0, 15 };
		decoded += agree(noise, len, &one, "noise");
		n++;
	}
	printf("  %d corrupted streams: ours agrees with zlib on each (%d decode)\n", n, decoded);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_zlib_streams),
		cmocka_unit_test(test_flushes),
		cmocka_unit_test(test_lengths_distances),
		cmocka_unit_test(test_bad_streams),
		cmocka_unit_test(test_pieces),
		cmocka_unit_test(test_history_apart),
		cmocka_unit_test(test_window),
		cmocka_unit_test(test_after_the_end),
		cmocka_unit_test(test_corruption),
	};
	int rc = cmocka_run_group_tests(tests, NULL, NULL);
	printf("  %d streams checked\n", g_streams);
	return rc;
}
