/* test_core.c: the firmware core under a simulated clock: session rules, the interlock,
 * break-before-make, the watchdog, sequence timing (within a millisecond, across the
 * clock's wrap), error replies, and a random stress that the interlock survives. */
#include <stdlib.h>
#include <string.h>

#include "fwtest.h"
#include "rigfw_core.h"

struct ev {
	uint32_t t;
	uint32_t lights;
	uint8_t flags;
};

struct tb {
	struct rigfw_core core;
	uint32_t now;
	struct ev ev[8192];
	int nev;
	int violations;          /* output calls with two lights, or make before break */
	uint32_t cur;            /* lights as the HAL last drove them */
	uint8_t rx[8192];
	size_t nrx;
	uint8_t seq;
};

static void tb_outputs(void *ctx, uint32_t lights, uint8_t flags)
{
	struct tb *t = ctx;
	if (lights & (lights - 1))
		t->violations++;
	if (t->cur && lights && lights != t->cur)
		t->violations++; /* one light straight to another: no break */
	t->cur = lights;
	if (t->nev < (int)(sizeof t->ev / sizeof *t->ev))
		t->ev[t->nev++] = (struct ev){ t->now, lights, flags };
}

static int tb_tx(void *ctx, const uint8_t *frame, size_t len)
{
	struct tb *t = ctx;
	if (t->nrx + len > sizeof t->rx)
		return -1;
	memcpy(t->rx + t->nrx, frame, len);
	t->nrx += len;
	return 0;
}

static struct tb *tb_new(uint8_t nlights, uint8_t backlight, uint32_t now)
{
	struct tb *t = calloc(1, sizeof *t);
	struct rigfw_hal hal = { .ctx = t, .outputs = tb_outputs, .tx = tb_tx };
	struct rigfw_board board = { .nlights = nlights, .backlight = backlight };
	t->now = now;
	rigfw_core_init(&t->core, &hal, &board, now);
	t->nev = 0;
	return t;
}

/* Sends raw bytes; the replies land in t->rx. */
static void tb_send_raw(struct tb *t, const uint8_t *buf, size_t n)
{
	t->nrx = 0;
	rigfw_core_rx(&t->core, buf, n, t->now);
}

/* Sends m with the next seq and decodes the one reply. Returns its status, or -1 when
 * there was no single well-formed reply with the right seq and command. */
static int tb_call(struct tb *t, struct rigfw_msg *m, struct rigfw_msg *r)
{
	uint8_t buf[RIGFW_MAX_FRAME];
	struct rigfw_msg dummy;
	if (!r)
		r = &dummy;
	m->seq = ++t->seq;
	int n = rigfw_encode(m, buf, sizeof buf);
	if (n < 0)
		return -1;
	tb_send_raw(t, buf, (size_t)n);
	struct rigfw_frame f;
	if (rigfw_frame_parse(t->rx, t->nrx, &f) || rigfw_decode(&f, r))
		return -1;
	if (r->seq != m->seq || r->cmd != (m->cmd | RIGFW_REPLY))
		return -1;
	return r->status;
}

static int tb_simple(struct tb *t, uint8_t cmd)
{
	struct rigfw_msg m = { .cmd = cmd };
	return tb_call(t, &m, NULL);
}

static int tb_hello(struct tb *t, uint16_t watchdog_ms)
{
	struct rigfw_msg m = { .cmd = RIGFW_CMD_HELLO, .u.hello.watchdog_ms = watchdog_ms };
	return tb_call(t, &m, NULL);
}

static int tb_set(struct tb *t, uint32_t lights, uint8_t flags)
{
	struct rigfw_msg m = { .cmd = RIGFW_CMD_SET, .u.set = { lights, flags } };
	return tb_call(t, &m, NULL);
}

static int tb_status(struct tb *t, struct rigfw_status_reply *s)
{
	struct rigfw_msg m = { .cmd = RIGFW_CMD_STATUS }, r;
	int st = tb_call(t, &m, &r);
	*s = r.u.status;
	return st;
}

