/* mapio.c: PNG and EXR writers for big maps, in row bands over threads. The compressed PNG
 * (what export_maps writes, see "compressed PNG" below) converts, filters and deflates each
 * band on its own thread, through our deflate coder (img/deflate.h) or zlib's. The uncompressed writers before it, 16-bit PNG with stored deflate blocks
 * and 32-bit float EXR, know every band's place in the file before any is encoded, so each
 * thread converts its rows and writes them with pwrite; only the PNG's Adler-32 is combined
 * at the end. They stay as bench/solve_export_bench.c's reference and for test fixtures: a 24 MP
 * scan's maps written both ways took 1.2 GB. */
#include "maps/mapio.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "img/deflate.h"
#include "math/par.h"
#include "math/range.h"
#include "math/vec8.h"

_Static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the EXR writer stores host-order floats");

#define BAND_BYTES ((size_t)1 << 20) /* raw bytes per band: small enough to stay in cache */
#define STORED_MAX 65535u            /* a stored deflate block holds at most this much */
#define SRGB_SEGS 16384              /* linear -> sRGB: piecewise linear over [0, 1] */

static float srgb_tab[SRGB_SEGS + 1];
static pthread_once_t srgb_once = PTHREAD_ONCE_INIT;

static void srgb_init(void)
{
	for (int i = 0; i <= SRGB_SEGS; i++)
		srgb_tab[i] = linear_to_srgb((float)i / SRGB_SEGS);
}

/* linear -> sRGB within 1e-6 (a tenth of a 16-bit code) of linear_to_srgb */
static inline float srgb_fast(float v)
{
	v = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f;
	float t = v * SRGB_SEGS;
	int i = (int)t;
	i = i < SRGB_SEGS ? i : SRGB_SEGS - 1;
	float f = t - (float)i;
	return srgb_tab[i] + (srgb_tab[i + 1] - srgb_tab[i]) * f;
}

/* linear -> sRGB for n samples of s into d (clamped to [0, 1]; NaN reads as 0). In AVX2 where
 * the CPU has it: v = 2^e m with m in [1, 2), so v^(1/2.4) = 2^(5e/12) m^(5/12): the first a
 * table of the ten octaves above 2^-9 (below it the curve is linear) in a register (vpermps),
 * the second a polynomial of degree 7 (within 1.6e-7: the result within 2e-7 of
 * linear_to_srgb, where the table is within 1e-6); elsewhere through srgb_fast. One way for
 * a whole file: the tail of fewer than 8 samples goes through the same vectors. */
#define SRGB_CHUNK 512

#if defined(__x86_64__)
#include <immintrin.h>
__attribute__((target("avx2,fma"))) static __m256 srgb8(__m256 v)
{
	const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
	v = _mm256_min_ps(_mm256_max_ps(v, zero), one); /* max(NaN, 0) is 0 */
	__m256i b = _mm256_castps_si256(v);
	__m256 m = _mm256_castsi256_ps(_mm256_or_si256(_mm256_and_si256(b, _mm256_set1_epi32(0x007fffff)),
						      _mm256_set1_epi32(0x3f800000)));
	__m256 u = _mm256_fmsub_ps(m, _mm256_set1_ps(2.0f), _mm256_set1_ps(3.0f)); /* [-1, 1) */
	__m256 p = _mm256_set1_ps(1.1494003e-05f);
	p = _mm256_fmadd_ps(p, u, _mm256_set1_ps(-4.28655806e-05f));
	p = _mm256_fmadd_ps(p, u, _mm256_set1_ps(0.000143551528f));
	p = _mm256_fmadd_ps(p, u, _mm256_set1_ps(-0.000601622958f));
	p = _mm256_fmadd_ps(p, u, _mm256_set1_ps(0.00281299377f));
	p = _mm256_fmadd_ps(p, u, _mm256_set1_ps(-0.0159891695f));
	p = _mm256_fmadd_ps(p, u, _mm256_set1_ps(0.16445188f));
	p = _mm256_fmadd_ps(p, u, _mm256_set1_ps(1.18405361f));
	/* 1.055 * 2^(5e/12) for e = -9 .. 0 (biased exponents 118 .. 127) */
	const __m256 lo = _mm256_setr_ps(0.0784133441f, 0.104669257f, 0.139716696f, 0.186499414f, 0.24894685f,
					 0.332304177f, 0.443572859f, 0.59209873f),
		     hi = _mm256_setr_ps(0.790356983f, 1.055f, 0, 0, 0, 0, 0, 0);
	__m256i k = _mm256_sub_epi32(_mm256_srli_epi32(b, 23), _mm256_set1_epi32(118));
	__m256 sc = _mm256_blendv_ps(_mm256_permutevar8x32_ps(lo, k), _mm256_permutevar8x32_ps(hi, k),
				     _mm256_castsi256_ps(_mm256_cmpgt_epi32(k, _mm256_set1_epi32(7))));
	__m256 r = _mm256_fmsub_ps(sc, p, _mm256_set1_ps(0.055f));
	__m256 lin = _mm256_mul_ps(v, _mm256_set1_ps(12.92f));
	return _mm256_blendv_ps(r, lin, _mm256_cmp_ps(v, _mm256_set1_ps(0.0031308f), _CMP_LE_OQ));
}

__attribute__((target("avx2,fma"))) static void srgb_avx2(const float *s, float *d, size_t n)
{
	size_t i = 0;
	for (; i + 8 <= n; i += 8)
		_mm256_storeu_ps(d + i, srgb8(_mm256_loadu_ps(s + i)));
	if (i < n) {
		float t[8] = { 0 };
		memcpy(t, s + i, (n - i) * sizeof *t);
		_mm256_storeu_ps(t, srgb8(_mm256_loadu_ps(t)));
		memcpy(d + i, t, (n - i) * sizeof *t);
	}
}
#endif

