/* test_par.c: par_for_err: every block runs exactly once when none fails; the first failure
 * stops new blocks and its error comes back; par_for still runs every block. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "math/par.h"

struct count {
	int ran[1000];
	int fail_at;   /* a block that fails, or -1 */
	int workers;   /* bit per worker that ran a block */
};

static int block(void *ctx, int b, int worker, struct sw_err *err)
{
	struct count *c = ctx;
	__atomic_fetch_add(&c->ran[b], 1, __ATOMIC_RELAXED);
	__atomic_fetch_or(&c->workers, 1 << worker, __ATOMIC_RELAXED);
	if (b == c->fail_at)
		return sw_err_set(err, "block %d failed", b);
	return 0;
}

static void plain(void *ctx, int b, int worker)
{
	struct sw_err e;
	block(ctx, b, worker, &e);
}

static void test_every_block_once(void **state)
{
	(void)state;
	for (int threads = 1; threads <= 4; threads++) {
		static struct count c;
		memset(&c, 0, sizeof c);
		c.fail_at = -1;
		struct sw_err err = { { 0 }, 0 };
		assert_int_equal(par_for_err(threads, 1000, &c, block, &err), 0);
		for (int b = 0; b < 1000; b++)
			assert_int_equal(c.ran[b], 1);
		assert_true(c.workers != 0 && c.workers < (1 << threads));
		memset(&c, 0, sizeof c);
		c.fail_at = -1;
		par_for(threads, 1000, &c, plain);
		for (int b = 0; b < 1000; b++)
			assert_int_equal(c.ran[b], 1);
	}
	assert_int_equal(par_for_err(2, 0, NULL, block, NULL), 0);
}

static void test_failure_stops(void **state)
{
	(void)state;
	static struct count c;
	memset(&c, 0, sizeof c);
	c.fail_at = 10;
	struct sw_err err = { { 0 }, 0 };
	/* one thread: blocks run in order, none after the failing one */
	assert_int_equal(par_for_err(1, 1000, &c, block, &err), -1);
	assert_string_equal(err.msg, "block 10 failed");
	for (int b = 0; b < 1000; b++)
		assert_int_equal(c.ran[b], b <= 10);
	/* four threads: the failing block's error, every block at most once (how many run after
	 * the failure depends on the scheduler: printed, not asserted) */
	memset(&c, 0, sizeof c);
	c.fail_at = 10;
	memset(&err, 0, sizeof err);
	assert_int_equal(par_for_err(4, 1000, &c, block, &err), -1);
	assert_string_equal(err.msg, "block 10 failed");
	int ran = 0;
	for (int b = 0; b < 1000; b++) {
		assert_true(c.ran[b] <= 1);
		ran += c.ran[b];
	}
	printf("4 threads, block 10 of 1000 failing: %d blocks ran\n", ran);
	assert_true(ran >= 11);
	/* no err to fill: still -1 */
	memset(&c, 0, sizeof c);
	c.fail_at = 0;
	assert_int_equal(par_for_err(2, 5, &c, block, NULL), -1);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_every_block_once),
		cmocka_unit_test(test_failure_stops),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
