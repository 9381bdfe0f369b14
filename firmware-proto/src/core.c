/* core.c: the firmware core: session, output state machine with the interlock, watchdog and
 * timed sequences. Every output change goes through drive(), the one place that enforces
 * the interlock and break-before-make. Freestanding: no libc, no allocation. */
#include "../include/rigfw_core.h"

/* a is at or after b on the wrapping microsecond clock. */
static int after_eq(uint32_t a, uint32_t b)
{
	return (int32_t)(a - b) >= 0;
}

static int one_bit_at_most(uint32_t v)
{
	return (v & (v - 1)) == 0;
}

static void drive(struct rigfw_core *c, uint32_t lights, uint8_t flags)
{
	if (!one_bit_at_most(lights)) {
		/* Unreachable: every caller checked. Refuse rather than break the interlock. */
		lights = 0;
		flags = 0;
	}
	if (lights == c->lights && flags == c->flags)
		return;
	if (c->lights && lights != c->lights && lights) {
		c->hal.outputs(c->hal.ctx, 0, c->flags);
		c->lights = 0;
	}
	c->hal.outputs(c->hal.ctx, lights, flags);
	c->lights = lights;
	c->flags = flags;
}

static void all_off(struct rigfw_core *c, uint8_t state)
{
	drive(c, 0, 0);
	c->state = state;
	c->seq.nsteps = 0;
	c->step = 0;
}

void rigfw_core_init(struct rigfw_core *c, const struct rigfw_hal *hal,
		     const struct rigfw_board *board, uint32_t now)
{
	/* No memset: freestanding, and every field is set here. */
	c->hal = *hal;
	c->board = *board;
	if (c->board.nlights < 1)
		c->board.nlights = 1;
	if (c->board.nlights > 32)
		c->board.nlights = 32;
	c->board.backlight = c->board.backlight ? 1 : 0;
	rigfw_framer_init(&c->framer);
	c->state = RIGFW_ST_IDLE;
	c->session = 0;
	c->now = now;
	c->uptime_us = 0;
	c->uptime_ms = 0;
	c->watchdog_us = (uint32_t)RIGFW_WATCHDOG_DEFAULT_MS * 1000u;
	c->last_rx = now;
	c->last_byte = now;
	c->seq.nsteps = 0;
	c->seq.shutter_pulse_ms = 0;
	c->step = 0;
	c->step_start = now;
	c->shutter_done = 1;
	c->trips = 0;
	c->rx_errors = 0;
	c->tx_errors = 0;
	/* Whatever the pins did at reset, drive them off now. */
	c->lights = 0;
	c->flags = 0;
	c->hal.outputs(c->hal.ctx, 0, 0);
}

/* ---- sequences ------------------------------------------------------------------------ */

static void step_outputs(const struct rigfw_core *c, const struct rigfw_seq_step *st,
			 uint32_t *lights, uint8_t *flags)
{
	*lights = 0;
	*flags = 0;
	if (st->channel == RIGFW_SEQ_BACKLIGHT)
		*flags = RIGFW_OUT_BACKLIGHT;
	else if (st->channel != RIGFW_SEQ_DARK)
		*lights = (uint32_t)1 << st->channel;
	(void)c;
}

static void step_begin(struct rigfw_core *c)
{
	const struct rigfw_seq_step *st = &c->seq.steps[c->step];
	uint32_t lights;
	uint8_t flags;
	step_outputs(c, st, &lights, &flags);
	c->shutter_done = st->shutter_at_ms == RIGFW_SEQ_NO_SHUTTER;
	drive(c, lights, flags);
}

static uint32_t ms_us(uint32_t ms)
{
	return ms * (uint32_t)1000;
}

