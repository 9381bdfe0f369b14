/* frames.c: loading a scan's light frames into the solver's blocked linear layout. */
#include "solve/frames.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "img/img.h"
#include "img/jpegdec.h"
#include "img/pngdec.h"
#include "math/par.h"

#include "base/alloc.h"
#include "base/flow.h"

enum { KIND_NONE, KIND_INT, KIND_FLOAT };

/* Decoding tables, code -> linear code (0..65534), for 8- and 16-bit sRGB sources. */
static uint16_t *srgb_lut(int codes)
{
	uint16_t *lut = sw_xmalloc((size_t)codes * sizeof *lut);
	for (int i = 0; i < codes; i++) {
		float v = srgb_to_linear((float)i / (float)(codes - 1)) * 65535.0f + 0.5f;
		lut[i] = (uint16_t)(v < 0 ? 0 : v > 65534.0f ? 65534.0f : v);
	}
	return lut;
}

/* Which interleaved channel holds R, G, B. */
static void channel_map(const struct img *im, int bgr, int map[3])
{
	for (int ch = 0; ch < 3; ch++)
		map[ch] = im->c >= 3 ? (bgr ? 2 - ch : ch) : 0;
}

/* Integer source -> frame `slot` of the blocks: linear codes (through lut when not NULL),
 * saturation marked (sat_code: first saturated source code; above the range: none), on
 * every core in chunks of blocks. The brightest luminance comes back as a linear value. */
#define QUANT_CHUNK 4096 /* blocks: 32 Ki pixels */
struct quant {
	struct ps_frames *f;
	int slot, c, map[3];
	const struct img *im; /* the frame's pixels from i0 on (all of it, or a band of rows) */
	size_t i0;
	const uint16_t *lut;
	unsigned sat_code;
	int simd;          /* whole blocks by quant_rgb16 (1) or quant_rgb8 (2) */
	unsigned ymax[64]; /* per worker: luminance in 1/65535 x 2^16 units (weights sum to 65536) */
};

/* One pixel's three source codes s to the block's lane l; returns its luminance. */
static inline unsigned quant_px(const struct quant *q, uint16_t *restrict o, int l, const unsigned s[3])
{
	unsigned sat = (s[0] >= q->sat_code) | (s[1] >= q->sat_code) | (s[2] >= q->sat_code);
	unsigned v[3];
	for (int ch = 0; ch < 3; ch++) {
		unsigned c = q->lut ? q->lut[s[ch]] : s[ch];
		v[ch] = sat ? PS_SAT16 : c > 65534u ? 65534u : c;
		o[ch * PS_LANES + l] = (uint16_t)v[ch];
	}
	return sat ? 65535u << 16 : 13933u * v[0] + 46871u * v[1] + 4732u * v[2];
}

/* Blocks [b0, b1) one lane at a time: any source, any block (partial, or at a band's edge). */
static unsigned quant_lanes(const struct quant *q, size_t b0, size_t b1, unsigned ymax)
{
	const struct ps_frames *f = q->f;
	const size_t c = (size_t)q->c, npix = (size_t)f->w * (size_t)f->h;
	const size_t i1 = q->i0 + (size_t)q->im->w * (size_t)q->im->h;
	const int m0 = q->map[0], m1 = q->map[1], m2 = q->map[2];
	for (size_t blk = b0; blk < b1; blk++) {
		uint16_t *restrict o = ps_block(f, blk, q->slot);
		for (int l = 0; l < PS_LANES; l++) {
			size_t i = blk * PS_LANES + (size_t)l;
			unsigned s[3];
			if (i >= npix) { /* the last block's lanes past the frame: black */
				for (int ch = 0; ch < 3; ch++)
					o[ch * PS_LANES + l] = 0;
				continue;
			}
			if (i < q->i0 || i >= i1) /* another band's */
				continue;
			if (q->im->type == IMG_U8) {
				const uint8_t *p = (const uint8_t *)q->im->data + (i - q->i0) * c;
				s[0] = p[m0], s[1] = p[m1], s[2] = p[m2];
			} else {
				const uint16_t *p = (const uint16_t *)q->im->data + (i - q->i0) * c;
				s[0] = p[m0], s[1] = p[m1], s[2] = p[m2];
			}
			unsigned y = quant_px(q, o, l, s);
			ymax = y > ymax ? y : ymax;
		}
	}
	return ymax;
}

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>

static int quant_have_avx2(void)
{
	__builtin_cpu_init();
	return __builtin_cpu_supports("avx2");
}

