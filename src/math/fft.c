/* fft.c: lane-parallel mixed-radix FFTs and the 2-D transform (fft.h).
 *
 * Stockham decimation in frequency: with ns the length still to transform (n at first) and s
 * the number of sub-sequences (1 at first), a pass of radix r (m = ns / r) takes, for every
 * p < m and q < s, the r inputs a_t = x[q + s (p + t m)], forms their r-point DFT b_u and
 * writes y[q + s (r p + u)] = b_u W^{p u} with W = e^{-2 pi i / ns}; then ns = m, s = s r.
 * After the last pass the result is in natural order. Every element is FFT_LANES floats. */
#include "math/fft.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "math/par.h"
#include "math/vec8.h"

#define L FFT_LANES
_Static_assert(FFT_LANES == 8, "the lane transposes (vec8.h) are 8 x 8");
#define MAX_PASSES 40
#define GENERIC_MAX 61 /* larger prime factors: Bluestein */

struct fft_pass {
	int r, m, s;
	size_t tw; /* offset of its twiddles in plan->tw: m * (r - 1) complex, [p][u - 1] */
	size_t om; /* radix above 5: offset of its r roots of unity e^{-2 pi i j / r} */
};

struct fft_plan {
	int n, npass;
	struct fft_pass pass[MAX_PASSES];
	float *tw;
	/* Bluestein */
	int M;
	struct fft_plan *sub;
	float *chirp; /* n complex: e^{-pi i j^2 / n} */
	float *bhat;  /* M complex: the DFT of the conjugate chirp, divided by M */
};

static int smallest_prime_factor(int n)
{
	if (n % 2 == 0)
		return 2;
	for (int p = 3; (long)p * p <= n; p += 2)
		if (n % p == 0)
			return p;
	return n;
}

static int largest_prime_factor(int n)
{
	int big = 1;
	while (n > 1) {
		int p = smallest_prime_factor(n);
		big = p > big ? p : big;
		while (n % p == 0)
			n /= p;
	}
	return big;
}

int fft_good_size(int n)
{
	for (int m = n;; m++) {
		int k = m;
		while (k % 2 == 0)
			k /= 2;
		while (k % 3 == 0)
			k /= 3;
		while (k % 5 == 0)
			k /= 5;
		if (k == 1)
			return m;
	}
}

/* e^{-2 pi i num / den} into c[0], c[1], the angle reduced first. */
static void root(long long num, long long den, float *c)
{
	num %= den;
	double a = -2.0 * M_PI * (double)num / (double)den;
	c[0] = (float)cos(a);
	c[1] = (float)sin(a);
}

static int bluestein_init(struct fft_plan *p, struct sw_err *err)
{
	int n = p->n;
	p->M = fft_good_size(2 * n - 1);
	if (fft_plan_new(p->M, &p->sub, err))
		return -1;
	int M = p->M;
	p->chirp = sw_try_malloc_array((size_t)n * 2, sizeof(float));
	p->bhat = sw_try_malloc_array((size_t)M * 2, sizeof(float));
	size_t ml = (size_t)M * L;
	float *br = sw_try_malloc_array(ml, sizeof(float)), *bi = sw_try_malloc_array(ml, sizeof(float));
	float *w = sw_try_malloc_array(fft_work_floats(p->sub), sizeof(float));
	if (!p->chirp || !p->bhat || !br || !bi || !w) {
		free(br);
		free(bi);
		free(w);
		return sw_err_set(err, "fft: out of memory for a length-%d plan", n);
	}
	for (int j = 0; j < n; j++) {
		/* e^{-pi i j^2 / n} = e^{-2 pi i (j^2 mod 2n) / 2n} */
		unsigned long long jj = (unsigned long long)j * (unsigned long long)j % (2ull * (unsigned)n);
		root((long long)jj, 2ll * n, &p->chirp[2 * j]);
	}
	memset(br, 0, ml * sizeof(float));
	memset(bi, 0, ml * sizeof(float));
	for (int j = 0; j < n; j++) {
		float cr = p->chirp[2 * j], ci = -p->chirp[2 * j + 1];
		for (int l = 0; l < L; l++) {
			br[(size_t)j * L + l] = cr;
			bi[(size_t)j * L + l] = ci;
			if (j > 0) {
				br[(size_t)(M - j) * L + l] = cr;
				bi[(size_t)(M - j) * L + l] = ci;
			}
		}
	}
	fft_lanes(p->sub, br, bi, w);
	for (int k = 0; k < M; k++) {
		p->bhat[2 * k] = br[(size_t)k * L] / (float)M;
		p->bhat[2 * k + 1] = bi[(size_t)k * L] / (float)M;
	}
	free(br);
	free(bi);
	free(w);
	return 0;
}

