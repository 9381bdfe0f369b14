/* inflate.c: the DEFLATE decoder behind inflate.h, written from RFC 1951. It owns the bit
 * reader (a 64-bit buffer refilled 8 bytes at a time from the current input piece, byte by
 * byte near a piece's end, where it steps to the next piece), the Huffman tables (two levels,
 * each entry holding all a decode needs), and two ways to decode a Huffman block: a fast loop
 * while plenty of input and output room is left, and one exact symbol at a time near the
 * ends, which also cuts a match at the end of the output and resumes it on the next call. */
#include "img/inflate.h"

#include <string.h>

#define likely(x) __builtin_expect(!!(x), 1)
#define unlikely(x) __builtin_expect(!!(x), 0)

enum { ST_HEADER, ST_STORED, ST_HUFF, ST_DONE, ST_FAILED };

/* A table entry (uint32_t):
 *   bits 0-5   the bits to consume: the code's and its extra bits' (a first-level entry that
 *              points to a second level: the first level's bits)
 *   bit 6      E_EXC: not a literal, length or distance (then E_SUB, E_EOB, or neither: a
 *              code no symbol has, or a symbol deflate forbids)
 *   bit 7      E_LIT: a literal
 *   bits 8-11  the code's own length, where its extra bits start (E_SUB: the second level's
 *              index bits)
 *   bit 12     E_SUB, bit 13 E_EOB
 *   bits 16-31 the literal, the length or distance base, or (E_SUB) the second level's offset */
#define E_EXC 0x40u
#define E_LIT 0x80u
#define E_SUB 0x1000u
#define E_EOB 0x2000u
#define E_BAD (E_EXC | 1u)

#define LL_MASK ((1u << INFL_LITLEN_BITS) - 1)
#define D_MASK ((1u << INFL_DIST_BITS) - 1)
#define CL_BITS 7

/* The fast loop runs while this much input is left in the current piece (it reads at most 15
 * bytes past `in` per round) and this much output room (3 literals, or 2 and a match of 258
 * whose word copies run up to 15 bytes past it). */
#define IN_MARGIN 32
#define OUT_MARGIN 288

static const uint16_t len_base[29] = { 3,  4,  5,  6,  7,  8,  9,  10, 11,  13,  15,  17,  19,  23, 27,
				       31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258 };
static const uint8_t len_extra[29] = { 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2,
				       2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0 };
static const uint16_t dist_base[30] = { 1,    2,    3,    4,    5,    7,     9,     13,    17,  25,
					33,   49,   65,   97,   129,  193,   257,   385,   513, 769,
					1025, 1537, 2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577 };
static const uint8_t dist_extra[30] = { 0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6,
					6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13 };
static const uint8_t cl_order[19] = { 16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15 };

static const unsigned char no_input[1];

/* ---- tables -------------------------------------------------------------------------------- */

enum { K_LITLEN, K_DIST, K_CL };

/* A symbol's entry without its code length: value, flags and extra bits (in bits 0-5). */
static uint32_t sym_entry(int kind, unsigned sym)
{
	if (kind == K_CL)
		return (uint32_t)sym << 16;
	if (kind == K_DIST)
		return sym < 30 ? (uint32_t)dist_base[sym] << 16 | dist_extra[sym] : E_EXC;
	if (sym < 256)
		return (uint32_t)sym << 16 | E_LIT;
	if (sym == 256)
		return E_EXC | E_EOB;
	if (sym < 286)
		return (uint32_t)len_base[sym - 257] << 16 | len_extra[sym - 257];
	return E_EXC; /* 286, 287: only the fixed code has them, and they are invalid */
}

static inline uint32_t with_len(uint32_t e, unsigned clen)
{
	return e + clen + (clen << 8);
}

/* The bits of a byte in reverse order (deflate sends Huffman codes first bit first). */
#define R2(n) n, n + 2 * 64, n + 1 * 64, n + 3 * 64
#define R4(n) R2(n), R2(n + 2 * 16), R2(n + 1 * 16), R2(n + 3 * 16)
#define R6(n) R4(n), R4(n + 2 * 4), R4(n + 1 * 4), R4(n + 3 * 4)
static const uint8_t rev8[256] = { R6(0), R6(2), R6(1), R6(3) };
#undef R2
#undef R4
#undef R6

