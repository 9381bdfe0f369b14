/* test_deflate.c: our DEFLATE encoder (src/img/deflate.c) read back by zlib's inflate
 * (uncompress) and by ours (src/img/inflate.c), byte for byte: random, skewed, all-zero,
 * one-symbol, every-byte-value and 16-bit-map-like data; runs of every length around the
 * run threshold and the 258-byte match; a histogram that forces the code-length limit;
 * streams cut into bands of sizes that do not divide them, written apart and joined with
 * defl_sync; every block within defl_block_bound; Adler-32 against zlib's. deflate.c is
 * included to reach its Huffman code builder. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>
#include <zlib.h>

#include "img/deflate.c"
#include "img/inflate.h"

static int g_streams;

static uint32_t rng_next(uint32_t *s)
{
	*s ^= *s << 13;
	*s ^= *s >> 17;
	*s ^= *s << 5;
	return *s;
}

/* ---- round trips --------------------------------------------------------------------------- */

struct infl_src {
	const unsigned char *p;
	size_t n;
	int given;
};

static int one_piece(void *ctx, const unsigned char **p, size_t *n)
{
	struct infl_src *s = ctx;
	if (s->given)
		return 0;
	s->given = 1;
	*p = s->p;
	*n = s->n;
	return 1;
}

/* Encodes in[0..n) as a zlib stream cut into blocks of `block` bytes, each band of `band`
 * bytes written into a buffer of its own (exactly its bound, so that a write past it is an
 * ASan report) and ended with defl_sync (the last one with a final block); checks each block
 * within its bound, joins them, and reads the stream back with zlib and with our inflate.
 * Returns the stream's length. */
static size_t round_trip(const unsigned char *in, size_t n, size_t band, size_t block, int precount)
{
	size_t cap = 2 + 4, nb = n ? (n + band - 1) / band : 1;
	unsigned char **bufs = calloc(nb, sizeof *bufs);
	size_t *lens = calloc(nb, sizeof *lens);
	assert_non_null(bufs);
	assert_non_null(lens);
	uLong adler = adler32(0L, Z_NULL, 0);
	for (size_t b = 0; b < nb; b++) {
		size_t at = b * band, m = n - at < band ? n - at : band;
		size_t bound = 5, blocks = m ? (m + block - 1) / block : 1;
		for (size_t k = 0; k < blocks; k++) {
			size_t bm = m - k * block < block ? m - k * block : block;
			bound += defl_block_bound(bm);
		}
		bufs[b] = malloc(bound);
		assert_non_null(bufs[b]);
		struct defl d;
		defl_start(&d, bufs[b]);
		for (size_t k = 0; k < blocks; k++) {
			size_t bm = m - k * block < block ? m - k * block : block;
			const unsigned char *p = in + at + k * block;
			unsigned char *before = d.out;
			uint32_t f[DEFL_NSYM];
			memset(f, 0, sizeof f);
			if (precount)
				defl_count(p, bm, f);
			int final = b == nb - 1 && k == blocks - 1;
			defl_block(&d, p, bm, precount ? f : NULL, final);
			assert_true((size_t)(defl_end(&d) - before) <= defl_block_bound(bm));
		}
		if (b < nb - 1)
			defl_sync(&d);
		lens[b] = (size_t)(defl_end(&d) - bufs[b]);
		assert_true(lens[b] <= bound);
		cap += lens[b];
		uint32_t ours = defl_adler32(1, in + at, m);
		assert_int_equal(ours, (uint32_t)adler32(1L, in + at, (uInt)m));
		adler = adler32_combine(adler, ours, (z_off_t)m);
	}
	assert_int_equal((uint32_t)adler, (uint32_t)adler32(adler32(0L, Z_NULL, 0), in, (uInt)n));
	unsigned char *z = malloc(cap);
	assert_non_null(z);
	z[0] = 0x78;
	z[1] = 0x01;
	size_t zn = 2;
	for (size_t b = 0; b < nb; b++) {
		memcpy(z + zn, bufs[b], lens[b]);
		zn += lens[b];
		free(bufs[b]);
	}
	z[zn++] = (unsigned char)(adler >> 24);
	z[zn++] = (unsigned char)(adler >> 16);
	z[zn++] = (unsigned char)(adler >> 8);
	z[zn++] = (unsigned char)adler;
	free(bufs);
	free(lens);

	uLongf got = (uLongf)n + 1;
	unsigned char *back = malloc(n + 1);
	assert_non_null(back);
	assert_int_equal(uncompress(back, &got, z, (uLong)zn), Z_OK);
	assert_int_equal(got, n);
	assert_memory_equal(back, in, n);

	/* ours, on the raw stream between the zlib header and trailer */
	struct infl *st = malloc(sizeof *st);
	assert_non_null(st);
	struct infl_src s = { z + 2, zn - 6, 0 };
	infl_init(st, 15, one_piece, &s);
	size_t out = 0;
	memset(back, 0, n + 1);
	assert_int_equal(infl_read(st, back, n + 1, &out), INFL_END);
	assert_int_equal(out, n);
	assert_memory_equal(back, in, n);
	free(st);
	free(back);
	free(z);
	g_streams++;
	return zn;
}