int fft_plan_new(int n, struct fft_plan **out, struct sw_err *err)
{
	*out = NULL;
	if (n < 1)
		return sw_err_set(err, "fft: length %d", n);
	struct fft_plan *p = sw_xcalloc(1, sizeof *p);
	p->n = n;
	if (largest_prime_factor(n) > GENERIC_MAX) {
		if (bluestein_init(p, err)) {
			fft_plan_free(p);
			return -1;
		}
		*out = p;
		return 0;
	}
	int radix[MAX_PASSES], np = 0, k = n;
	while (k % 4 == 0) {
		radix[np++] = 4;
		k /= 4;
	}
	while (k > 1) {
		int f = smallest_prime_factor(k);
		radix[np++] = f;
		k /= f;
	}
	size_t ntw = 0;
	int ns = n;
	for (int i = 0; i < np; i++) {
		ntw += (size_t)(ns / radix[i]) * (size_t)(radix[i] - 1) + (radix[i] > 5 ? (size_t)radix[i] : 0);
		ns /= radix[i];
	}
	p->tw = sw_try_malloc_array(ntw * 2 + 2, sizeof(float));
	if (!p->tw) {
		fft_plan_free(p);
		return sw_err_set(err, "fft: out of memory for a length-%d plan", n);
	}
	size_t at = 0;
	ns = n;
	int s = 1;
	for (int i = 0; i < np; i++) {
		int r = radix[i], m = ns / r;
		struct fft_pass *ps = &p->pass[i];
		ps->r = r;
		ps->m = m;
		ps->s = s;
		ps->tw = at;
		for (int q = 0; q < m; q++)
			for (int u = 1; u < r; u++) {
				root((long long)q * u, ns, &p->tw[2 * at]);
				at++;
			}
		if (r > 5) {
			ps->om = at;
			for (int j = 0; j < r; j++) {
				root(j, r, &p->tw[2 * at]);
				at++;
			}
		}
		ns = m;
		s *= r;
	}
	p->npass = np;
	*out = p;
	return 0;
}

void fft_plan_free(struct fft_plan *p)
{
	if (!p)
		return;
	fft_plan_free(p->sub);
	free(p->tw);
	free(p->chirp);
	free(p->bhat);
	free(p);
}

int fft_plan_len(const struct fft_plan *p)
{
	return p->n;
}

size_t fft_work_floats(const struct fft_plan *p)
{
	if (p->sub)
		return 2 * (size_t)p->M * L + fft_work_floats(p->sub);
	return 2 * (size_t)p->n * L;
}

/* ---- the passes: a_t at x + (q + s p) L + t m s L, b_u to y + (q + s r p) L + u s L ----
 * One element is one vector of the FFT_LANES lanes (GCC/Clang vector extensions: AVX2 in the
 * avx2 clones, two SSE registers otherwise), loaded and stored without assuming alignment. */

typedef float vf __attribute__((vector_size(L * sizeof(float))));
typedef float vf_mem __attribute__((vector_size(L * sizeof(float)), aligned(4), may_alias));
#define V(p, i) (*(vf_mem *)((p) + (i)))
#define VC(p, i) (*(const vf_mem *)((p) + (i)))

