/* outcome.h: what an uninstrumented decoder made of an input, as coverage libFuzzer can see.
 * OpenCV (with libpng, libjpeg, libtiff, OpenEXR) and LibRaw are Debian's builds, without
 * SanitizerCoverage: to libFuzzer every input they decode, or refuse, takes the same path
 * through swatch's code, so it keeps one input per such path and mutates only those, whatever
 * the seeds. fuzz_outcome(k) enters a separate function for each class k (0..127: the
 * input's format and what it decoded to, or which step refused it), so inputs that differ
 * there are kept and mutated too. In the replay build (no libFuzzer) it does nothing useful
 * and costs nothing. */
#ifndef SW_FUZZ_OUTCOME_H
#define SW_FUZZ_OUTCOME_H

static volatile unsigned fuzz_outcome_sink;

#define FO(h, l) \
	__attribute__((noinline)) static void fuzz_outcome_##h##l(void) { fuzz_outcome_sink = 0x##h##l; }
#define FO16(h) FO(h, 0) FO(h, 1) FO(h, 2) FO(h, 3) FO(h, 4) FO(h, 5) FO(h, 6) FO(h, 7) \
	FO(h, 8) FO(h, 9) FO(h, a) FO(h, b) FO(h, c) FO(h, d) FO(h, e) FO(h, f)
FO16(0) FO16(1) FO16(2) FO16(3) FO16(4) FO16(5) FO16(6) FO16(7)
#define FP(h, l) fuzz_outcome_##h##l,
#define FP16(h) FP(h, 0) FP(h, 1) FP(h, 2) FP(h, 3) FP(h, 4) FP(h, 5) FP(h, 6) FP(h, 7) \
	FP(h, 8) FP(h, 9) FP(h, a) FP(h, b) FP(h, c) FP(h, d) FP(h, e) FP(h, f)
static void (*const fuzz_outcomes[128])(void) = { FP16(0) FP16(1) FP16(2) FP16(3) FP16(4) FP16(5) FP16(6) FP16(7) };
#undef FO
#undef FO16
#undef FP
#undef FP16

static inline void fuzz_outcome(unsigned k)
{
	fuzz_outcomes[k & 127]();
}

/* A number 0..n-1 from a text (an error message's cause), the same for the same text. */
static inline unsigned fuzz_text_class(const char *s, unsigned n)
{
	unsigned h = 2166136261u;
	for (; *s; s++)
		h = (h ^ (unsigned char)*s) * 16777619u;
	return h % n;
}

#endif