static inline unsigned reverse(unsigned code, unsigned len)
{
	return ((unsigned)rev8[code & 255] << 8 | rev8[code >> 8 & 255]) >> (16 - len);
}

/* Builds the decode table t (tb first-level bits, at most `enough` entries) for the canonical
 * code of lens[0..n). Returns 0, or -1 for a set of lengths zlib refuses: over-subscribed, or
 * incomplete other than one code of length 1 or (literal/length, distance) none at all, whose
 * missing codes decode as invalid. */
static int build(uint32_t *t, unsigned tb, unsigned enough, const uint8_t *lens, unsigned n, int kind)
{
	unsigned count[16] = { 0 }, offs[16];
	uint16_t sorted[288];
	for (unsigned i = 0; i < n; i++)
		count[lens[i]]++;
	count[0] = 0;
	int room = 1;
	unsigned minlen = 0, maxlen = 0;
	for (unsigned l = 1; l <= 15; l++) {
		room = 2 * room - (int)count[l];
		if (room < 0)
			return -1;
		if (count[l]) {
			maxlen = l;
			if (!minlen)
				minlen = l;
		}
	}
	offs[1] = 0;
	for (unsigned l = 1; l < 15; l++)
		offs[l + 1] = offs[l] + count[l];
	for (unsigned i = 0; i < n; i++)
		if (lens[i])
			sorted[offs[lens[i]]++] = (uint16_t)i;
	const uint16_t *sym = sorted;
	if (room > 0) {
		if (kind == K_CL || maxlen > 1)
			return -1;
		uint32_t one = maxlen ? with_len(sym_entry(kind, sym[0]), 1) : E_BAD; /* its code: 0 */
		for (unsigned i = 0; i < 1u << tb; i += 2) {
			t[i] = one;
			t[i + 1] = E_BAD;
		}
		return 0;
	}
	if (minlen > tb) /* a complete code of at most 288 symbols has a shorter one */
		return -1;
	/* the first level, one length at a time: the table so far (2^(l-1) entries, every code
	 * shorter than l in place, repeated) doubled, then the codes of length l put in */
	unsigned code = 0, l = minlen;
	for (; l <= tb && l <= maxlen; l++) {
		if (l > minlen)
			memcpy(t + (1u << (l - 1)), t, (sizeof *t) << (l - 1));
		for (unsigned k = 0; k < count[l]; k++, code++)
			t[reverse(code, l)] = with_len(sym_entry(kind, *sym++), l);
		code <<= 1;
	}
	for (; l <= tb; l++)
		memcpy(t + (1u << (l - 1)), t, (sizeof *t) << (l - 1));
	if (maxlen <= tb)
		return 0;
	/* longer codes: a second level per first-level prefix, wide enough for that prefix's
	 * subtree (grown while the codes of each length do not fill it) */
	unsigned left[16];
	memcpy(left, count, sizeof left);
	unsigned next = 1u << tb, sub_prefix = ~0u, sub_off = 0, sub_bits = 0;
	for (l = tb + 1; l <= maxlen; l++) {
		for (unsigned k = 0; k < count[l]; k++, code++) {
			unsigned rev = reverse(code, l), prefix = rev & ((1u << tb) - 1);
			if (prefix != sub_prefix) {
				unsigned b = l - tb;
				int slots = 1 << b;
				while (b + tb < maxlen) {
					slots -= (int)left[b + tb];
					if (slots <= 0)
						break;
					b++;
					slots <<= 1;
				}
				if (next + (1u << b) > enough)
					return -1;
				sub_prefix = prefix;
				sub_off = next;
				sub_bits = b;
				next += 1u << b;
				t[prefix] = sub_off << 16 | E_EXC | E_SUB | b << 8 | tb;
			}
			uint32_t e = with_len(sym_entry(kind, *sym++), l - tb);
			for (unsigned i = rev >> tb; i < 1u << sub_bits; i += 1u << (l - tb))
				t[sub_off + i] = e;
			left[l]--;
		}
		code <<= 1;
	}
	return 0;
}