static void srgb_row(const float *s, float *d, size_t n)
{
#if defined(__x86_64__)
	if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
		srgb_avx2(s, d, n);
		return;
	}
#endif
	for (size_t i = 0; i < n; i++)
		d[i] = srgb_fast(s[i]);
}

/* ---- files --------------------------------------------------------------------------------- */

struct out {
	int fd;
	char tmp[4096];
	const char *path;
};

static int out_open(struct out *o, const char *path, struct sw_err *err)
{
	o->path = path;
	if (snprintf(o->tmp, sizeof o->tmp, "%s.tmp.%d", path, (int)getpid()) >= (int)sizeof o->tmp)
		return sw_err_set(err, "%s: path too long", path);
	o->fd = open(o->tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
	if (o->fd < 0)
		return sw_err_errno(err, "writing %s", path);
	return 0;
}

static int out_close(struct out *o, int ok, struct sw_err *err)
{
	if (!ok) {
		close(o->fd);
		unlink(o->tmp);
		return -1;
	}
	if (close(o->fd) < 0) {
		sw_err_errno(err, "writing %s", o->path);
		unlink(o->tmp);
		return -1;
	}
	/* a file renamed over an old one has its blocks allocated at once by ext4 (auto_da_alloc),
	 * so the next journal commit, the fsync of material.json, waits for every map to reach
	 * the disk: a solve into its old folder exported in 0.50 s where a new folder took 0.34
	 * (24 MP). The old file goes first; the new one takes its name, as in a new folder. */
	if (unlink(o->path) < 0 && errno != ENOENT) {
		sw_err_errno(err, "replacing %s", o->path);
		unlink(o->tmp);
		return -1;
	}
	if (rename(o->tmp, o->path) < 0) {
		sw_err_errno(err, "renaming %s into place", o->path);
		unlink(o->tmp);
		return -1;
	}
	return 0;
}

/* ---- the band pool ------------------------------------------------------------------------- */

static void be32(unsigned char *p, uint32_t v)
{
	p[0] = (unsigned char)(v >> 24);
	p[1] = (unsigned char)(v >> 16);
	p[2] = (unsigned char)(v >> 8);
	p[3] = (unsigned char)v;
}

static void le32(unsigned char *p, uint32_t v)
{
	p[0] = (unsigned char)v;
	p[1] = (unsigned char)(v >> 8);
	p[2] = (unsigned char)(v >> 16);
	p[3] = (unsigned char)(v >> 24);
}

/* ---- the range ----------------------------------------------------------------------------- */

void mapio_range(const struct img *im, int threads, float *lo, float *scale)
{
	float a, b;
	range_f32(im->data, (size_t)im->w * (size_t)im->h * (size_t)im->c, threads, &a, &b);
	*lo = a;
	*scale = b > a ? 1.0f / (b - a) : 0.0f;
}

/* ---- PNG ----------------------------------------------------------------------------------- */

static inline uint16_t fill_code(int v, int up, int vmax, int mid, int ones)
{
	return (uint16_t)(v << up | (v == 0 ? 0 : v == vmax ? ones : mid));
}

/* Row y of im as codes of o->bits bits in o's encoding (both PNG writers). One straight loop
 * per encoding. */
PAR_CLONES PAR_VECTORISE
static void png_codes(const struct img *im, const struct mapio_png *o, int y, uint16_t *restrict q)
{
	const int c = im->c;
	const size_t n = (size_t)im->w * (size_t)c;
	const float *restrict s = (const float *)im->data + (size_t)y * n;
	const float lo = o->lo, scale = o->scale;
	/* sig significant bits (PNG's sBIT): code v in the high bits, the low 16 - sig bits a
	 * constant half of their range (all 0 at v = 0, all 1 at the top code), so that readers
	 * ignoring sBIT get within a step of the value, 0 and 1 exactly, and the filtered low
	 * bytes keep nothing but v's own low bits (replicating v's top bits there would add
	 * noise to them wherever neighbours straddle a 256-code boundary) */
	const int sig = o->bits == 16 && o->sig ? o->sig : o->bits;
	const int vmax = (1 << sig) - 1, up = o->bits - sig;
	const float top = (float)vmax;
	const int mid = up ? 1 << (up - 1) : 0, ones = (1 << up) - 1;
#define CODE(v) fill_code((int)((v) * top + 0.5f), up, vmax, mid, ones)
#define CLAMP(v) ((v) > 0.0f ? ((v) < 1.0f ? (v) : 1.0f) : 0.0f) /* NaN reads as 0 */
	switch (o->enc) {
	case MAPIO_SRGB:
		/* in chunks through srgb_row (a multiple of 4 samples: a fourth channel, linear,
		 * is taken back from s) */
		for (size_t i0 = 0; i0 < n; i0 += SRGB_CHUNK) {
			const size_t m = n - i0 < SRGB_CHUNK ? n - i0 : SRGB_CHUNK;
			float t[SRGB_CHUNK];
			srgb_row(s + i0, t, m);
			if (c == 4)
				for (size_t k = 3; k < m; k += 4)
					t[k] = s[i0 + k];
			for (size_t k = 0; k < m; k++)
				q[i0 + k] = CODE(CLAMP(t[k]));
		}
		break;
	case MAPIO_SIGNED:
		for (size_t i = 0; i < n; i++) {
			float v = (s[i] + 1.0f) * 0.5f;
			q[i] = CODE(CLAMP(v));
		}
		break;
	case MAPIO_RANGE:
		for (size_t i = 0; i < n; i++) {
			float v = (s[i] - lo) * scale;
			q[i] = CODE(CLAMP(v));
		}
		break;
	case MAPIO_PLAIN:
		for (size_t i = 0; i < n; i++)
			q[i] = CODE(CLAMP(s[i]));
		break;
	}
#undef CODE
#undef CLAMP
}

void mapio_png_row(const struct img *im, const struct mapio_png *o, int y, uint16_t *q)
{
	pthread_once(&srgb_once, srgb_init);
	png_codes(im, o, y, q);
}

struct png_job {
	const char *path;
	const struct img *im;
	struct mapio_png opt; /* the encoding (16 bits, every one significant) */
	int fd, rows_per_band;
	size_t rowbytes;
	off_t *at;          /* [bands] file offset of band b's IDAT chunk */
	size_t *raw;        /* [bands] raw (filtered) bytes of band b */
	uint32_t *adler;    /* [bands] Adler-32 of band b's raw bytes */
	int last_band;
};

static size_t band_data_bytes(size_t raw, int first)
{
	size_t blocks = (raw + STORED_MAX - 1) / STORED_MAX;
	return raw + 5 * blocks + (first ? 2 : 0);
}

/* One row: filter byte 0, then big-endian codes; the byte swap is a loop of its own the
 * compiler vectorises. */
static void png_row(const struct png_job *j, int y, unsigned char *row, uint16_t *restrict q)
{
	const size_t n = (size_t)j->im->w * (size_t)j->im->c;
	png_codes(j->im, &j->opt, y, q);
	row[0] = 0; /* filter: none */
	unsigned char *restrict d = row + 1;
	for (size_t i = 0; i < n; i++) {
		d[2 * i] = (unsigned char)(q[i] >> 8);
		d[2 * i + 1] = (unsigned char)q[i];
	}
}

static int png_band(void *ctx, int b, int worker, struct sw_err *err)
{
	(void)worker;
	struct png_job *j = ctx;
	int y0 = b * j->rows_per_band, y1 = y0 + j->rows_per_band;
	y1 = y1 > j->im->h ? j->im->h : y1;
	size_t raw = j->raw[b], data = band_data_bytes(raw, b == 0);
	unsigned char *buf = sw_try_malloc_array(data + 12, 1);
	unsigned char *row = sw_try_malloc_array(j->rowbytes, 1);
	uint16_t *codes = sw_try_malloc_array(j->rowbytes / 2, sizeof(uint16_t));
	if (!buf || !row || !codes) {
		free(buf);
		free(row);
		free(codes);
		errno = ENOMEM;
		return sw_err_errno(err, "writing %s", j->path);
	}
	be32(buf, (uint32_t)data);
	memcpy(buf + 4, "IDAT", 4);
	unsigned char *d = buf + 8;
	if (b == 0) {
		*d++ = 0x78; /* deflate, 32K window */
		*d++ = 0x01; /* no preset dictionary, fastest; (0x78 << 8 | 0x01) % 31 == 0 */
	}
	size_t left_in_band = raw, left_in_block = 0;
	uLong adler = adler32(0L, Z_NULL, 0);
	for (int y = y0; y < y1; y++) {
		png_row(j, y, row, codes);
		adler = adler32(adler, row, (uInt)j->rowbytes);
		size_t done = 0;
		while (done < j->rowbytes) {
			if (left_in_block == 0) {
				size_t blk = left_in_band < STORED_MAX ? left_in_band : STORED_MAX;
				int final = b == j->last_band && blk == left_in_band;
				d[0] = (unsigned char)(final ? 1 : 0);
				d[1] = (unsigned char)blk;
				d[2] = (unsigned char)(blk >> 8);
				d[3] = (unsigned char)~blk;
				d[4] = (unsigned char)(~blk >> 8);
				d += 5;
				left_in_block = blk;
			}
			size_t n = j->rowbytes - done < left_in_block ? j->rowbytes - done : left_in_block;
			memcpy(d, row + done, n);
			d += n;
			done += n;
			left_in_block -= n;
			left_in_band -= n;
		}
	}
	uLong crc = crc32(0L, buf + 4, (uInt)(data + 4));
	be32(buf + 8 + data, (uint32_t)crc);
	j->adler[b] = (uint32_t)adler;
	int rc = sw_pwrite_all(j->fd, buf, data + 12, j->at[b]);
	if (rc)
		sw_err_errno(err, "writing %s", j->path);
	free(codes);
	free(row);
	free(buf);
	return rc;
}

static void chunk(unsigned char *p, const char *type, const unsigned char *data, uint32_t len)
{
	be32(p, len);
	memcpy(p + 4, type, 4);
	if (len)
		memcpy(p + 8, data, len);
	be32(p + 8 + len, (uint32_t)crc32(0L, p + 4, len + 4));
}

/* The bytes before the first IDAT: signature, IHDR, and an sBIT chunk when fewer than bits
 * of them are significant (sig 0: all). */
#define PNG_HEAD_MAX (8 + 25 + 12 + 4)
static size_t png_head(unsigned char head[PNG_HEAD_MAX], const struct img *im, int bits, int sig)
{
	static const unsigned char magic[8] = { 0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n' };
	static const unsigned char color[5] = { 0, 0, 4, 2, 6 }; /* grey, -, grey+alpha, RGB, RGBA */
	memcpy(head, magic, 8);
	unsigned char ihdr[13];
	be32(ihdr, (uint32_t)im->w);
	be32(ihdr + 4, (uint32_t)im->h);
	ihdr[8] = (unsigned char)bits;
	ihdr[9] = color[im->c];
	ihdr[10] = ihdr[11] = ihdr[12] = 0;
	chunk(head + 8, "IHDR", ihdr, 13);
	size_t n = 8 + 25;
	if (sig && sig < bits) {
		unsigned char sb[4] = { (unsigned char)sig, (unsigned char)sig, (unsigned char)sig, (unsigned char)sig };
		chunk(head + n, "sBIT", sb, (uint32_t)im->c);
		n += 12 + (size_t)im->c;
	}
	return n;
}

/* The last IDAT (the zlib stream's Adler-32, the bands' combined) and IEND at `at`. */
static int png_tail(int fd, off_t at, const uint32_t *adler, const size_t *raw, int bands, const char *path,
		    struct sw_err *err)
{
	uLong a = adler32(0L, Z_NULL, 0);
	for (int b = 0; b < bands; b++)
		a = adler32_combine(a, adler[b], (z_off_t)raw[b]);
	unsigned char tail[16 + 12], ad[4];
	be32(ad, (uint32_t)a);
	chunk(tail, "IDAT", ad, 4);
	chunk(tail + 16, "IEND", NULL, 0);
	if (sw_pwrite_all(fd, tail, sizeof tail, at))
		return sw_err_errno(err, "writing %s", path);
	return 0;
}

int mapio_write_png16(const char *path, const struct img *im, enum mapio_enc enc, float lo,
		      float scale, int threads, struct sw_err *err)
{
	if (im->type != IMG_F32 || im->c < 1 || im->c > 4 || im->w <= 0 || im->h <= 0)
		return sw_err_set(err, "%s: a PNG map needs a float image of 1 to 4 channels", path);
	pthread_once(&srgb_once, srgb_init);
	struct png_job j;
	memset(&j, 0, sizeof j);
	j.im = im;
	mapio_png_default(&j.opt);
	j.opt.enc = enc;
	j.opt.lo = lo;
	j.opt.scale = scale;
	j.rowbytes = 1 + (size_t)im->w * (size_t)im->c * 2;
	j.rows_per_band = (int)(BAND_BYTES / j.rowbytes);
	j.rows_per_band = j.rows_per_band < 1 ? 1 : j.rows_per_band;
	int bands = (im->h + j.rows_per_band - 1) / j.rows_per_band;
	j.last_band = bands - 1;
	j.at = sw_xcalloc((size_t)bands, sizeof *j.at);
	j.raw = sw_xcalloc((size_t)bands, sizeof *j.raw);
	j.adler = sw_xcalloc((size_t)bands, sizeof *j.adler);
	unsigned char head[PNG_HEAD_MAX];
	const size_t nhead = png_head(head, im, 16, 0);
	off_t at = (off_t)nhead;
	for (int b = 0; b < bands; b++) {
		int rows = b == bands - 1 ? im->h - b * j.rows_per_band : j.rows_per_band;
		j.raw[b] = (size_t)rows * j.rowbytes;
		j.at[b] = at;
		at += (off_t)(band_data_bytes(j.raw[b], b == 0) + 12);
	}
	struct out o;
	int rc = -1;
	if (out_open(&o, path, err))
		goto out_free;
	j.fd = o.fd;
	j.path = path;
	int ok = sw_pwrite_all(o.fd, head, nhead, 0) == 0;
	if (!ok)
		sw_err_errno(err, "writing %s", path);
	else
		ok = par_for_err(threads, bands, &j, png_band, err) == 0;
	if (ok)
		ok = png_tail(o.fd, at, j.adler, j.raw, bands, path, err) == 0;
	rc = out_close(&o, ok, err);
out_free:
	free(j.at);
	free(j.raw);
	free(j.adler);
	return rc;
}

/* ---- compressed PNG ------------------------------------------------------------------------
 * Row bands over threads. Each band's rows are converted to codes, filtered into a buffer of
 * the band (about 1 MB, in cache), and deflated as one raw deflate stream ended at a byte
 * boundary and not final (defl_sync, or zlib's sync flush) so that the bands' streams joined
 * are one zlib stream; the last band finishes it. Our coder (img/deflate.h) writes one block
 * a band, coded for the band's own counts; zlib's (the reference) takes the level and
 * strategy asked. A band's size is known only once it is compressed: bands are handed out in
 * order and each waits for the one before it to be written (its offset), then writes its IDAT
 * chunk with pwrite. The Adler-32s are combined at the end. */

/* One thread's buffers, reused from band to band. */
struct zpng_scratch {
	unsigned char *band;  /* the band's filtered rows */
	unsigned char *out;   /* the IDAT chunk: length, type, data, CRC */
	size_t out_cap;
	uint16_t *codes;      /* a row's codes */
	unsigned char *rows[2]; /* a row's bytes and the row above's, unfiltered */
};

struct zpng_job {
	const char *path;
	const struct img *im;
	struct mapio_png opt;
	int fd, rows_per_band, bands;
	size_t rowbytes;        /* filter byte + samples */
	uint32_t *adler;        /* [bands] */
	size_t *raw;            /* [bands] raw bytes */
	struct zpng_scratch *scratch; /* [workers] */
	pthread_mutex_t lock;
	pthread_cond_t turn;
	int next;               /* the band whose turn it is to be written */
	int failed;             /* a band failed: the others stop waiting */
	struct sw_err first;    /* what the first band to fail said: the bands after it say the same */
	off_t at;               /* where the next band's chunk goes */
};

/* PNG's Paeth predictor of a byte from the one to its left (a), above (b) and above left (c),
 * in 16-bit arithmetic (|a + b - 2c| <= 510), so that the compiler can take 16 lanes a vector. */
static inline int16_t paeth(int16_t a, int16_t b, int16_t c)
{
	int16_t pa = (int16_t)(b - c), pb = (int16_t)(a - c), pc = (int16_t)(pa + pb);
	pa = pa < 0 ? (int16_t)-pa : pa;
	pb = pb < 0 ? (int16_t)-pb : pb;
	pc = pc < 0 ? (int16_t)-pc : pc;
	return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
}

/* The row's bytes as the PNG holds them from its codes: 8-bit, or 16-bit big-endian. */
PAR_CLONES PAR_VECTORISE
static void zpng_bytes(int bits, const uint16_t *restrict q, size_t n, unsigned char *restrict x)
{
	if (bits == 8) {
		for (size_t i = 0; i < n; i++)
			x[i] = (unsigned char)q[i];
		return;
	}
	for (size_t i = 0; i < n; i++) {
		x[2 * i] = (unsigned char)(q[i] >> 8);
		x[2 * i + 1] = (unsigned char)q[i];
	}
}

/* Paeth over bytes [from, n) of a row x with the row above u, bpp bytes a pixel, into d. */
PAR_CLONES PAR_VECTORISE
static void paeth_bytes(const unsigned char *restrict x, const unsigned char *restrict u, unsigned char *restrict d,
			size_t from, size_t n, size_t bpp)
{
	for (size_t i = from; i < n; i++)
		d[i] = (unsigned char)(x[i] - paeth(x[i - bpp], u[i], u[i - bpp]));
}

#if defined(__x86_64__)
#include <immintrin.h>
/* The same in AVX2, 16 bytes a step widened to 16-bit lanes: four times the compiler's. */
__attribute__((target("avx2"))) static size_t paeth_avx2(const unsigned char *x, const unsigned char *u,
							  unsigned char *d, size_t from, size_t n, size_t bpp)
{
	size_t i = from;
	for (; i + 16 <= n; i += 16) {
		__m256i a = _mm256_cvtepu8_epi16(_mm_loadu_si128((const __m128i *)(x + i - bpp)));
		__m256i b = _mm256_cvtepu8_epi16(_mm_loadu_si128((const __m128i *)(u + i)));
		__m256i c = _mm256_cvtepu8_epi16(_mm_loadu_si128((const __m128i *)(u + i - bpp)));
		__m256i bc = _mm256_sub_epi16(b, c), ac = _mm256_sub_epi16(a, c);
		__m256i pa = _mm256_abs_epi16(bc), pb = _mm256_abs_epi16(ac),
			pc = _mm256_abs_epi16(_mm256_add_epi16(bc, ac));
		__m256i not_a = _mm256_or_si256(_mm256_cmpgt_epi16(pa, pb), _mm256_cmpgt_epi16(pa, pc));
		__m256i p = _mm256_blendv_epi8(b, c, _mm256_cmpgt_epi16(pb, pc));
		p = _mm256_blendv_epi8(a, p, not_a);
		__m128i p8 = _mm_packus_epi16(_mm256_castsi256_si128(p), _mm256_extracti128_si256(p, 1));
		_mm_storeu_si128((__m128i *)(d + i), _mm_sub_epi8(_mm_loadu_si128((const __m128i *)(x + i)), p8));
	}
	return i;
}
#endif

/* A row's filter byte and filtered bytes into d from its bytes x (nb of them) and the row
 * above's (u, NULL on the first row: Up is then no filter, Paeth is Sub), bpp bytes a pixel:
 * PNG filters bytes, so a 16-bit sample's high byte is predicted from high bytes, its low
 * from low. */
PAR_CLONES PAR_VECTORISE
static void zpng_filter(enum mapio_filter f, const unsigned char *restrict x, const unsigned char *restrict u,
			size_t nb, size_t bpp, unsigned char *restrict d)
{
	if (f == MAPIO_FILTER_UP && !u)
		f = MAPIO_FILTER_NONE; /* nothing above the first row: Up would be the row itself */
	if (f == MAPIO_FILTER_PAETH && !u)
		f = MAPIO_FILTER_SUB;  /* Paeth with zeros above */
	static const unsigned char type[] = { [MAPIO_FILTER_NONE] = 0, [MAPIO_FILTER_SUB] = 1,
					      [MAPIO_FILTER_UP] = 2, [MAPIO_FILTER_PAETH] = 4 };
	d[0] = type[f];
	d++;
	const size_t lead = bpp < nb ? bpp : nb; /* the first pixel's bytes: nothing to the left */
	switch (f) {
	case MAPIO_FILTER_NONE:
		memcpy(d, x, nb);
		break;
	case MAPIO_FILTER_UP:
		for (size_t i = 0; i < nb; i++)
			d[i] = (unsigned char)(x[i] - u[i]);
		break;
	case MAPIO_FILTER_SUB:
		memcpy(d, x, lead);
		for (size_t i = lead; i < nb; i++)
			d[i] = (unsigned char)(x[i] - x[i - bpp]);
		break;
	case MAPIO_FILTER_PAETH: {
		for (size_t i = 0; i < lead; i++) /* nothing to the left: Paeth is Up */
			d[i] = (unsigned char)(x[i] - u[i]);
		size_t i = lead;
#if defined(__x86_64__)
		if (__builtin_cpu_supports("avx2"))
			i = paeth_avx2(x, u, d, i, nb, bpp);
#endif
		paeth_bytes(x, u, d, i, nb, bpp);
		break;
	}
	}
}

/* Waits for band b's turn to be written: 0, or -1 with err the failed band's error (whichever
 * band's error par_for_err keeps, it names the cause, not "an earlier band failed"). */
static int zpng_wait_turn(struct zpng_job *j, int b, struct sw_err *err)
{
	pthread_mutex_lock(&j->lock);
	while (j->next != b && !j->failed)
		pthread_cond_wait(&j->turn, &j->lock);
	int failed = j->failed;
	if (failed)
		*err = j->first;
	pthread_mutex_unlock(&j->lock);
	return failed ? -1 : 0;
}

/* Band done: written (e NULL, len bytes) or failed with e. */
static void zpng_done(struct zpng_job *j, const struct sw_err *e, off_t len)
{
	pthread_mutex_lock(&j->lock);
	if (e) {
		if (!j->failed)
			j->first = *e;
		j->failed = 1;
	} else {
		j->at += len;
		j->next++;
	}
	pthread_cond_broadcast(&j->turn);
	pthread_mutex_unlock(&j->lock);
}

/* The band's filtered rows deflated by zlib into data[0..cap): returns the bytes written, or 0
 * with err set. */
static size_t zpng_zlib(struct zpng_job *j, int b, const unsigned char *raw, size_t n, unsigned char *data,
			size_t cap, struct sw_err *err)
{
	z_stream z;
	memset(&z, 0, sizeof z);
	if (deflateInit2(&z, j->opt.level, Z_DEFLATED, -15, 8, j->opt.strategy) != Z_OK) {
		sw_err_set(err, "writing %s: zlib's deflate would not start", j->path);
		return 0;
	}
	z.next_in = (unsigned char *)raw;
	z.avail_in = (uInt)n;
	z.next_out = data;
	z.avail_out = (uInt)cap;
	int zrc = deflate(&z, b == j->bands - 1 ? Z_FINISH : Z_SYNC_FLUSH);
	size_t len = (size_t)(z.next_out - data);
	int ok = (zrc == Z_OK || zrc == Z_STREAM_END) && z.avail_in == 0;
	deflateEnd(&z);
	if (!ok) {
		sw_err_set(err, "writing %s: deflate failed (%d)", j->path, zrc);
		return 0;
	}
	return len;
}

/* The bytes a band's deflate data may take, zlib header included. */
static size_t zpng_data_bound(const struct zpng_job *j, size_t raw)
{
	if (j->opt.coder == MAPIO_CODER_ZLIB)
		return compressBound((uLong)raw) + 64;
	return 2 + defl_block_bound(raw) + 5;
}

static int zpng_band(void *ctx, int b, int worker, struct sw_err *err)
{
	struct zpng_job *j = ctx;
	struct zpng_scratch *s = &j->scratch[worker];
	const size_t n = (size_t)j->im->w * (size_t)j->im->c;
	if (!s->band) {
		size_t full = (size_t)j->rows_per_band * j->rowbytes;
		s->out_cap = 8 + zpng_data_bound(j, full) + 4;
		s->band = sw_try_malloc_array(full, 1);
		s->out = sw_try_malloc_array(s->out_cap, 1);
		s->codes = sw_try_malloc_array(n, sizeof(uint16_t));
		s->rows[0] = sw_try_malloc_array(j->rowbytes, 1);
		s->rows[1] = sw_try_malloc_array(j->rowbytes, 1);
		if (!s->band || !s->out || !s->codes || !s->rows[0] || !s->rows[1]) {
			errno = ENOMEM;
			sw_err_errno(err, "writing %s", j->path);
			zpng_done(j, err, 0);
			return -1;
		}
	}
	int y0 = b * j->rows_per_band, y1 = y0 + j->rows_per_band;
	y1 = y1 > j->im->h ? j->im->h : y1;
	size_t raw = (size_t)(y1 - y0) * j->rowbytes;
	j->raw[b] = raw;
	const size_t nb = j->rowbytes - 1, bpp = (size_t)j->im->c * (size_t)j->opt.bits / 8;
	unsigned char *cur = s->rows[0], *above = s->rows[1];
	const int up = j->opt.filter == MAPIO_FILTER_UP || j->opt.filter == MAPIO_FILTER_PAETH;
	if (up && y0 > 0) {
		png_codes(j->im, &j->opt, y0 - 1, s->codes);
		zpng_bytes(j->opt.bits, s->codes, n, above);
	}
	for (int y = y0; y < y1; y++) {
		png_codes(j->im, &j->opt, y, s->codes);
		zpng_bytes(j->opt.bits, s->codes, n, cur);
		zpng_filter(j->opt.filter, cur, y > 0 ? above : NULL, nb, bpp, s->band + (size_t)(y - y0) * j->rowbytes);
		unsigned char *t = above;
		above = cur;
		cur = t;
	}
	j->adler[b] = defl_adler32(1, s->band, raw);
	unsigned char *data = s->out + 8, *d = data;
	const int last = b == j->bands - 1;
	if (b == 0) {
		*d++ = 0x78; /* deflate, 32K window */
		*d++ = 0x01; /* (0x78 << 8 | 0x01) % 31 == 0 */
	}
	size_t len;
	if (j->opt.coder == MAPIO_CODER_ZLIB) {
		size_t k = zpng_zlib(j, b, s->band, raw, d, s->out_cap - 12 - (size_t)(d - data), err);
		if (!k) {
			zpng_done(j, err, 0);
			return -1;
		}
		len = (size_t)(d - data) + k;
	} else {
		uint32_t freq[DEFL_NSYM];
		memset(freq, 0, sizeof freq);
		defl_count(s->band, raw, freq);
		struct defl df;
		defl_start(&df, d);
		defl_block(&df, s->band, raw, freq, last);
		if (!last)
			defl_sync(&df);
		len = (size_t)(defl_end(&df) - data);
	}
	be32(s->out, (uint32_t)len);
	memcpy(s->out + 4, "IDAT", 4);
	be32(data + len, defl_crc32(0, s->out + 4, len + 4));
	if (zpng_wait_turn(j, b, err))
		return -1;
	int rc = sw_pwrite_all(j->fd, s->out, len + 12, j->at);
	if (rc)
		sw_err_errno(err, "writing %s", j->path);
	zpng_done(j, rc ? err : NULL, (off_t)(len + 12));
	return rc;
}

void mapio_png_default(struct mapio_png *o)
{
	memset(o, 0, sizeof *o);
	o->bits = 16;
	o->enc = MAPIO_PLAIN;
	o->scale = 1.0f;
	o->coder = MAPIO_CODER_OURS;
	o->level = 1;
	o->strategy = Z_DEFAULT_STRATEGY;
	o->filter = MAPIO_FILTER_UP;
	o->threads = 0;
}

const char *mapio_png_compression(const struct mapio_png *o, char *buf, size_t size)
{
	const char *filter = o->filter == MAPIO_FILTER_UP ? "Up" : o->filter == MAPIO_FILTER_SUB ? "Sub"
			     : o->filter == MAPIO_FILTER_PAETH ? "Paeth" : "no";
	if (o->coder == MAPIO_CODER_OURS)
		snprintf(buf, size, "deflate-huffman (literals and runs, %s filter)", filter);
	else
		snprintf(buf, size, "deflate (zlib level %d, %s, %s filter)", o->level,
			 o->strategy == Z_RLE ? "RLE" : o->strategy == Z_HUFFMAN_ONLY ? "Huffman only" : "default strategy",
			 filter);
	return buf;
}

int mapio_write_png(const char *path, const struct img *im, const struct mapio_png *opt,
		    struct sw_err *err)
{
	if (im->type != IMG_F32 || im->c < 1 || im->c > 4 || im->w <= 0 || im->h <= 0)
		return sw_err_set(err, "%s: a PNG map needs a float image of 1 to 4 channels", path);
	if (opt->bits != 8 && opt->bits != 16)
		return sw_err_set(err, "%s: a PNG map has 8 or 16 bits, not %d", path, opt->bits);
	if (opt->coder != MAPIO_CODER_OURS && opt->coder != MAPIO_CODER_ZLIB)
		return sw_err_set(err, "%s: unknown deflate coder %d", path, (int)opt->coder);
	if (opt->coder == MAPIO_CODER_ZLIB && (opt->level < 0 || opt->level > 9))
		return sw_err_set(err, "%s: zlib level %d is not 0 to 9", path, opt->level);
	if (opt->filter != MAPIO_FILTER_NONE && opt->filter != MAPIO_FILTER_SUB && opt->filter != MAPIO_FILTER_UP &&
	    opt->filter != MAPIO_FILTER_PAETH)
		return sw_err_set(err, "%s: unknown PNG filter %d", path, (int)opt->filter);
	if (opt->sig && (opt->bits != 16 || opt->sig < 8 || opt->sig > 16))
		return sw_err_set(err, "%s: a 16-bit PNG map keeps 8 to 16 significant bits, not %d", path, opt->sig);
	if ((size_t)im->w * (size_t)im->c > ((size_t)1 << 30) / (size_t)opt->bits)
		return sw_err_set(err, "%s: a PNG row of %d x %d samples is too long", path, im->w, im->c);
	pthread_once(&srgb_once, srgb_init);
	struct zpng_job j;
	memset(&j, 0, sizeof j);
	j.im = im;
	j.opt = *opt;
	j.path = path;
	j.rowbytes = 1 + (size_t)im->w * (size_t)im->c * (size_t)opt->bits / 8;
	j.rows_per_band = (int)(BAND_BYTES / j.rowbytes);
	j.rows_per_band = j.rows_per_band < 1 ? 1 : j.rows_per_band;
	j.bands = (im->h + j.rows_per_band - 1) / j.rows_per_band;
	int workers = par_threads(opt->threads);
	j.adler = sw_xcalloc((size_t)j.bands, sizeof *j.adler);
	j.raw = sw_xcalloc((size_t)j.bands, sizeof *j.raw);
	j.scratch = sw_xcalloc((size_t)workers, sizeof *j.scratch);
	pthread_mutex_init(&j.lock, NULL);
	pthread_cond_init(&j.turn, NULL);
	struct out o;
	int rc = -1;
	if (out_open(&o, path, err))
		goto out_free;
	j.fd = o.fd;
	unsigned char head[PNG_HEAD_MAX];
	size_t nhead = png_head(head, im, opt->bits, opt->sig);
	j.at = (off_t)nhead;
	int ok = sw_pwrite_all(o.fd, head, nhead, 0) == 0;
	if (!ok)
		sw_err_errno(err, "writing %s", path);
	else
		ok = par_for_err(workers, j.bands, &j, zpng_band, err) == 0;
	if (ok)
		ok = png_tail(o.fd, j.at, j.adler, j.raw, j.bands, path, err) == 0;
	rc = out_close(&o, ok, err);
out_free:
	for (int w = 0; w < workers; w++) {
		free(j.scratch[w].band);
		free(j.scratch[w].out);
		free(j.scratch[w].codes);
		free(j.scratch[w].rows[0]);
		free(j.scratch[w].rows[1]);
	}
	free(j.scratch);
	pthread_cond_destroy(&j.turn);
	pthread_mutex_destroy(&j.lock);
	free(j.adler);
	free(j.raw);
	return rc;
}

/* ---- EXR ----------------------------------------------------------------------------------- */

struct exr_job {
	const char *path;
	const struct img *im;
	int fd, rows_per_band;
	off_t first;        /* offset of scan line 0's block */
	size_t line;        /* bytes of one scan-line block */
	int order[4];       /* channel written k-th (names sorted: A B G R, or Y) */
};

static int exr_band(void *ctx, int b, int worker, struct sw_err *err)
{
	(void)worker;
	struct exr_job *j = ctx;
	const struct img *im = j->im;
	int y0 = b * j->rows_per_band, y1 = y0 + j->rows_per_band;
	y1 = y1 > im->h ? im->h : y1;
	size_t n = (size_t)(y1 - y0) * j->line;
	unsigned char *buf = sw_try_malloc_array(n, 1);
	if (!buf) {
		errno = ENOMEM;
		return sw_err_errno(err, "writing %s", j->path);
	}
	const int c = im->c, w = im->w;
	for (int y = y0; y < y1; y++) {
		unsigned char *d = buf + (size_t)(y - y0) * j->line;
		le32(d, (uint32_t)y);
		le32(d + 4, (uint32_t)(j->line - 8));
		float *f = (float *)(d + 8); /* 8-byte aligned in a malloc'd buffer: little endian */
		const float *s = (const float *)im->data + (size_t)y * (size_t)w * (size_t)c;
		for (int k = 0; k < c; k++) {
			int ch = j->order[k];
			float *o = f + (size_t)k * (size_t)w;
			for (int x = 0; x < w; x++)
				o[x] = s[(size_t)x * (size_t)c + (size_t)ch];
		}
	}
	int rc = sw_pwrite_all(j->fd, buf, n, j->first + (off_t)((size_t)y0 * j->line));
	if (rc)
		sw_err_errno(err, "writing %s", j->path);
	free(buf);
	return rc;
}

static unsigned char *attr(unsigned char *p, const char *name, const char *type, const void *v,
			   uint32_t size)
{
	size_t ln = strlen(name) + 1, lt = strlen(type) + 1;
	memcpy(p, name, ln);
	p += ln;
	memcpy(p, type, lt);
	p += lt;
	le32(p, size);
	p += 4;
	memcpy(p, v, size);
	return p + size;
}

int mapio_write_exr(const char *path, const struct img *im, int threads, struct sw_err *err)
{
	if (im->type != IMG_F32 || (im->c != 1 && im->c != 3 && im->c != 4) || im->w <= 0 || im->h <= 0)
		return sw_err_set(err, "%s: an EXR map needs a float image of 1, 3 or 4 channels", path);
	struct exr_job j;
	memset(&j, 0, sizeof j);
	j.im = im;
	static const char *names1[] = { "Y" }, *names3[] = { "B", "G", "R" }, *names4[] = { "A", "B", "G", "R" };
	static const int order1[] = { 0 }, order3[] = { 2, 1, 0 }, order4[] = { 3, 2, 1, 0 };
	const char **names = im->c == 1 ? names1 : im->c == 3 ? names3 : names4;
	memcpy(j.order, im->c == 1 ? order1 : im->c == 3 ? order3 : order4, sizeof(int) * (size_t)im->c);
	unsigned char head[1024], *p = head;
	static const unsigned char magic[8] = { 0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0 };
	memcpy(p, magic, 8);
	p += 8;
	unsigned char chl[4 * 18 + 1], *q = chl;
	for (int k = 0; k < im->c; k++) {
		*q++ = (unsigned char)names[k][0];
		*q++ = 0;
		le32(q, 2); /* FLOAT */
		q[4] = 0;   /* pLinear */
		q[5] = q[6] = q[7] = 0;
		le32(q + 8, 1);
		le32(q + 12, 1);
		q += 16;
	}
	*q++ = 0;
	p = attr(p, "channels", "chlist", chl, (uint32_t)(q - chl));
	unsigned char none = 0;
	p = attr(p, "compression", "compression", &none, 1);
	unsigned char box[16];
	le32(box, 0);
	le32(box + 4, 0);
	le32(box + 8, (uint32_t)(im->w - 1));
	le32(box + 12, (uint32_t)(im->h - 1));
	p = attr(p, "dataWindow", "box2i", box, 16);
	p = attr(p, "displayWindow", "box2i", box, 16);
	p = attr(p, "lineOrder", "lineOrder", &none, 1);
	float one = 1.0f, zero2[2] = { 0.0f, 0.0f };
	p = attr(p, "pixelAspectRatio", "float", &one, 4);
	p = attr(p, "screenWindowCenter", "v2f", zero2, 8);
	p = attr(p, "screenWindowWidth", "float", &one, 4);
	*p++ = 0;
	size_t hlen = (size_t)(p - head);
	j.line = 8 + (size_t)im->w * (size_t)im->c * 4;
	j.first = (off_t)(hlen + 8 * (size_t)im->h);
	j.rows_per_band = (int)(BAND_BYTES / j.line);
	j.rows_per_band = j.rows_per_band < 1 ? 1 : j.rows_per_band;
	int bands = (im->h + j.rows_per_band - 1) / j.rows_per_band;
	uint64_t *offs = sw_try_malloc_array((size_t)im->h, sizeof *offs);
	if (!offs)
		return sw_err_set(err, "%s: out of memory", path);
	for (int y = 0; y < im->h; y++)
		offs[y] = (uint64_t)j.first + (uint64_t)y * j.line; /* little endian on x86 and arm */
	struct out o;
	if (out_open(&o, path, err)) {
		free(offs);
		return -1;
	}
	j.fd = o.fd;
	j.path = path;
	int ok = sw_pwrite_all(o.fd, head, hlen, 0) == 0 &&
		 sw_pwrite_all(o.fd, offs, 8 * (size_t)im->h, (off_t)hlen) == 0;
	free(offs);
	if (!ok)
		sw_err_errno(err, "writing %s", path);
	else
		ok = par_for_err(threads, bands, &j, exr_band, err) == 0;
	return out_close(&o, ok, err);
}