static unsigned char *random_bytes(size_t n, uint32_t seed)
{
	unsigned char *p = malloc(n ? n : 1);
	assert_non_null(p);
	for (size_t i = 0; i < n; i++)
		p[i] = (unsigned char)rng_next(&seed);
	return p;
}

static const size_t sizes[] = { 0, 1, 2, 3, 4, 5, 7, 8, 15, 16, 17, 31, 255, 1000, 65535, 65536, 65537, 200003 };
#define NSIZES (sizeof sizes / sizeof sizes[0])

/* Uniform random bytes compress to nothing: stored blocks, within the bound. */
static void test_random(void **state)
{
	(void)state;
	for (size_t k = 0; k < NSIZES; k++) {
		unsigned char *p = random_bytes(sizes[k], (uint32_t)(7 + k));
		size_t zn = round_trip(p, sizes[k], sizes[k] ? sizes[k] : 1, sizes[k] ? sizes[k] : 1, 0);
		assert_true(zn <= sizes[k] + 5 * (sizes[k] / 65535 + 1) + 8);
		free(p);
	}
}

/* Skewed bytes (a 16-bit map's after the Up filter, roughly: the high byte 0 or 255, the low
 * one small noise) take the Huffman path and shrink. */
static void test_skewed(void **state)
{
	(void)state;
	for (size_t k = 0; k < NSIZES; k++) {
		size_t n = sizes[k];
		unsigned char *p = malloc(n ? n : 1);
		assert_non_null(p);
		uint32_t r = (uint32_t)(99 + k);
		for (size_t i = 0; i < n; i += 2) {
			int v = (int)(rng_next(&r) % 61) - 30;
			p[i] = (unsigned char)(v < 0 ? 255 : 0);
			if (i + 1 < n)
				p[i + 1] = (unsigned char)v;
		}
		size_t zn = round_trip(p, n, n ? n : 1, n ? n : 1, k & 1);
		if (n >= 1000)
			assert_true(zn < n * 3 / 4);
		free(p);
	}
}

/* All zero, and one byte value throughout: runs, and blocks of one literal symbol (with the
 * end of block the code has two; one more literal is given a code so it is complete). */
static void test_one_symbol(void **state)
{
	(void)state;
	for (size_t k = 0; k < NSIZES; k++) {
		size_t n = sizes[k];
		unsigned char *p = malloc(n ? n : 1);
		assert_non_null(p);
		memset(p, 0, n);
		size_t zn = round_trip(p, n, n ? n : 1, n ? n : 1, 0);
		if (n >= 65536)
			assert_true(zn < n / 50); /* runs of 258 */
		memset(p, 0xa7, n);
		round_trip(p, n, n ? n : 1, n ? n : 1, 1);
		free(p);
	}
	/* one symbol without runs: shorter than a run, in many blocks */
	unsigned char p[12];
	memset(p, 0, sizeof p);
	for (size_t n = 1; n <= sizeof p; n++)
		round_trip(p, n, 3, 1, 0);
}

/* Every byte value, in order and as pairs, in one block. */
static void test_every_byte(void **state)
{
	(void)state;
	unsigned char p[256 * 5];
	for (int i = 0; i < 256; i++)
		p[i] = (unsigned char)i;
	for (int i = 0; i < 512; i++)
		p[256 + 2 * i] = p[256 + 2 * i + 1] = (unsigned char)(i & 255);
	uint32_t r = 3;
	for (int i = 0; i < 256; i++)
		p[1024 + i] = (unsigned char)(rng_next(&r) & 3); /* skewed, so not stored */
	round_trip(p, sizeof p, sizeof p, sizeof p, 0);
	round_trip(p, 256, 256, 256, 1);
}

/* Runs of every length around the threshold, 258 and its multiples, at a block's start,
 * after other bytes, and at its end. */