PAR_CLONES
static void pass2(int m, int s, const float *restrict tw, const float *restrict xr, const float *restrict xi,
		  float *restrict yr, float *restrict yi)
{
	const size_t in = (size_t)m * s * L, out = (size_t)s * L;
	for (int p = 0; p < m; p++) {
		const float wr = tw[2 * p], wi = tw[2 * p + 1];
		for (int q = 0; q < s; q++) {
			const size_t a = ((size_t)q + (size_t)s * p) * L, b = ((size_t)q + (size_t)s * 2 * p) * L;
			vf ar = VC(xr, a), ai = VC(xi, a), br = VC(xr, a + in), bi = VC(xi, a + in);
			vf dr = ar - br, di = ai - bi;
			V(yr, b) = ar + br;
			V(yi, b) = ai + bi;
			V(yr, b + out) = dr * wr - di * wi;
			V(yi, b + out) = dr * wi + di * wr;
		}
	}
}

PAR_CLONES
static void pass3(int m, int s, const float *restrict tw, const float *restrict xr, const float *restrict xi,
		  float *restrict yr, float *restrict yi)
{
	const size_t in = (size_t)m * s * L, out = (size_t)s * L;
	const float h = 0.86602540378443864676f; /* sin(2 pi / 3) */
	for (int p = 0; p < m; p++) {
		const float w1r = tw[4 * p], w1i = tw[4 * p + 1], w2r = tw[4 * p + 2], w2i = tw[4 * p + 3];
		for (int q = 0; q < s; q++) {
			const size_t a = ((size_t)q + (size_t)s * p) * L, b = ((size_t)q + (size_t)s * 3 * p) * L;
			vf a0r = VC(xr, a), a0i = VC(xi, a);
			vf a1r = VC(xr, a + in), a1i = VC(xi, a + in);
			vf a2r = VC(xr, a + 2 * in), a2i = VC(xi, a + 2 * in);
			vf tr = a1r + a2r, ti = a1i + a2i, dr = a1r - a2r, di = a1i - a2i;
			vf mr = a0r - 0.5f * tr, mi = a0i - 0.5f * ti;
			/* b1 = m - i h d, b2 = m + i h d */
			vf b1r = mr + h * di, b1i = mi - h * dr, b2r = mr - h * di, b2i = mi + h * dr;
			V(yr, b) = a0r + tr;
			V(yi, b) = a0i + ti;
			V(yr, b + out) = b1r * w1r - b1i * w1i;
			V(yi, b + out) = b1r * w1i + b1i * w1r;
			V(yr, b + 2 * out) = b2r * w2r - b2i * w2i;
			V(yi, b + 2 * out) = b2r * w2i + b2i * w2r;
		}
	}
}

PAR_CLONES
static void pass4(int m, int s, const float *restrict tw, const float *restrict xr, const float *restrict xi,
		  float *restrict yr, float *restrict yi)
{
	const size_t in = (size_t)m * s * L, out = (size_t)s * L;
	for (int p = 0; p < m; p++) {
		const float *w = tw + 6 * (size_t)p;
		const float w1r = w[0], w1i = w[1], w2r = w[2], w2i = w[3], w3r = w[4], w3i = w[5];
		for (int q = 0; q < s; q++) {
			const size_t a = ((size_t)q + (size_t)s * p) * L, b = ((size_t)q + (size_t)s * 4 * p) * L;
			vf a0r = VC(xr, a), a0i = VC(xi, a);
			vf a1r = VC(xr, a + in), a1i = VC(xi, a + in);
			vf a2r = VC(xr, a + 2 * in), a2i = VC(xi, a + 2 * in);
			vf a3r = VC(xr, a + 3 * in), a3i = VC(xi, a + 3 * in);
			vf t0r = a0r + a2r, t0i = a0i + a2i, t1r = a0r - a2r, t1i = a0i - a2i;
			vf t2r = a1r + a3r, t2i = a1i + a3i, t3r = a1r - a3r, t3i = a1i - a3i;
			/* b1 = t1 - i t3, b3 = t1 + i t3 */
			vf b1r = t1r + t3i, b1i = t1i - t3r, b2r = t0r - t2r, b2i = t0i - t2i;
			vf b3r = t1r - t3i, b3i = t1i + t3r;
			V(yr, b) = t0r + t2r;
			V(yi, b) = t0i + t2i;
			V(yr, b + out) = b1r * w1r - b1i * w1i;
			V(yi, b + out) = b1r * w1i + b1i * w1r;
			V(yr, b + 2 * out) = b2r * w2r - b2i * w2i;
			V(yi, b + 2 * out) = b2r * w2i + b2i * w2r;
			V(yr, b + 3 * out) = b3r * w3r - b3i * w3i;
			V(yi, b + 3 * out) = b3r * w3i + b3i * w3r;
		}
	}
}

