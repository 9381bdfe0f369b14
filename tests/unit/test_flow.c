/* test_flow.c: a file's bytes as they arrive (base/flow.h): readers wait for what they need
 * and see the end, short or failed; a wrapped buffer is complete at once; bytes are given back
 * only below every reader's mark, whole pages past the first 4 KiB. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <pthread.h>
#include <unistd.h>
#include <cmocka.h>

#include "base/flow.h"

struct producer {
	struct sw_flow *f;
	size_t upto, step;
	int ok;
};

static void *produce(void *arg)
{
	struct producer *p = arg;
	for (size_t got = 0; got < p->upto;) {
		size_t n = p->upto - got < p->step ? p->upto - got : p->step;
		for (size_t i = 0; i < n; i++)
			p->f->data[got + i] = (unsigned char)((got + i) * 7);
		got += n;
		sw_flow_arrived(p->f, got);
		usleep(100);
	}
	sw_flow_end(p->f, p->ok);
	return NULL;
}

static void test_wait(void **state)
{
	(void)state;
	for (int ok = 0; ok <= 1; ok++) {
		struct sw_flow f;
		struct sw_err err;
		assert_int_equal(sw_flow_init(&f, 100000, &err), 0);
		struct producer p = { &f, 60000, 777, ok };
		pthread_t t;
		assert_int_equal(pthread_create(&t, NULL, produce, &p), 0);
		/* every byte waited for is there, and what it should be */
		for (size_t need = 1; need <= 60000; need += 1237) {
			enum sw_flow_state st;
			size_t n = sw_flow_wait(&f, need, &st);
			assert_true(n >= need);
			for (size_t i = need - 1; i < need; i++)
				assert_int_equal(f.data[i], (unsigned char)(i * 7));
		}
		/* more than will come: the end, with what came */
		enum sw_flow_state st;
		assert_int_equal(sw_flow_wait(&f, 100000, &st), 60000);
		assert_int_equal(st, ok ? SW_FLOW_COMPLETE : SW_FLOW_FAILED);
		pthread_join(t, NULL);
		sw_flow_destroy(&f);
	}
	/* wrapped: complete, not owned (destroy leaves the buffer) */
	static unsigned char buf[10] = "abcdefghi";
	struct sw_flow w;
	sw_flow_wrap(&w, buf, sizeof buf);
	enum sw_flow_state st;
	assert_int_equal(sw_flow_wait(&w, 1 << 20, &st), sizeof buf);
	assert_int_equal(st, SW_FLOW_COMPLETE);
	assert_int_equal(sw_flow_claim(&w), -1); /* gives nothing back */
	sw_flow_destroy(&w);
	assert_int_equal(buf[0], 'a');
}

static void test_give_back(void **state)
{
	(void)state;
	const size_t n = 1 << 20;
	struct sw_flow f;
	struct sw_err err;
	assert_int_equal(sw_flow_init(&f, n, &err), 0);
	sw_flow_readers(&f, 2);
	memset(f.data, 0x5a, n);
	sw_flow_arrived(&f, n);
	sw_flow_end(&f, 1);
	int a = sw_flow_claim(&f), b = sw_flow_claim(&f);
	assert_int_equal(a, 0);
	assert_int_equal(b, 1);
	assert_int_equal(sw_flow_claim(&f), -1);
	/* one reader far ahead, the other not: nothing goes */
	sw_flow_done(&f, a, n);
	assert_int_equal(sw_flow_released(&f), 0);
	for (size_t i = 0; i < n; i += 4096)
		assert_int_equal(f.data[i], 0x5a);
	/* both past 600 KB: whole pages below it go, the first 4 KiB and the rest stay */
	sw_flow_done(&f, b, 600000);
	assert_int_equal(sw_flow_released(&f), 1);
	size_t zeros = 0;
	for (size_t i = 0; i < n; i++) {
		if (i < 4096 || i >= 600000)
			assert_int_equal(f.data[i], 0x5a);
		zeros += f.data[i] == 0;
	}
	long ps = sysconf(_SC_PAGESIZE);
	assert_true(zeros > 600000 - 4096 - 2 * (size_t)ps);
	printf("  %zu of %zu bytes given back below both readers' marks\n", zeros, n);
	/* a mark going back gives nothing back twice and breaks nothing */
	sw_flow_done(&f, b, 100);
	sw_flow_done(&f, b, SIZE_MAX);
	for (size_t i = 600000 + (size_t)ps; i < n - (size_t)ps; i++) /* (the last page is partly past data) */
		assert_int_equal(f.data[i], 0);
	assert_int_equal(f.data[0], 0x5a);
	sw_flow_destroy(&f);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_wait),
		cmocka_unit_test(test_give_back),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