/* Advances the clock by us in ticks of step us. */
static void tb_run(struct tb *t, uint32_t us, uint32_t step)
{
	for (uint32_t done = 0; done < us;) {
		uint32_t d = us - done < step ? us - done : step;
		t->now += d;
		done += d;
		rigfw_core_tick(&t->core, t->now);
	}
}

static void test_session(void)
{
	struct tb *t = tb_new(6, 1, 1000);
	CHECK_EQ(t->core.lights, 0);
	CHECK_EQ(tb_set(t, 1, 0), RIGFW_E_HELLO);
	CHECK_EQ(tb_simple(t, RIGFW_CMD_HEARTBEAT), RIGFW_E_HELLO);
	struct rigfw_msg seq = { .cmd = RIGFW_CMD_RUN_SEQ, .u.seq = { 10, 1, { { 0, 100, 0 } } } };
	CHECK_EQ(tb_call(t, &seq, NULL), RIGFW_E_HELLO);
	CHECK_EQ(tb_simple(t, RIGFW_CMD_ALL_OFF), RIGFW_OK);
	struct rigfw_status_reply s;
	CHECK_EQ(tb_status(t, &s), RIGFW_OK);
	CHECK_EQ(s.state, RIGFW_ST_IDLE);

	struct rigfw_msg m = { .cmd = RIGFW_CMD_HELLO, .u.hello.watchdog_ms = 1500 }, r;
	CHECK_EQ(tb_call(t, &m, &r), RIGFW_OK);
	CHECK_EQ(r.u.hello_reply.proto, RIGFW_PROTO_VERSION);
	CHECK_EQ(r.u.hello_reply.nlights, 6);
	CHECK_EQ(r.u.hello_reply.backlight, 1);
	CHECK_EQ(r.u.hello_reply.max_steps, RIGFW_SEQ_MAX);
	CHECK_EQ(r.u.hello_reply.watchdog_ms, 1500);
	CHECK_EQ(t->core.watchdog_us, 1500000);
	CHECK_EQ(tb_simple(t, RIGFW_CMD_HEARTBEAT), RIGFW_OK);
	/* a new HELLO while a light is on switches it off */
	CHECK_EQ(tb_set(t, 1u << 3, 0), RIGFW_OK);
	CHECK_EQ(t->cur, 1u << 3);
	CHECK_EQ(tb_hello(t, 1000), RIGFW_OK);
	CHECK_EQ(t->cur, 0);
	CHECK_EQ(t->violations, 0);
	free(t);
}