PAR_CLONES
static void pass5(int m, int s, const float *restrict tw, const float *restrict xr, const float *restrict xi,
		  float *restrict yr, float *restrict yi)
{
	const size_t in = (size_t)m * s * L, out = (size_t)s * L;
	const float c1 = 0.30901699437494742410f, c2 = -0.80901699437494742410f; /* cos 2pi/5, 4pi/5 */
	const float s1 = 0.95105651629515357212f, s2 = 0.58778525229247312917f;  /* sin 2pi/5, 4pi/5 */
	for (int p = 0; p < m; p++) {
		const float *w = tw + 8 * (size_t)p;
		const float w1r = w[0], w1i = w[1], w2r = w[2], w2i = w[3], w3r = w[4], w3i = w[5];
		const float w4r = w[6], w4i = w[7];
		for (int q = 0; q < s; q++) {
			const size_t a = ((size_t)q + (size_t)s * p) * L, b = ((size_t)q + (size_t)s * 5 * p) * L;
			vf a0r = VC(xr, a), a0i = VC(xi, a);
			vf a1r = VC(xr, a + in), a1i = VC(xi, a + in);
			vf a2r = VC(xr, a + 2 * in), a2i = VC(xi, a + 2 * in);
			vf a3r = VC(xr, a + 3 * in), a3i = VC(xi, a + 3 * in);
			vf a4r = VC(xr, a + 4 * in), a4i = VC(xi, a + 4 * in);
			vf t1r = a1r + a4r, t1i = a1i + a4i, d1r = a1r - a4r, d1i = a1i - a4i;
			vf t2r = a2r + a3r, t2i = a2i + a3i, d2r = a2r - a3r, d2i = a2i - a3i;
			vf m1r = a0r + c1 * t1r + c2 * t2r, m1i = a0i + c1 * t1i + c2 * t2i;
			vf m2r = a0r + c2 * t1r + c1 * t2r, m2i = a0i + c2 * t1i + c1 * t2i;
			/* e1 = s1 d1 + s2 d2, e2 = s2 d1 - s1 d2; b1,4 = m1 -/+ i e1; b2,3 = m2 -/+ i e2 */
			vf e1r = s1 * d1r + s2 * d2r, e1i = s1 * d1i + s2 * d2i;
			vf e2r = s2 * d1r - s1 * d2r, e2i = s2 * d1i - s1 * d2i;
			vf b1r = m1r + e1i, b1i = m1i - e1r, b4r = m1r - e1i, b4i = m1i + e1r;
			vf b2r = m2r + e2i, b2i = m2i - e2r, b3r = m2r - e2i, b3i = m2i + e2r;
			V(yr, b) = a0r + t1r + t2r;
			V(yi, b) = a0i + t1i + t2i;
			V(yr, b + out) = b1r * w1r - b1i * w1i;
			V(yi, b + out) = b1r * w1i + b1i * w1r;
			V(yr, b + 2 * out) = b2r * w2r - b2i * w2i;
			V(yi, b + 2 * out) = b2r * w2i + b2i * w2r;
			V(yr, b + 3 * out) = b3r * w3r - b3i * w3i;
			V(yi, b + 3 * out) = b3r * w3i + b3i * w3r;
			V(yr, b + 4 * out) = b4r * w4r - b4i * w4i;
			V(yi, b + 4 * out) = b4r * w4i + b4i * w4r;
		}
	}
}

