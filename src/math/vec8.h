/* vec8.h: eight-float vectors (GCC/Clang vector extensions) for the stages after the solve
 * (flatten, tile): unaligned loads and stores, lane selects, a 1/sqrt by Newton steps, and
 * the interleaved RGB (or xyz) rows of the maps split into channels in registers and joined
 * back. Compiled for AVX2 in the PAR_CLONES functions (par.h), for SSE2 otherwise.
 * Macros, not functions: 32-byte vectors as arguments would change the ABI between clones. */
#ifndef SW_VEC8_H
#define SW_VEC8_H

typedef float v8f __attribute__((vector_size(8 * sizeof(float))));
typedef int v8i __attribute__((vector_size(8 * sizeof(int))));
typedef unsigned v8u __attribute__((vector_size(8 * sizeof(unsigned))));
typedef double v4d __attribute__((vector_size(4 * sizeof(double))));
typedef float v4f __attribute__((vector_size(4 * sizeof(float))));
typedef float v8f_mem __attribute__((vector_size(8 * sizeof(float)), aligned(4), may_alias));
typedef int v8i_mem __attribute__((vector_size(8 * sizeof(int)), aligned(4), may_alias));
typedef double v4d_mem __attribute__((vector_size(4 * sizeof(double)), aligned(8), may_alias));

#define V8_LD(p) ((v8f)(*(const v8f_mem *)(p)))
#define V8_ST(p, v) (*(v8f_mem *)(p) = (v))
#define V4D_LD(p) ((v4d)(*(const v4d_mem *)(p)))
#define V4D_ST(p, v) (*(v4d_mem *)(p) = (v))

/* m ? a : b, lane by lane, for a mask m of all-ones or zero lanes */
#define V8_SEL(m, a, b) ((v8f)(((v8i)(a) & (m)) | ((v8i)(b) & ~(m))))

#if defined(__has_builtin)
#if __has_builtin(__builtin_shufflevector)
#define VEC8_SHUFFLEVECTOR 1
#endif
#endif
#ifdef VEC8_SHUFFLEVECTOR
#define V8_SHUF(a, b, i0, i1, i2, i3, i4, i5, i6, i7) __builtin_shufflevector(a, b, i0, i1, i2, i3, i4, i5, i6, i7)
#define V4_HALF(a, h) __builtin_shufflevector(a, a, 4 * (h), 4 * (h) + 1, 4 * (h) + 2, 4 * (h) + 3)
#else
#define V8_SHUF(a, b, i0, i1, i2, i3, i4, i5, i6, i7) __builtin_shuffle(a, b, (v8i){ i0, i1, i2, i3, i4, i5, i6, i7 })
#define V4_HALF(a, h)                                                                              \
	((v4f){ (a)[4 * (h)], (a)[4 * (h) + 1], (a)[4 * (h) + 2], (a)[4 * (h) + 3] })
#endif

/* The low (h 0) or high (h 1) four lanes of a v8f, widened to double. */
#define V8_TO_V4D(a, h) __builtin_convertvector(V4_HALF(a, h), v4d)

/* 1 / sqrt(x) for normal positive x: the classic bit estimate and two Newton steps (relative
 * error under 1e-7, the float rounding). */
#define V8_RSQRT(x)                                                                                \
	({                                                                                         \
		v8f x_ = (x), y_ = (v8f)(0x5f3759dfu - ((v8u)x_ >> 1));                            \
		y_ = y_ * (1.5f - 0.5f * x_ * y_ * y_);                                            \
		y_ * (1.5f - 0.5f * x_ * y_ * y_);                                                 \
	})

/* Eight pixels of three interleaved channels at p (24 floats) into x, y, z. */
#define V8_LOAD3(p, x, y, z)                                                                       \
	do {                                                                                       \
		v8f a_ = V8_LD(p), b_ = V8_LD((p) + 8), c_ = V8_LD((p) + 16);                      \
		v8f tx_ = V8_SHUF(a_, b_, 0, 3, 6, 9, 12, 15, 0, 0);                               \
		v8f ty_ = V8_SHUF(a_, b_, 1, 4, 7, 10, 13, 0, 0, 0);                               \
		v8f tz_ = V8_SHUF(a_, b_, 2, 5, 8, 11, 14, 0, 0, 0);                               \
		(x) = V8_SHUF(tx_, c_, 0, 1, 2, 3, 4, 5, 10, 13);                                  \
		(y) = V8_SHUF(ty_, c_, 0, 1, 2, 3, 4, 8, 11, 14);                                  \
		(z) = V8_SHUF(tz_, c_, 0, 1, 2, 3, 4, 9, 12, 15);                                  \
	} while (0)