static void seq_tick(struct rigfw_core *c, uint32_t now)
{
	while (c->state == RIGFW_ST_SEQ) {
		const struct rigfw_seq_step *st = &c->seq.steps[c->step];
		if (!c->shutter_done) {
			uint32_t on = c->step_start + ms_us(st->shutter_at_ms);
			uint32_t off = on + ms_us(c->seq.shutter_pulse_ms);
			if (!(c->flags & RIGFW_OUT_SHUTTER) && after_eq(now, on))
				drive(c, c->lights, c->flags | RIGFW_OUT_SHUTTER);
			if ((c->flags & RIGFW_OUT_SHUTTER) && after_eq(now, off)) {
				drive(c, c->lights, c->flags & (uint8_t)~RIGFW_OUT_SHUTTER);
				c->shutter_done = 1;
			}
		}
		uint32_t end = c->step_start + ms_us(st->duration_ms);
		if (!after_eq(now, end))
			return;
		/* The protocol keeps the pulse inside the step, so it has ended by now. */
		if (c->flags & RIGFW_OUT_SHUTTER)
			drive(c, c->lights, c->flags & (uint8_t)~RIGFW_OUT_SHUTTER);
		c->step_start = end; /* on schedule, not on the tick: no drift */
		if (++c->step >= c->seq.nsteps) {
			all_off(c, RIGFW_ST_IDLE);
			return;
		}
		step_begin(c);
	}
}

/* ---- time ----------------------------------------------------------------------------- */

void rigfw_core_tick(struct rigfw_core *c, uint32_t now)
{
	uint32_t d = now - c->now;
	if ((int32_t)d > 0) {
		c->uptime_us += d;
		c->uptime_ms += c->uptime_us / 1000u;
		c->uptime_us %= 1000u;
		c->now = now;
	}
	seq_tick(c, now);
	if ((c->state == RIGFW_ST_ON || c->state == RIGFW_ST_SEQ) &&
	    after_eq(now, c->last_rx + c->watchdog_us)) {
		all_off(c, RIGFW_ST_TRIPPED);
		if (c->trips != 0xFFFF)
			c->trips++;
	}
}

int rigfw_core_next(const struct rigfw_core *c, uint32_t *when)
{
	if (c->state != RIGFW_ST_ON && c->state != RIGFW_ST_SEQ)
		return 0;
	uint32_t t = c->last_rx + c->watchdog_us;
	if (c->state == RIGFW_ST_SEQ) {
		const struct rigfw_seq_step *st = &c->seq.steps[c->step];
		uint32_t end = c->step_start + ms_us(st->duration_ms);
		if (!after_eq(end, t))
			t = end;
		if (!c->shutter_done) {
			uint32_t on = c->step_start + ms_us(st->shutter_at_ms);
			uint32_t e = (c->flags & RIGFW_OUT_SHUTTER) ?
				on + ms_us(c->seq.shutter_pulse_ms) : on;
			if (!after_eq(e, t))
				t = e;
		}
	}
	*when = t;
	return 1;
}

/* ---- commands ------------------------------------------------------------------------- */

static void send_frame(struct rigfw_core *c, const uint8_t *buf, int len)
{
	if (len < 0 || c->hal.tx(c->hal.ctx, buf, (size_t)len) != 0)
		c->tx_errors++;
}

/* A reply that is the status byte alone; works for codes the codec does not know. */
static void reply_status(struct rigfw_core *c, uint8_t seq, uint8_t cmd, uint8_t status)
{
	uint8_t buf[RIGFW_HDR_LEN + 1 + RIGFW_CRC_LEN];
	send_frame(c, buf, rigfw_frame_build(RIGFW_PROTO_VERSION, seq, cmd | RIGFW_REPLY,
					     &status, 1, buf, sizeof buf));
}

static void reply(struct rigfw_core *c, const struct rigfw_msg *m)
{
	uint8_t buf[RIGFW_MAX_FRAME];
	send_frame(c, buf, rigfw_encode(m, buf, sizeof buf));
}

static uint8_t do_set(struct rigfw_core *c, const struct rigfw_set *s)
{
	int off = s->lights == 0 && s->flags == 0;
	if (!c->session)
		return RIGFW_E_HELLO;
	if (c->state == RIGFW_ST_SEQ)
		return RIGFW_E_BUSY;
	if (c->state == RIGFW_ST_TRIPPED && !off)
		return RIGFW_E_TRIPPED;
	if (c->board.nlights < 32 && (s->lights >> c->board.nlights))
		return RIGFW_E_RANGE;
	if ((s->flags & RIGFW_OUT_BACKLIGHT) && !c->board.backlight)
		return RIGFW_E_RANGE;
	if (!one_bit_at_most(s->lights))
		return RIGFW_E_INTERLOCK;
	drive(c, s->lights, s->flags);
	c->state = off ? RIGFW_ST_IDLE : RIGFW_ST_ON;
	return RIGFW_OK;
}