static void test_set_and_interlock(void)
{
	struct tb *t = tb_new(6, 1, 0);
	CHECK_EQ(tb_hello(t, 1000), RIGFW_OK);
	for (int k = 0; k < 6; k++) {
		t->nev = 0;
		CHECK_EQ(tb_set(t, 1u << k, 0), RIGFW_OK);
		CHECK_EQ(t->cur, 1u << k);
		CHECK_EQ(t->core.state, RIGFW_ST_ON);
		/* from another light: off first, then the new one */
		if (k > 0) {
			CHECK_EQ(t->nev, 2);
			CHECK_EQ(t->ev[0].lights, 0);
			CHECK_EQ(t->ev[1].lights, 1u << k);
		}
	}
	CHECK_EQ(tb_set(t, 0x3, 0), RIGFW_E_INTERLOCK);
	CHECK_EQ(tb_set(t, 0x21, 0), RIGFW_E_INTERLOCK);
	CHECK_EQ(tb_set(t, 0xFFFFFFFFu >> 26, 0), RIGFW_E_INTERLOCK);
	CHECK_EQ(t->cur, 1u << 5); /* refused: nothing changed */
	CHECK_EQ(tb_set(t, 1u << 6, 0), RIGFW_E_RANGE);
	CHECK_EQ(tb_set(t, 1u << 31, 0), RIGFW_E_RANGE);
	/* the backlight is no light: alone, or beside one light */
	CHECK_EQ(tb_set(t, 0, RIGFW_OUT_BACKLIGHT), RIGFW_OK);
	CHECK_EQ(t->cur, 0);
	CHECK_EQ(t->core.flags, RIGFW_OUT_BACKLIGHT);
	CHECK_EQ(t->core.state, RIGFW_ST_ON);
	CHECK_EQ(tb_set(t, 1u << 2, RIGFW_OUT_BACKLIGHT), RIGFW_OK);
	CHECK_EQ(tb_set(t, 0, 0), RIGFW_OK);
	CHECK_EQ(t->core.state, RIGFW_ST_IDLE);
	CHECK_EQ(t->core.flags, 0);
	CHECK_EQ(tb_set(t, 1, 0), RIGFW_OK);
	CHECK_EQ(tb_simple(t, RIGFW_CMD_ALL_OFF), RIGFW_OK);
	CHECK_EQ(t->cur, 0);
	CHECK_EQ(t->core.state, RIGFW_ST_IDLE);
	CHECK_EQ(t->violations, 0);
	free(t);

	/* a board without a backlight, and one with all 32 lights */
	t = tb_new(3, 0, 0);
	CHECK_EQ(tb_hello(t, 1000), RIGFW_OK);
	CHECK_EQ(tb_set(t, 0, RIGFW_OUT_BACKLIGHT), RIGFW_E_RANGE);
	CHECK_EQ(tb_set(t, 1u << 3, 0), RIGFW_E_RANGE);
	CHECK_EQ(tb_set(t, 1u << 2, 0), RIGFW_OK);
	free(t);
	t = tb_new(32, 1, 0);
	CHECK_EQ(tb_hello(t, 1000), RIGFW_OK);
	CHECK_EQ(tb_set(t, 1u << 31, 0), RIGFW_OK);
	CHECK_EQ(t->cur, 1u << 31);
	free(t);
}

static void test_watchdog_fires(void)
{
	struct tb *t = tb_new(6, 1, 5000);
	CHECK_EQ(tb_hello(t, 200), RIGFW_OK);
	CHECK_EQ(tb_set(t, 1u << 1, RIGFW_OUT_BACKLIGHT), RIGFW_OK);
	uint32_t t_set = t->now;
	uint32_t when;
	CHECK(rigfw_core_next(&t->core, &when));
	CHECK_EQ(when, t_set + 200000);
	tb_run(t, 199999, 100);
	CHECK_EQ(t->cur, 1u << 1);
	CHECK_EQ(t->core.state, RIGFW_ST_ON);
	tb_run(t, 1, 1);
	CHECK_EQ(t->cur, 0);
	CHECK_EQ(t->core.flags, 0);
	CHECK_EQ(t->core.state, RIGFW_ST_TRIPPED);
	CHECK_EQ(t->ev[t->nev - 1].t, t_set + 200000);
	CHECK(!rigfw_core_next(&t->core, &when));
	/* latched: the host hears of it, and only an explicit off clears it */
	CHECK_EQ(tb_simple(t, RIGFW_CMD_HEARTBEAT), RIGFW_E_TRIPPED);
	CHECK_EQ(tb_set(t, 1, 0), RIGFW_E_TRIPPED);
	struct rigfw_msg seq = { .cmd = RIGFW_CMD_RUN_SEQ, .u.seq = { 10, 1, { { 0, 100, 0 } } } };
	CHECK_EQ(tb_call(t, &seq, NULL), RIGFW_E_TRIPPED);
	struct rigfw_status_reply s;
	CHECK_EQ(tb_status(t, &s), RIGFW_OK);
	CHECK_EQ(s.state, RIGFW_ST_TRIPPED);
	CHECK_EQ(s.trips, 1);
	CHECK_EQ(tb_set(t, 0, 0), RIGFW_OK);
	CHECK_EQ(tb_simple(t, RIGFW_CMD_HEARTBEAT), RIGFW_OK);
	CHECK_EQ(tb_set(t, 1, 0), RIGFW_OK);
	/* ALL_OFF clears a trip too */
	tb_run(t, 300000, 1000);
	CHECK_EQ(t->core.state, RIGFW_ST_TRIPPED);
	CHECK_EQ(tb_simple(t, RIGFW_CMD_ALL_OFF), RIGFW_OK);
	CHECK_EQ(tb_set(t, 1, 0), RIGFW_OK);
	CHECK_EQ(t->violations, 0);
	free(t);
}