/* ---- the bit reader ------------------------------------------------------------------------ */

static inline uint64_t load64(const unsigned char *p)
{
	uint64_t v;
	memcpy(&v, p, 8);
#if __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
	v = __builtin_bswap64(v);
#endif
	return v;
}

static int fail(struct infl *s, int err, const char *msg)
{
	s->state = ST_FAILED;
	s->err = err;
	s->msg = msg;
	return err;
}

/* Steps to the next non-empty input piece: 1, 0 when the input is over, or INFL_ESOURCE. */
static int next_piece(struct infl *s)
{
	while (!s->in_over) {
		const unsigned char *p;
		size_t n;
		int rc = s->next_in(s->ctx, &p, &n);
		if (rc < 0)
			return fail(s, INFL_ESOURCE, "input failed");
		if (rc == 0) {
			s->in_over = 1;
			break;
		}
		if (n > 0) {
			s->in = p;
			s->in_end = p + n;
			return 1;
		}
	}
	return 0;
}

/* Fills the bit buffer to 56 bits or more, a byte at a time, stepping from piece to piece;
 * past the end of the input with zero bytes, counted in overrun. 0 or INFL_ESOURCE. */
static int refill_slow(struct infl *s)
{
	/* the fast loop leaves input bits above bitcnt (they are read again) */
	s->bitbuf &= ((uint64_t)1 << s->bitcnt) - 1;
	while (s->bitcnt < 56) {
		if (s->in == s->in_end) {
			int rc = next_piece(s);
			if (rc < 0)
				return rc;
			if (rc == 0) {
				s->overrun++;
				s->bitcnt += 8;
				continue;
			}
		}
		s->bitbuf |= (uint64_t)*s->in++ << s->bitcnt;
		s->bitcnt += 8;
	}
	return 0;
}

/* 1 when the stream has used bits past the end of its input. */
static inline int overran(const struct infl *s)
{
	return s->bitcnt < 8 * s->overrun;
}

/* n (at most 32) bits; the caller checks overran(). 0 or INFL_ESOURCE in *rc. */
static unsigned getbits(struct infl *s, unsigned n, int *rc)
{
	if (s->bitcnt < n && (*rc = refill_slow(s)) != 0)
		return 0;
	unsigned v = (unsigned)(s->bitbuf & (((uint64_t)1 << n) - 1));
	s->bitbuf >>= n;
	s->bitcnt -= n;
	return v;
}

/* ---- block headers ------------------------------------------------------------------------- */

static int fixed_tables(struct infl *s)
{
	uint8_t lens[288];
	memset(lens, 8, 144);
	memset(lens + 144, 9, 112);
	memset(lens + 256, 7, 24);
	memset(lens + 280, 8, 8);
	if (build(s->litlen, INFL_LITLEN_BITS, INFL_LITLEN_ENOUGH, lens, 288, K_LITLEN))
		return fail(s, INFL_ECORRUPT, "fixed code"); /* cannot happen */
	memset(lens, 5, 32);
	if (build(s->dist, INFL_DIST_BITS, INFL_DIST_ENOUGH, lens, 32, K_DIST))
		return fail(s, INFL_ECORRUPT, "fixed code");
	return 0;
}

