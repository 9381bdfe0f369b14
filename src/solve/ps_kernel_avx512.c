/* ps_kernel_avx512.c: the photometric solve's kernel for x86-64 with AVX-512 (F, BW, VL),
 * chosen at run time (ps_have_avx512): the AVX2 kernel's arithmetic (ps_kernel_avx2.c) on
 * sixteen pixels at a time, two blocks of the stack side by side in each 512-bit register.
 * The kernel is bound by how many instructions it issues, not by memory or by any one
 * unit; sixteen lanes halve the count, mask registers replace blends, broadcasts fold into
 * the FMAs that use them, and 32 registers hold a block's lights without spilling.
 *
 * A pair of blocks whose pixels all use the same lights takes its pseudo-inverse from the
 * table once; otherwise one per distinct subset, kept where the lanes use it. An odd block
 * at the end of a task, or the frame's last partial block, goes to the AVX2 kernel. */
#include "solve/ps_kernel.h"

#if defined(__x86_64__) && defined(__GNUC__)

#include <float.h>
#include <immintrin.h>
#include <string.h>

#define TARGET __attribute__((target("avx512f,avx512bw,avx512vl,avx2,fma")))
#define INLINE static inline __attribute__((always_inline))
#define W 16 /* lanes: two blocks */

int ps_have_avx512(void)
{
	__builtin_cpu_init();
	return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
	       __builtin_cpu_supports("avx512vl") && ps_have_avx2();
}

/* A mask's bits in a GPR. (GCC 12 can spill a mask with a 16-bit store and read it back
 * with a 32-bit load, garbage above bit 15, when the conversion is left to it; seen under
 * -fsanitize=address, an endless loop in the subset search.) */
TARGET INLINE unsigned bits(__mmask16 k)
{
	unsigned r;
	__asm__("kmovw %1, %0" : "=r"(r) : "k"(k));
	return r;
}

/* 1/x and 1/sqrt(x) for x > 0 (finite, normal) to about 2^-22, as in the AVX2 kernel. */
TARGET INLINE __m512 recip_nr(__m512 x)
{
	__m512 r = _mm512_rcp14_ps(x);
	return _mm512_mul_ps(r, _mm512_fnmadd_ps(x, r, _mm512_set1_ps(2.0f)));
}

TARGET INLINE __m512 rsqrt_nr(__m512 x)
{
	__m512 r = _mm512_rsqrt14_ps(x);
	__m512 hx = _mm512_mul_ps(x, _mm512_set1_ps(0.5f));
	return _mm512_mul_ps(r, _mm512_fnmadd_ps(hx, _mm512_mul_ps(r, r), _mm512_set1_ps(1.5f)));
}

/* x, y, z of 16 pixels to 48 interleaved floats: per output vector, x and y merged by one
 * two-source permute, z by a second. */
TARGET INLINE void store3(float *out, __m512 x, __m512 y, __m512 z)
{
	const __m512i a0 = _mm512_setr_epi32(0, 16, 0, 1, 17, 0, 2, 18, 0, 3, 19, 0, 4, 20, 0, 5);
	const __m512i b0 = _mm512_setr_epi32(0, 1, 16, 3, 4, 17, 6, 7, 18, 9, 10, 19, 12, 13, 20, 15);
	const __m512i a1 = _mm512_setr_epi32(21, 0, 6, 22, 0, 7, 23, 0, 8, 24, 0, 9, 25, 0, 10, 26);
	const __m512i b1 = _mm512_setr_epi32(0, 21, 2, 3, 22, 5, 6, 23, 8, 9, 24, 11, 12, 25, 14, 15);
	const __m512i a2 = _mm512_setr_epi32(0, 11, 27, 0, 12, 28, 0, 13, 29, 0, 14, 30, 0, 15, 31, 0);
	const __m512i b2 = _mm512_setr_epi32(26, 1, 2, 27, 4, 5, 28, 7, 8, 29, 10, 11, 30, 13, 14, 31);
	_mm512_storeu_ps(out, _mm512_permutex2var_ps(_mm512_permutex2var_ps(x, a0, y), b0, z));
	_mm512_storeu_ps(out + 16, _mm512_permutex2var_ps(_mm512_permutex2var_ps(x, a1, y), b1, z));
	_mm512_storeu_ps(out + 32, _mm512_permutex2var_ps(_mm512_permutex2var_ps(x, a2, y), b2, z));
}