/* Any radix r up to GENERIC_MAX: the r-point DFT by its definition. */
PAR_CLONES
static void pass_any(int r, int m, int s, const float *restrict tw, const float *restrict om,
		     const float *restrict xr, const float *restrict xi, float *restrict yr, float *restrict yi)
{
	const size_t in = (size_t)m * s * L, out = (size_t)s * L;
	for (int p = 0; p < m; p++) {
		const float *w = tw + 2 * (size_t)p * (size_t)(r - 1);
		for (int q = 0; q < s; q++) {
			const size_t a = ((size_t)q + (size_t)s * p) * L, b = ((size_t)q + (size_t)s * r * p) * L;
			for (int u = 0; u < r; u++) {
				vf accr = VC(xr, a), acci = VC(xi, a);
				for (int t = 1; t < r; t++) {
					const int j = (int)(((long)t * u) % r);
					const float cr = om[2 * j], ci = om[2 * j + 1];
					vf vr = VC(xr, a + t * in), vi = VC(xi, a + t * in);
					accr += vr * cr - vi * ci;
					acci += vr * ci + vi * cr;
				}
				const float wr = u ? w[2 * (u - 1)] : 1.0f, wi = u ? w[2 * (u - 1) + 1] : 0.0f;
				V(yr, b + u * out) = accr * wr - acci * wi;
				V(yi, b + u * out) = accr * wi + acci * wr;
			}
		}
	}
}

/* y = x c element by element (y may be x). */
static void chirp_mul(const float *c, int n, const float *xr, const float *xi, float *yr, float *yi)
{
	for (int j = 0; j < n; j++) {
		const float cr = c[2 * j], ci = c[2 * j + 1];
		for (int l = 0; l < L; l++) {
			const size_t k = (size_t)j * L + l;
			float ar = xr[k], ai = xi[k];
			yr[k] = ar * cr - ai * ci;
			yi[k] = ar * ci + ai * cr;
		}
	}
}

static void bluestein(const struct fft_plan *p, float *re, float *im, float *work)
{
	const int n = p->n, M = p->M;
	const size_t ml = (size_t)M * L;
	float *ar = work, *ai = work + ml, *sw = work + 2 * ml;
	chirp_mul(p->chirp, n, re, im, ar, ai);
	memset(ar + (size_t)n * L, 0, (ml - (size_t)n * L) * sizeof(float));
	memset(ai + (size_t)n * L, 0, (ml - (size_t)n * L) * sizeof(float));
	fft_lanes(p->sub, ar, ai, sw);
	chirp_mul(p->bhat, M, ar, ai, ar, ai);
	fft_lanes(p->sub, ai, ar, sw); /* inverse */
	chirp_mul(p->chirp, n, ar, ai, re, im);
}

void fft_lanes(const struct fft_plan *p, float *re, float *im, float *work)
{
	if (p->sub) {
		bluestein(p, re, im, work);
		return;
	}
	const size_t nl = (size_t)p->n * L;
	float *xr = re, *xi = im, *yr = work, *yi = work + nl;
	for (int i = 0; i < p->npass; i++) {
		const struct fft_pass *ps = &p->pass[i];
		const float *tw = p->tw + 2 * ps->tw;
		switch (ps->r) {
		case 2:
			pass2(ps->m, ps->s, tw, xr, xi, yr, yi);
			break;
		case 3:
			pass3(ps->m, ps->s, tw, xr, xi, yr, yi);
			break;
		case 4:
			pass4(ps->m, ps->s, tw, xr, xi, yr, yi);
			break;
		case 5:
			pass5(ps->m, ps->s, tw, xr, xi, yr, yi);
			break;
		default:
			pass_any(ps->r, ps->m, ps->s, tw, p->tw + 2 * ps->om, xr, xi, yr, yi);
			break;
		}
		float *t = xr;
		xr = yr;
		yr = t;
		t = xi;
		xi = yi;
		yi = t;
	}
	if (xr != re) {
		memcpy(re, xr, nl * sizeof(float));
		memcpy(im, xi, nl * sizeof(float));
	}
}