static int dynamic_tables(struct infl *s)
{
	int rc = 0;
	unsigned nlen = getbits(s, 5, &rc) + 257;
	unsigned ndist = getbits(s, 5, &rc) + 1;
	unsigned ncl = getbits(s, 4, &rc) + 4;
	if (rc)
		return rc;
	if (overran(s))
		return fail(s, INFL_ETRUNC, "truncated");
	if (nlen > 286 || ndist > 30)
		return fail(s, INFL_ECORRUPT, "too many length or distance symbols");
	uint8_t lens[286 + 30];
	memset(lens, 0, 19);
	for (unsigned i = 0; i < ncl; i++)
		lens[cl_order[i]] = (uint8_t)getbits(s, 3, &rc);
	if (rc)
		return rc;
	if (overran(s))
		return fail(s, INFL_ETRUNC, "truncated");
	uint32_t cl[1u << CL_BITS];
	if (build(cl, CL_BITS, 1u << CL_BITS, lens, 19, K_CL))
		return fail(s, INFL_ECORRUPT, "invalid code lengths set");
	unsigned total = nlen + ndist;
	for (unsigned i = 0; i < total;) {
		if (s->bitcnt < 14 && (rc = refill_slow(s)) != 0)
			return rc;
		uint32_t e = cl[s->bitbuf & ((1u << CL_BITS) - 1)];
		s->bitbuf >>= e & 63;
		s->bitcnt -= e & 63;
		unsigned sym = e >> 16, rep, val = 0;
		if (sym < 16) {
			rep = 1;
			val = sym;
		} else if (sym == 16) {
			if (i == 0)
				return fail(s, INFL_ECORRUPT, "invalid bit length repeat");
			val = lens[i - 1];
			rep = 3 + getbits(s, 2, &rc);
		} else if (sym == 17) {
			rep = 3 + getbits(s, 3, &rc);
		} else {
			rep = 11 + getbits(s, 7, &rc);
		}
		if (rc)
			return rc;
		if (overran(s))
			return fail(s, INFL_ETRUNC, "truncated");
		if (rep > total - i)
			return fail(s, INFL_ECORRUPT, "invalid bit length repeat");
		memset(lens + i, (int)val, rep);
		i += rep;
	}
	if (lens[256] == 0)
		return fail(s, INFL_ECORRUPT, "invalid code -- missing end-of-block");
	if (build(s->litlen, INFL_LITLEN_BITS, INFL_LITLEN_ENOUGH, lens, nlen, K_LITLEN))
		return fail(s, INFL_ECORRUPT, "invalid literal/lengths set");
	if (build(s->dist, INFL_DIST_BITS, INFL_DIST_ENOUGH, lens + nlen, ndist, K_DIST))
		return fail(s, INFL_ECORRUPT, "invalid distances set");
	return 0;
}

/* The next block's header: 0 with s->state set for its body, or an error. */
static int block_header(struct infl *s)
{
	int rc = 0;
	unsigned h = getbits(s, 3, &rc);
	if (rc)
		return rc;
	if (overran(s))
		return fail(s, INFL_ETRUNC, "truncated");
	s->final = h & 1;
	switch (h >> 1) {
	case 0: {
		unsigned pad = s->bitcnt & 7;
		s->bitbuf >>= pad;
		s->bitcnt -= pad;
		unsigned len = getbits(s, 16, &rc);
		unsigned nlen = getbits(s, 16, &rc);
		if (rc)
			return rc;
		if (overran(s))
			return fail(s, INFL_ETRUNC, "truncated");
		if ((len ^ nlen) != 0xffff)
			return fail(s, INFL_ECORRUPT, "invalid stored block lengths");
		s->stored_left = len;
		s->state = ST_STORED;
		return 0;
	}
	case 1:
		rc = fixed_tables(s);
		break;
	case 2:
		rc = dynamic_tables(s);
		break;
	default:
		return fail(s, INFL_ECORRUPT, "invalid block type");
	}
	if (rc == 0)
		s->state = ST_HUFF;
	return rc;
}

/* ---- block bodies -------------------------------------------------------------------------- */