static void test_watchdog_held_off(void)
{
	struct tb *t = tb_new(6, 1, 0);
	CHECK_EQ(tb_hello(t, 100), RIGFW_OK);
	CHECK_EQ(tb_set(t, 1u << 4, 0), RIGFW_OK);
	for (int i = 0; i < 100; i++) { /* 10 s of heartbeats, 99 ms apart */
		tb_run(t, 99000, 500);
		CHECK_EQ(tb_simple(t, RIGFW_CMD_HEARTBEAT), RIGFW_OK);
	}
	CHECK_EQ(t->cur, 1u << 4);
	/* silence with everything off trips nothing: the next scan just works */
	CHECK_EQ(tb_set(t, 0, 0), RIGFW_OK);
	tb_run(t, 30000000, 10000);
	CHECK_EQ(t->core.state, RIGFW_ST_IDLE);
	CHECK_EQ(tb_set(t, 1, 0), RIGFW_OK);
	/* any well-formed frame counts as life, even one the board refuses */
	tb_run(t, 90000, 1000);
	CHECK_EQ(tb_set(t, 3, 0), RIGFW_E_INTERLOCK);
	tb_run(t, 90000, 1000);
	CHECK_EQ(t->cur, 1);
	/* a corrupted frame does not */
	uint8_t junk[9] = { RIGFW_SOF, 1, 0, RIGFW_CMD_HEARTBEAT, 0, 0, 0 };
	tb_send_raw(t, junk, 7);
	CHECK_EQ(t->nrx, 0);
	tb_run(t, 10000, 1000);
	CHECK_EQ(t->core.state, RIGFW_ST_TRIPPED);
	free(t);
}

/* Runs a 6-light sequence and checks every edge against its schedule. tick_max: largest
 * tick interval in us (jittered); 0 ticks exactly at rigfw_core_next's deadlines. */
