/* deflate.c: the DEFLATE encoder behind deflate.h, written from RFC 1951. It owns the
 * tokens (literals, and runs of the byte before as matches at distance 1, found the same way
 * when counting and when writing), the Huffman code of a block (lengths from the counts by the
 * two-queue method, limited to DEFL_MAXBITS by the JPEG standard's adjustment of the length
 * counts, then canonical codes), the block header (code lengths run-length coded with their
 * own code), the bit writer (a 64-bit buffer stored 8 bytes at a time), Adler-32 and CRC-32. */
#include "img/deflate.h"

#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#define MIN_RUN 16       /* a run shorter than this stays literals: a length code and its
			  * distance cost about what a few of the commonest literals do */
#define MAX_MATCH 258
#define STORED_MAX 65535u
#define EOB 256
#define NCL 19           /* the code-length alphabet */
#define CL_MAXBITS 7

/* ---- bits ---------------------------------------------------------------------------------- */

static inline void put(struct defl *d, uint64_t v, unsigned n)
{
	d->bits |= v << d->nbits;
	d->nbits += n;
}

/* Stores the whole bytes of the buffer (nbits <= 63 on entry; at most 7 left). Writes 8
 * bytes at out. */
static inline void flush(struct defl *d)
{
	memcpy(d->out, &d->bits, 8);
	unsigned k = d->nbits >> 3;
	d->out += k;
	d->bits >>= 8 * k;
	d->nbits &= 7;
}

static void align(struct defl *d)
{
	d->nbits = (d->nbits + 7) & ~7u;
	flush(d);
}

void defl_start(struct defl *d, unsigned char *out)
{
	d->out = out;
	d->bits = 0;
	d->nbits = 0;
}

unsigned char *defl_end(struct defl *d)
{
	return d->out + ((d->nbits + 7) >> 3);
}

size_t defl_block_bound(size_t n)
{
	/* stored: 3 header bits and the padding (with the bits pending before, two bytes at
	 * most), then per block of 65535 bytes LEN and NLEN; a dynamic block is written only when
	 * no longer than that */
	return n + 5 * (n / STORED_MAX + 1) + 2 + 8;
}

/* ---- runs ---------------------------------------------------------------------------------- */

static inline uint32_t load32(const unsigned char *p)
{
	uint32_t v;
	memcpy(&v, p, 4);
	return v;
}

/* The bytes from in[i] on equal to in[i - 1] (i >= 1). */
static size_t run_at(const unsigned char *in, size_t n, size_t i)
{
	const unsigned char b = in[i - 1];
	size_t j = i;
	uint64_t rep = 0x0101010101010101ull * b;
	while (j + 8 <= n) {
		uint64_t v;
		memcpy(&v, in + j, 8);
		uint64_t x = v ^ rep;
		if (x)
			return j - i + (size_t)(__builtin_ctzll(x) >> 3);
		j += 8;
	}
	while (j < n && in[j] == b)
		j++;
	return j - i;
}

/* Length code of a match of len (3..258): symbol, extra bits and their value. */
static const uint16_t len_base[29] = { 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31,
				       35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258 };
static const uint8_t len_extra[29] = { 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2,
				       3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0 };

static int len_code(unsigned len)
{
	int k = 28;
	while (len_base[k] > len)
		k--;
	return k;
}

/* The pieces a run of r bytes is written as: matches of 258 while more than that is left,
 * then one of what is left when at least 3, else literals. Calls piece(ctx, len) for a match
 * and lit(ctx, count) for the literals at the end. Shared by counting and writing so that the
 * two agree. */
#define RUN_PIECES(r, MATCH, LITS)                                                             \
	do {                                                                                   \
		size_t left_ = (r);                                                            \
		while (left_ >= MAX_MATCH) {                                                   \
			MATCH(MAX_MATCH);                                                      \
			left_ -= MAX_MATCH;                                                    \
		}                                                                              \
		if (left_ >= 3)                                                                \
			MATCH((unsigned)left_);                                                \
		else if (left_)                                                                \
			LITS((unsigned)left_);                                                 \
	} while (0)

