/* fuzz_inflate.c: libFuzzer target for our DEFLATE decoder (src/img/inflate.c) against zlib's
 * inflate. The first byte picks how the input is cut into pieces (each its own allocation, so
 * a read past one is an ASan report) and how the output is asked for (a piece size; in one
 * buffer or in buffers apart, history in front); the rest is a raw deflate stream. Where zlib
 * ends the stream, ours must end it with the same bytes and the same input left over; where
 * zlib fails, ours must fail (maybe sooner: see test_inflate's agree_as); where zlib's output
 * fills the 1 MB buffer, ours must give the same first 1 MB. zlib's verdict is reported as
 * coverage (outcome.h): zlib is not instrumented. Seeds: raw deflate streams from zlib
 * (tests/fuzz/corpus/fuzz_inflate). */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "img/inflate.h"
#include "outcome.h"

#define CAP (1u << 20)

struct src {
	const uint8_t *z;
	size_t n, at, piece;
	uint8_t *copy; /* the piece handed out last, freed at the next */
};

static int src_next(void *ctx, const unsigned char **p, size_t *n)
{
	struct src *s = ctx;
	free(s->copy);
	s->copy = NULL;
	if (s->at >= s->n)
		return 0;
	size_t k = s->n - s->at < s->piece ? s->n - s->at : s->piece;
	s->copy = malloc(k);
	if (!s->copy)
		__builtin_trap();
	memcpy(s->copy, s->z + s->at, k);
	s->at += k;
	*p = s->copy;
	*n = k;
	return 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size < 1)
		return 0;
	static const size_t in_pieces[8] = { 1, 2, 7, 12, 100, 8192, 65536, SIZE_MAX };
	static const size_t out_pieces[4] = { 1, 13, 4096, CAP };
	unsigned ctl = data[0];
	const uint8_t *z = data + 1;
	size_t zn = size - 1;

	/* zlib, all at once */
	uint8_t *want = malloc(CAP);
	if (!want)
		__builtin_trap();
	z_stream zs;
	memset(&zs, 0, sizeof zs);
	if (inflateInit2(&zs, -15) != Z_OK)
		__builtin_trap();
	zs.next_in = (uint8_t *)z;
	zs.avail_in = (uInt)zn;
	zs.next_out = want;
	zs.avail_out = CAP;
	int zr = inflate(&zs, Z_FINISH);
	size_t zout = zs.total_out, zleft = zs.avail_in;
	int full = zr == Z_BUF_ERROR && zs.avail_out == 0;
	inflateEnd(&zs);

	/* ours, in pieces */
	struct src s = { z, zn, 0, in_pieces[ctl & 7], NULL };
	struct infl *st = malloc(sizeof *st);
	uint8_t *got = malloc(CAP), *prev = NULL;
	if (!st || !got)
		__builtin_trap();
	infl_init(st, 15, src_next, &s);
	size_t piece = out_pieces[(ctl >> 3) & 3], n = 0;
	int apart = (ctl >> 5) & 1, rc = 0;
	while (rc == 0 && n < CAP) {
		size_t k = CAP - n < piece ? CAP - n : piece, g = 0;
		if (apart) {
			uint8_t *b = malloc(INFL_HISTORY + k);
			if (!b)
				__builtin_trap();
			rc = infl_read(st, b + INFL_HISTORY, k, &g);
			memcpy(got + n, b + INFL_HISTORY, g);
			free(prev);
			prev = b;
		} else {
			rc = infl_read(st, got + n, k, &g);
		}
		if (g > k || (rc == 0 && g != k))
			__builtin_trap();
		n += g;
	}
	free(prev);
	/* what follows the stream comes back through infl_bytes, in order */
	size_t left = 0;
	if (rc == INFL_END) {
		uint8_t b;
		while (infl_bytes(st, &b, 1) == 0) {
			if (left >= zn || b != z[zn - zleft + left])
				__builtin_trap();
			left++;
		}
	}

	if (zr == Z_STREAM_END) {
		if (rc != INFL_END || n != zout || memcmp(got, want, n) || left != zleft)
			__builtin_trap();
	} else if (full) {
		if (rc != 0 || n != CAP || memcmp(got, want, CAP))
			__builtin_trap();
	} else {
		/* zlib failed: corrupt, or out of input (ours may find such a stream corrupt
		 * sooner: zlib takes a code-length code with no codes, then runs out) */
		if (rc >= 0)
			__builtin_trap();
	}
	free(s.copy);
	free(st);
	free(got);
	free(want);
	fuzz_outcome(zr == Z_STREAM_END ? 1 : full ? 2 : zr == Z_BUF_ERROR ? 3 : 4);
	return 0;
}