static int stored(struct infl *s, unsigned char **outp, unsigned char *end)
{
	unsigned char *out = *outp;
	int rc = 0;
	while (s->stored_left > 0 && out < end) {
		if (s->bitcnt >= 8) { /* whole bytes left in the bit buffer come first */
			if (s->bitcnt <= 8 * s->overrun) {
				rc = fail(s, INFL_ETRUNC, "truncated");
				break;
			}
			*out++ = (unsigned char)s->bitbuf;
			s->bitbuf >>= 8;
			s->bitcnt -= 8;
			s->stored_left--;
			continue;
		}
		if (s->in == s->in_end) {
			rc = next_piece(s);
			if (rc == 0)
				rc = fail(s, INFL_ETRUNC, "truncated");
			if (rc < 0)
				break;
			rc = 0;
		}
		size_t k = s->stored_left;
		if (k > (size_t)(end - out))
			k = (size_t)(end - out);
		if (k > (size_t)(s->in_end - s->in))
			k = (size_t)(s->in_end - s->in);
		memcpy(out, s->in, k);
		out += k;
		s->in += k;
		s->stored_left -= (unsigned)k;
	}
	*outp = out;
	if (rc == 0 && s->stored_left == 0)
		s->state = s->final ? ST_DONE : ST_HEADER;
	return rc;
}

/* A distance that passes what the output holds or the declared window. */
static int far(struct infl *s, size_t dist, size_t have)
{
	if (dist > have)
		return fail(s, INFL_ECORRUPT, "invalid distance too far back");
	return fail(s, INFL_EWINDOW, "distance past the declared window");
}

/* One symbol, exactly: 0 (go on), 1 (end of block) or an error. There is room for at least one
 * byte; a longer match than the room is cut, its rest kept in pend_len and pend_dist. */
static int slow_symbol(struct infl *s, unsigned char **outp, unsigned char *end, const unsigned char *hist_base)
{
	int rc;
	if (s->bitcnt < 48 && (rc = refill_slow(s)) != 0)
		return rc;
	uint32_t e = s->litlen[s->bitbuf & LL_MASK];
	if ((e & (E_EXC | E_SUB)) == (E_EXC | E_SUB)) {
		s->bitbuf >>= e & 63;
		s->bitcnt -= e & 63;
		e = s->litlen[(e >> 16) + (s->bitbuf & ((1u << ((e >> 8) & 15)) - 1))];
	}
	unsigned n = e & 63;
	uint32_t extra = (uint32_t)((s->bitbuf & (((uint64_t)1 << n) - 1)) >> ((e >> 8) & 15));
	s->bitbuf >>= n;
	s->bitcnt -= n;
	if (overran(s))
		return fail(s, INFL_ETRUNC, "truncated");
	if (e & E_LIT) {
		*(*outp)++ = (unsigned char)(e >> 16);
		return 0;
	}
	if (e & E_EXC) {
		if (e & E_EOB)
			return 1;
		return fail(s, INFL_ECORRUPT, "invalid literal/length code");
	}
	unsigned len = (e >> 16) + extra;
	e = s->dist[s->bitbuf & D_MASK];
	if ((e & (E_EXC | E_SUB)) == (E_EXC | E_SUB)) {
		s->bitbuf >>= e & 63;
		s->bitcnt -= e & 63;
		e = s->dist[(e >> 16) + (s->bitbuf & ((1u << ((e >> 8) & 15)) - 1))];
	}
	n = e & 63;
	extra = (uint32_t)((s->bitbuf & (((uint64_t)1 << n) - 1)) >> ((e >> 8) & 15));
	s->bitbuf >>= n;
	s->bitcnt -= n;
	if (overran(s))
		return fail(s, INFL_ETRUNC, "truncated");
	if (e & E_EXC)
		return fail(s, INFL_ECORRUPT, "invalid distance code");
	unsigned dist = (e >> 16) + extra;
	unsigned char *out = *outp;
	size_t have = (size_t)(out - hist_base);
	if (dist > have || dist > s->wsize)
		return far(s, dist, have);
	size_t k = len;
	if (k > (size_t)(end - out))
		k = (size_t)(end - out);
	for (size_t i = 0; i < k; i++, out++)
		*out = out[-(ptrdiff_t)dist];
	s->pend_len = len - (unsigned)k;
	s->pend_dist = dist;
	*outp = out;
	return 0;
}

