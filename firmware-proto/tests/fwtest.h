/* fwtest.h: the firmware tests' tiny harness: CHECK() fails the running test with the file,
 * line and condition; RUN() runs one test and counts it. */
#ifndef FWTEST_H
#define FWTEST_H

#include <stdio.h>

extern int fw_passed, fw_failed, fw_cur_failed;

void fw_fail(const char *file, int line, const char *what);

#define CHECK(c)                                                   \
	do {                                                       \
		if (!(c)) {                                        \
			fw_fail(__FILE__, __LINE__, #c);           \
			return;                                    \
		}                                                  \
	} while (0)

#define CHECK_EQ(a, b)                                                             \
	do {                                                                       \
		long long a_ = (long long)(a), b_ = (long long)(b);                \
		if (a_ != b_) {                                                    \
			char m_[256];                                              \
			snprintf(m_, sizeof m_, "%s == %s (%lld != %lld)", #a, #b, a_, b_); \
			fw_fail(__FILE__, __LINE__, m_);                           \
			return;                                                    \
		}                                                                  \
	} while (0)

#define RUN(fn)                                                    \
	do {                                                       \
		fw_cur_failed = 0;                                 \
		fn();                                              \
		if (fw_cur_failed) {                               \
			fw_failed++;                               \
			printf("FAIL %s\n", #fn);                  \
		} else {                                           \
			fw_passed++;                               \
			printf("ok   %s\n", #fn);                  \
		}                                                  \
	} while (0)

void codec_tests(void);
void core_tests(void);
void sim_tests(const char *sim_path);

/* Small deterministic PRNG shared by the tests (xorshift32). */
static inline unsigned fw_rand(unsigned *s)
{
	unsigned x = *s;
	x ^= x << 13;
	x ^= x >> 17;
	x ^= x << 5;
	return *s = x;
}

#endif