void defl_count(const unsigned char *in, size_t n, uint32_t freq[DEFL_NSYM])
{
	uint32_t h[4][256];
	memset(h, 0, sizeof h);
	size_t i = 0;
	while (i + 4 <= n) {
		uint32_t w = load32(in + i);
		if (i > 0 && w == 0x01010101u * in[i - 1]) {
			size_t r = run_at(in, n, i);
			if (r >= MIN_RUN) {
				unsigned char b = in[i - 1];
#define COUNT_MATCH(len) freq[257 + len_code(len)]++
#define COUNT_LITS(k) h[0][b] += (k)
				RUN_PIECES(r, COUNT_MATCH, COUNT_LITS);
#undef COUNT_MATCH
#undef COUNT_LITS
				i += r;
				continue;
			}
		}
		h[0][w & 255]++;
		h[1][(w >> 8) & 255]++;
		h[2][(w >> 16) & 255]++;
		h[3][w >> 24]++;
		i += 4;
	}
	for (; i < n; i++)
		h[0][in[i]]++;
	for (int s = 0; s < 256; s++)
		freq[s] += h[0][s] + h[1][s] + h[2][s] + h[3][s];
}

/* ---- Huffman codes ------------------------------------------------------------------------- */

struct symf {
	uint32_t f;
	uint16_t s;
};

static int cmp_symf(const void *a, const void *b)
{
	const struct symf *x = a, *y = b;
	if (x->f != y->f)
		return x->f < y->f ? -1 : 1;
	return (int)x->s - (int)y->s;
}

/* Code lengths len[0..n) for freq[0..n) (0 for a symbol with no count), none over maxlen bits
 * (2^maxlen >= n). At least two symbols must have counts; the code is then complete. */
static void huff_lengths(const uint32_t *freq, int n, int maxlen, uint8_t *len)
{
	struct symf sf[DEFL_NSYM];
	int m = 0;
	for (int i = 0; i < n; i++)
		if (freq[i])
			sf[m++] = (struct symf){ freq[i], (uint16_t)i };
	memset(len, 0, (size_t)n);
	if (m < 2) { /* not called so (the callers add a second symbol); a code of one bit */
		if (m == 1)
			len[sf[0].s] = 1;
		return;
	}
	qsort(sf, (size_t)m, sizeof sf[0], cmp_symf);
	/* two queues: the leaves in order, and the internal nodes, made in order of weight */
	uint64_t w[2 * DEFL_NSYM];
	int parent[2 * DEFL_NSYM];
	unsigned char depth[2 * DEFL_NSYM];
	for (int i = 0; i < m; i++)
		w[i] = sf[i].f;
	int leaf = 0, node = m, made = m;
	while (made < 2 * m - 1) {
		int pick[2];
		for (int k = 0; k < 2; k++) {
			if (leaf < m && (node >= made || w[leaf] <= w[node]))
				pick[k] = leaf++;
			else
				pick[k] = node++;
		}
		w[made] = w[pick[0]] + w[pick[1]];
		parent[pick[0]] = parent[pick[1]] = made;
		made++;
	}
	/* depths from the root down (a parent comes after its children); capped at 255 */
	int count[256];
	memset(count, 0, sizeof count);
	depth[2 * m - 2] = 0;
	for (int k = 2 * m - 3; k >= 0; k--) {
		int dk = depth[parent[k]] + 1;
		depth[k] = (unsigned char)(dk < 255 ? dk : 255);
	}
	int deepest = 0;
	for (int i = 0; i < m; i++) {
		count[depth[i]]++;
		deepest = depth[i] > deepest ? depth[i] : deepest;
	}
	/* the length limit (ITU T.81 K.3's adjustment, which keeps the Kraft sum at 1): two
	 * codes of the deepest length become one a level up, and a shorter code becomes two one
	 * level longer */
	for (int i = deepest; i > maxlen; i--) {
		while (count[i] > 0) {
			int j = i - 2;
			while (count[j] == 0)
				j--;
			count[i] -= 2;
			count[i - 1]++;
			count[j + 1] += 2;
			count[j]--;
		}
	}
	/* the commonest symbols (the end of sf) get the shortest codes */
	int at = m - 1;
	for (int l = 1; l <= maxlen; l++)
		for (int k = 0; k < count[l]; k++)
			len[sf[at--].s] = (uint8_t)l;
}

