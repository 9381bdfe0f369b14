/* deflate.h: swatch's own DEFLATE encoder (RFC 1951), written for the IDAT streams of big
 * 16-bit maps (maps/mapio.c): no LZ77 search (after a PNG filter a 16-bit map's low bytes are
 * noise and long matches are rare), only literals and runs of the byte before (a match at
 * distance 1, what flat areas filter to), each block with a Huffman code of its own counts.
 * Raw deflate, no zlib wrapper; the caller owns the output memory and cuts its input into
 * blocks, so that threads can encode row bands apart and join them (defl_sync). inflate.h is
 * the decoder. */
#ifndef SW_DEFLATE_H
#define SW_DEFLATE_H

#include <stddef.h>
#include <stdint.h>

/* Symbols of the literal/length alphabet a block may use: 256 literals, end of block, and the
 * length codes 257..285. */
#define DEFL_NSYM 286

/* Code lengths are limited to this many bits (deflate allows 15): two codes and their length
 * fit a 32-bit entry of the table of byte pairs a big block's literals are coded through, and
 * four codes and a partial byte the 64-bit bit buffer, so that the emit loop stores once every
 * four literals. What the limit costs is the rarest symbols' few bits. */
#define DEFL_MAXBITS 13

/* One stream being written. Plain data: bits not yet stored wait in `bits` (the first at
 * bit 0); `out` is where the next whole byte goes. */
struct defl {
	unsigned char *out;
	uint64_t bits;
	unsigned nbits;
};

/* The most bytes one defl_block of n input bytes writes (a stored block when Huffman coding
 * would not be smaller), with the 8 bytes of slack the bit buffer's stores need. */
size_t defl_block_bound(size_t n);

/* Starts writing at out. */
void defl_start(struct defl *d, unsigned char *out);

/* Counts what in[0..n) codes to: freq[s] for s < DEFL_NSYM (literals, run lengths; not the end
 * of block), added to what freq holds. Runs are found as defl_block finds them. */
void defl_count(const unsigned char *in, size_t n, uint32_t freq[DEFL_NSYM]);

/* Writes in[0..n) as one block (n may be 0), the last of the stream when final: a dynamic
 * Huffman block coded for freq (defl_count's counts of exactly these bytes; NULL: counted
 * here), or stored blocks when those are smaller. A block's runs reach no further back
 * than its own first byte, so blocks stand alone. After a final block the stream is padded
 * to a byte: defl_end gives its length. */
void defl_block(struct defl *d, const unsigned char *in, size_t n, const uint32_t *freq, int final);

/* Brings a stream that is not over to a byte boundary with an empty stored block (zlib's
 * sync flush): streams written apart so, and the last one finished by a final block, join
 * into one. At most 5 bytes. */
void defl_sync(struct defl *d);

/* Where the written bytes end (after defl_sync or a final block: every bit stored). */
unsigned char *defl_end(struct defl *d);

/* Adler-32 (RFC 1950) of p[0..n) continued from adler (1 to start): zlib's adler32, 32 bytes
 * a step in AVX2 where the CPU has it (chosen at run time), else in 32 lanes of plain C. */
uint32_t defl_adler32(uint32_t adler, const unsigned char *p, size_t n);

/* CRC-32 (ISO 3309, the one PNG's chunks and zlib's crc32 carry) of p[0..n) continued from crc
 * (0 to start): zlib's crc32, folded 64 bytes a step with carry-less multiplies (PCLMULQDQ)
 * where the CPU has them. */
uint32_t defl_crc32(uint32_t crc, const unsigned char *p, size_t n);

#endif
