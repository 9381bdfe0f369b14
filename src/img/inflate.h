/* inflate.h: swatch's own DEFLATE decoder (RFC 1951), written for the IDAT streams of big PNGs
 * (pngdec.c): raw deflate, no zlib wrapper. Input is pulled piece by piece from a callback (a
 * PNG's IDAT chunks, read where they lie in the file); output goes where the caller says, a
 * requested number of bytes at a time, with the 32 KB of history kept in the caller's memory
 * (see infl_read). Takes what zlib's inflate takes with a 32 KB window, with the same output,
 * and refuses what it refuses (some streams sooner: a code-length code with no codes). */
#ifndef SW_INFLATE_H
#define SW_INFLATE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The history a match may reach back into, in bytes. */
#define INFL_HISTORY 32768u

/* Gives the next piece of input: 1 with *p and *n set (*n may be 0), 0 when the input is
 * over, -1 on a failure of the caller's own (which it reports itself). */
typedef int (*infl_input)(void *ctx, const unsigned char **p, size_t *n);

/* What the calls return besides 0. */
#define INFL_END 1         /* infl_read: the final block has ended */
#define INFL_ESOURCE (-1)  /* the input callback failed */
#define INFL_ETRUNC (-2)   /* the input ended inside the stream */
#define INFL_ECORRUPT (-3) /* not a valid deflate stream (msg says why) */
#define INFL_EWINDOW (-4)  /* a distance past the window the caller declared (infl_init), within
			    * 32 KB and within the output: zlib with that window may or may not
			    * refuse it, depending on how its output is handed out */

/* Sizes of the decode tables: an 11-bit first level for literals and lengths, 8 bits for
 * distances, and second levels for the longer codes. A second level of 2^k entries serves a
 * complete subtree of depth k, so at least k + 1 codes: at most 16 entries for 5 of the 288
 * literal/length codes, 128 for 8 of the 32 distance codes. */
#define INFL_LITLEN_BITS 11
#define INFL_DIST_BITS 8
#define INFL_LITLEN_ENOUGH (2048 + 288 / 5 * 16 + 16)
#define INFL_DIST_ENOUGH (256 + 32 / 8 * 128)

/* One stream being decoded. Plain data: it may live anywhere, it owns no memory. */
struct infl {
	/* the bit reader: bitcnt bits in bitbuf, the first at bit 0; the bytes from `in` on are
	 * unread; overrun counts zero bytes made up after the input ended (a stream that
	 * consumes any of them is truncated) */
	uint64_t bitbuf;
	unsigned bitcnt, overrun;
	const unsigned char *in, *in_end;
	infl_input next_in;
	void *ctx;
	int in_over;           /* next_in said 0 */
	/* output */
	unsigned char *prev_end; /* where the last piece of output ended */
	size_t hist;           /* valid history bytes before prev_end, at most INFL_HISTORY */
	uint64_t total_out;
	size_t wsize;          /* the window the caller declared */
	/* where the decode is */
	int state;             /* a block header is next, inside a stored or Huffman block, done,
				* failed */
	int final;             /* this block is the last */
	unsigned stored_left;  /* bytes left of a stored block */
	unsigned pend_len, pend_dist; /* what is left of a match cut by the end of the output */
	int err;               /* the error once failed (sticky) */
	const char *msg;       /* what went wrong, for messages */
	uint32_t litlen[INFL_LITLEN_ENOUGH];
	uint32_t dist[INFL_DIST_ENOUGH];
};

/* Starts a stream: window_bits 8..15 (a zlib header's CINFO + 8; 15 for plain deflate), input
 * from next_in(ctx). Never fails. */
void infl_init(struct infl *s, unsigned window_bits, infl_input next_in, void *ctx);

/* Sets the window (8..15 bits) once it is known, before the first infl_read: a zlib header
 * read through infl_bytes declares it. */
void infl_window(struct infl *s, unsigned window_bits);

/* Decodes up to n bytes into dst: returns 0 with *got == n, INFL_END when the final block
 * ended (*got <= n bytes were written before it), or an INFL_E* error with s->msg set (also
 * on every later call). A match reaches up to 32 KB back, so the last INFL_HISTORY bytes of
 * output must sit just before where the decoder writes: either dst is where the previous
 * call's output ended (the first call may write anywhere), or the INFL_HISTORY bytes before
 * dst are the caller's and writable, and the previous call's output (the last 32 KB before
 * where it ended) is still in place: the decoder copies that history in front of dst.
 * Bytes of dst past *got may be overwritten. */
int infl_read(struct infl *s, unsigned char *dst, size_t n, size_t *got);

/* Takes n raw bytes from the input at the next byte boundary: a zlib header before the
 * first infl_read, the trailer after INFL_END. Returns 0, INFL_ETRUNC or INFL_ESOURCE. */
int infl_bytes(struct infl *s, unsigned char *dst, size_t n);

/* After the stream and what infl_bytes took: 1 when input is left, 0 when none,
 * INFL_ESOURCE. */
int infl_input_left(struct infl *s);

#ifdef __cplusplus
}
#endif

#endif
