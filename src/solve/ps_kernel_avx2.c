/* ps_kernel_avx2.c: the photometric solve's kernel for x86-64 with AVX2 and FMA, chosen at
 * run time (ps_have_avx2); the same arithmetic as the portable kernel in photometric.c, in
 * intrinsics, so that each step is the one or two instructions it needs: 16-bit codes to
 * float in two, saturation and the dark frame in 16-bit lanes, blends for selects, one
 * permute and two blends per interleaved output vector.
 *
 * A block's pixels mostly use the same lights; that is found from each light's lane mask
 * (movemask) with scalar work, and the block's subset then takes one pseudo-inverse from
 * the table. Blocks at a shadow's edge take one per distinct subset, blended by lane. */
#include "solve/ps_kernel.h"

#if defined(__x86_64__) && defined(__GNUC__)

#include <float.h>
#include <immintrin.h>
#include <string.h>

#define TARGET __attribute__((target("avx2,fma")))
#define INLINE static inline __attribute__((always_inline))

int ps_have_avx2(void)
{
	__builtin_cpu_init();
	return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}

/* x, y, z of 8 pixels to 24 interleaved floats: x' = x permuted so that each output
 * vector takes its x at three fixed positions (likewise y', z'), then two blends each. */
TARGET INLINE void store3(float *out, __m256 x, __m256 y, __m256 z)
{
	const __m256i px = _mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5);
	const __m256i py = _mm256_setr_epi32(5, 0, 3, 6, 1, 4, 7, 2);
	const __m256i pz = _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7);
	__m256 X = _mm256_permutevar8x32_ps(x, px);
	__m256 Y = _mm256_permutevar8x32_ps(y, py);
	__m256 Z = _mm256_permutevar8x32_ps(z, pz);
	/* o0: x at 0 3 6, y at 1 4 7, z at 2 5; o1: z at 0 3 6, x at 1 4 7, y at 2 5;
	 * o2: y at 0 3 6, z at 1 4 7, x at 2 5 */
	__m256 o0 = _mm256_blend_ps(_mm256_blend_ps(X, Y, 0x92), Z, 0x24);
	__m256 o1 = _mm256_blend_ps(_mm256_blend_ps(Z, X, 0x92), Y, 0x24);
	__m256 o2 = _mm256_blend_ps(_mm256_blend_ps(Y, Z, 0x92), X, 0x24);
	_mm256_storeu_ps(out, o0);
	_mm256_storeu_ps(out + 8, o1);
	_mm256_storeu_ps(out + 16, o2);
}

/* 1/x and 1/sqrt(x) for x > 0 (finite, normal), to about 2^-22: the estimate's 12 bits and
 * one Newton step, a fraction of a divide's or square root's cost (the kernel has five per
 * block, and they were a third of its time) */
TARGET INLINE __m256 recip_nr(__m256 x)
{
	__m256 r = _mm256_rcp_ps(x);
	return _mm256_mul_ps(r, _mm256_fnmadd_ps(x, r, _mm256_set1_ps(2.0f)));
}

TARGET INLINE __m256 rsqrt_nr(__m256 x)
{
	__m256 r = _mm256_rsqrt_ps(x);
	__m256 hx = _mm256_mul_ps(x, _mm256_set1_ps(0.5f));
	return _mm256_mul_ps(r, _mm256_fnmadd_ps(hx, _mm256_mul_ps(r, r), _mm256_set1_ps(1.5f)));
}

/* x = P y for one subset's P ([3][n]): even and odd lights summed apart, to halve the chain
 * of dependent FMAs (the kernel waits on latency more than on throughput). */