/* x, y, z of eight pixels interleaved into p (24 floats). */
#define V8_STORE3(p, x, y, z)                                                                      \
	do {                                                                                       \
		v8f t0_ = V8_SHUF(x, y, 0, 8, 0, 1, 9, 0, 2, 10);                                  \
		v8f t1_ = V8_SHUF(x, y, 0, 3, 11, 0, 4, 12, 0, 5);                                 \
		v8f t2_ = V8_SHUF(x, y, 13, 0, 6, 14, 0, 7, 15, 0);                                \
		V8_ST(p, V8_SHUF(t0_, z, 0, 1, 8, 3, 4, 9, 6, 7));                                 \
		V8_ST((p) + 8, V8_SHUF(t1_, z, 10, 1, 2, 11, 4, 5, 12, 7));                        \
		V8_ST((p) + 16, V8_SHUF(t2_, z, 0, 13, 2, 3, 14, 5, 6, 15));                       \
	} while (0)

/* A weight (or mask) per pixel w spread over the 24 interleaved floats of eight pixels: w0
 * for floats 0-7 (pixels 0, 0, 0, 1, 1, 1, 2, 2), w1 for 8-15, w2 for 16-23. */
#define V8_SPREAD3(w, w0, w1, w2)                                                                  \
	do {                                                                                       \
		(w0) = V8_SHUF(w, w, 0, 0, 0, 1, 1, 1, 2, 2);                                      \
		(w1) = V8_SHUF(w, w, 2, 3, 3, 3, 4, 4, 4, 5);                                      \
		(w2) = V8_SHUF(w, w, 5, 5, 6, 6, 6, 7, 7, 7);                                      \
	} while (0)

/* r[0..7] (an array of eight v8f) transposed in place: r[j][i] becomes r[i][j]. */
#define V8_TRANSPOSE8(r)                                                                           \
	do {                                                                                       \
		v8f t_[8], u_[8];                                                                  \
		for (int i_ = 0; i_ < 8; i_ += 2) {                                                \
			t_[i_] = V8_SHUF(r[i_], r[i_ + 1], 0, 8, 1, 9, 4, 12, 5, 13);              \
			t_[i_ + 1] = V8_SHUF(r[i_], r[i_ + 1], 2, 10, 3, 11, 6, 14, 7, 15);        \
		}                                                                                  \
		for (int i_ = 0; i_ < 8; i_ += 4)                                                  \
			for (int k_ = 0; k_ < 2; k_++) {                                           \
				u_[i_ + 2 * k_] = V8_SHUF(t_[i_ + k_], t_[i_ + k_ + 2], 0, 1, 8, 9, 4, 5, 12, 13); \
				u_[i_ + 2 * k_ + 1] = V8_SHUF(t_[i_ + k_], t_[i_ + k_ + 2], 2, 3, 10, 11, 6, 7, 14, 15); \
			}                                                                          \
		for (int i_ = 0; i_ < 4; i_++) {                                                   \
			r[i_] = V8_SHUF(u_[i_], u_[i_ + 4], 0, 1, 2, 3, 8, 9, 10, 11);             \
			r[i_ + 4] = V8_SHUF(u_[i_], u_[i_ + 4], 4, 5, 6, 7, 12, 13, 14, 15);       \
		}                                                                                  \
	} while (0)

/* a[l], b[l] (real and imaginary parts of pixels x..x+7 of lane l) transposed and stored as
 * the FFT's lanes: pixel x + k's L lanes at re + (x + k) * L and im + (x + k) * L. */
#define V8_TO_LANES(a, b, re, im, x, L)                                                            \
	do {                                                                                       \
		V8_TRANSPOSE8(a);                                                                  \
		V8_TRANSPOSE8(b);                                                                  \
		for (int k_ = 0; k_ < 8; k_++) {                                                   \
			V8_ST((re) + (size_t)((x) + k_) * (L), (a)[k_]);                           \
			V8_ST((im) + (size_t)((x) + k_) * (L), (b)[k_]);                           \
		}                                                                                  \
	} while (0)

/* Eight complex numbers at p (re, im interleaved: 16 floats) into re and im; and back. */
#define V8_LOAD2(p, re, im)                                                                        \
	do {                                                                                       \
		v8f l_ = V8_LD(p), h_ = V8_LD((p) + 8);                                            \
		(re) = V8_SHUF(l_, h_, 0, 2, 4, 6, 8, 10, 12, 14);                                 \
		(im) = V8_SHUF(l_, h_, 1, 3, 5, 7, 9, 11, 13, 15);                                 \
	} while (0)
#define V8_STORE2(p, re, im)                                                                       \
	do {                                                                                       \
		V8_ST(p, V8_SHUF(re, im, 0, 8, 1, 9, 2, 10, 3, 11));                               \
		V8_ST((p) + 8, V8_SHUF(re, im, 4, 12, 5, 13, 6, 14, 7, 15));                       \
	} while (0)
/* The same read backwards: lane l of re, im is the number 7 - l at p. */
#define V8_LOAD2_REV(p, re, im)                                                                    \
	do {                                                                                       \
		v8f l_ = V8_LD(p), h_ = V8_LD((p) + 8);                                            \
		(re) = V8_SHUF(l_, h_, 14, 12, 10, 8, 6, 4, 2, 0);                                 \
		(im) = V8_SHUF(l_, h_, 15, 13, 11, 9, 7, 5, 3, 1);                                 \
	} while (0)

#endif