/* Canonical codes (RFC 1951 3.2.2), bit-reversed for the LSB-first stream. */
static void huff_codes(const uint8_t *len, int n, uint16_t *code)
{
	unsigned bl[16] = { 0 }, next[16];
	for (int i = 0; i < n; i++)
		bl[len[i]]++;
	bl[0] = 0;
	unsigned c = 0;
	for (int b = 1; b < 16; b++) {
		c = (c + bl[b - 1]) << 1;
		next[b] = c;
	}
	for (int i = 0; i < n; i++) {
		if (!len[i]) {
			code[i] = 0;
			continue;
		}
		unsigned v = next[len[i]]++, r = 0;
		for (int b = 0; b < len[i]; b++)
			r |= ((v >> b) & 1u) << (len[i] - 1 - b);
		code[i] = (uint16_t)r;
	}
}

/* ---- the block header ---------------------------------------------------------------------- */

/* Code-length tokens for lens[0..n): symbols 0..18, with their extra bits' value. */
struct cltok {
	uint8_t sym, extra;
};

static int cl_tokens(const uint8_t *lens, int n, struct cltok *t)
{
	int k = 0;
	for (int i = 0; i < n;) {
		int l = lens[i], r = 1;
		while (i + r < n && lens[i + r] == l)
			r++;
		i += r;
		if (l == 0) {
			while (r >= 11) {
				int c = r < 138 ? r : 138;
				t[k++] = (struct cltok){ 18, (uint8_t)(c - 11) };
				r -= c;
			}
			if (r >= 3) {
				t[k++] = (struct cltok){ 17, (uint8_t)(r - 3) };
				r = 0;
			}
			while (r-- > 0)
				t[k++] = (struct cltok){ 0, 0 };
		} else {
			t[k++] = (struct cltok){ (uint8_t)l, 0 };
			r--;
			while (r >= 3) {
				int c = r < 6 ? r : 6;
				t[k++] = (struct cltok){ 16, (uint8_t)(c - 3) };
				r -= c;
			}
			while (r-- > 0)
				t[k++] = (struct cltok){ (uint8_t)l, 0 };
		}
	}
	return k;
}

static const uint8_t cl_extra[NCL] = { [16] = 2, [17] = 3, [18] = 7 };
static const uint8_t cl_order[NCL] = { 16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15 };

/* A dynamic block's header, laid out to be written or costed. */
struct header {
	int hlit, hdist, hclen;
	uint8_t ll_len[DEFL_NSYM], d_len[2], cl_len[NCL];
	uint16_t ll_code[DEFL_NSYM], d_code[2], cl_code[NCL];
	struct cltok tok[DEFL_NSYM + 2];
	int ntok, ntok_ll;
	uint64_t bits; /* the header's */
};

static void header_make(struct header *h, const uint32_t *freq)
{
	huff_lengths(freq, DEFL_NSYM, DEFL_MAXBITS, h->ll_len);
	huff_codes(h->ll_len, DEFL_NSYM, h->ll_code);
	/* two distance codes of one bit (distance 1 and 2; only 1 is used): a complete code, which
	 * every decoder takes, whether or not the block has a run */
	h->d_len[0] = h->d_len[1] = 1;
	h->d_code[0] = 0;
	h->d_code[1] = 1;
	h->hlit = DEFL_NSYM;
	while (h->hlit > 257 && h->ll_len[h->hlit - 1] == 0)
		h->hlit--;
	h->hdist = 2;
	h->ntok_ll = cl_tokens(h->ll_len, h->hlit, h->tok);
	h->ntok = h->ntok_ll + cl_tokens(h->d_len, h->hdist, h->tok + h->ntok_ll);
	uint32_t cf[NCL] = { 0 };
	for (int i = 0; i < h->ntok; i++)
		cf[h->tok[i].sym]++;
	/* at least two code-length symbols: the code must be complete */
	int used = 0;
	for (int i = 0; i < NCL; i++)
		used += cf[i] != 0;
	if (used < 2)
		cf[cf[0] ? 1 : 0]++;
	huff_lengths(cf, NCL, CL_MAXBITS, h->cl_len);
	huff_codes(h->cl_len, NCL, h->cl_code);
	h->hclen = NCL;
	while (h->hclen > 4 && h->cl_len[cl_order[h->hclen - 1]] == 0)
		h->hclen--;
	h->bits = 3 + 5 + 5 + 4 + 3 * (uint64_t)h->hclen;
	for (int i = 0; i < h->ntok; i++)
		h->bits += h->cl_len[h->tok[i].sym] + cl_extra[h->tok[i].sym];
}