/* 16 codes: 8 from each block */
TARGET INLINE __m256i load16(const uint16_t *q0, const uint16_t *q1)
{
	return _mm256_inserti128_si256(_mm256_castsi128_si256(_mm_loadu_si128((const __m128i *)q0)),
				       _mm_loadu_si128((const __m128i *)q1), 1);
}

TARGET INLINE __m512 to_float(__m256i c)
{
	return _mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(c));
}

/* x = P y for one subset's P ([3][n]), even and odd lights summed apart */
TARGET INLINE void apply_pinv(const float *P, const __m512 *Y, const int n, __m512 *x0, __m512 *x1, __m512 *x2)
{
	__m512 a[2][3];
	for (int h = 0; h < 2; h++)
		for (int i = 0; i < 3; i++)
			a[h][i] = _mm512_setzero_ps();
	for (int k = 0; k < n; k++)
		for (int i = 0; i < 3; i++)
			a[k & 1][i] = _mm512_fmadd_ps(_mm512_set1_ps(P[i * n + k]), Y[k], a[k & 1][i]);
	*x0 = _mm512_add_ps(a[0][0], a[1][0]);
	*x1 = _mm512_add_ps(a[0][1], a[1][1]);
	*x2 = _mm512_add_ps(a[0][2], a[1][2]);
}

struct vlanes {
	__m512i pix, fb;
	__m512 used, rsum;
};

/* Blocks blk and blk + 1 (both full): q0, q1 their codes, inside the lanes in the mask,
 * outputs from pixel i = blk * 8. */