/* Whole blocks [b0, b1) of a 16-bit, three-channel source without a table (the rig's linear
 * frames), eight pixels at a time: the 24 interleaved codes split into R, G and B by byte
 * shuffles, saturation and the clamp in 16-bit lanes, the luminance in 32-bit ones. The same
 * codes and luminance as quant_px. */
__attribute__((target("avx2"))) static unsigned quant_rgb16(const struct quant *q, size_t b0, size_t b1,
							      unsigned ymax)
{
	/* word j of a (pixels 0-2), b (2-5), c (5-7) to its channel's lane (-1: none) */
	const __m128i ra = _mm_setr_epi8(0, 1, 6, 7, 12, 13, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
	const __m128i rb = _mm_setr_epi8(-1, -1, -1, -1, -1, -1, 2, 3, 8, 9, 14, 15, -1, -1, -1, -1);
	const __m128i rc = _mm_setr_epi8(-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 4, 5, 10, 11);
	const __m128i ga = _mm_setr_epi8(2, 3, 8, 9, 14, 15, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
	const __m128i gb = _mm_setr_epi8(-1, -1, -1, -1, -1, -1, 4, 5, 10, 11, -1, -1, -1, -1, -1, -1);
	const __m128i gc = _mm_setr_epi8(-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 0, 1, 6, 7, 12, 13);
	const __m128i ba = _mm_setr_epi8(4, 5, 10, 11, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
	const __m128i bb = _mm_setr_epi8(-1, -1, -1, -1, 0, 1, 6, 7, 12, 13, -1, -1, -1, -1, -1, -1);
	const __m128i bc = _mm_setr_epi8(-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 2, 3, 8, 9, 14, 15);
	const int swap = q->map[0] == 2; /* BGR */
	const int has_sat = q->sat_code <= 65535u;
	const __m128i satv = _mm_set1_epi16((short)(has_sat ? q->sat_code : 65535u));
	const __m128i top = _mm_set1_epi16((short)65534), full = _mm_set1_epi16(-1);
	const __m256i wr = _mm256_set1_epi32(13933), wg = _mm256_set1_epi32(46871), wb = _mm256_set1_epi32(4732);
	const __m256i ysat = _mm256_set1_epi32((int)(65535u << 16));
	__m256i ym = _mm256_set1_epi32((int)ymax);
	const uint16_t *src = (const uint16_t *)q->im->data + (b0 * PS_LANES - q->i0) * 3;
	for (size_t blk = b0; blk < b1; blk++, src += 3 * PS_LANES) {
		__m128i a = _mm_loadu_si128((const __m128i *)src);
		__m128i b = _mm_loadu_si128((const __m128i *)(src + 8));
		__m128i c = _mm_loadu_si128((const __m128i *)(src + 16));
		__m128i x0 = _mm_or_si128(_mm_or_si128(_mm_shuffle_epi8(a, ra), _mm_shuffle_epi8(b, rb)),
					  _mm_shuffle_epi8(c, rc));
		__m128i x1 = _mm_or_si128(_mm_or_si128(_mm_shuffle_epi8(a, ga), _mm_shuffle_epi8(b, gb)),
					  _mm_shuffle_epi8(c, gc));
		__m128i x2 = _mm_or_si128(_mm_or_si128(_mm_shuffle_epi8(a, ba), _mm_shuffle_epi8(b, bb)),
					  _mm_shuffle_epi8(c, bc));
		if (swap) {
			__m128i t = x0;
			x0 = x2, x2 = t;
		}
		__m128i sat = _mm_setzero_si128();
		if (has_sat)
			sat = _mm_or_si128(_mm_or_si128(_mm_cmpeq_epi16(_mm_max_epu16(x0, satv), x0),
							_mm_cmpeq_epi16(_mm_max_epu16(x1, satv), x1)),
					   _mm_cmpeq_epi16(_mm_max_epu16(x2, satv), x2));
		x0 = _mm_blendv_epi8(_mm_min_epu16(x0, top), full, sat);
		x1 = _mm_blendv_epi8(_mm_min_epu16(x1, top), full, sat);
		x2 = _mm_blendv_epi8(_mm_min_epu16(x2, top), full, sat);
		uint16_t *o = ps_block(q->f, blk, q->slot);
		_mm_storeu_si128((__m128i *)o, x0);
		_mm_storeu_si128((__m128i *)(o + PS_LANES), x1);
		_mm_storeu_si128((__m128i *)(o + 2 * PS_LANES), x2);
		__m256i y = _mm256_add_epi32(_mm256_mullo_epi32(_mm256_cvtepu16_epi32(x0), wr),
					     _mm256_add_epi32(_mm256_mullo_epi32(_mm256_cvtepu16_epi32(x1), wg),
							      _mm256_mullo_epi32(_mm256_cvtepu16_epi32(x2), wb)));
		y = _mm256_blendv_epi8(y, ysat, _mm256_cvtepi16_epi32(sat));
		ym = _mm256_max_epu32(ym, y);
	}
	__m128i m = _mm_max_epu32(_mm256_castsi256_si128(ym), _mm256_extracti128_si256(ym, 1));
	m = _mm_max_epu32(m, _mm_shuffle_epi32(m, 0x4e));
	m = _mm_max_epu32(m, _mm_shuffle_epi32(m, 0xb1));
	return (unsigned)_mm_cvtsi128_si32(m);
}
#endif

/* Whole blocks [b0, b1) of an 8-bit, three-channel source through its table (JPEG frames, 8-bit
 * PNGs): no per-lane tests. The same codes and luminance as quant_px (the tables stop at
 * 65534, so no clamp). */
static unsigned quant_rgb8(const struct quant *q, size_t b0, size_t b1, unsigned ymax)
{
	const uint16_t *restrict lut = q->lut;
	const unsigned satc = q->sat_code;
	const int m0 = q->map[0], m1 = q->map[1], m2 = q->map[2];
	const uint8_t *src = (const uint8_t *)q->im->data + (b0 * PS_LANES - q->i0) * 3;
	for (size_t blk = b0; blk < b1; blk++, src += 3 * PS_LANES) {
		uint16_t *restrict o = ps_block(q->f, blk, q->slot);
		for (int l = 0; l < PS_LANES; l++) {
			const unsigned s0 = src[3 * l + m0], s1 = src[3 * l + m1], s2 = src[3 * l + m2];
			const unsigned sat = (s0 >= satc) | (s1 >= satc) | (s2 >= satc);
			const unsigned v0 = sat ? PS_SAT16 : lut[s0], v1 = sat ? PS_SAT16 : lut[s1],
				       v2 = sat ? PS_SAT16 : lut[s2];
			o[l] = (uint16_t)v0;
			o[PS_LANES + l] = (uint16_t)v1;
			o[2 * PS_LANES + l] = (uint16_t)v2;
			const unsigned y = sat ? 65535u << 16 : 13933u * v0 + 46871u * v1 + 4732u * v2;
			ymax = y > ymax ? y : ymax;
		}
	}
	return ymax;
}

static void quant_chunk(void *ctx, int chunk, int worker)
{
	struct quant *q = ctx;
	const struct ps_frames *f = q->f;
	const size_t i1 = q->i0 + (size_t)q->im->w * (size_t)q->im->h;
	const size_t first = q->i0 / PS_LANES, last = (i1 + PS_LANES - 1) / PS_LANES;
	const size_t b0 = first + (size_t)chunk * QUANT_CHUNK;
	const size_t b1 = b0 + QUANT_CHUNK < last ? b0 + QUANT_CHUNK : last;
	unsigned ymax = q->ymax[worker];
	if (q->simd) {
		/* the blocks wholly inside this band and the frame go a block at a time */
		size_t end = i1 < (size_t)f->w * (size_t)f->h ? i1 : (size_t)f->w * (size_t)f->h;
		size_t w0 = (q->i0 + PS_LANES - 1) / PS_LANES, w1 = end / PS_LANES;
		w0 = w0 > b0 ? w0 : b0;
		w1 = w1 < b1 ? w1 : b1;
		if (w0 < w1) {
			ymax = quant_lanes(q, b0, w0, ymax);
#if defined(__x86_64__) && defined(__GNUC__)
			if (q->simd == 1)
				ymax = quant_rgb16(q, w0, w1, ymax);
			else
#endif
				ymax = quant_rgb8(q, w0, w1, ymax);
			q->ymax[worker] = quant_lanes(q, w1, b1, ymax);
			return;
		}
	}
	q->ymax[worker] = quant_lanes(q, b0, b1, ymax);
}

static float quantise_int(struct ps_frames *f, int slot, const struct img *im, size_t i0, int bgr,
			  const uint16_t *lut, unsigned sat_code, int threads)
{
	struct quant q;
	memset(&q, 0, sizeof q);
	q.f = f;
	q.slot = slot;
	q.c = im->c;
	q.im = im;
	q.i0 = i0;
	q.lut = lut;
	q.sat_code = sat_code;
	channel_map(im, bgr, q.map);
#if defined(__x86_64__) && defined(__GNUC__)
	q.simd = im->type == IMG_U16 && im->c == 3 && !lut && quant_have_avx2();
#endif
	if (im->type == IMG_U8 && im->c == 3 && lut)
		q.simd = 2;
	size_t n = (size_t)im->w * (size_t)im->h;
	size_t blocks = (i0 + n + PS_LANES - 1) / PS_LANES - i0 / PS_LANES;
	par_for(threads, (int)((blocks + QUANT_CHUNK - 1) / QUANT_CHUNK), &q, quant_chunk);
	unsigned ymax = 0;
	for (int t = 0; t < 64; t++)
		ymax = q.ymax[t] > ymax ? q.ymax[t] : ymax;
	return (float)ymax / (65535.0f * 65536.0f);
}

/* The largest finite sample of a float source (0 when none). */
static float float_max(const struct img *im)
{
	size_t n = (size_t)im->w * (size_t)im->h * (size_t)im->c;
	const float *d = im->data;
	float mx = 0;
	for (size_t i = 0; i < n; i++)
		if (isfinite(d[i]) && d[i] > mx)
			mx = d[i];
	return mx;
}

/* Float source -> frame `slot` at unit 2^e / 65535 (sRGB decoded when srgb). */
static float quantise_float(struct ps_frames *f, int slot, const struct img *im, int bgr, int e)
{
	size_t n = (size_t)im->w * (size_t)im->h;
	int c = im->c, map[3];
	channel_map(im, bgr, map);
	const float scale = 65535.0f / ldexpf(1.0f, e);
	const float *d = im->data;
	float ymax = 0;
	for (size_t blk = 0; blk < f->nblocks; blk++) {
		uint16_t *o = ps_block(f, blk, slot);
		for (int l = 0; l < PS_LANES; l++) {
			size_t i = blk * PS_LANES + (size_t)l;
			float v[3];
			for (int ch = 0; ch < 3; ch++) {
				float x = i < n ? d[i * (size_t)c + (size_t)map[ch]] : 0.0f;
				x = f->srgb ? srgb_to_linear(x) : x;
				x = isfinite(x) && x > 0 ? x * scale + 0.5f : 0.0f;
				x = x > 65534.0f ? 65534.0f : x;
				o[ch * PS_LANES + l] = (uint16_t)x;
				v[ch] = (float)(uint16_t)x;
			}
			float y = 0.2126f * v[0] + 0.7152f * v[1] + 0.0722f * v[2];
			ymax = y > ymax ? y : ymax;
		}
	}
	return ymax / scale;
}

/* Halves every stored code of frame `slot` e times (rounding): float sources, when a brighter
 * frame needs a larger unit. Saturated samples do not occur in float sources. */
static void rescale_frame(struct ps_frames *f, int slot, int e)
{
	for (size_t blk = 0; blk < f->nblocks; blk++) {
		uint16_t *p = ps_block(f, blk, slot);
		for (int j = 0; j < 3 * PS_LANES; j++)
			p[j] = (uint16_t)(((unsigned)p[j] + (1u << (e - 1))) >> e);
	}
}

void frames_free(struct ps_frames *f)
{
	free(f->q);
	free(f->lut8);
	free(f->lut16);
	if (f->locked_init)
		pthread_mutex_destroy(&f->lock);
	memset(f, 0, sizeof *f);
}

int frames_begin(struct ps_frames *f, int n, int with_dark, int srgb, double saturation,
		 struct sw_err *err)
{
	memset(f, 0, sizeof *f);
	if (n < 3)
		return sw_err_set(err, "%d light frame%s: photometric stereo needs at least 3 lights", n,
				  n == 1 ? "" : "s");
	if (n > SCAN_MAX_LIGHTS)
		return sw_err_set(err, "%d light frames: at most %d are supported", n, SCAN_MAX_LIGHTS);
	f->n = n;
	f->slots = n + (with_dark ? 1 : 0);
	f->dark_slot = with_dark ? n : -1;
	for (int k = 0; k < n; k++)
		f->slot[k] = k;
	f->srgb = srgb;
	f->saturation = saturation;
	f->unit = 1.0f / 65535.0f;
	/* 8-bit sources: sRGB decoded, or linear spread to 16 bits; 16-bit sRGB sources */
	if (srgb) {
		f->lut8 = srgb_lut(256);
		f->lut16 = srgb_lut(65536);
	} else {
		f->lut8 = sw_xmalloc(256 * sizeof *f->lut8);
		for (int i = 0; i < 256; i++)
			f->lut8[i] = (uint16_t)(i * 257 > 65534 ? 65534 : i * 257);
	}
	pthread_mutex_init(&f->lock, NULL);
	f->locked_init = 1;
	return 0;
}

int frames_alloc(struct ps_frames *f, int w, int h, struct sw_err *err)
{
	if (w <= 0 || h <= 0 || (size_t)w * (size_t)h > IMG_MAX_PIXELS)
		return sw_err_set(err, "bad frame size %dx%d", w, h);
	if (f->slots < 1)
		f->slots = f->n + (f->dark_slot >= 0 ? 1 : 0);
	f->w = w;
	f->h = h;
	f->nblocks = ((size_t)w * (size_t)h + PS_LANES - 1) / PS_LANES;
	size_t bytes = f->nblocks * (size_t)f->slots * 3 * PS_LANES * sizeof(uint16_t);
	f->q = par_alloc_big(bytes);
	if (!f->q)
		return sw_err_set(err, "out of memory for %d frames of %dx%d", f->slots, w, h);
	/* the last block's lanes past the frame read as black */
	memset(ps_block(f, f->nblocks - 1, 0), 0, (size_t)f->slots * 3 * PS_LANES * sizeof(uint16_t));
	return 0;
}

static uint64_t frame_bit(int k)
{
	return k == FRAMES_DARK ? 1ull << 63 : 1ull << k;
}

/* Takes the frame size and kind from the first frame added; checks the others against it.
 * Called with the lock held. */
static int frame_shape(struct ps_frames *f, const struct img *im, const char *name, int kind,
		       struct sw_err *err)
{
	if (!f->w) {
		if (frames_alloc(f, im->w, im->h, err))
			return sw_err_prefix(err, "%s", name);
		f->kind = kind;
		f->saturation_checked = kind == KIND_INT;
		snprintf(f->first, sizeof f->first, "%s", name);
		return 0;
	}
	if (im->w != f->w || im->h != f->h)
		return sw_err_set(err, "%s is %dx%d but %s is %dx%d: all frames of a scan must have one size",
				  name, im->w, im->h, f->first, f->w, f->h);
	if (kind != f->kind)
		return sw_err_set(err, "%s has %s samples but %s has %s: all frames of a scan must be of one kind",
				  name, kind == KIND_FLOAT ? "float" : "integer", f->first,
				  f->kind == KIND_FLOAT ? "float" : "integer");
	return 0;
}

/* Light k (or the dark frame) may come in with the shape of im (of height h): not in yet, of
 * the stack's size and kind (the first frame sets them). Returns its slot, or -1 with err. */
static int admit(struct ps_frames *f, int k, const struct img *im, int h, const struct img_meta *meta,
		 const char *name, struct sw_err *err)
{
	if (k != FRAMES_DARK && (k < 0 || k >= f->n))
		return sw_err_set(err, "%s: light %d of a scan of %d", name, k, f->n);
	if (k == FRAMES_DARK && f->dark_slot < 0)
		return sw_err_set(err, "%s: a dark frame, but the stack was begun without room for one", name);
	struct img shape = *im;
	shape.h = h;
	pthread_mutex_lock(&f->lock);
	int bad = (f->added & frame_bit(k)) ? sw_err_set(err, "%s: light %d was added twice", name, k)
					    : frame_shape(f, &shape, name, im->type == IMG_F32 ? KIND_FLOAT : KIND_INT, err);
	if (!bad && k == 0)
		f->focal_mm = meta->focal_mm;
	if (!bad && meta->half)
		f->half = 1;
	pthread_mutex_unlock(&f->lock);
	return bad ? -1 : k == FRAMES_DARK ? f->dark_slot : k;
}

/* The first saturated code of an integer source and its decoding table (NULL: none). */
static unsigned sat_code(const struct ps_frames *f, int k, enum img_type type)
{
	int codes = type == IMG_U8 ? 255 : 65535;
	double t = k == FRAMES_DARK ? 2.0 : f->saturation;
	return t * codes > codes ? (unsigned)codes + 1 : (unsigned)ceil(t * codes);
}

static const uint16_t *int_lut(const struct ps_frames *f, enum img_type type, const struct img_meta *meta)
{
	/* RAW is linear whatever the manifest says */
	return type == IMG_U8 ? f->lut8 : f->srgb && !meta->raw ? f->lut16 : NULL;
}

/* Light k is in, its brightest luminance ymax. */
static void commit(struct ps_frames *f, int k, float ymax)
{
	pthread_mutex_lock(&f->lock);
	if (k == FRAMES_DARK)
		f->dark = f->dark_present = 1;
	else
		f->lum_max[k] = ymax;
	f->added |= frame_bit(k);
	pthread_mutex_unlock(&f->lock);
}

int frames_add_image(struct ps_frames *f, int k, const struct img *im, int bgr,
		     const struct img_meta *meta, const char *name, struct sw_err *err)
{
	const int slot = admit(f, k, im, im->h, meta, name, err);
	if (slot < 0)
		return -1;
	float ymax;
	if (im->type != IMG_F32) {
		ymax = quantise_int(f, slot, im, 0, bgr, int_lut(f, im->type, meta), sat_code(f, k, im->type), 0);
	} else {
		/* one unit for the whole stack: a brighter frame than any before halves the codes
		 * of those (float sources are rare: done under the lock) */
		pthread_mutex_lock(&f->lock);
		float mx = float_max(im);
		if (f->srgb)
			mx = srgb_to_linear(mx);
		int e = f->unit_exp;
		while (mx > ldexpf(65534.0f / 65535.0f, e) && e < 60)
			e++;
		if (e > f->unit_exp) {
			for (int j = 0; j < f->slots; j++)
				if (f->added & frame_bit(j == f->dark_slot ? FRAMES_DARK : j))
					rescale_frame(f, j, e - f->unit_exp);
			f->unit_exp = e;
			f->unit = ldexpf(1.0f, e) / 65535.0f;
		}
		ymax = quantise_float(f, slot, im, bgr, e);
		pthread_mutex_unlock(&f->lock);
	}
	commit(f, k, ymax);
	return 0;
}

/* A PNG or JPEG frame quantised band by band as pngdec or jpegdec decodes it: no image of the
 * whole frame. */
struct banded {
	struct ps_frames *f;
	int k, slot;
	const char *name;
	struct img_meta meta;
	float ymax;
	frames_observer obs;
	void *obs_ctx;
};

static int band_in(void *ctx, const struct img *band, int y0, int h, struct sw_err *err)
{
	struct banded *b = ctx;
	if (b->obs) /* first: a frame the stack refuses is still seen (its size tells why) */
		b->obs(b->obs_ctx, band, y0, h);
	if (y0 == 0 && (b->slot = admit(b->f, b->k, band, h, &b->meta, b->name, err)) < 0)
		return -1;
	/* on one thread: pngdec's other one is inflating; JPEG frames decode two or more at a time */
	float y = quantise_int(b->f, b->slot, band, (size_t)y0 * (size_t)band->w, 0,
			       int_lut(b->f, band->type, &b->meta), sat_code(b->f, b->k, band->type), 1);
	b->ymax = y > b->ymax ? y : b->ymax;
	return 0;
}

/* A PNG's or JPEG's bytes (in memory, or still arriving) band by band into the stack: 0, -1
 * with err, or 1 when pngdec and jpegdec leave the file to be decoded whole. A JPEG's sRGB codes
 * become linear through the stack's 8-bit table as each band comes. */
static int add_banded(struct ps_frames *f, int k, struct sw_flow *flow, const char *path, const char *name,
		      frames_observer obs, void *ctx, struct sw_err *err)
{
	struct banded b = { f, k, -1, name, { 0 }, 0, obs, ctx };
	int rc = pngdec_decode_arriving(flow, path, 0, 0, band_in, &b, err);
	if (rc == PNGDEC_DECLINED && !sw_flow_released(flow))
		rc = jpegdec_decode_arriving(flow, path, 0, band_in, &b, err);
	if (rc == 0)
		commit(f, k, b.ymax);
	return rc;
}

int frames_add(struct ps_frames *f, struct img_reader *reader, int k, const char *path,
	       const char *name, struct sw_err *err)
{
	struct img_reader own = { 0 };
	struct img_reader *r = reader ? reader : &own;
	int rc = img_reader_read(r, path, err);
	if (rc == 0) { /* a PNG or JPEG goes from the file's bytes into the stack (pngdec and jpegdec
			* decline anything else) */
		struct sw_flow whole;
		sw_flow_wrap(&whole, r->file, r->len);
		rc = add_banded(f, k, &whole, path, name, NULL, NULL, err);
		sw_flow_destroy(&whole);
	}
	if (rc > 0) {
		/* decoded whole: RAW, other formats, PNGs and JPEGs left to OpenCV */
		struct img_meta meta;
		rc = img_reader_decode(r, path, &meta, err);
		if (rc == 0)
			rc = frames_add_image(f, k, &r->im, r->bgr, &meta, name, err);
	}
	if (!reader)
		img_reader_free(&own);
	return rc ? -1 : 0;
}

int frames_add_arriving(struct ps_frames *f, int k, struct sw_flow *flow, const char *name, frames_observer obs,
			void *ctx, struct sw_err *err)
{
	int rc = add_banded(f, k, flow, name, name, obs, ctx, err);
	if (rc > 0 && sw_flow_released(flow)) /* declined after its bytes went */
		return sw_err_set(err, "%s: PNG left to OpenCV after its bytes were given back", name), FRAMES_GONE;
	if (rc > 0) {
		/* not a PNG or JPEG that pngdec or jpegdec decodes: whole, once all of it is there */
		enum sw_flow_state st;
		size_t len = sw_flow_wait(flow, SIZE_MAX, &st);
		struct img im;
		rc = st == SW_FLOW_FAILED ? sw_err_set(err, "%s: the download failed", name)
					  : img_decode(flow->data, len, name, &im, err);
		if (rc == 0) {
			struct img_meta meta;
			memset(&meta, 0, sizeof meta);
			if (obs)
				obs(ctx, &im, 0, im.h);
			rc = frames_add_image(f, k, &im, 0, &meta, name, err);
			img_free(&im);
		}
	}
	return rc ? -1 : 0;
}

int frames_add_bytes(struct ps_frames *f, int k, const void *buf, size_t len, const char *name,
		     frames_observer obs, void *ctx, struct sw_err *err)
{
	struct sw_flow whole;
	sw_flow_wrap(&whole, buf, len);
	int rc = frames_add_arriving(f, k, &whole, name, obs, ctx, err);
	sw_flow_destroy(&whole);
	return rc ? -1 : 0;
}

int frames_complete(const struct ps_frames *f, int want_dark)
{
	uint64_t all = f->n == 64 ? ~0ull : (1ull << f->n) - 1;
	if (want_dark)
		all |= 1ull << 63;
	return f->n > 0 && (f->added & all) == all;
}

int frames_end(struct ps_frames *f, const struct scan *s, struct sw_err *err)
{
	for (int k = 0; k < f->n; k++) {
		const struct scan_frame *fr = s ? scan_light_frame(s, k) : NULL;
		char name[PATH_MAX + 4] = "";
		if (fr)
			snprintf(name, sizeof name, " (%s)", fr->file);
		if (!(f->added >> k & 1))
			return sw_err_set(err, "light %d%s: the frame was not loaded", k, name);
		/* A light frame with nothing in it: the light did not fire, or the lens was capped. */
		float mx = f->lum_max[k];
		if (f->dark && mx > 1e-3f) {
			/* after the dark frame: every fourth row tells */
			size_t w = (size_t)f->w;
			mx = 0;
			for (int y = 0; y < f->h; y += 4)
				for (size_t x = 0; x < w; x++) {
					float v = ps_lum(f, k, (size_t)y * w + x);
					mx = v > mx ? v : mx;
				}
		}
		if (!(mx > 1e-3f))
			return sw_err_set(err, "light %d%s: the frame is black%s: no light reached the camera",
					  k, name, f->dark ? " after the dark frame" : "");
	}
	free(f->lut8);
	free(f->lut16);
	f->lut8 = f->lut16 = NULL;
	return 0;
}

struct load_job {
	const struct scan *s;
	int raw_half;
	struct ps_frames *f;
	struct img_reader *r;  /* one a worker: its file buffer is kept from frame to frame */
};

/* Item i of the load: light frame i, then the dark frame (FRAMES_DARK) when there is one. */
static int load_item(void *ctx, int i, int worker, struct sw_err *err)
{
	struct load_job *j = ctx;
	int k = i < j->f->n ? i : FRAMES_DARK;
	const struct scan_frame *fr = k == FRAMES_DARK ? scan_role_frame(j->s, ROLE_DARK, BACKDROP_NONE)
						       : scan_light_frame(j->s, k);
	char path[PATH_MAX];
	if (scan_path(j->s, fr->file, path, sizeof path))
		return sw_err_set(err, "%s: path too long", fr->file);
	return frames_add(j->f, &j->r[worker], k, path, fr->file, err) ? -1 : 0;
}

int frames_all_raw(const struct scan *s)
{
	int n = 0;
	for (int i = 0; i < s->nframes; i++) {
		const struct scan_frame *fr = &s->frames[i];
		if (fr->role != ROLE_LIGHT && fr->role != ROLE_DARK)
			continue;
		if (!img_is_raw_name(fr->file))
			return 0;
		n++;
	}
	return n > 0;
}

int frames_load_opts(const struct scan *s, double saturation, int threads, int raw_half, struct ps_frames *f,
		     struct sw_err *err)
{
	if (frames_begin(f, s->nlights, scan_role_frame(s, ROLE_DARK, BACKDROP_NONE) != NULL, s->srgb,
			 saturation, err))
		return sw_err_prefix(err, "%s", s->dir);
	int nitems = s->nlights + (scan_role_frame(s, ROLE_DARK, BACKDROP_NONE) ? 1 : 0);
	int nt = par_threads(threads);
	struct load_job j = { s, raw_half, f, sw_xcalloc((size_t)nt, sizeof *j.r) };
	/* frames develop side by side, one a core: LibRaw's own threads would oversubscribe them */
	for (int t = 0; t < nt; t++) {
		j.r[t].raw_threads = nt > 1 && nitems > 1 ? 1 : 0;
		j.r[t].raw_half = raw_half;
	}
	int rc = par_for_err(nt, nitems, &j, load_item, err);
	for (int t = 0; t < nt; t++)
		img_reader_free(&j.r[t]);
	free(j.r);
	if (rc || frames_end(f, s, err)) {
		frames_free(f);
		return -1;
	}
	return 0;
}

int frames_load_threads(const struct scan *s, double saturation, int threads, struct ps_frames *f,
			struct sw_err *err)
{
	return frames_load_opts(s, saturation, threads, 0, f, err);
}

int frames_load(const struct scan *s, double saturation, struct ps_frames *f, struct sw_err *err)
{
	return frames_load_threads(s, saturation, 0, f, err);
}

void frames_apply_gain(struct ps_frames *f, float *const *gain)
{
	size_t np = (size_t)f->w * (size_t)f->h;
	for (int k = 0; k < f->n; k++) {
		const float *g = gain[k];
		for (size_t i = 0; i < np; i++) {
			if (ps_sample_sat(f, k, i))
				continue;
			float v[3];
			int over = 0;
			for (int ch = 0; ch < 3; ch++) {
				v[ch] = ps_sample(f, k, ch, i) / f->unit * g[i] + 0.5f;
				over |= v[ch] > 65534.0f;
			}
			for (int ch = 0; ch < 3; ch++)
				*ps_at(f, f->slot[k], ch, i) = over ? PS_SAT16 : (uint16_t)v[ch];
		}
	}
	/* the dark frame is in the codes now */
	f->dark = 0;
	f->flatfield = 1;
}

int frames_load_mask(const struct scan *s, const char *file, int w, int h, float **out,
		     struct sw_err *err)
{
	*out = NULL;
	char path[PATH_MAX];
	if (scan_path(s, file, path, sizeof path))
		return sw_err_set(err, "%s: path too long", file);
	struct img im, fl;
	if (img_load(path, &im, NULL, err))
		return sw_err_prefix(err, "mask");
	/* a mask drawn on the full frames, for frames developed at half size: binned 2x2 */
	int bin = (im.w != w || im.h != h) && (im.w == 2 * w || im.w == 2 * w - 1) &&
		  (im.h == 2 * h || im.h == 2 * h - 1);
	if ((im.w != w || im.h != h) && !bin) {
		sw_err_set(err, "mask %s is %dx%d but the frames are %dx%d", file, im.w, im.h, w, h);
		img_free(&im);
		return -1;
	}
	int rc = img_to_float(&im, &fl, err);
	img_free(&im);
	if (rc)
		return -1;
	size_t np = (size_t)w * (size_t)h;
	float *m = sw_try_malloc_array(np, sizeof(float));
	if (!m) {
		img_free(&fl);
		return sw_err_set(err, "mask %s: out of memory", file);
	}
	const float *d = fl.data;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			int in = 0, all = 0;
			for (int dy = 0; dy <= bin; dy++)
				for (int dx = 0; dx <= bin; dx++) {
					int sx = bin ? 2 * x + dx : x, sy = bin ? 2 * y + dy : y;
					if (sx >= fl.w || sy >= fl.h)
						continue;
					size_t i = (size_t)sy * (size_t)fl.w + (size_t)sx;
					float v = 0;
					for (int c = 0; c < (fl.c >= 3 ? 3 : 1); c++)
						v = d[i * (size_t)fl.c + (size_t)c] > v ? d[i * (size_t)fl.c + (size_t)c] : v;
					in += v > 0.5f;
					all++;
				}
			m[(size_t)y * (size_t)w + (size_t)x] = 2 * in > all ? 1.0f : 0.0f;
		}
	img_free(&fl);
	*out = m;
	return 0;
}