TARGET INLINE void apply_pinv(const float *P, const __m256 *Y, const int n, __m256 *x0, __m256 *x1, __m256 *x2)
{
	__m256 a[2][3];
	for (int h = 0; h < 2; h++)
		for (int i = 0; i < 3; i++)
			a[h][i] = _mm256_setzero_ps();
	for (int k = 0; k < n; k++)
		for (int i = 0; i < 3; i++)
			a[k & 1][i] = _mm256_fmadd_ps(_mm256_broadcast_ss(P + i * n + k), Y[k], a[k & 1][i]);
	*x0 = _mm256_add_ps(a[0][0], a[1][0]);
	*x1 = _mm256_add_ps(a[0][1], a[1][1]);
	*x2 = _mm256_add_ps(a[0][2], a[1][2]);
}

/* Lane accumulators over one task. */
struct vlanes {
	__m256i pix, fb;
	__m256 used, rsum;
};

/* One block: q its codes, inside the lanes that are real and in the mask (all_in: all),
 * outputs at no, al, co. */
TARGET INLINE void block(const struct ps_task *t, const struct ps_kconst *K, struct ps_pcache *cache,
			 const uint16_t *q, __m256 inside, int all_in, float *no, float *al_out, float *co,
			 struct ps_tally *st, struct vlanes *ln, const int n)
{
	const struct ps_pinv *p = t->p;
	const __m256 zero = _mm256_setzero_ps();
	const __m256 lr = _mm256_set1_ps(0.2126f), lg = _mm256_set1_ps(0.7152f), lb = _mm256_set1_ps(0.0722f);
	const __m256 fullv = _mm256_set1_ps(K->full), saty = _mm256_set1_ps(K->sat_y);
	const __m128i ones16 = _mm_set1_epi16(-1);
	__m256 R[SCAN_MAX_LIGHTS], G[SCAN_MAX_LIGHTS], B[SCAN_MAX_LIGHTS], Y[SCAN_MAX_LIGHTS], U[SCAN_MAX_LIGHTS];
	__m256 ymax = zero;
	__m128i dr = _mm_setzero_si128(), dg = dr, db = dr;
	if (K->dark) {
		dr = _mm_loadu_si128((const __m128i *)(q + K->dark_off));
		dg = _mm_loadu_si128((const __m128i *)(q + K->dark_off + PS_LANES));
		db = _mm_loadu_si128((const __m128i *)(q + K->dark_off + 2 * PS_LANES));
	}
	/* samples in codes, dark subtracted (saturating, in 16 bits); a saturated sample's
	 * luminance reads as sat_y and counts as full scale for the pixel's brightest */
	for (int k = 0; k < n; k++) {
		const uint16_t *fq = q + K->off[k];
		__m128i r = _mm_loadu_si128((const __m128i *)fq);
		__m128i g = _mm_loadu_si128((const __m128i *)(fq + PS_LANES));
		__m128i b = _mm_loadu_si128((const __m128i *)(fq + 2 * PS_LANES));
		__m256 sat = _mm256_castsi256_ps(_mm256_cvtepi16_epi32(_mm_cmpeq_epi16(r, ones16)));
		if (K->dark) {
			r = _mm_subs_epu16(r, dr);
			g = _mm_subs_epu16(g, dg);
			b = _mm_subs_epu16(b, db);
		}
		R[k] = _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(r));
		G[k] = _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(g));
		B[k] = _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(b));
		__m256 v = _mm256_fmadd_ps(lb, B[k], _mm256_fmadd_ps(lg, G[k], _mm256_mul_ps(lr, R[k])));
		Y[k] = _mm256_blendv_ps(v, saty, sat);
		ymax = _mm256_max_ps(ymax, _mm256_blendv_ps(v, fullv, sat));
	}
	/* the usable lights: not saturated, above shadow x the brightest and above zero; each
	 * light's lanes as a movemask tell whether the block agrees on one subset */
	const __m256 thr = _mm256_max_ps(_mm256_mul_ps(ymax, _mm256_set1_ps(t->shadow)), zero);
	__m256i cnti = _mm256_setzero_si256();
	uint64_t m = 0;
	unsigned mixed = 0;
	for (int k = 0; k < n; k++) {
		__m256 ok = _mm256_and_ps(_mm256_cmp_ps(Y[k], thr, _CMP_GT_OQ), _mm256_cmp_ps(Y[k], saty, _CMP_LT_OQ));
		if (!all_in)
			ok = _mm256_and_ps(ok, inside);
		U[k] = ok;
		Y[k] = _mm256_and_ps(Y[k], ok);
		cnti = _mm256_sub_epi32(cnti, _mm256_castps_si256(ok));
		unsigned mm = (unsigned)_mm256_movemask_ps(ok);
		mixed |= (mm + 1) & 0xfe;  /* 0 for none and for all eight */
		m |= (uint64_t)(mm & 1) << k;
	}
	/* x = P[subset] y */
	__m256 x0 = zero, x1 = zero, x2 = zero;
	if (!mixed) {
		const float *P = m ? ps_pinv_for(p, cache, m) : NULL;
		if (P)
			apply_pinv(P, Y, n, &x0, &x1, &x2);
	} else {
		/* each lane's subset (lights 32 and up in mhi), then one row per distinct one */
		__m256i mlo = _mm256_setzero_si256(), mhi = mlo;
		for (int k = 0; k < n; k++) {
			__m256i bit = _mm256_castps_si256(U[k]);
			if (k < 32)
				mlo = _mm256_or_si256(mlo, _mm256_and_si256(bit, _mm256_set1_epi32((int)(1u << k))));
			else
				mhi = _mm256_or_si256(mhi, _mm256_and_si256(bit, _mm256_set1_epi32((int)(1u << (k - 32)))));
		}
		uint32_t lo[PS_LANES], hi[PS_LANES];
		_mm256_storeu_si256((__m256i *)lo, mlo);
		_mm256_storeu_si256((__m256i *)hi, mhi);
		unsigned pend = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(
			_mm256_cmpgt_epi32(cnti, _mm256_setzero_si256())));
		while (pend) {
			int l = __builtin_ctz(pend);
			__m256 sel = _mm256_castsi256_ps(_mm256_and_si256(
				_mm256_cmpeq_epi32(mlo, _mm256_set1_epi32((int)lo[l])),
				_mm256_cmpeq_epi32(mhi, _mm256_set1_epi32((int)hi[l]))));
			pend &= ~(unsigned)_mm256_movemask_ps(sel);
			const float *P = ps_pinv_for(p, cache, (uint64_t)hi[l] << 32 | lo[l]);
			if (!P)
				continue;
			__m256 s0, s1, s2;
			apply_pinv(P, Y, n, &s0, &s1, &s2);
			x0 = _mm256_blendv_ps(x0, s0, sel);
			x1 = _mm256_blendv_ps(x1, s1, sel);
			x2 = _mm256_blendv_ps(x2, s2, sel);
		}
	}
	/* normal and albedo from x = rho N */
	const __m256 one = _mm256_set1_ps(1.0f);
	__m256 a2 = _mm256_fmadd_ps(x2, x2, _mm256_fmadd_ps(x1, x1, _mm256_mul_ps(x0, x0)));
	/* |x| > 1e-12 and finite (a2 of a NaN compares false) */
	__m256 solved = _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(a2, _mm256_set1_ps(1e-24f), _CMP_GT_OQ),
						    _mm256_cmp_ps(a2, _mm256_set1_ps(FLT_MAX), _CMP_LE_OQ)),
				      _mm256_castsi256_ps(_mm256_cmpgt_epi32(cnti, _mm256_setzero_si256())));
	__m256 inv = _mm256_and_ps(solved, rsqrt_nr(a2));
	__m256 al = _mm256_mul_ps(a2, inv);
	__m256 nx = _mm256_mul_ps(x0, inv), ny = _mm256_mul_ps(x1, inv);
	__m256 nz = _mm256_blendv_ps(one, _mm256_mul_ps(x2, inv), solved);
	/* shading, per-channel albedo and residual over the used lights */
	/* (sums: even and odd lights apart, as in apply_pinv) */
	__m256 acc[2][6];
	for (int h = 0; h < 2; h++)
		for (int i = 0; i < 6; i++)
			acc[h][i] = zero;
	for (int k = 0; k < n; k++) {
		__m256 *a = acc[k & 1];
		__m256 s = _mm256_fmadd_ps(nz, _mm256_broadcast_ss(&p->a[k][2]),
					   _mm256_fmadd_ps(ny, _mm256_broadcast_ss(&p->a[k][1]),
							   _mm256_mul_ps(nx, _mm256_broadcast_ss(&p->a[k][0]))));
		s = _mm256_and_ps(s, U[k]);
		a[0] = _mm256_fmadd_ps(s, s, a[0]);
		a[1] = _mm256_fmadd_ps(s, R[k], a[1]);
		a[2] = _mm256_fmadd_ps(s, G[k], a[2]);
		a[3] = _mm256_fmadd_ps(s, B[k], a[3]);
		__m256 e = _mm256_fnmadd_ps(al, s, Y[k]);
		a[4] = _mm256_fmadd_ps(e, e, a[4]);
		a[5] = _mm256_fmadd_ps(Y[k], Y[k], a[5]);
	}
	__m256 ss = _mm256_add_ps(acc[0][0], acc[1][0]), sr = _mm256_add_ps(acc[0][1], acc[1][1]);
	__m256 sg = _mm256_add_ps(acc[0][2], acc[1][2]), sb = _mm256_add_ps(acc[0][3], acc[1][3]);
	__m256 res = _mm256_add_ps(acc[0][4], acc[1][4]), yy = _mm256_add_ps(acc[0][5], acc[1][5]);
	/* albedo back from codes to linear values; confidence from the lights used and the
	 * relative residual */
	__m256 is = _mm256_and_ps(_mm256_and_ps(solved, _mm256_cmp_ps(ss, _mm256_set1_ps(1e-20f), _CMP_GT_OQ)),
				  _mm256_mul_ps(_mm256_set1_ps(K->unit), recip_nr(ss)));
	/* (yy is a sum of squared codes: 0 or well above 1e-30) */
	__m256 lit = _mm256_cmp_ps(yy, _mm256_set1_ps(1e-30f), _CMP_GT_OQ);
	__m256 rel2 = _mm256_blendv_ps(one, _mm256_mul_ps(res, recip_nr(_mm256_blendv_ps(one, yy, lit))), lit);
	__m256 rel = _mm256_sqrt_ps(rel2);
	__m256 cnt = _mm256_cvtepi32_ps(cnti);
	/* (cnt - 2) / (n - 2) / (1 + (rel / 0.05)^2) */
	__m256 conf = _mm256_and_ps(solved, _mm256_mul_ps(_mm256_mul_ps(_mm256_sub_ps(cnt, _mm256_set1_ps(2.0f)),
									_mm256_set1_ps(K->cnorm)),
							  recip_nr(_mm256_fmadd_ps(rel2, _mm256_set1_ps(400.0f), one))));
	store3(no, nx, ny, nz);
	store3(al_out, _mm256_mul_ps(sr, is), _mm256_mul_ps(sg, is), _mm256_mul_ps(sb, is));
	_mm256_storeu_ps(co, conf);
	/* statistics: a histogram per lane (interleaved: neighbours' residuals fall in one bin,
	 * and eight increments of one counter would wait on each other), every PS_HIST_STEP-th
	 * pixel; unsolved lanes count in the last row, which is not read */
	const __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
	__m256i bin = _mm256_cvttps_epi32(_mm256_mul_ps(rel, _mm256_set1_ps((float)PS_HIST_BINS)));
	bin = _mm256_min_epi32(_mm256_max_epi32(bin, _mm256_setzero_si256()), _mm256_set1_epi32(PS_HIST_BINS));
	bin = _mm256_blendv_epi8(_mm256_set1_epi32(PS_HIST_BINS + 1), bin, _mm256_castps_si256(solved));
	bin = _mm256_add_epi32(_mm256_slli_epi32(bin, 3), iota);
	uint32_t bi[PS_LANES];
	_mm256_storeu_si256((__m256i *)bi, bin);
	for (int l = 0; l < PS_LANES; l += PS_HIST_STEP)
		st->hist[bi[l]]++;
	__m256i in = _mm256_castps_si256(inside);
	ln->pix = _mm256_sub_epi32(ln->pix, in);
	ln->fb = _mm256_sub_epi32(ln->fb, _mm256_andnot_si256(_mm256_castps_si256(solved), in));
	ln->used = _mm256_add_ps(ln->used, _mm256_and_ps(solved, cnt));
	ln->rsum = _mm256_add_ps(ln->rsum, _mm256_and_ps(solved, rel));
}