static void run_timed_sequence(uint32_t start, uint32_t tick_max, uint32_t *worst)
{
	struct tb *t = tb_new(6, 1, start);
	*worst = 0xFFFFFFFF;
	CHECK_EQ(tb_hello(t, 500), RIGFW_OK);
	struct rigfw_msg m = { .cmd = RIGFW_CMD_RUN_SEQ };
	m.u.seq.shutter_pulse_ms = 30;
	m.u.seq.nsteps = 8;
	for (int i = 0; i < 6; i++)
		m.u.seq.steps[i] = (struct rigfw_seq_step){ (uint8_t)i, 100, 20 };
	m.u.seq.steps[6] = (struct rigfw_seq_step){ RIGFW_SEQ_BACKLIGHT, 250, 200 };
	m.u.seq.steps[7] = (struct rigfw_seq_step){ RIGFW_SEQ_DARK, 50, RIGFW_SEQ_NO_SHUTTER };
	t->nev = 0;
	CHECK_EQ(tb_call(t, &m, NULL), RIGFW_OK);
	uint32_t t0 = t->now;
	CHECK_EQ(t->core.state, RIGFW_ST_SEQ);
	CHECK_EQ(tb_set(t, 1, 0), RIGFW_E_BUSY);
	CHECK_EQ(tb_call(t, &m, NULL), RIGFW_E_BUSY);

	unsigned rnd = 12345;
	uint32_t last_hb = t->now;
	int mid_checked = 0;
	while (t->core.state == RIGFW_ST_SEQ) {
		if (tick_max) {
			t->now += 1 + fw_rand(&rnd) % tick_max;
		} else {
			uint32_t when;
			CHECK(rigfw_core_next(&t->core, &when));
			t->now = when;
		}
		rigfw_core_tick(&t->core, t->now);
		if ((int32_t)(t->now - last_hb) > 200000) {
			CHECK_EQ(tb_simple(t, RIGFW_CMD_HEARTBEAT), RIGFW_OK);
			last_hb = t->now;
		}
		if (!mid_checked && (int32_t)(t->now - t0) > 310000 && (int32_t)(t->now - t0) < 390000) {
			struct rigfw_status_reply s;
			CHECK_EQ(tb_status(t, &s), RIGFW_OK);
			CHECK_EQ(s.state, RIGFW_ST_SEQ);
			CHECK_EQ(s.step, 3);
			CHECK_EQ(s.nsteps, 8);
			CHECK_EQ(s.lights, 1u << 3);
			mid_checked = 1;
		}
	}
	CHECK(mid_checked);
	CHECK_EQ(t->violations, 0);
	uint32_t end = t->now - t0; /* the last step ended at 900 ms */
	CHECK(end >= 900000 && end < 900000 + (tick_max ? tick_max : 1));

	/* expected edges: (time from t0 in ms, lights, flags) */
	struct { uint32_t ms; uint32_t lights; uint8_t flags; } want[64];
	int nw = 0;
	for (int i = 0; i < 6; i++) {
		uint32_t b = (uint32_t)i * 100;
		if (i > 0)
			want[nw++] = (typeof(want[0])){ b, 0, 0 }; /* break */
		want[nw++] = (typeof(want[0])){ b, 1u << i, 0 };
		want[nw++] = (typeof(want[0])){ b + 20, 1u << i, RIGFW_OUT_SHUTTER };
		want[nw++] = (typeof(want[0])){ b + 50, 1u << i, 0 };
	}
	want[nw++] = (typeof(want[0])){ 600, 0, RIGFW_OUT_BACKLIGHT };
	want[nw++] = (typeof(want[0])){ 800, 0, RIGFW_OUT_BACKLIGHT | RIGFW_OUT_SHUTTER };
	want[nw++] = (typeof(want[0])){ 830, 0, RIGFW_OUT_BACKLIGHT };
	want[nw++] = (typeof(want[0])){ 850, 0, 0 };
	CHECK_EQ(t->nev, nw);
	uint32_t w = 0;
	for (int i = 0; i < nw; i++) {
		CHECK_EQ(t->ev[i].lights, want[i].lights);
		CHECK_EQ(t->ev[i].flags, want[i].flags);
		int32_t err = (int32_t)(t->ev[i].t - (t0 + want[i].ms * 1000));
		CHECK(err >= 0);      /* never early */
		CHECK(err < 1000);    /* and within a millisecond */
		if ((uint32_t)err > w)
			w = (uint32_t)err;
	}
	/* the end of the sequence is on schedule too: no drift over the steps */
	CHECK_EQ(t->core.state, RIGFW_ST_IDLE);
	*worst = w;
	free(t);
}

static void test_sequence_timing(void)
{
	uint32_t worst;
	run_timed_sequence(1000, 0, &worst);
	CHECK_EQ(worst, 0); /* ticked at the deadlines: exact */
	run_timed_sequence(1000, 997, &worst);
	CHECK(worst < 1000);
	run_timed_sequence(77, 250, &worst);
	CHECK(worst < 250);
}

static void test_sequence_clock_wrap(void)
{
	uint32_t worst;
	run_timed_sequence(0xFFFFFFFFu - 300000, 0, &worst); /* wraps in step 3 */
	CHECK_EQ(worst, 0);
	run_timed_sequence(0xFFFFFFFFu - 123457, 600, &worst);
	CHECK(worst < 1000);
}