static void header_put(struct defl *d, const struct header *h, int final)
{
	put(d, final ? 1u : 0u, 1);
	put(d, 2, 2); /* dynamic Huffman */
	put(d, (uint64_t)(h->hlit - 257), 5);
	put(d, (uint64_t)(h->hdist - 1), 5);
	put(d, (uint64_t)(h->hclen - 4), 4);
	flush(d);
	for (int i = 0; i < h->hclen; i++) {
		put(d, h->cl_len[cl_order[i]], 3);
		flush(d);
	}
	for (int i = 0; i < h->ntok; i++) {
		const struct cltok *t = &h->tok[i];
		put(d, h->cl_code[t->sym], h->cl_len[t->sym]);
		put(d, t->extra, cl_extra[t->sym]);
		flush(d);
	}
}

/* ---- blocks -------------------------------------------------------------------------------- */

#define PAIR_MIN ((size_t)1 << 17) /* a block this long pays for the pair table */
#define PAIR_SHIFT 27              /* a pair's code below, its length from this bit */
#define PAIR_CODE ((1u << PAIR_SHIFT) - 1)
_Static_assert(2 * DEFL_MAXBITS <= PAIR_SHIFT && 2 * DEFL_MAXBITS < 32, "a pair's code and length fit 32 bits");

/* pair[a | b << 8]: the codes of bytes a then b, the second above the first, and their
 * length from PAIR_SHIFT up. */
static void pair_table(const uint32_t tab[256], uint32_t *pair)
{
	for (unsigned b = 0; b < 256; b++) {
		uint32_t cb = tab[b] & 0xffff, lb = tab[b] >> 16;
		uint32_t *row = pair + (b << 8);
		for (unsigned a = 0; a < 256; a++) {
			uint32_t la = tab[a] >> 16;
			row[a] = (tab[a] & 0xffff) | cb << la | (la + lb) << PAIR_SHIFT;
		}
	}
}

static void stored(struct defl *d, const unsigned char *in, size_t n, int final)
{
	size_t at = 0;
	do {
		size_t k = n - at < STORED_MAX ? n - at : STORED_MAX;
		int last = final && at + k == n;
		put(d, last ? 1u : 0u, 1);
		put(d, 0, 2);
		align(d);
		d->out[0] = (unsigned char)k;
		d->out[1] = (unsigned char)(k >> 8);
		d->out[2] = (unsigned char)~k;
		d->out[3] = (unsigned char)(~k >> 8);
		memcpy(d->out + 4, in + at, k);
		d->out += 4 + k;
		at += k;
	} while (at < n);
}