TARGET INLINE void pair(const struct ps_task *t, const struct ps_kconst *K, struct ps_pcache *cache,
			const uint16_t *q0, const uint16_t *q1, __mmask16 inside, size_t i, struct ps_tally *st,
			struct vlanes *ln, const int n)
{
	const struct ps_pinv *p = t->p;
	const __m512 zero = _mm512_setzero_ps(), one = _mm512_set1_ps(1.0f);
	const __m512 lr = _mm512_set1_ps(0.2126f), lg = _mm512_set1_ps(0.7152f), lb = _mm512_set1_ps(0.0722f);
	const __m512 fullv = _mm512_set1_ps(K->full), saty = _mm512_set1_ps(K->sat_y);
	const __m256i ones16 = _mm256_set1_epi16(-1);
	__m512 R[SCAN_MAX_LIGHTS], G[SCAN_MAX_LIGHTS], B[SCAN_MAX_LIGHTS], Y[SCAN_MAX_LIGHTS];
	__mmask16 U[SCAN_MAX_LIGHTS];
	__m512 ymax = zero;
	__m256i dr = _mm256_setzero_si256(), dg = dr, db = dr;
	if (K->dark) {
		dr = load16(q0 + K->dark_off, q1 + K->dark_off);
		dg = load16(q0 + K->dark_off + PS_LANES, q1 + K->dark_off + PS_LANES);
		db = load16(q0 + K->dark_off + 2 * PS_LANES, q1 + K->dark_off + 2 * PS_LANES);
	}
	for (int k = 0; k < n; k++) {
		const size_t o = K->off[k];
		__m256i r = load16(q0 + o, q1 + o);
		__m256i g = load16(q0 + o + PS_LANES, q1 + o + PS_LANES);
		__m256i b = load16(q0 + o + 2 * PS_LANES, q1 + o + 2 * PS_LANES);
		__mmask16 sat = _mm256_cmpeq_epi16_mask(r, ones16);
		if (K->dark) {
			r = _mm256_subs_epu16(r, dr);
			g = _mm256_subs_epu16(g, dg);
			b = _mm256_subs_epu16(b, db);
		}
		R[k] = to_float(r);
		G[k] = to_float(g);
		B[k] = to_float(b);
		__m512 v = _mm512_fmadd_ps(lb, B[k], _mm512_fmadd_ps(lg, G[k], _mm512_mul_ps(lr, R[k])));
		Y[k] = _mm512_mask_blend_ps(sat, v, saty);
		ymax = _mm512_max_ps(ymax, _mm512_mask_blend_ps(sat, v, fullv));
	}
	const __m512 thr = _mm512_max_ps(_mm512_mul_ps(ymax, _mm512_set1_ps(t->shadow)), zero);
	__m512i cnti = _mm512_setzero_si512();
	const __m512i onei = _mm512_set1_epi32(1);
	uint64_t m = 0;
	unsigned mixed = 0;
	for (int k = 0; k < n; k++) {
		__mmask16 ok = _mm512_mask_cmp_ps_mask(_mm512_cmp_ps_mask(Y[k], thr, _CMP_GT_OQ) & inside, Y[k], saty,
						       _CMP_LT_OQ);
		U[k] = ok;
		Y[k] = _mm512_maskz_mov_ps(ok, Y[k]);
		cnti = _mm512_mask_add_epi32(cnti, ok, cnti, onei);
		unsigned mm = bits(ok);
		mixed |= (mm + 1) & 0xfffe; /* 0 for none and for all sixteen */
		m |= (uint64_t)(mm & 1) << k;
	}
	__m512 x0 = zero, x1 = zero, x2 = zero;
	if (!mixed) {
		const float *P = m ? ps_pinv_for(p, cache, m) : NULL;
		if (P)
			apply_pinv(P, Y, n, &x0, &x1, &x2);
	} else {
		__m512i mlo = _mm512_setzero_si512(), mhi = mlo;
		for (int k = 0; k < n; k++) {
			if (k < 32)
				mlo = _mm512_mask_or_epi32(mlo, U[k], mlo, _mm512_set1_epi32((int)(1u << k)));
			else
				mhi = _mm512_mask_or_epi32(mhi, U[k], mhi, _mm512_set1_epi32((int)(1u << (k - 32))));
		}
		unsigned pend = bits(_mm512_cmpgt_epi32_mask(cnti, _mm512_setzero_si512()));
		while (pend) {
			/* lane l's subset, in every lane */
			__m512i l = _mm512_set1_epi32(__builtin_ctz(pend));
			__m512i bl = _mm512_permutexvar_epi32(l, mlo);
			__mmask16 sel = _mm512_cmpeq_epi32_mask(mlo, bl);
			uint64_t ml = (uint32_t)_mm_cvtsi128_si32(_mm512_castsi512_si128(bl)), mh = 0;
			if (n > 32) { /* (a constant for the unrolled copies) */
				__m512i bh = _mm512_permutexvar_epi32(l, mhi);
				sel &= _mm512_cmpeq_epi32_mask(mhi, bh);
				mh = (uint32_t)_mm_cvtsi128_si32(_mm512_castsi512_si128(bh));
			}
			pend &= ~bits(sel);
			const float *P = ps_pinv_for(p, cache, mh << 32 | ml);
			if (!P)
				continue;
			__m512 s0, s1, s2;
			apply_pinv(P, Y, n, &s0, &s1, &s2);
			x0 = _mm512_mask_mov_ps(x0, sel, s0);
			x1 = _mm512_mask_mov_ps(x1, sel, s1);
			x2 = _mm512_mask_mov_ps(x2, sel, s2);
		}
	}
	/* normal and albedo from x = rho N */
	__m512 a2 = _mm512_fmadd_ps(x2, x2, _mm512_fmadd_ps(x1, x1, _mm512_mul_ps(x0, x0)));
	__mmask16 solved = _mm512_cmp_ps_mask(a2, _mm512_set1_ps(1e-24f), _CMP_GT_OQ) &
			   _mm512_cmp_ps_mask(a2, _mm512_set1_ps(FLT_MAX), _CMP_LE_OQ) &
			   _mm512_cmpgt_epi32_mask(cnti, _mm512_setzero_si512());
	__m512 inv = _mm512_maskz_mov_ps(solved, rsqrt_nr(a2));
	__m512 al = _mm512_mul_ps(a2, inv);
	__m512 nx = _mm512_mul_ps(x0, inv), ny = _mm512_mul_ps(x1, inv);
	__m512 nz = _mm512_mask_mul_ps(one, solved, x2, inv);
	/* shading, per-channel albedo and residual over the used lights */
	__m512 acc[2][6];
	for (int h = 0; h < 2; h++)
		for (int c = 0; c < 6; c++)
			acc[h][c] = zero;
	for (int k = 0; k < n; k++) {
		__m512 *a = acc[k & 1];
		__m512 s = _mm512_fmadd_ps(nz, _mm512_set1_ps(p->a[k][2]),
					   _mm512_fmadd_ps(ny, _mm512_set1_ps(p->a[k][1]),
							   _mm512_mul_ps(nx, _mm512_set1_ps(p->a[k][0]))));
		s = _mm512_maskz_mov_ps(U[k], s);
		a[0] = _mm512_fmadd_ps(s, s, a[0]);
		a[1] = _mm512_fmadd_ps(s, R[k], a[1]);
		a[2] = _mm512_fmadd_ps(s, G[k], a[2]);
		a[3] = _mm512_fmadd_ps(s, B[k], a[3]);
		__m512 e = _mm512_fnmadd_ps(al, s, Y[k]);
		a[4] = _mm512_fmadd_ps(e, e, a[4]);
		a[5] = _mm512_fmadd_ps(Y[k], Y[k], a[5]);
	}
	__m512 ss = _mm512_add_ps(acc[0][0], acc[1][0]), sr = _mm512_add_ps(acc[0][1], acc[1][1]);
	__m512 sg = _mm512_add_ps(acc[0][2], acc[1][2]), sb = _mm512_add_ps(acc[0][3], acc[1][3]);
	__m512 res = _mm512_add_ps(acc[0][4], acc[1][4]), yy = _mm512_add_ps(acc[0][5], acc[1][5]);
	__mmask16 has = solved & _mm512_cmp_ps_mask(ss, _mm512_set1_ps(1e-20f), _CMP_GT_OQ);
	__m512 is = _mm512_maskz_mul_ps(has, _mm512_set1_ps(K->unit), recip_nr(_mm512_mask_mov_ps(one, has, ss)));
	__mmask16 lit = _mm512_cmp_ps_mask(yy, _mm512_set1_ps(1e-30f), _CMP_GT_OQ);
	__m512 rel2 = _mm512_mask_mul_ps(one, lit, res, recip_nr(_mm512_mask_mov_ps(one, lit, yy)));
	__m512 rel = _mm512_sqrt_ps(rel2);
	__m512 cnt = _mm512_cvtepi32_ps(cnti);
	__m512 conf = _mm512_maskz_mul_ps(solved,
					  _mm512_mul_ps(_mm512_sub_ps(cnt, _mm512_set1_ps(2.0f)), _mm512_set1_ps(K->cnorm)),
					  recip_nr(_mm512_fmadd_ps(rel2, _mm512_set1_ps(400.0f), one)));
	store3(t->normal + 3 * i, nx, ny, nz);
	store3(t->albedo + 3 * i, _mm512_mul_ps(sr, is), _mm512_mul_ps(sg, is), _mm512_mul_ps(sb, is));
	_mm512_storeu_ps(t->conf + i, conf);
	/* statistics (the histogram's lanes: pixel i + l counts in lane l mod 8, every
	 * PS_HIST_STEP-th) */
	const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 0, 1, 2, 3, 4, 5, 6, 7);
	__m512i bin = _mm512_cvttps_epi32(_mm512_mul_ps(rel, _mm512_set1_ps((float)PS_HIST_BINS)));
	bin = _mm512_min_epi32(_mm512_max_epi32(bin, _mm512_setzero_si512()), _mm512_set1_epi32(PS_HIST_BINS));
	bin = _mm512_mask_mov_epi32(_mm512_set1_epi32(PS_HIST_BINS + 1), solved, bin);
	bin = _mm512_add_epi32(_mm512_slli_epi32(bin, 3), lane);
	uint32_t bi[W];
	_mm512_storeu_si512(bi, bin);
	for (int l = 0; l < W; l += PS_HIST_STEP)
		st->hist[bi[l]]++;
	ln->pix = _mm512_mask_add_epi32(ln->pix, inside, ln->pix, onei);
	ln->fb = _mm512_mask_add_epi32(ln->fb, inside & ~solved, ln->fb, onei);
	ln->used = _mm512_mask_add_ps(ln->used, solved, ln->used, cnt);
	ln->rsum = _mm512_mask_add_ps(ln->rsum, solved, ln->rsum, rel);
}