/* ---- 2-D ----------------------------------------------------------------------------------- */

int fft_2d_ctx_new(struct fft_2d_ctx *c, int w, int h, int threads, struct sw_err *err)
{
	memset(c, 0, sizeof *c);
	if (fft_plan_new(w, &c->pw, err) || fft_plan_new(h, &c->ph, err)) {
		fft_2d_ctx_free(c);
		return -1;
	}
	size_t n = (size_t)(w > h ? w : h), ww = fft_work_floats(c->pw), wh = fft_work_floats(c->ph);
	c->workers = par_threads(threads);
	c->per_worker = 2 * n * L + (ww > wh ? ww : wh);
	c->scratch = sw_try_malloc_array(c->per_worker, (size_t)c->workers * sizeof(float));
	if (!c->scratch) {
		fft_2d_ctx_free(c);
		return sw_err_set(err, "fft: out of memory for the %dx%d transform's scratch", w, h);
	}
	return 0;
}

void fft_2d_ctx_free(struct fft_2d_ctx *c)
{
	fft_plan_free(c->pw);
	fft_plan_free(c->ph);
	free(c->scratch);
	memset(c, 0, sizeof *c);
}

void fft_2d_ctx_lanes(const struct fft_2d_ctx *c, int worker, float **re, float **im, float **work)
{
	size_t n = (size_t)(fft_plan_len(c->pw) > fft_plan_len(c->ph) ? fft_plan_len(c->pw) : fft_plan_len(c->ph));
	float *base = c->scratch + (size_t)worker * c->per_worker;
	*re = base;
	*im = base + n * L;
	*work = base + 2 * n * L;
}

struct job2d {
	const struct fft_2d_ctx *c;
	float *z;
	int w, h, inverse;
};

/* ---- rows to lanes and back: eight numbers of eight rows at a time, transposed in
 * registers. The clones are static (par.h says why); fft_rows_to_lanes and fft_lanes_to_rows
 * below are the calls other files link to. ---- */

PAR_CLONES
static void rows_to_lanes(const float *restrict z, int w, int rows, float *restrict re, float *restrict im)
{
	int x = 0;
	for (; x + 8 <= w; x += 8) {
		v8f a[L], b[L];
		for (int l = 0; l < L; l++) {
			if (l < rows)
				V8_LOAD2(z + ((size_t)l * w + x) * 2, a[l], b[l]);
			else
				a[l] = b[l] = (v8f){ 0 };
		}
		V8_TO_LANES(a, b, re, im, x, L);
	}
	for (int l = 0; l < L; l++)
		for (int i = x; i < w; i++) {
			re[(size_t)i * L + l] = l < rows ? z[((size_t)l * w + i) * 2] : 0.0f;
			im[(size_t)i * L + l] = l < rows ? z[((size_t)l * w + i) * 2 + 1] : 0.0f;
		}
}

PAR_CLONES
static void lanes_to_rows(const float *restrict re, const float *restrict im, int w, int rows, float *restrict z)
{
	int x = 0;
	for (; x + 8 <= w; x += 8) {
		v8f a[L], b[L];
		for (int k = 0; k < 8; k++) {
			a[k] = V8_LD(re + (size_t)(x + k) * L);
			b[k] = V8_LD(im + (size_t)(x + k) * L);
		}
		V8_TRANSPOSE8(a);
		V8_TRANSPOSE8(b);
		for (int l = 0; l < rows; l++)
			V8_STORE2(z + ((size_t)l * w + x) * 2, a[l], b[l]);
	}
	for (int l = 0; l < rows; l++)
		for (int i = x; i < w; i++) {
			z[((size_t)l * w + i) * 2] = re[(size_t)i * L + l];
			z[((size_t)l * w + i) * 2 + 1] = im[(size_t)i * L + l];
		}
}