static void test_sequence_abort_and_watchdog(void)
{
	struct tb *t = tb_new(6, 0, 0);
	CHECK_EQ(tb_hello(t, 300), RIGFW_OK);
	struct rigfw_msg m = { .cmd = RIGFW_CMD_RUN_SEQ };
	m.u.seq.shutter_pulse_ms = 10;
	m.u.seq.nsteps = 1;
	m.u.seq.steps[0] = (struct rigfw_seq_step){ 6, 100, 0 }; /* no light 6 */
	CHECK_EQ(tb_call(t, &m, NULL), RIGFW_E_RANGE);
	m.u.seq.steps[0].channel = RIGFW_SEQ_BACKLIGHT; /* no backlight on this board */
	CHECK_EQ(tb_call(t, &m, NULL), RIGFW_E_RANGE);
	m.u.seq.steps[0].channel = RIGFW_SEQ_DARK;
	CHECK_EQ(tb_call(t, &m, NULL), RIGFW_OK);
	tb_run(t, 100000, 1000);
	CHECK_EQ(t->core.state, RIGFW_ST_IDLE);

	/* ALL_OFF aborts a running sequence */
	m.u.seq.nsteps = 2;
	m.u.seq.steps[0] = (struct rigfw_seq_step){ 2, 1000, 200 };
	m.u.seq.steps[1] = (struct rigfw_seq_step){ 3, 1000, RIGFW_SEQ_NO_SHUTTER };
	CHECK_EQ(tb_call(t, &m, NULL), RIGFW_OK);
	tb_run(t, 205000, 1000);
	CHECK_EQ(t->cur, 1u << 2);
	CHECK_EQ(t->core.flags, RIGFW_OUT_SHUTTER);
	CHECK_EQ(tb_simple(t, RIGFW_CMD_ALL_OFF), RIGFW_OK);
	CHECK_EQ(t->cur, 0);
	CHECK_EQ(t->core.flags, 0);
	CHECK_EQ(t->core.state, RIGFW_ST_IDLE);
	tb_run(t, 2000000, 1000);
	CHECK_EQ(t->nev > 0 && t->ev[t->nev - 1].lights == 0, 1);

	/* a sequence without heartbeats trips the watchdog mid-step */
	CHECK_EQ(tb_call(t, &m, NULL), RIGFW_OK);
	uint32_t t0 = t->now;
	tb_run(t, 1000000, 1000);
	CHECK_EQ(t->core.state, RIGFW_ST_TRIPPED);
	CHECK_EQ(t->cur, 0);
	CHECK_EQ(t->ev[t->nev - 1].t - t0, 300000);
	CHECK_EQ(t->violations, 0);
	free(t);
}