/* A Huffman block's symbols until the output is full (0), the block ends (1) or an error. */
static int huffman(struct infl *s, unsigned char **outp, unsigned char *end, const unsigned char *hist_base)
{
	const uint32_t *restrict ll = s->litlen, *restrict dt = s->dist;
	const size_t wsize = s->wsize;
	unsigned char *out = *outp;
	int rc = 0;
	/* the rest of a match the previous call's output cut */
	for (; s->pend_len > 0 && out < end; s->pend_len--, out++)
		*out = out[-(ptrdiff_t)s->pend_dist];
	while (out < end) {
		uint64_t bitbuf = s->bitbuf;
		unsigned bitcnt = s->bitcnt;
		const unsigned char *in = s->in, *in_end = s->in_end;
/* In the fast loop only bitcnt's low 6 bits count: an entry is taken off it whole (its low
 * 6 bits are what it consumes), which saves masking it */
#define REFILL()                                               \
	do {                                                   \
		bitbuf |= load64(in) << (bitcnt & 63);         \
		in += (~bitcnt & 63) >> 3;                     \
		bitcnt |= 56;                                  \
	} while (0)
#define CONSUME(e)                      \
	do {                            \
		bitbuf >>= (e) & 63;    \
		bitcnt -= (e);          \
	} while (0)
#define EXTRA(e) ((unsigned)((bitbuf & (((uint64_t)1 << ((e) & 63)) - 1)) >> (((e) >> 8) & 15)))
		while (likely(in_end - in >= IN_MARGIN && end - out >= OUT_MARGIN)) {
			REFILL();
			uint32_t e = ll[bitbuf & LL_MASK];
			if (e & E_LIT) {
				/* after a refill, 56 bits: three literals of at most 15 */
				CONSUME(e);
				out[0] = (unsigned char)(e >> 16);
				e = ll[bitbuf & LL_MASK];
				if (e & E_LIT) {
					CONSUME(e);
					out[1] = (unsigned char)(e >> 16);
					e = ll[bitbuf & LL_MASK];
					if (e & E_LIT) {
						CONSUME(e);
						out[2] = (unsigned char)(e >> 16);
						out += 3;
						continue;
					}
					out += 2;
				} else {
					out += 1;
				}
				/* the entry stands: the bits it was looked up from were input bits */
				REFILL();
			}
			if (unlikely(e & E_EXC)) {
				if (e & E_SUB) {
					CONSUME(e);
					e = ll[(e >> 16) + (bitbuf & ((1u << ((e >> 8) & 15)) - 1))];
					if (e & E_LIT) {
						CONSUME(e);
						*out++ = (unsigned char)(e >> 16);
						continue;
					}
				}
				if (e & E_EXC) {
					if (e & E_EOB) {
						CONSUME(e);
						rc = 1;
					} else {
						rc = fail(s, INFL_ECORRUPT, "invalid literal/length code");
					}
					break;
				}
			}
			/* a match: at most 15 + 5 bits of length, 15 + 13 of distance */
			unsigned len = (e >> 16) + EXTRA(e);
			CONSUME(e);
			e = dt[bitbuf & D_MASK];
			if (unlikely(e & E_EXC)) {
				if (e & E_SUB) {
					CONSUME(e);
					e = dt[(e >> 16) + (bitbuf & ((1u << ((e >> 8) & 15)) - 1))];
				}
				if (e & E_EXC) {
					rc = fail(s, INFL_ECORRUPT, "invalid distance code");
					break;
				}
			}
			size_t dist = (e >> 16) + EXTRA(e);
			CONSUME(e);
			size_t have = (size_t)(out - hist_base);
			if (unlikely(dist > have || dist > wsize)) {
				rc = far(s, dist, have);
				break;
			}
			const unsigned char *src = out - dist;
			unsigned char *stop = out + len;
			if (likely(dist >= 16)) {
				do {
					unsigned char v[16];
					memcpy(v, src, 16);
					memcpy(out, v, 16);
					out += 16;
					src += 16;
				} while (out < stop);
			} else if (dist >= 8) {
				do {
					uint64_t v;
					memcpy(&v, src, 8);
					memcpy(out, &v, 8);
					out += 8;
					src += 8;
				} while (out < stop);
			} else if (dist == 1) {
				uint64_t v = 0x0101010101010101ull * *src;
				do {
					memcpy(out, &v, 8);
					out += 8;
				} while (out < stop);
			} else {
				do
					*out++ = *src++;
				while (out < stop);
			}
			out = stop;
		}
#undef REFILL
#undef CONSUME
#undef EXTRA
		s->bitbuf = bitbuf;
		s->bitcnt = bitcnt & 63;
		s->in = in;
		if (rc || out >= end)
			break;
		/* near the end of the input piece or of the output: one symbol exactly */
		rc = slow_symbol(s, &out, end, hist_base);
		if (rc)
			break;
	}
	*outp = out;
	if (rc == 1)
		s->state = s->final ? ST_DONE : ST_HEADER;
	return rc < 0 ? rc : 0;
}