TARGET INLINE size_t pairs(const struct ps_task *t, struct ps_pcache *cache, size_t b0, size_t b1,
			   struct ps_tally *st, const int n)
{
	const struct ps_frames *f = t->f;
	const size_t np = (size_t)f->w * (size_t)f->h;
	const size_t full = np / PS_LANES; /* blocks of eight real pixels */
	const size_t stride = (size_t)f->slots * 3 * PS_LANES;
	struct ps_kconst K;
	ps_kconst_init(&K, f);
	struct vlanes ln = { _mm512_setzero_si512(), _mm512_setzero_si512(), _mm512_setzero_ps(), _mm512_setzero_ps() };
	size_t blk = b0;
	for (; blk + 1 < b1 && blk + 1 < full; blk += 2) {
		const uint16_t *q0 = ps_block(f, blk, 0);
		size_t i = blk * PS_LANES;
		__mmask16 in = 0xffff;
		if (t->mask)
			in = _mm512_cmp_ps_mask(_mm512_loadu_ps(t->mask + i), _mm512_set1_ps(0.5f), _CMP_GT_OQ);
		pair(t, &K, cache, q0, q0 + stride, in, i, st, &ln, n);
	}
	st->pix += _mm512_reduce_add_epi32(ln.pix);
	st->fb += _mm512_reduce_add_epi32(ln.fb);
	float used[W], rsum[W];
	_mm512_storeu_ps(used, ln.used);
	_mm512_storeu_ps(rsum, ln.rsum);
	for (int l = 0; l < W; l++) {
		st->used += used[l];
		st->rsum += rsum[l];
	}
	return blk;
}

TARGET static size_t pairs_6(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1, struct ps_tally *st)
{
	return pairs(t, c, b0, b1, st, 6);
}

TARGET static size_t pairs_n(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1, struct ps_tally *st)
{
	return pairs(t, c, b0, b1, st, t->f->n);
}

/* Six lights (the rig's) get the unrolled copy; what is left over, the AVX2 kernel. */
void ps_blocks_avx512(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1, struct ps_tally *st)
{
	size_t done = t->f->n == 6 ? pairs_6(t, c, b0, b1, st) : pairs_n(t, c, b0, b1, st);
	if (done < b1)
		ps_blocks_avx2(t, c, done, b1, st);
}

#else

int ps_have_avx512(void)
{
	return 0;
}

void ps_blocks_avx512(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1, struct ps_tally *st)
{
	ps_blocks_avx2(t, c, b0, b1, st);
}

#endif