void defl_block(struct defl *dp, const unsigned char *in, size_t n, const uint32_t *freq, int final)
{
	uint32_t f[DEFL_NSYM];
	if (freq)
		memcpy(f, freq, sizeof f);
	else {
		memset(f, 0, sizeof f);
		defl_count(in, n, f);
	}
	f[EOB] = 1;
	/* two symbols at least, so that the code is complete (one symbol alone would have a
	 * code of zero bits, which deflate has not): a literal besides */
	int used = 0;
	for (int i = 0; i < DEFL_NSYM && used < 2; i++)
		used += f[i] != 0;
	if (used < 2)
		f[f[0] ? 1 : 0] = 1;
	struct header h;
	header_make(&h, f);
	uint64_t body = 0;
	for (int s = 0; s < DEFL_NSYM; s++) {
		uint64_t per = h.ll_len[s];
		if (s > EOB)
			per += len_extra[s - 257] + 1; /* the extra bits and the distance's bit */
		body += per * f[s];
	}
	/* as stored: the header bits and padding to a byte, then LEN and NLEN per 65535 bytes */
	uint64_t stored_bits = 8 * (uint64_t)(n + 5 * (n / STORED_MAX + (n % STORED_MAX || !n ? 1 : 0))) + 8;
	if (h.bits + body > stored_bits) {
		stored(dp, in, n, final);
		return;
	}
	header_put(dp, &h, final);
	/* the writer's state in a local the output's stores cannot alias: kept in registers
	 * through the loop, not stored and loaded again after every 8 bytes written */
	struct defl st = *dp, *d = &st;
	uint32_t tab[256];
	for (int s = 0; s < 256; s++)
		tab[s] = h.ll_code[s] | (uint32_t)h.ll_len[s] << 16;
	/* a big block's literals go two at a time through a table of byte pairs (codes of up to
	 * 2 x DEFL_MAXBITS bits and their length above them), two pairs a store */
	uint32_t *pair = n >= PAIR_MIN ? malloc(sizeof(uint32_t) << 16) : NULL;
	if (pair)
		pair_table(tab, pair);
	size_t i = 0;
	while (i + 4 <= n) {
		uint32_t w = load32(in + i);
		if (i > 0 && w == 0x01010101u * in[i - 1]) {
			size_t r = run_at(in, n, i);
			if (r >= MIN_RUN) {
				uint32_t lit = tab[in[i - 1]];
#define PUT_MATCH(len)                                                                          \
	do {                                                                                   \
		int k_ = len_code(len);                                                        \
		put(d, h.ll_code[257 + k_], h.ll_len[257 + k_]);                               \
		put(d, (len) - len_base[k_], len_extra[k_]);                                   \
		put(d, h.d_code[0], h.d_len[0]);                                               \
		flush(d);                                                                      \
	} while (0)
#define PUT_LITS(k)                                                                             \
	do {                                                                                   \
		for (unsigned q_ = 0; q_ < (k); q_++) {                                        \
			put(d, lit & 0xffff, lit >> 16);                                       \
			flush(d);                                                              \
		}                                                                              \
	} while (0)
				RUN_PIECES(r, PUT_MATCH, PUT_LITS);
#undef PUT_MATCH
#undef PUT_LITS
				i += r;
				continue;
			}
		}
		if (pair) {
			uint32_t p0 = pair[w & 0xffff], p1 = pair[w >> 16];
			uint64_t v = (p0 & PAIR_CODE) | (uint64_t)(p1 & PAIR_CODE) << (p0 >> PAIR_SHIFT);
			unsigned nb = (p0 >> PAIR_SHIFT) + (p1 >> PAIR_SHIFT);
			/* the next 4 bytes in the same store when they start no run (what the
			 * loop's next turn would find) and all 8 codes fit the buffer beside the
			 * 7 bits a flush may leave, short of 64 (flush shifts by the bytes
			 * stored): one dependent shift and store every 8 bytes, the same bits */
			if (i + 8 <= n) {
				uint32_t w2 = load32(in + i + 4);
				if (w2 != 0x01010101u * in[i + 3]) {
					uint32_t p2 = pair[w2 & 0xffff], p3 = pair[w2 >> 16];
					unsigned n2 = (p2 >> PAIR_SHIFT) + (p3 >> PAIR_SHIFT);
					if (nb + n2 <= 56) {
						uint64_t v2 = (p2 & PAIR_CODE) |
							      (uint64_t)(p3 & PAIR_CODE) << (p2 >> PAIR_SHIFT);
						put(d, v | v2 << nb, nb + n2);
						flush(d);
						i += 8;
						continue;
					}
				}
			}
			put(d, v, nb);
			flush(d);
			i += 4;
			continue;
		}
		uint32_t e0 = tab[w & 255], e1 = tab[(w >> 8) & 255], e2 = tab[(w >> 16) & 255],
			 e3 = tab[w >> 24];
		uint64_t v = e0 & 0xffff;
		unsigned nb = e0 >> 16;
		v |= (uint64_t)(e1 & 0xffff) << nb;
		nb += e1 >> 16;
		v |= (uint64_t)(e2 & 0xffff) << nb;
		nb += e2 >> 16;
		v |= (uint64_t)(e3 & 0xffff) << nb;
		nb += e3 >> 16;
		put(d, v, nb);
		flush(d);
		i += 4;
	}
	free(pair);
	for (; i < n; i++) {
		put(d, tab[in[i]] & 0xffff, tab[in[i]] >> 16);
		flush(d);
	}
	put(d, h.ll_code[EOB], h.ll_len[EOB]);
	if (final)
		align(d);
	else
		flush(d);
	*dp = st;
}