static void test_runs(void **state)
{
	(void)state;
	const size_t lens[] = { 3, 4, 5, MIN_RUN - 1, MIN_RUN, MIN_RUN + 1, MIN_RUN + 3, 257, 258, 259,
				260, 261, 262, 515, 516, 517, 518, 519, 1000, 70000 };
	const size_t nl = sizeof lens / sizeof lens[0];
	size_t cap = 0;
	for (size_t i = 0; i < nl; i++)
		cap += lens[i] + 7;
	unsigned char *p = malloc(cap);
	assert_non_null(p);
	uint32_t r = 11;
	size_t n = 0;
	for (size_t i = 0; i < nl; i++) {
		memset(p + n, (int)(rng_next(&r) & 7), lens[i]);
		n += lens[i];
		for (size_t j = 0; j < i % 8; j++)
			p[n++] = (unsigned char)(rng_next(&r) & 7);
	}
	round_trip(p, n, n, n, 0);
	round_trip(p, n, 4099, 1021, 1);
	for (size_t i = 0; i < nl; i++) { /* a run alone, then with one other byte before it */
		memset(p, 5, lens[i]);
		round_trip(p, lens[i], lens[i], lens[i], 0);
		p[0] = 6;
		round_trip(p, lens[i], lens[i], lens[i], 1);
	}
	free(p);
}

/* Symbol k about 1.6^k times as common as symbol 0: an unlimited Huffman code would be
 * about 25 bits deep. The lengths stay within DEFL_MAXBITS with the Kraft sum exactly 1,
 * and the stream reads back. */
static void test_length_limit(void **state)
{
	(void)state;
	uint32_t freq[DEFL_NSYM] = { 0 };
	uint32_t a = 1, b = 1;
	size_t n = 0;
	for (int k = 0; k < 27; k++) {
		freq[k] = a;
		n += a;
		uint32_t c = a + b;
		a = b;
		b = c;
	}
	uint8_t len[DEFL_NSYM];
	huff_lengths(freq, DEFL_NSYM, 40, len);
	int deep = 0;
	for (int s = 0; s < DEFL_NSYM; s++)
		deep = len[s] > deep ? len[s] : deep;
	assert_true(deep > DEFL_MAXBITS + 5); /* the counts do force the limit */
	huff_lengths(freq, DEFL_NSYM, DEFL_MAXBITS, len);
	double kraft = 0;
	deep = 0;
	for (int s = 0; s < DEFL_NSYM; s++) {
		if (freq[s])
			assert_true(len[s] >= 1);
		else
			assert_int_equal(len[s], 0);
		if (len[s])
			kraft += 1.0 / (double)(1u << len[s]);
		deep = len[s] > deep ? len[s] : deep;
	}
	assert_int_equal(deep, DEFL_MAXBITS);
	assert_true(kraft == 1.0);
	/* the code-length code's limit too: 19 symbols within 7 bits */
	uint32_t cf[NCL];
	uint8_t cl[NCL];
	for (int s = 0; s < NCL; s++)
		cf[s] = 1u << s;
	huff_lengths(cf, NCL, CL_MAXBITS, cl);
	kraft = 0;
	for (int s = 0; s < NCL; s++) {
		assert_true(cl[s] >= 1 && cl[s] <= CL_MAXBITS);
		kraft += 1.0 / (double)(1u << cl[s]);
	}
	assert_true(kraft == 1.0);
	/* those counts as bytes, shuffled so that no runs form, through zlib */
	unsigned char *p = malloc(n);
	assert_non_null(p);
	size_t at = 0;
	for (int k = 0; k < 27; k++)
		for (uint32_t i = 0; i < freq[k]; i++)
			p[at++] = (unsigned char)k;
	uint32_t r = 17;
	for (size_t i = n - 1; i > 0; i--) {
		size_t j = rng_next(&r) % (i + 1);
		unsigned char t = p[i];
		p[i] = p[j];
		p[j] = t;
	}
	round_trip(p, n, n, n, 1);
	free(p);
}

/* A map-like 16-bit image (big-endian samples after the Up filter) in bands of rows and
 * bands that cut rows, blocks of sizes that divide nothing, 1x1 and one-row images and odd
 * widths. */