static void test_error_replies(void)
{
	struct tb *t = tb_new(6, 1, 0);
	uint8_t buf[RIGFW_MAX_FRAME];
	struct rigfw_frame f;
	struct rigfw_msg r;
	/* another protocol version: answered in ours, E_VERSION */
	int n = rigfw_frame_build(2, 44, RIGFW_CMD_HELLO, (const uint8_t *)"\x00\x10\x00", 3, buf, sizeof buf);
	tb_send_raw(t, buf, (size_t)n);
	CHECK_EQ(rigfw_frame_parse(t->rx, t->nrx, &f), 0);
	CHECK_EQ(f.version, RIGFW_PROTO_VERSION);
	CHECK_EQ(f.seq, 44);
	CHECK_EQ(rigfw_decode(&f, &r), 0);
	CHECK_EQ(r.status, RIGFW_E_VERSION);
	/* unknown command: E_CMD, in a frame the codec cannot decode further */
	n = rigfw_frame_build(1, 45, 0x33, NULL, 0, buf, sizeof buf);
	tb_send_raw(t, buf, (size_t)n);
	CHECK_EQ(rigfw_frame_parse(t->rx, t->nrx, &f), 0);
	CHECK_EQ(f.cmd, 0x33 | RIGFW_REPLY);
	CHECK_EQ(f.len, 1);
	CHECK_EQ(f.payload[0], RIGFW_E_CMD);
	/* a reply sent to the board */
	n = rigfw_frame_build(1, 46, RIGFW_CMD_SET | RIGFW_REPLY, (const uint8_t *)"", 1, buf, sizeof buf);
	tb_send_raw(t, buf, (size_t)n);
	CHECK_EQ(rigfw_frame_parse(t->rx, t->nrx, &f), 0);
	CHECK_EQ(f.payload[0], RIGFW_E_CMD);
	/* wrong length */
	n = rigfw_frame_build(1, 47, RIGFW_CMD_SET, (const uint8_t *)"\x01\x00", 2, buf, sizeof buf);
	tb_send_raw(t, buf, (size_t)n);
	CHECK_EQ(rigfw_frame_parse(t->rx, t->nrx, &f), 0);
	CHECK_EQ(rigfw_decode(&f, &r), 0);
	CHECK_EQ(r.status, RIGFW_E_LEN);
	/* bad flag bit */
	n = rigfw_frame_build(1, 48, RIGFW_CMD_SET, (const uint8_t *)"\x01\x00\x00\x00\x04", 5, buf, sizeof buf);
	tb_send_raw(t, buf, (size_t)n);
	CHECK_EQ(rigfw_frame_parse(t->rx, t->nrx, &f), 0);
	CHECK_EQ(rigfw_decode(&f, &r), 0);
	CHECK_EQ(r.status, RIGFW_E_RANGE);
	/* garbage and a bad CRC get no reply but are counted */
	n = rigfw_frame_build(1, 49, RIGFW_CMD_STATUS, NULL, 0, buf, sizeof buf);
	buf[n - 1] ^= 1;
	tb_send_raw(t, (const uint8_t *)"\x01\x02\x03", 3);
	CHECK_EQ(t->nrx, 0);
	tb_send_raw(t, buf, (size_t)n);
	CHECK_EQ(t->nrx, 0);
	struct rigfw_status_reply s;
	CHECK_EQ(tb_status(t, &s), RIGFW_OK);
	CHECK_EQ(s.rx_errors, 4);
	/* a partial frame, then silence: the next frame is not swallowed by it */
	n = rigfw_frame_build(1, 50, RIGFW_CMD_STATUS, NULL, 0, buf, sizeof buf);
	tb_send_raw(t, (const uint8_t *)"\xA5\x01\x09\x02\x05\x01", 6);
	t->now += RIGFW_RX_GAP_US + 1;
	tb_send_raw(t, buf, (size_t)n);
	CHECK_EQ(rigfw_frame_parse(t->rx, t->nrx, &f), 0);
	CHECK_EQ(f.seq, 50);
	CHECK_EQ(t->core.framer.bad, 2);
	/* two frames in one read: two replies, in order */
	uint8_t two[2 * RIGFW_MAX_FRAME];
	struct rigfw_msg a = { .cmd = RIGFW_CMD_STATUS, .seq = 1 }, b = { .cmd = RIGFW_CMD_ALL_OFF, .seq = 2 };
	int na = rigfw_encode(&a, two, sizeof two);
	int nb = rigfw_encode(&b, two + na, sizeof two - (size_t)na);
	tb_send_raw(t, two, (size_t)(na + nb));
	struct rigfw_framer fr;
	rigfw_framer_init(&fr);
	int got;
	size_t used = rigfw_framer_feed(&fr, t->rx, t->nrx, &f, &got);
	CHECK(got && f.seq == 1 && f.cmd == (RIGFW_CMD_STATUS | RIGFW_REPLY));
	rigfw_framer_feed(&fr, t->rx + used, t->nrx - used, &f, &got);
	CHECK(got && f.seq == 2 && f.cmd == (RIGFW_CMD_ALL_OFF | RIGFW_REPLY));
	free(t);
}

static void test_uptime(void)
{
	struct tb *t = tb_new(6, 1, 0xFFFFF000u);
	tb_run(t, 3600000000u, 999999); /* an hour, across the wrap */
	struct rigfw_status_reply s;
	CHECK_EQ(tb_status(t, &s), RIGFW_OK);
	CHECK_EQ(s.uptime_ms, 3600000);
	free(t);
}