TARGET INLINE void blocks(const struct ps_task *t, struct ps_pcache *cache, size_t b0, size_t b1,
			  struct ps_tally *st, const int n)
{
	const struct ps_frames *f = t->f;
	const size_t np = (size_t)f->w * (size_t)f->h;
	struct ps_kconst K;
	ps_kconst_init(&K, f);
	const __m256 all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
	const __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
	struct vlanes ln = { _mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_ps(), _mm256_setzero_ps() };
	for (size_t blk = b0; blk < b1; blk++) {
		size_t i = blk * PS_LANES;
		const uint16_t *q = ps_block(f, blk, 0);
		int cnt = np - i < PS_LANES ? (int)(np - i) : PS_LANES;
		if (cnt == PS_LANES) {
			if (!t->mask) {
				block(t, &K, cache, q, all, 1, t->normal + 3 * i, t->albedo + 3 * i, t->conf + i, st,
				      &ln, n);
			} else {
				__m256 in = _mm256_cmp_ps(_mm256_loadu_ps(t->mask + i), _mm256_set1_ps(0.5f), _CMP_GT_OQ);
				block(t, &K, cache, q, in, 0, t->normal + 3 * i, t->albedo + 3 * i, t->conf + i, st,
				      &ln, n);
			}
			continue;
		}
		/* the last block: padded outputs and mask */
		float padm[PS_LANES] = { 0 }, pado[3 * PS_LANES], pada[3 * PS_LANES], padc[PS_LANES];
		size_t c = (size_t)cnt;
		__m256 in = _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(cnt), iota));
		if (t->mask) {
			memcpy(padm, t->mask + i, c * sizeof(float));
			in = _mm256_and_ps(in, _mm256_cmp_ps(_mm256_loadu_ps(padm), _mm256_set1_ps(0.5f), _CMP_GT_OQ));
		}
		block(t, &K, cache, q, in, 0, pado, pada, padc, st, &ln, n);
		memcpy(t->normal + 3 * i, pado, c * 3 * sizeof(float));
		memcpy(t->albedo + 3 * i, pada, c * 3 * sizeof(float));
		memcpy(t->conf + i, padc, c * sizeof(float));
	}
	int32_t pix[PS_LANES], fb[PS_LANES];
	float used[PS_LANES], rsum[PS_LANES];
	_mm256_storeu_si256((__m256i *)pix, ln.pix);
	_mm256_storeu_si256((__m256i *)fb, ln.fb);
	_mm256_storeu_ps(used, ln.used);
	_mm256_storeu_ps(rsum, ln.rsum);
	for (int l = 0; l < PS_LANES; l++) {
		st->pix += pix[l];
		st->fb += fb[l];
		st->used += used[l];
		st->rsum += rsum[l];
	}
}

/* Six lights (the rig's) get the unrolled copy. */
TARGET void ps_blocks_avx2(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1, struct ps_tally *st)
{
	if (t->f->n == 6)
		blocks(t, c, b0, b1, st, 6);
	else
		blocks(t, c, b0, b1, st, t->f->n);
}

#else

int ps_have_avx2(void)
{
	return 0;
}

void ps_blocks_avx2(const struct ps_task *t, struct ps_pcache *c, size_t b0, size_t b1, struct ps_tally *st)
{
	ps_blocks_portable(t, c, b0, b1, st);
}

#endif