void defl_sync(struct defl *d)
{
	put(d, 0, 3); /* not final, stored */
	align(d);
	memset(d->out, 0, 2);
	d->out[2] = d->out[3] = 0xff;
	d->out += 4;
}

/* ---- Adler-32 ------------------------------------------------------------------------------ */

#define ADLER_MOD 65521u
#define ADLER_LANES 32
#define ADLER_CHUNKS 160 /* chunks of 32 bytes before the lanes' sums must be reduced */

/* The tail of fewer than 32 bytes, and the whole on a CPU without AVX2: s1, s2 as zlib keeps
 * them, reduced at the end (n < 32 * ADLER_CHUNKS between reductions, as zlib's NMAX). */
static uint32_t adler_portable(uint64_t s1, uint64_t s2, const unsigned char *p, size_t n)
{
	while (n >= ADLER_LANES) {
		size_t k = n / ADLER_LANES;
		k = k < ADLER_CHUNKS ? k : ADLER_CHUNKS;
		/* a[j]: the sum of lane j's bytes; c[j]: the sum over chunks of a[j] before each */
		uint32_t a[ADLER_LANES] = { 0 }, c[ADLER_LANES] = { 0 };
		for (size_t q = 0; q < k; q++) {
			const unsigned char *b = p + q * ADLER_LANES;
			for (int j = 0; j < ADLER_LANES; j++) {
				c[j] += a[j];
				a[j] += b[j];
			}
		}
		/* over m = 32k bytes: s2 += m s1 + sum (m - i) b_i, where byte i = 32q + j has
		 * weight 32 (k - q) - j */
		uint64_t sa = 0, sc = 0, sj = 0;
		for (int j = 0; j < ADLER_LANES; j++) {
			sa += a[j];
			sc += c[j];
			sj += (uint64_t)j * a[j];
		}
		size_t m = k * ADLER_LANES;
		s2 += (uint64_t)m * s1 + ADLER_LANES * (sc + sa) - sj;
		s1 += sa;
		s1 %= ADLER_MOD;
		s2 %= ADLER_MOD;
		p += m;
		n -= m;
	}
	for (size_t i = 0; i < n; i++) {
		s1 += p[i];
		s2 += s1;
	}
	s1 %= ADLER_MOD;
	s2 %= ADLER_MOD;
	return (uint32_t)(s2 << 16 | s1);
}

#if defined(__x86_64__) && (defined(__clang__) || __GNUC__ >= 6)
#include <immintrin.h>
#define DEFL_X86 1

/* The same in AVX2, 32 bytes a step: the bytes' sums (vpsadbw) into s1's lanes, the sum of
 * s1's lanes before each step into ps (each step's s1 counts 32 times in s2), and the bytes
 * weighted 32 down to 1 (vpmaddubsw, vpmaddwd) into s2's; reduced every ADLER_CHUNKS steps.
 * The tail through adler_portable. */
__attribute__((target("avx2"))) static uint32_t adler_avx2(uint64_t s1, uint64_t s2, const unsigned char *p,
							     size_t n)
{
	const __m256i w = _mm256_setr_epi8(32, 31, 30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15,
					   14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1);
	const __m256i ones = _mm256_set1_epi16(1), zero = _mm256_setzero_si256();
	while (n >= ADLER_LANES) {
		size_t k = n / ADLER_LANES;
		k = k < ADLER_CHUNKS ? k : ADLER_CHUNKS;
		__m256i vs1 = zero, vps = zero, vs2 = zero;
		for (size_t q = 0; q < k; q++) {
			__m256i b = _mm256_loadu_si256((const __m256i *)(p + q * ADLER_LANES));
			vps = _mm256_add_epi32(vps, vs1);
			vs1 = _mm256_add_epi32(vs1, _mm256_sad_epu8(b, zero));
			vs2 = _mm256_add_epi32(vs2, _mm256_madd_epi16(_mm256_maddubs_epi16(b, w), ones));
		}
		uint32_t a1[8], aps[8], a2[8];
		_mm256_storeu_si256((__m256i *)a1, vs1);
		_mm256_storeu_si256((__m256i *)aps, vps);
		_mm256_storeu_si256((__m256i *)a2, vs2);
		uint64_t t1 = 0, tps = 0, t2 = 0;
		for (int j = 0; j < 8; j++) {
			t1 += a1[j];
			tps += aps[j];
			t2 += a2[j];
		}
		size_t m = k * ADLER_LANES;
		s2 += (uint64_t)m * s1 + ADLER_LANES * tps + t2;
		s1 += t1;
		s1 %= ADLER_MOD;
		s2 %= ADLER_MOD;
		p += m;
		n -= m;
	}
	return adler_portable(s1, s2, p, n);
}
#endif