static void test_bands(void **state)
{
	(void)state;
	static const struct { int w, h, c; } dims[] = { { 1, 1, 1 }, { 1, 1, 3 }, { 7, 1, 3 }, { 1, 9, 1 },
							{ 333, 5, 3 }, { 1001, 37, 4 }, { 6000, 12, 3 } };
	for (size_t k = 0; k < sizeof dims / sizeof dims[0]; k++) {
		size_t row = 1 + (size_t)dims[k].w * (size_t)dims[k].c * 2, n = row * (size_t)dims[k].h;
		unsigned char *p = malloc(n);
		assert_non_null(p);
		uint32_t r = (uint32_t)(5 + k);
		for (int y = 0; y < dims[k].h; y++) {
			unsigned char *d = p + (size_t)y * row;
			d[0] = y ? 2 : 0;
			for (size_t i = 0; i < row / 2; i++) {
				int v = (int)(rng_next(&r) % 41) - 20;
				if ((i / (size_t)dims[k].c) % 50 < 10)
					v = 0; /* flat stretches: runs */
				d[1 + 2 * i] = (unsigned char)(v < 0 ? 255 : 0);
				d[2 + 2 * i] = (unsigned char)v;
			}
		}
		const size_t bands[] = { n, row, 3 * row, 1000, 65536 + 3 };
		for (size_t b = 0; b < sizeof bands / sizeof bands[0]; b++) {
			size_t band = bands[b] < n ? bands[b] : n;
			round_trip(p, n, band, band, (int)b & 1);
			round_trip(p, n, band, band > 7 ? band / 3 + 1 : band, 0);
		}
		free(p);
	}
}

/* Adler-32 against zlib's at lengths around its lanes and reductions, from any start. */
static void test_adler(void **state)
{
	(void)state;
	unsigned char *p = random_bytes(20000, 1);
	memset(p + 10000, 255, 10000); /* the largest sums */
	const size_t ns[] = { 0, 1, 31, 32, 33, 5119, 5120, 5121, 5552, 5553, 9999, 10000, 20000 };
	for (size_t i = 0; i < sizeof ns / sizeof ns[0]; i++)
		for (size_t off = 0; off + ns[i] <= 20000; off += 6661) {
			uint32_t start = i % 2 ? 1 : (65000u << 16 | 65520u);
			assert_int_equal(defl_adler32(start, p + off, ns[i]),
					 (uint32_t)adler32(start, p + off, (uInt)ns[i]));
		}
	free(p);
}

/* Codes of 7 and 8 bits in a block long enough for the table of byte pairs (160 symbols
 * uniform): eight literals at a store fit the bit buffer only just, when they fit at all, so
 * the emit loop's 8-byte stores meet the buffer's edge (64 bits with what a flush leaves). */
static void test_wide_codes(void **state)
{
	(void)state;
	const size_t ns[] = { 200003, (size_t)1 << 20 };
	for (size_t k = 0; k < sizeof ns / sizeof ns[0]; k++) {
		unsigned char *p = malloc(ns[k]);
		assert_non_null(p);
		uint32_t r = (uint32_t)(5 + k);
		for (size_t i = 0; i < ns[k]; i++)
			p[i] = (unsigned char)(rng_next(&r) % 160);
		size_t zn = round_trip(p, ns[k], ns[k], ns[k], (int)k);
		assert_true(zn < ns[k]); /* Huffman, not stored */
		free(p);
	}
}

/* CRC-32 against zlib's at lengths around the folds (64 bytes, then 16), from any start. */
static void test_crc(void **state)
{
	(void)state;
	unsigned char *p = random_bytes(20000, 2);
	memset(p + 15000, 0, 2000);
	memset(p + 17000, 255, 3000);
	const size_t ns[] = { 0, 1, 15, 16, 17, 63, 64, 65, 79, 80, 127, 128, 129, 191, 200, 4096, 9999, 20000 };
	for (size_t i = 0; i < sizeof ns / sizeof ns[0]; i++)
		for (size_t off = 0; off + ns[i] <= 20000; off += 3331) {
			uint32_t start = i % 3 == 0 ? 0 : i % 3 == 1 ? 0xffffffffu : 0x12345678u;
			assert_int_equal(defl_crc32(start, p + off, ns[i]), (uint32_t)crc32(start, p + off, (uInt)ns[i]));
		}
	free(p);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_random),
		cmocka_unit_test(test_crc),
		cmocka_unit_test(test_wide_codes),
		cmocka_unit_test(test_skewed),
		cmocka_unit_test(test_one_symbol),
		cmocka_unit_test(test_every_byte),
		cmocka_unit_test(test_runs),
		cmocka_unit_test(test_length_limit),
		cmocka_unit_test(test_bands),
		cmocka_unit_test(test_adler),
	};
	int rc = cmocka_run_group_tests(tests, NULL, NULL);
	printf("  %d streams read back by zlib and by our inflate\n", g_streams);
	return rc;
}