void fft_rows_to_lanes(const float *z, int w, int rows, float *re, float *im)
{
	rows_to_lanes(z, w, rows, re, im);
}

void fft_lanes_to_rows(const float *re, const float *im, int w, int rows, float *z)
{
	lanes_to_rows(re, im, w, rows, z);
}

static void rows_block(void *ctx, int b, int worker)
{
	const struct job2d *j = ctx;
	float *re, *im, *work;
	fft_2d_ctx_lanes(j->c, worker, &re, &im, &work);
	const int w = j->w, y0 = b * L, rows = j->h - y0 < L ? j->h - y0 : L;
	rows_to_lanes(j->z + (size_t)y0 * w * 2, w, rows, re, im);
	if (j->inverse)
		fft_lanes(j->c->pw, im, re, work);
	else
		fft_lanes(j->c->pw, re, im, work);
	lanes_to_rows(re, im, w, rows, j->z + (size_t)y0 * w * 2);
}

/* Columns x0 .. x0 + nl - 1 of every row into the lanes (the others zero), and back. */
PAR_CLONES
static void cols_to_lanes(const float *restrict z, int w, int h, int x0, int nl, float *restrict re, float *restrict im)
{
	for (int y = 0; y < h; y++) {
		const float *src = z + ((size_t)y * w + x0) * 2;
		if (nl == L) {
			v8f a, b;
			V8_LOAD2(src, a, b);
			V8_ST(re + (size_t)y * L, a);
			V8_ST(im + (size_t)y * L, b);
			continue;
		}
		for (int l = 0; l < L; l++) {
			re[(size_t)y * L + l] = l < nl ? src[2 * l] : 0.0f;
			im[(size_t)y * L + l] = l < nl ? src[2 * l + 1] : 0.0f;
		}
	}
}

PAR_CLONES
static void lanes_to_cols(const float *restrict re, const float *restrict im, int w, int h, int x0, int nl, float *restrict z)
{
	for (int y = 0; y < h; y++) {
		float *dst = z + ((size_t)y * w + x0) * 2;
		if (nl == L) {
			V8_STORE2(dst, V8_LD(re + (size_t)y * L), V8_LD(im + (size_t)y * L));
			continue;
		}
		for (int l = 0; l < nl; l++) {
			dst[2 * l] = re[(size_t)y * L + l];
			dst[2 * l + 1] = im[(size_t)y * L + l];
		}
	}
}

static void cols_block(void *ctx, int b, int worker)
{
	const struct job2d *j = ctx;
	float *re, *im, *work;
	fft_2d_ctx_lanes(j->c, worker, &re, &im, &work);
	const int w = j->w, x0 = b * L, nl = w - x0 < L ? w - x0 : L;
	cols_to_lanes(j->z, w, j->h, x0, nl, re, im);
	if (j->inverse)
		fft_lanes(j->c->ph, im, re, work);
	else
		fft_lanes(j->c->ph, re, im, work);
	lanes_to_cols(re, im, w, j->h, x0, nl, j->z);
}

int fft_2d_part(float *z, int w, int h, int rows, int inverse, int threads, struct sw_err *err)
{
	struct fft_2d_ctx c;
	if (fft_2d_ctx_new(&c, w, h, threads, err))
		return -1;
	struct job2d j = { &c, z, w, rows < h ? rows : h, inverse };
	par_for(c.workers, (j.h + L - 1) / L, &j, rows_block);
	j.h = h;
	par_for(c.workers, (w + L - 1) / L, &j, cols_block);
	fft_2d_ctx_free(&c);
	return 0;
}

int fft_2d(float *z, int w, int h, int inverse, int threads, struct sw_err *err)
{
	return fft_2d_part(z, w, h, h, inverse, threads, err);
}