static uint8_t do_seq(struct rigfw_core *c, const struct rigfw_seq *s)
{
	if (!c->session)
		return RIGFW_E_HELLO;
	if (c->state == RIGFW_ST_SEQ)
		return RIGFW_E_BUSY;
	if (c->state == RIGFW_ST_TRIPPED)
		return RIGFW_E_TRIPPED;
	for (int i = 0; i < s->nsteps; i++) {
		uint8_t ch = s->steps[i].channel;
		if (ch == RIGFW_SEQ_DARK)
			continue;
		if (ch == RIGFW_SEQ_BACKLIGHT ? !c->board.backlight : ch >= c->board.nlights)
			return RIGFW_E_RANGE;
	}
	c->seq = *s;
	c->step = 0;
	c->step_start = c->now;
	c->state = RIGFW_ST_SEQ;
	step_begin(c);
	return RIGFW_OK;
}

static void dispatch(struct rigfw_core *c, const struct rigfw_frame *f)
{
	struct rigfw_msg m;
	int err = rigfw_decode(f, &m);
	if (err == 0 && (f->cmd & RIGFW_REPLY))
		err = RIGFW_ERR_CMD; /* a reply is not a command */
	if (err) {
		reply_status(c, f->seq, f->cmd, rigfw_status_for(err));
		return;
	}

	struct rigfw_msg r;
	r.cmd = f->cmd | RIGFW_REPLY;
	r.seq = f->seq;
	r.status = RIGFW_OK;
	switch (f->cmd) {
	case RIGFW_CMD_HELLO:
		all_off(c, RIGFW_ST_IDLE);
		c->session = 1;
		c->watchdog_us = ms_us(m.u.hello.watchdog_ms);
		r.u.hello_reply.proto = RIGFW_PROTO_VERSION;
		r.u.hello_reply.fw_major = RIGFW_FW_MAJOR;
		r.u.hello_reply.fw_minor = RIGFW_FW_MINOR;
		r.u.hello_reply.nlights = c->board.nlights;
		r.u.hello_reply.backlight = c->board.backlight;
		r.u.hello_reply.max_steps = RIGFW_SEQ_MAX;
		r.u.hello_reply.watchdog_ms = m.u.hello.watchdog_ms;
		break;
	case RIGFW_CMD_SET:
		r.status = do_set(c, &m.u.set);
		break;
	case RIGFW_CMD_ALL_OFF:
		all_off(c, RIGFW_ST_IDLE);
		break;
	case RIGFW_CMD_STATUS: {
		struct rigfw_status_reply *s = &r.u.status;
		uint32_t e = c->framer.bad + c->framer.dropped;
		s->state = c->state;
		s->outputs = c->flags;
		s->lights = c->lights;
		s->step = c->state == RIGFW_ST_SEQ ? c->step : 0;
		s->nsteps = c->state == RIGFW_ST_SEQ ? c->seq.nsteps : 0;
		s->uptime_ms = c->uptime_ms;
		s->trips = c->trips;
		s->rx_errors = e > 0xFFFF ? 0xFFFF : (uint16_t)e;
		break;
	}
	case RIGFW_CMD_HEARTBEAT:
		if (!c->session)
			r.status = RIGFW_E_HELLO;
		else if (c->state == RIGFW_ST_TRIPPED)
			r.status = RIGFW_E_TRIPPED;
		r.u.heartbeat.state = c->state;
		break;
	case RIGFW_CMD_RUN_SEQ:
		r.status = do_seq(c, &m.u.seq);
		break;
	default:
		r.status = RIGFW_E_CMD;
		break;
	}
	reply(c, &r);
}

void rigfw_core_rx(struct rigfw_core *c, const uint8_t *buf, size_t n, uint32_t now)
{
	rigfw_core_tick(c, now);
	if (c->framer.fill && now - c->last_byte > RIGFW_RX_GAP_US) {
		c->framer.fill = 0; /* a stale partial frame */
		c->framer.pos = 0;
		c->framer.bad++;
	}
	if (n)
		c->last_byte = now;
	size_t off = 0;
	for (;;) {
		struct rigfw_frame f;
		int got;
		off += rigfw_framer_feed(&c->framer, buf + off, n - off, &f, &got);
		if (!got)
			break;
		c->last_rx = now; /* any good frame shows the host is alive */
		dispatch(c, &f);
	}
}