uint32_t defl_adler32(uint32_t adler, const unsigned char *p, size_t n)
{
	uint64_t s1 = adler & 0xffff, s2 = adler >> 16;
#ifdef DEFL_X86
	if (__builtin_cpu_supports("avx2"))
		return adler_avx2(s1, s2, p, n);
#endif
	return adler_portable(s1, s2, p, n);
}

/* ---- CRC-32 -------------------------------------------------------------------------------- */

#ifdef DEFL_X86
/* Folding (Intel's "Fast CRC Computation for Generic Polynomials Using PCLMULQDQ"): the
 * message in 16-byte lanes, four at a time, each lane carried 512 bits on by two carry-less
 * products with x^(512+64-1), x^(512-1) mod P reflected (k1, k2), then the four into one
 * 128 bits at a time (k3, k4). The 16 bytes left are congruent to the message so far: their
 * CRC from a zero register, then the tail, through zlib's table. The initial CRC goes into
 * the first lane as zlib's register would (inverted). */
__attribute__((target("pclmul,sse4.1"))) static __m128i crc_fold(__m128i x, __m128i k, __m128i next)
{
	return _mm_xor_si128(_mm_xor_si128(_mm_clmulepi64_si128(x, k, 0x00), _mm_clmulepi64_si128(x, k, 0x11)),
			     next);
}

__attribute__((target("pclmul,sse4.1"))) static uint32_t crc_clmul(uint32_t crc, const unsigned char *p, size_t n)
{
	const __m128i k12 = _mm_set_epi64x(0x1c6e41596ll, 0x154442bd4ll), k34 = _mm_set_epi64x(0x0ccaa009ell, 0x1751997d0ll);
	__m128i x0 = _mm_xor_si128(_mm_loadu_si128((const __m128i *)p), _mm_cvtsi32_si128((int)~crc));
	__m128i x1 = _mm_loadu_si128((const __m128i *)(p + 16)), x2 = _mm_loadu_si128((const __m128i *)(p + 32)),
		x3 = _mm_loadu_si128((const __m128i *)(p + 48));
	p += 64;
	n -= 64;
	for (; n >= 64; p += 64, n -= 64) {
		x0 = crc_fold(x0, k12, _mm_loadu_si128((const __m128i *)p));
		x1 = crc_fold(x1, k12, _mm_loadu_si128((const __m128i *)(p + 16)));
		x2 = crc_fold(x2, k12, _mm_loadu_si128((const __m128i *)(p + 32)));
		x3 = crc_fold(x3, k12, _mm_loadu_si128((const __m128i *)(p + 48)));
	}
	x0 = crc_fold(x0, k34, x1);
	x0 = crc_fold(x0, k34, x2);
	x0 = crc_fold(x0, k34, x3);
	for (; n >= 16; p += 16, n -= 16)
		x0 = crc_fold(x0, k34, _mm_loadu_si128((const __m128i *)p));
	unsigned char rest[16];
	_mm_storeu_si128((__m128i *)rest, x0);
	uint32_t c = (uint32_t)crc32(0xffffffffu, rest, 16); /* zlib inverts: a zero register */
	return (uint32_t)crc32_z(c, p, n);
}
#endif

uint32_t defl_crc32(uint32_t crc, const unsigned char *p, size_t n)
{
#ifdef DEFL_X86
	if (n >= 64 && __builtin_cpu_supports("pclmul") && __builtin_cpu_supports("sse4.1"))
		return crc_clmul(crc, p, n);
#endif
	return (uint32_t)crc32_z(crc, p, n);
}