/* Random frames, random timing: the interlock holds, every good frame gets one reply. */
static void test_stress(void)
{
	struct tb *t = tb_new(6, 1, 0);
	unsigned rnd = 99;
	int replies = 0, sent = 0, corrupted = 0, last = -1;
	for (int i = 0; i < 20000; i++) {
		struct rigfw_msg m;
		memset(&m, 0, sizeof m);
		m.cmd = (uint8_t)(1 + fw_rand(&rnd) % 6);
		m.seq = (uint8_t)i;
		switch (m.cmd) {
		case RIGFW_CMD_HELLO:
			m.u.hello.watchdog_ms = (uint16_t)(50 + fw_rand(&rnd) % 500);
			break;
		case RIGFW_CMD_SET:
			m.u.set.lights = fw_rand(&rnd) % 3 ? 1u << (fw_rand(&rnd) % 8) : fw_rand(&rnd) & 0xFF;
			m.u.set.flags = fw_rand(&rnd) & 1;
			break;
		case RIGFW_CMD_RUN_SEQ:
			m.u.seq.shutter_pulse_ms = 1;
			m.u.seq.nsteps = (uint8_t)(1 + fw_rand(&rnd) % RIGFW_SEQ_MAX);
			for (int k = 0; k < m.u.seq.nsteps; k++) {
				unsigned c = fw_rand(&rnd) % 9;
				m.u.seq.steps[k].channel = c == 7 ? RIGFW_SEQ_DARK : c == 8 ? RIGFW_SEQ_BACKLIGHT : (uint8_t)c;
				m.u.seq.steps[k].duration_ms = (uint16_t)(1 + fw_rand(&rnd) % 40);
				m.u.seq.steps[k].shutter_at_ms = fw_rand(&rnd) % 2 ? 0 : RIGFW_SEQ_NO_SHUTTER;
			}
			break;
		}
		uint8_t buf[RIGFW_MAX_FRAME];
		int n = rigfw_encode(&m, buf, sizeof buf);
		CHECK(n > 0);
		if (fw_rand(&rnd) % 50 == 0) {
			buf[fw_rand(&rnd) % (unsigned)n] ^= 0x10; /* corrupt some */
			corrupted++;
		} else {
			sent++;
		}
		tb_send_raw(t, buf, (size_t)n);
		/* Usually one reply, to this frame; after a corrupted length field the framer
		 * holds the good frames behind it until the bad candidate is complete, then
		 * answers them all at once, in order. */
		struct rigfw_framer fr;
		rigfw_framer_init(&fr);
		for (size_t used = 0;;) {
			struct rigfw_frame f;
			int got;
			used += rigfw_framer_feed(&fr, t->rx + used, t->nrx - used, &f, &got);
			if (!got)
				break;
			int j = i - (uint8_t)(m.seq - f.seq);
			CHECK(j > last); /* in order, once each */
			last = j;
			replies++;
		}
		CHECK_EQ(fr.bad + fr.dropped + fr.fill, 0);
		tb_run(t, fw_rand(&rnd) % 20000, 1 + fw_rand(&rnd) % 3000);
	}
	/* A corrupted frame gets no reply and may cost the next good one while the framer
	 * resynchronises; no frame ever gets a reply that is not its own. */
	CHECK(replies <= sent);
	CHECK(replies >= sent - 2 * corrupted);
	CHECK(corrupted > 100);
	CHECK_EQ(t->violations, 0);
	free(t);
}

void core_tests(void)
{
	RUN(test_session);
	RUN(test_set_and_interlock);
	RUN(test_watchdog_fires);
	RUN(test_watchdog_held_off);
	RUN(test_sequence_timing);
	RUN(test_sequence_clock_wrap);
	RUN(test_sequence_abort_and_watchdog);
	RUN(test_error_replies);
	RUN(test_uptime);
	RUN(test_stress);
}
