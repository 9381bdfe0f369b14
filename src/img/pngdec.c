/* pngdec.c: the PNG decoder behind pngdec.h, written from the PNG specification. It owns
 * chunk parsing (every CRC checked), the zlib stream (its header and Adler-32 checked here, the
 * deflate data decoded by our inflate.h straight from the IDAT chunks where they lie in the
 * file), unfiltering and the conversion to struct img's layout. The work is cut into bands of
 * rows: one thread inflates band after band into a small ring while another checks the IDAT
 * CRCs, the Adler-32, unfilters and converts the bands before it, so inflate alone is on the
 * critical path; small images take the same path on one thread. zlib gives crc32 and
 * adler32. */
#include "img/pngdec.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#if defined(__SSE2__) && defined(__x86_64__)
#define PNGDEC_SSE2 1
#include <emmintrin.h>
#endif

#include "base/alloc.h"
#include "base/flow.h"
#include "img/inflate.h"

#define BAND_BYTES (256u << 10)   /* filtered bytes per band, about */
#define RING_BANDS 8              /* bands in flight when threaded: about 2 MB */
#define THREAD_MIN_BYTES (4u << 20) /* threads 0: two threads from this many filtered bytes */
#define DIM_MAX 1000000u          /* libpng's default width and height limit */

static const unsigned char png_sig[8] = { 0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n' };

static uint32_t rd32(const unsigned char *p)
{
	return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}

/* ---- chunks -------------------------------------------------------------------------------- */

struct chunk {
	uint32_t len;
	char type[5];
	const unsigned char *data;
	size_t next;          /* offset of the chunk after this one */
};

/* One decode. The producer (inflate) fills ring bands, the consumer (unfilter, convert)
 * empties them; in one-thread mode the producer calls the consumer itself. */
struct dec {
	const unsigned char *buf;
	size_t len;           /* the file's length: announced while it arrives, then final */
	struct sw_flow *flow; /* the file arriving (NULL: all there) */
	size_t seen;          /* bytes known to have arrived */
	int slot;             /* the flow's reader slot: bytes given back behind the decode */
	_Atomic size_t in_use; /* the IDAT chunk inflate reads from (the producer's) */
	const char *name;
	struct sw_err *err;   /* the producer's; the consumer reports through cerr */
	/* the image */
	uint32_t w, h;
	int depth, ctype, cin, cout, bgr;
	size_t bpp;           /* bytes per whole pixel in the file (1..8) */
	size_t rowbytes;      /* a row's samples in the file, without the filter byte */
	size_t stride;        /* rowbytes + 1 */
	size_t outrow;        /* a row of out, in bytes */
	unsigned char *out;   /* the whole image, or (with a sink) one band */
	pngdec_sink sink;     /* NULL: rows go to out at their place */
	void *sink_ctx;
	/* the IDAT stream */
	size_t pos;           /* the next chunk's offset */
	size_t crc_pos;       /* the first IDAT chunk whose CRC is not checked yet */
	struct infl *inf;     /* reads the IDAT chunks' data through idat_input */
	int inf_end;          /* the deflate stream has ended */
	/* bands */
	int rows_per_band, nbands, ring;
	unsigned char *mem;   /* INFL_HISTORY bytes, then the ring of bands: */
	unsigned char *bands; /* ring * rows_per_band * stride */
	unsigned char *prev;  /* the unfiltered row above (zeros above row 0), SLACK more */
	unsigned char *cur;   /* the row being unfiltered, SLACK more */
	uLong adler;          /* of the filtered bytes, kept by the consumer */
	/* the threaded handoff */
	int threaded;
	pthread_mutex_t lock;
	pthread_cond_t cond;
	int produced, consumed; /* bands */
	size_t fed[RING_BANDS]; /* per ring slot: pos when its band was inflated */
	int stop;             /* producer failed or finished early: the consumer stops */
	int cfail;            /* the consumer failed: the producer stops */
	struct sw_err cerr;
};

static int is_letter(char ch)
{
	return (ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z');
}

/* 1 when the type is four letters (chunk_at turns anything else into '?', for messages). */
static int is_letters(const char *t)
{
	for (int i = 0; i < 4; i++)
		if (!is_letter(t[i]))
			return 0;
	return 1;
}

/* Makes sure the file's bytes up to end have arrived, waiting for them while it downloads.
 * A file that ended short of end is that long: d->len says so. Bytes past d->len are never
 * read, so this is the decode's only wait. */
static void ensure(struct dec *d, size_t end)
{
	if (!d->flow || end <= d->seen)
		return;
	size_t n = sw_flow_wait(d->flow, end, NULL);
	d->seen = n;
	if (n < end && n < d->len)
		d->len = n;
}

/* Reads the chunk at off: 0, or -1 with err (truncated, length out of range). */
static int chunk_at(struct dec *d, size_t off, struct chunk *c)
{
	ensure(d, off + 12);
	if (off > d->len || d->len - off < 12)
		return sw_err_set(d->err, "%s: truncated PNG (chunk header at byte %zu of %zu)", d->name, off,
				  d->len);
	const unsigned char *p = d->buf + off;
	c->len = rd32(p);
	if (c->len > 0x7fffffffu)
		return sw_err_set(d->err, "%s: bad PNG chunk length %u at byte %zu", d->name, c->len, off);
	for (int i = 0; i < 4; i++)
		c->type[i] = is_letter((char)p[4 + i]) ? (char)p[4 + i] : '?';
	c->type[4] = 0;
	ensure(d, off + 12 + (size_t)c->len);
	if (d->len - off - 12 < c->len)
		return sw_err_set(d->err, "%s: truncated PNG (%s chunk at byte %zu needs %u bytes, %zu left)",
				  d->name, c->type, off, c->len, d->len - off - 12);
	c->data = p + 8;
	c->next = off + 12 + c->len;
	return 0;
}

/* 1 when the chunk's CRC (over its type and data) holds. */
static int crc_holds(const struct chunk *c)
{
	uLong crc = crc32(0L, c->data - 4, 4);
	crc = crc32(crc, c->data, c->len);
	return (uint32_t)crc == rd32(c->data + c->len);
}

static int decline(struct dec *d, const char *why)
{
	sw_err_set(d->err, "%s: PNG left to OpenCV: %s", d->name, why);
	return PNGDEC_DECLINED;
}

/* A chunk that is neither IHDR, IDAT nor IEND: ancillary chunks are skipped after their CRC
 * is checked; anything libpng would treat specially (a palette, tRNS, an unknown critical
 * chunk, a bad CRC it may only warn about) is left to it. */
static int other_chunk(struct dec *d, const struct chunk *c, int crc_ok)
{
	if (!is_letters(c->type))
		return decline(d, "a chunk type that is not four letters");
	if (!strcmp(c->type, "tRNS"))
		return decline(d, "tRNS chunk");
	if (!strcmp(c->type, "PLTE"))
		return decline(d, "PLTE chunk");
	if (c->type[0] >= 'A' && c->type[0] <= 'Z')
		return decline(d, "an unknown critical chunk");
	if (!crc_ok)
		return decline(d, "an ancillary chunk with a bad CRC");
	return 0;
}

static int parse_ihdr(struct dec *d, const struct chunk *c, int crc_ok)
{
	if (strcmp(c->type, "IHDR") || c->len != 13)
		return sw_err_set(d->err, "%s: PNG does not start with an IHDR chunk", d->name);
	if (!crc_ok)
		return sw_err_set(d->err, "%s: PNG IHDR chunk has a bad CRC", d->name);
	const unsigned char *p = c->data;
	d->w = rd32(p);
	d->h = rd32(p + 4);
	d->depth = p[8];
	d->ctype = p[9];
	int comp = p[10], filt = p[11], lace = p[12];
	if (d->w == 0 || d->h == 0 || d->w > 0x7fffffffu || d->h > 0x7fffffffu)
		return sw_err_set(d->err, "%s: bad PNG dimensions %ux%u", d->name, d->w, d->h);
	if (d->w > DIM_MAX || d->h > DIM_MAX || (uint64_t)d->w * d->h > IMG_MAX_PIXELS)
		return sw_err_set(d->err, "%s: image too large (%ux%u)", d->name, d->w, d->h);
	int valid;
	switch (d->ctype) {
	case 0: valid = d->depth == 1 || d->depth == 2 || d->depth == 4 || d->depth == 8 || d->depth == 16; break;
	case 3: valid = d->depth == 1 || d->depth == 2 || d->depth == 4 || d->depth == 8; break;
	case 2: case 4: case 6: valid = d->depth == 8 || d->depth == 16; break;
	default: valid = 0;
	}
	if (!valid || comp != 0 || filt != 0 || lace > 1)
		return sw_err_set(d->err, "%s: bad PNG header (bit depth %d, colour type %d, methods %d/%d/%d)",
				  d->name, d->depth, d->ctype, comp, filt, lace);
	if (d->ctype == 3)
		return decline(d, "palette image");
	if (d->depth < 8)
		return decline(d, "fewer than 8 bits per sample");
	if (lace)
		return decline(d, "interlaced");
	static const int chans[7] = { 1, 0, 3, 0, 2, 0, 4 };
	d->cin = chans[d->ctype];
	d->cout = d->ctype == 4 ? 4 : d->cin; /* OpenCV spreads gray+alpha to G, G, G, A */
	d->bpp = (size_t)d->cin * (size_t)(d->depth / 8);
	d->rowbytes = (size_t)d->w * d->bpp;
	d->stride = d->rowbytes + 1;
	d->outrow = (size_t)d->w * (size_t)d->cout * (size_t)(d->depth / 8);
	return 0;
}

/* ---- the zlib stream ----------------------------------------------------------------------- */

/* Steps to the next IDAT chunk: 1 with its data, 0 when the IDAT run is over (d->pos then
 * names the chunk after it), -1 with err. inflate's input (infl_input): it reads the chunks'
 * data where they lie, hopping over the 12 bytes between them; their CRCs are checked on the
 * consumer's side (check_idat_crcs). */
static int idat_input(void *ctx, const unsigned char **p, size_t *n)
{
	struct dec *d = ctx;
	struct chunk c;
	if (chunk_at(d, d->pos, &c))
		return -1;
	if (strcmp(c.type, "IDAT"))
		return 0;
	atomic_store_explicit(&d->in_use, d->pos, memory_order_release);
	d->pos = c.next;
	*p = c.data;
	*n = c.len;
	return 1;
}

/* Checks the CRCs of the IDAT chunks from d->crc_pos up to (not including) offset upto,
 * which the producer has walked (so their bounds hold). The IDAT CRCs are checked here, off
 * the inflate thread, a band behind it: inflating a corrupt chunk first is harmless, and no
 * decode succeeds before every CRC is checked. Returns 0, or -1 with err. */
static int check_idat_crcs(struct dec *d, size_t upto, struct sw_err *err)
{
	while (d->crc_pos < upto) {
		struct chunk c;
		const unsigned char *p = d->buf + d->crc_pos;
		c.len = rd32(p);
		c.data = p + 8;
		if (!crc_holds(&c))
			return sw_err_set(err, "%s: PNG IDAT chunk at byte %zu has a bad CRC", d->name, d->crc_pos);
		d->crc_pos += 12 + (size_t)c.len;
	}
	return 0;
}

/* An inflate failure as the decode's result: -1 with err, or PNGDEC_DECLINED for a distance
 * past the window the zlib header declares (zlib refuses some of those and not others,
 * depending on how its output is handed out: OpenCV's libpng decides). */
static int infl_failed(struct dec *d, int rc, const char *what)
{
	switch (rc) {
	case INFL_ESOURCE:
		return -1; /* idat_input set err */
	case INFL_ETRUNC:
		return sw_err_set(d->err, "%s: truncated PNG image data%s", d->name, what);
	case INFL_EWINDOW:
		return decline(d, "a deflate distance past the window its zlib header declares");
	default:
		return sw_err_set(d->err, "%s: corrupt PNG image data (%s)", d->name, d->inf->msg);
	}
}

static int zlib_start(struct dec *d)
{
	unsigned char h[2];
	infl_init(d->inf, 15, idat_input, d);
	int rc = infl_bytes(d->inf, h, 2);
	if (rc)
		return infl_failed(d, rc, " (no zlib header)");
	if ((h[0] & 15) != 8 || (h[0] >> 4) > 7 || ((unsigned)h[0] << 8 | h[1]) % 31 != 0 || (h[1] & 0x20))
		return sw_err_set(d->err, "%s: bad zlib header in PNG image data", d->name);
	infl_window(d->inf, (unsigned)(h[0] >> 4) + 8);
	return 0;
}

/* Inflates exactly n bytes into dst (a band of the ring, with the ring's rule for inflate's
 * history: the band before it in memory, or INFL_HISTORY bytes in front of the ring): 0, -1
 * with err, or PNGDEC_DECLINED. */
static int inflate_n(struct dec *d, unsigned char *dst, size_t n)
{
	size_t got;
	int rc = infl_read(d->inf, dst, n, &got);
	if (rc == INFL_END) {
		d->inf_end = 1;
		if (got < n)
			return sw_err_set(d->err, "%s: PNG image data ends early (row data missing)", d->name);
		return 0;
	}
	return rc ? infl_failed(d, rc, "") : 0;
}

/* After the last row: the deflate stream must end there, its Adler-32 follow, and the IDAT
 * run hold nothing more. Returns 0 (*want_adler set), -1 with err, or PNGDEC_DECLINED for
 * extra data libpng would only warn about. */
static int zlib_finish(struct dec *d, uLong *want_adler)
{
	if (!d->inf_end) {
		/* more blocks (empty ones, or the final one's end) may follow: room for history
		 * in front of a little spare output, which must stay empty */
		unsigned char *spare = sw_try_malloc_array(INFL_HISTORY + 64, 1);
		if (!spare)
			return sw_err_set(d->err, "%s: out of memory decoding PNG", d->name);
		size_t got;
		int rc = infl_read(d->inf, spare + INFL_HISTORY, 64, &got);
		free(spare);
		if (got > 0 && (rc == 0 || rc == INFL_END))
			return decline(d, "more image data than the image holds");
		if (rc != INFL_END)
			return infl_failed(d, rc, " (deflate stream not ended)");
		d->inf_end = 1;
	}
	unsigned char a[4];
	int rc = infl_bytes(d->inf, a, 4);
	if (rc)
		return infl_failed(d, rc, " (no Adler-32)");
	*want_adler = rd32(a);
	rc = infl_input_left(d->inf); /* only empty IDAT chunks may follow */
	if (rc < 0)
		return -1;
	if (rc > 0)
		return decline(d, "data after the zlib stream");
	return 0;
}

/* The chunks after the image data, up to IEND. */
static int tail_chunks(struct dec *d)
{
	for (;;) {
		struct chunk c;
		if (chunk_at(d, d->pos, &c))
			return -1;
		int crc_ok = crc_holds(&c);
		if (!strcmp(c.type, "IEND")) {
			if (!crc_ok)
				return sw_err_set(d->err, "%s: PNG IEND chunk has a bad CRC", d->name);
			if (c.len != 0)
				return decline(d, "IEND chunk with data");
			return 0;
		}
		if (!strcmp(c.type, "IDAT") || !strcmp(c.type, "IHDR"))
			return decline(d, "IDAT or IHDR after the image data");
		int rc = other_chunk(d, &c, crc_ok);
		if (rc)
			return rc;
		d->pos = c.next;
	}
}

/* ---- unfiltering --------------------------------------------------------------------------- */

static inline unsigned paeth(unsigned a, unsigned b, unsigned c)
{
	int p = (int)a + (int)b - (int)c;
	int pa = abs(p - (int)a), pb = abs(p - (int)b), pc = abs(p - (int)c);
	return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
}

/* Every row buffer has this much slack past its end: the vector loops read and write whole
 * 8-byte pixels. */
#define SLACK 16

static void unfilter_scalar(int f, const unsigned char *src, unsigned char *dst, const unsigned char *prev,
			    size_t n, size_t bpp)
{
	size_t i;
	switch (f) {
	case 0:
		memcpy(dst, src, n);
		break;
	case 1:
		for (i = 0; i < bpp; i++)
			dst[i] = src[i];
		for (; i < n; i++)
			dst[i] = (unsigned char)(src[i] + dst[i - bpp]);
		break;
	case 2:
		for (i = 0; i < n; i++)
			dst[i] = (unsigned char)(src[i] + prev[i]);
		break;
	case 3:
		for (i = 0; i < bpp; i++)
			dst[i] = (unsigned char)(src[i] + (prev[i] >> 1));
		for (; i < n; i++)
			dst[i] = (unsigned char)(src[i] + ((dst[i - bpp] + prev[i]) >> 1));
		break;
	case 4:
		for (i = 0; i < bpp; i++)
			dst[i] = (unsigned char)(src[i] + prev[i]);
		for (; i < n; i++)
			dst[i] = (unsigned char)(src[i] + paeth(dst[i - bpp], prev[i], prev[i - bpp]));
		break;
	}
}

#ifdef PNGDEC_SSE2
/* Sub, Average and Paeth carry from pixel to pixel: one pixel (bpp bytes, at most 8) per step
 * in a vector register, loaded and stored 8 bytes at a time (the bytes past the pixel are
 * rewritten by the next step, or land in the slack). bpp is a constant in each instance. */
static inline __attribute__((always_inline)) void unfilter_sse2(int f, const unsigned char *src,
								 unsigned char *dst,
								 const unsigned char *prev, size_t n,
								 const size_t bpp)
{
	const __m128i zero = _mm_setzero_si128();
	size_t i;
	switch (f) {
	case 0:
		memcpy(dst, src, n);
		break;
	case 1: {
		__m128i a = zero;
		for (i = 0; i < n; i += bpp) {
			a = _mm_add_epi8(a, _mm_loadl_epi64((const __m128i *)(src + i)));
			_mm_storel_epi64((__m128i *)(dst + i), a);
		}
		break;
	}
	case 2:
		for (i = 0; i < n; i += 16) {
			__m128i x = _mm_loadu_si128((const __m128i *)(src + i));
			__m128i b = _mm_loadu_si128((const __m128i *)(prev + i));
			_mm_storeu_si128((__m128i *)(dst + i), _mm_add_epi8(x, b));
		}
		break;
	case 3: {
		__m128i a = zero, one = _mm_set1_epi8(1);
		for (i = 0; i < n; i += bpp) {
			__m128i b = _mm_loadl_epi64((const __m128i *)(prev + i));
			/* floor((a + b) / 2) = rounding-up average minus the odd bit */
			__m128i avg = _mm_sub_epi8(_mm_avg_epu8(a, b), _mm_and_si128(_mm_xor_si128(a, b), one));
			a = _mm_add_epi8(_mm_loadl_epi64((const __m128i *)(src + i)), avg);
			_mm_storel_epi64((__m128i *)(dst + i), a);
		}
		break;
	}
	case 4: {
		/* 16-bit lanes: pa = |b - c|, pb = |a - c|, pc = |a + b - 2c|; only lanes below bpp
		 * matter, the others carry junk that is never stored past the row's slack */
		__m128i a = zero, c = zero, mask = _mm_set1_epi16(0xff);
		for (i = 0; i < n; i += bpp) {
			__m128i b = _mm_unpacklo_epi8(_mm_loadl_epi64((const __m128i *)(prev + i)), zero);
			__m128i x = _mm_unpacklo_epi8(_mm_loadl_epi64((const __m128i *)(src + i)), zero);
			__m128i bc = _mm_sub_epi16(b, c), ac = _mm_sub_epi16(a, c);
			__m128i pa = _mm_max_epi16(bc, _mm_sub_epi16(zero, bc));
			__m128i pb = _mm_max_epi16(ac, _mm_sub_epi16(zero, ac));
			__m128i pc = _mm_add_epi16(bc, ac);
			pc = _mm_max_epi16(pc, _mm_sub_epi16(zero, pc));
			__m128i not_a = _mm_or_si128(_mm_cmpgt_epi16(pa, pb), _mm_cmpgt_epi16(pa, pc));
			__m128i use_c = _mm_cmpgt_epi16(pb, pc);
			__m128i pbc = _mm_or_si128(_mm_and_si128(use_c, c), _mm_andnot_si128(use_c, b));
			__m128i pred = _mm_or_si128(_mm_and_si128(not_a, pbc), _mm_andnot_si128(not_a, a));
			a = _mm_and_si128(_mm_add_epi16(x, pred), mask);
			c = b;
			_mm_storel_epi64((__m128i *)(dst + i), _mm_packus_epi16(a, a));
		}
		break;
	}
	}
}
#endif

/* Undoes filter f on one row of n bytes: src (filtered) into dst, with prev the unfiltered
 * row above (zeros above row 0). src, dst and prev have SLACK readable bytes past n; dst's
 * may be overwritten. */
static void unfilter(int f, const unsigned char *src, unsigned char *dst, const unsigned char *prev, size_t n,
		     size_t bpp)
{
#ifdef PNGDEC_SSE2
	switch (bpp) {
	case 1: unfilter_sse2(f, src, dst, prev, n, 1); return;
	case 2: unfilter_sse2(f, src, dst, prev, n, 2); return;
	case 3: unfilter_sse2(f, src, dst, prev, n, 3); return;
	case 4: unfilter_sse2(f, src, dst, prev, n, 4); return;
	case 6: unfilter_sse2(f, src, dst, prev, n, 6); return;
	case 8: unfilter_sse2(f, src, dst, prev, n, 8); return;
	}
#endif
	unfilter_scalar(f, src, dst, prev, n, bpp);
}

/* ---- conversion to struct img -------------------------------------------------------------- */

static inline uint16_t be16(const unsigned char *p)
{
	uint16_t v;
	memcpy(&v, p, 2);
#if __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
	v = __builtin_bswap16(v);
#endif
	return v;
}

/* One unfiltered row s (file order, big-endian samples) into one row of out. */
static void convert_row(const struct dec *d, const unsigned char *restrict s, unsigned char *restrict o)
{
	const size_t w = d->w;
	size_t x;
	if (d->depth == 8) {
		switch (d->ctype) {
		case 4:
			for (x = 0; x < w; x++) {
				o[4 * x] = o[4 * x + 1] = o[4 * x + 2] = s[2 * x];
				o[4 * x + 3] = s[2 * x + 1];
			}
			return;
		case 2:
			if (d->bgr) {
				for (x = 0; x < w; x++) {
					o[3 * x] = s[3 * x + 2];
					o[3 * x + 1] = s[3 * x + 1];
					o[3 * x + 2] = s[3 * x];
				}
				return;
			}
			break;
		case 6:
			if (d->bgr) {
				for (x = 0; x < w; x++) {
					o[4 * x] = s[4 * x + 2];
					o[4 * x + 1] = s[4 * x + 1];
					o[4 * x + 2] = s[4 * x];
					o[4 * x + 3] = s[4 * x + 3];
				}
				return;
			}
			break;
		}
		memcpy(o, s, d->rowbytes);
		return;
	}
	uint16_t *restrict q = (uint16_t *)(void *)o;
	switch (d->ctype) {
	case 4:
		for (x = 0; x < w; x++) {
			uint16_t g = be16(s + 4 * x);
			q[4 * x] = q[4 * x + 1] = q[4 * x + 2] = g;
			q[4 * x + 3] = be16(s + 4 * x + 2);
		}
		return;
	case 2:
		if (d->bgr) {
			for (x = 0; x < w; x++) {
				q[3 * x] = be16(s + 6 * x + 4);
				q[3 * x + 1] = be16(s + 6 * x + 2);
				q[3 * x + 2] = be16(s + 6 * x);
			}
			return;
		}
		break;
	case 6:
		if (d->bgr) {
			for (x = 0; x < w; x++) {
				q[4 * x] = be16(s + 8 * x + 4);
				q[4 * x + 1] = be16(s + 8 * x + 2);
				q[4 * x + 2] = be16(s + 8 * x);
				q[4 * x + 3] = be16(s + 8 * x + 6);
			}
			return;
		}
		break;
	}
	const size_t n = d->rowbytes / 2;
	for (x = 0; x < n; x++)
		q[x] = be16(s + 2 * x);
}

/* ---- bands --------------------------------------------------------------------------------- */

static int band_rows(const struct dec *d, int b)
{
	int y0 = b * d->rows_per_band;
	return (int)d->h - y0 < d->rows_per_band ? (int)d->h - y0 : d->rows_per_band;
}

static unsigned char *band_at(const struct dec *d, int b)
{
	return d->bands + (size_t)(b % d->ring) * (size_t)d->rows_per_band * d->stride;
}

/* Checks the CRCs of the IDAT chunks band b was inflated from, unfilters and converts it: 0,
 * or -1 with cerr (a bad CRC, a bad filter type). */
static int consume_band(struct dec *d, int b)
{
	const unsigned char *row = band_at(d, b);
	int rows = band_rows(d, b);
	size_t y = (size_t)b * (size_t)d->rows_per_band;
	if (check_idat_crcs(d, d->fed[b % d->ring], &d->cerr))
		return -1;
	if (d->slot >= 0) { /* what neither inflate nor the CRCs will read again */
		size_t use = atomic_load_explicit(&d->in_use, memory_order_acquire);
		sw_flow_done(d->flow, d->slot, use < d->crc_pos ? use : d->crc_pos);
	}
	const size_t y0 = y;
	for (int r = 0; r < rows; r++, y++, row += d->stride) {
		d->adler = adler32(d->adler, row, (uInt)d->stride);
		if (row[0] > 4)
			return sw_err_set(&d->cerr, "%s: bad PNG filter type %d in row %zu", d->name, row[0], y);
		unfilter(row[0], row + 1, d->cur, d->prev, d->rowbytes, d->bpp);
		convert_row(d, d->cur, d->out + (d->sink ? (size_t)r : y) * d->outrow);
		unsigned char *t = d->prev;
		d->prev = d->cur;
		d->cur = t;
	}
	if (d->sink) {
		struct img band = { (int)d->w, rows, d->cout, d->depth == 16 ? IMG_U16 : IMG_U8, d->out };
		if (d->sink(d->sink_ctx, &band, (int)y0, (int)d->h, &d->cerr))
			return -1;
	}
	return 0;
}

static void *consumer_main(void *arg)
{
	struct dec *d = arg;
	for (int b = 0; b < d->nbands; b++) {
		pthread_mutex_lock(&d->lock);
		while (d->produced <= b && !d->stop)
			pthread_cond_wait(&d->cond, &d->lock);
		int go = d->produced > b;
		pthread_mutex_unlock(&d->lock);
		if (!go)
			break;
		int rc = consume_band(d, b);
		pthread_mutex_lock(&d->lock);
		if (rc)
			d->cfail = 1;
		else
			d->consumed = b + 1;
		pthread_cond_broadcast(&d->cond);
		pthread_mutex_unlock(&d->lock);
		if (rc)
			break;
	}
	return NULL;
}

/* Inflates every band, handing each to the consumer (or consuming it here when not
 * threaded). Returns 0, -1 with err (the producer's or the consumer's failure), or
 * PNGDEC_DECLINED (inflate_n's). */
static int produce(struct dec *d)
{
	for (int b = 0; b < d->nbands; b++) {
		if (d->threaded) {
			pthread_mutex_lock(&d->lock);
			while (d->produced - d->consumed >= d->ring && !d->cfail)
				pthread_cond_wait(&d->cond, &d->lock);
			int failed = d->cfail;
			pthread_mutex_unlock(&d->lock);
			if (failed)
				return -1;
		}
		int rc = inflate_n(d, band_at(d, b), (size_t)band_rows(d, b) * d->stride);
		if (rc)
			return rc;
		d->fed[b % d->ring] = d->pos;
		if (d->threaded) {
			pthread_mutex_lock(&d->lock);
			d->produced = b + 1;
			pthread_cond_broadcast(&d->cond);
			pthread_mutex_unlock(&d->lock);
		} else if (consume_band(d, b)) {
			return -1;
		}
	}
	return 0;
}

/* Runs the decode proper into d->out: 0, -1 with err, or PNGDEC_DECLINED. */
static int run(struct dec *d, int threads)
{
	uint64_t total = (uint64_t)d->stride * d->h;
	d->rows_per_band = (int)(BAND_BYTES / d->stride);
	if (d->rows_per_band < 1)
		d->rows_per_band = 1;
	if ((uint32_t)d->rows_per_band > d->h)
		d->rows_per_band = (int)d->h;
	d->nbands = (int)((d->h + (uint32_t)d->rows_per_band - 1) / (uint32_t)d->rows_per_band);
	d->threaded = threads == 2 || (threads == 0 && total >= THREAD_MIN_BYTES);
	if (d->threaded && d->nbands < 2)
		d->threaded = 0;
	d->ring = d->threaded ? (d->nbands < RING_BANDS ? d->nbands : RING_BANDS) : 1;
	/* inflate writes each band after the one before it in memory, and the first one of
	 * the ring after the INFL_HISTORY bytes in front, where it copies its history when it
	 * wraps around (infl_read) */
	d->mem = sw_try_calloc(INFL_HISTORY + (size_t)d->ring * (size_t)d->rows_per_band * d->stride + SLACK, 1);
	d->bands = d->mem ? d->mem + INFL_HISTORY : NULL;
	d->prev = sw_try_calloc(d->rowbytes + SLACK, 1);
	d->cur = sw_try_calloc(d->rowbytes + SLACK, 1);
	d->inf = sw_try_malloc_array(1, sizeof *d->inf);
	d->adler = adler32(0L, Z_NULL, 0);
	int rc = -1;
	if (!d->mem || !d->prev || !d->cur || !d->inf) {
		sw_err_set(d->err, "%s: out of memory decoding PNG", d->name);
		goto out;
	}
	rc = zlib_start(d);
	if (rc == 0) {
		if (!d->threaded) {
			rc = produce(d);
		} else {
			pthread_t t;
			pthread_mutex_init(&d->lock, NULL);
			pthread_cond_init(&d->cond, NULL);
			if (pthread_create(&t, NULL, consumer_main, d) != 0) {
				/* no second thread to be had: decode on this one */
				d->threaded = 0;
				d->ring = 1;
				rc = produce(d);
			} else {
				rc = produce(d);
				pthread_mutex_lock(&d->lock);
				if (rc)
					d->stop = 1;
				pthread_cond_broadcast(&d->cond);
				pthread_mutex_unlock(&d->lock);
				pthread_join(t, NULL);
				if (d->cfail)
					rc = -1;
			}
			pthread_mutex_destroy(&d->lock);
			pthread_cond_destroy(&d->cond);
		}
	}
	if (rc && d->cerr.msg[0] && d->err)
		*d->err = d->cerr;
	uLong want = 0;
	if (rc == 0)
		rc = zlib_finish(d, &want);
	/* every IDAT chunk inflated so far; a bad CRC explains any failure above */
	struct sw_err crc_err = { { 0 }, 0 };
	if (check_idat_crcs(d, d->pos, &crc_err)) {
		if (d->err)
			*d->err = crc_err;
		rc = -1;
	}
	if (rc)
		goto out;
	if (want != d->adler) {
		rc = sw_err_set(d->err, "%s: PNG image data fails its Adler-32 check", d->name);
		goto out;
	}
	rc = tail_chunks(d);
out:
	free(d->mem);
	free(d->prev);
	free(d->cur);
	free(d->inf);
	return rc;
}

/* The signature, IHDR and the chunks before the image data: 0 with d at the first IDAT,
 * -1 with err, or PNGDEC_DECLINED. */
static int start(struct dec *d, const void *buf, size_t len, struct sw_flow *flow, const char *name, int bgr,
		 struct sw_err *err)
{
	memset(d, 0, sizeof *d);
	d->buf = buf;
	d->len = len;
	d->flow = flow;
	d->name = name;
	d->err = err;
	d->bgr = bgr;
	ensure(d, 8);
	if (d->len < 8 || memcmp(buf, png_sig, 8) != 0)
		return decline(d, "not a PNG");
	struct chunk c;
	if (chunk_at(d, 8, &c))
		return -1;
	int rc = parse_ihdr(d, &c, crc_holds(&c));
	if (rc)
		return rc;
	d->pos = c.next;
	for (;;) {
		if (chunk_at(d, d->pos, &c))
			return -1;
		if (!strcmp(c.type, "IDAT"))
			break;
		if (!strcmp(c.type, "IEND"))
			return sw_err_set(err, "%s: PNG has no image data", name);
		if (!strcmp(c.type, "IHDR"))
			return decline(d, "a second IHDR");
		rc = other_chunk(d, &c, crc_holds(&c));
		if (rc)
			return rc;
		d->pos = c.next;
	}
	d->crc_pos = d->pos;
	atomic_init(&d->in_use, d->pos);
	d->slot = flow ? sw_flow_claim(flow) : -1;
	return 0;
}

static int decode_rows(const void *buf, size_t len, struct sw_flow *flow, const char *name, int bgr, int threads,
		       pngdec_sink sink, void *ctx, struct sw_err *err)
{
	struct dec d;
	int rc = start(&d, buf, len, flow, name, bgr, err);
	if (rc)
		return rc;
	/* one band's rows at most (run picks rows_per_band the same way) */
	size_t rows = BAND_BYTES / d.stride < 1 ? 1 : BAND_BYTES / d.stride;
	rows = rows > d.h ? d.h : rows;
	d.out = sw_try_malloc_array(rows, d.outrow);
	if (!d.out)
		return sw_err_set(err, "%s: out of memory for a band of %zu rows", name, rows);
	d.sink = sink;
	d.sink_ctx = ctx;
	rc = run(&d, threads);
	free(d.out);
	return rc;
}

int pngdec_decode_rows(const void *buf, size_t len, const char *name, int bgr, int threads, pngdec_sink sink,
		       void *ctx, struct sw_err *err)
{
	return decode_rows(buf, len, NULL, name, bgr, threads, sink, ctx, err);
}

int pngdec_decode_arriving(struct sw_flow *flow, const char *name, int bgr, int threads, pngdec_sink sink,
			   void *ctx, struct sw_err *err)
{
	return decode_rows(flow->data, flow->cap, flow, name, bgr, threads, sink, ctx, err);
}

int pngdec_decode_into(const void *buf, size_t len, const char *name, struct img *out, int bgr,
		       int threads, struct sw_err *err)
{
	struct dec d;
	int rc = start(&d, buf, len, NULL, name, bgr, err);
	if (rc)
		return rc;
	enum img_type type = d.depth == 16 ? IMG_U16 : IMG_U8;
	size_t need = (size_t)d.h * d.outrow;
	unsigned char *fresh = NULL;
	if (out->data && img_bytes(out) >= need) {
		d.out = out->data;
	} else {
		fresh = sw_try_malloc_array(need, 1);
		if (!fresh)
			return sw_err_set(err, "%s: out of memory for a %ux%u image", name, d.w, d.h);
		d.out = fresh;
	}
	rc = run(&d, threads);
	if (rc) {
		free(fresh);
		return rc;
	}
	if (fresh) {
		img_free(out);
		out->data = fresh;
	}
	out->w = (int)d.w;
	out->h = (int)d.h;
	out->c = d.cout;
	out->type = type;
	return 0;
}