/* ---- the calls ----------------------------------------------------------------------------- */

void infl_init(struct infl *s, unsigned window_bits, infl_input next_in, void *ctx)
{
	s->bitbuf = 0;
	s->bitcnt = s->overrun = 0;
	s->in = s->in_end = no_input;
	s->next_in = next_in;
	s->ctx = ctx;
	s->in_over = 0;
	s->prev_end = NULL;
	s->hist = 0;
	s->total_out = 0;
	infl_window(s, window_bits);
	s->state = ST_HEADER;
	s->final = 0;
	s->stored_left = s->pend_len = s->pend_dist = 0;
	s->err = 0;
	s->msg = NULL;
}

void infl_window(struct infl *s, unsigned window_bits)
{
	if (window_bits < 8 || window_bits > 15)
		window_bits = 15;
	s->wsize = (size_t)1 << window_bits;
}

int infl_read(struct infl *s, unsigned char *dst, size_t n, size_t *got)
{
	*got = 0;
	if (s->state == ST_FAILED)
		return s->err;
	if (n == 0)
		return s->state == ST_DONE ? INFL_END : 0;
	if (dst != s->prev_end && s->hist > 0)
		memmove(dst - s->hist, s->prev_end - s->hist, s->hist);
	const unsigned char *hist_base = dst - s->hist;
	unsigned char *out = dst, *end = dst + n;
	int rc = 0;
	while (rc == 0 && out < end && s->state != ST_DONE) {
		switch (s->state) {
		case ST_HEADER:
			rc = block_header(s);
			break;
		case ST_STORED:
			rc = stored(s, &out, end);
			break;
		default:
			rc = huffman(s, &out, end, hist_base);
			break;
		}
	}
	size_t have = (size_t)(out - hist_base);
	s->hist = have < INFL_HISTORY ? have : INFL_HISTORY;
	s->prev_end = out;
	s->total_out += (uint64_t)(out - dst);
	*got = (size_t)(out - dst);
	if (rc)
		return rc;
	return s->state == ST_DONE ? INFL_END : 0;
}

int infl_bytes(struct infl *s, unsigned char *dst, size_t n)
{
	unsigned pad = s->bitcnt & 7;
	s->bitbuf >>= pad;
	s->bitcnt -= pad;
	for (size_t i = 0; i < n; i++) {
		if (s->bitcnt >= 8) {
			if (s->bitcnt <= 8 * s->overrun)
				return INFL_ETRUNC;
			dst[i] = (unsigned char)s->bitbuf;
			s->bitbuf >>= 8;
			s->bitcnt -= 8;
			continue;
		}
		if (s->in == s->in_end) {
			int rc = next_piece(s);
			if (rc < 0)
				return rc;
			if (rc == 0)
				return INFL_ETRUNC;
		}
		dst[i] = *s->in++;
	}
	return 0;
}

int infl_input_left(struct infl *s)
{
	unsigned pad = s->bitcnt & 7;
	s->bitbuf >>= pad;
	s->bitcnt -= pad;
	if (s->bitcnt > 8 * s->overrun || s->in < s->in_end)
		return 1;
	return next_piece(s);
}
