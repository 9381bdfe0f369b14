/* proto.c: the rigfw codec: CRC, frame build and parse, message encode and decode, and the
 * stream framer. Shared by the firmware, the simulator and the host; never allocates, no
 * libc calls (freestanding). */
#include "../include/rigfw_proto.h"

/* ---- little-endian helpers ------------------------------------------------------------ */

static void put16(uint8_t *p, uint16_t v)
{
	p[0] = (uint8_t)v;
	p[1] = (uint8_t)(v >> 8);
}

static void put32(uint8_t *p, uint32_t v)
{
	p[0] = (uint8_t)v;
	p[1] = (uint8_t)(v >> 8);
	p[2] = (uint8_t)(v >> 16);
	p[3] = (uint8_t)(v >> 24);
}

static uint16_t get16(const uint8_t *p)
{
	return (uint16_t)((unsigned)p[0] | ((unsigned)p[1] << 8));
}

static uint32_t get32(const uint8_t *p)
{
	return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
	       ((uint32_t)p[3] << 24);
}

static int popcount32(uint32_t v)
{
	int n = 0;
	for (; v; v &= v - 1)
		n++;
	return n;
}

/* ---- CRC and frames ------------------------------------------------------------------- */

uint16_t rigfw_crc16(uint16_t crc, const uint8_t *buf, size_t n)
{
	for (size_t i = 0; i < n; i++) {
		crc ^= (uint16_t)((unsigned)buf[i] << 8);
		for (int b = 0; b < 8; b++)
			crc = (crc & 0x8000u) ? (uint16_t)(((unsigned)crc << 1) ^ 0x1021u) : (uint16_t)((unsigned)crc << 1);
	}
	return crc;
}

int rigfw_frame_build(uint8_t version, uint8_t seq, uint8_t cmd, const uint8_t *payload,
		      size_t len, uint8_t *out, size_t cap)
{
	if (len > RIGFW_MAX_PAYLOAD)
		return RIGFW_ERR_LEN;
	size_t total = RIGFW_HDR_LEN + len + RIGFW_CRC_LEN;
	if (cap < total)
		return RIGFW_ERR_SPACE;
	out[0] = RIGFW_SOF;
	out[1] = version;
	out[2] = seq;
	out[3] = cmd;
	out[4] = (uint8_t)len;
	for (size_t i = 0; i < len; i++)
		out[RIGFW_HDR_LEN + i] = payload[i];
	put16(out + RIGFW_HDR_LEN + len, rigfw_crc16(0xFFFF, out + 1, RIGFW_HDR_LEN - 1 + len));
	return (int)total;
}

int rigfw_frame_parse(const uint8_t *buf, size_t n, struct rigfw_frame *f)
{
	if (n < 1)
		return RIGFW_ERR_TRUNC;
	if (buf[0] != RIGFW_SOF)
		return RIGFW_ERR_SOF;
	if (n < RIGFW_HDR_LEN)
		return RIGFW_ERR_TRUNC;
	size_t len = buf[4];
	if (len > RIGFW_MAX_PAYLOAD)
		return RIGFW_ERR_LEN;
	size_t total = RIGFW_HDR_LEN + len + RIGFW_CRC_LEN;
	if (n < total)
		return RIGFW_ERR_TRUNC;
	if (get16(buf + RIGFW_HDR_LEN + len) != rigfw_crc16(0xFFFF, buf + 1, RIGFW_HDR_LEN - 1 + len))
		return RIGFW_ERR_CRC;
	if (n > total)
		return RIGFW_ERR_TRAIL;
	f->version = buf[1];
	f->seq = buf[2];
	f->cmd = buf[3];
	f->len = (uint8_t)len;
	for (size_t i = 0; i < len; i++)
		f->payload[i] = buf[RIGFW_HDR_LEN + i];
	return 0;
}

/* ---- message bodies ------------------------------------------------------------------- */

#define HELLO_LEN        2
#define HELLO_REPLY_LEN  (1 + 8)
#define SET_LEN          5
#define STATUS_REPLY_LEN (1 + 16)
#define HB_REPLY_LEN     (1 + 1)
#define SEQ_HDR_LEN      3
#define SEQ_STEP_LEN     5

static int check_seq(const struct rigfw_seq *s)
{
	if (s->shutter_pulse_ms == 0 || s->nsteps == 0 || s->nsteps > RIGFW_SEQ_MAX)
		return RIGFW_ERR_RANGE;
	for (int i = 0; i < s->nsteps; i++) {
		const struct rigfw_seq_step *st = &s->steps[i];
		if (st->duration_ms == 0)
			return RIGFW_ERR_RANGE;
		if (st->channel >= 32 && st->channel != RIGFW_SEQ_DARK &&
		    st->channel != RIGFW_SEQ_BACKLIGHT)
			return RIGFW_ERR_RANGE;
		/* The release opens again before the step's light goes off. */
		if (st->shutter_at_ms != RIGFW_SEQ_NO_SHUTTER &&
		    (uint32_t)st->shutter_at_ms + s->shutter_pulse_ms > st->duration_ms)
			return RIGFW_ERR_RANGE;
	}
	return 0;
}

static int check_set(const struct rigfw_set *s)
{
	if (s->flags & ~RIGFW_OUT_BACKLIGHT)
		return RIGFW_ERR_RANGE;
	/* More than one light is a valid frame the board refuses (E_INTERLOCK): not checked
	 * here, so that the board can name the reason. */
	return 0;
}

static int known_cmd(uint8_t c)
{
	return c >= RIGFW_CMD_HELLO && c <= RIGFW_CMD_RUN_SEQ;
}

int rigfw_decode(const struct rigfw_frame *f, struct rigfw_msg *m)
{
	const uint8_t *p = f->payload;
	size_t len = f->len;

	if (f->version != RIGFW_PROTO_VERSION)
		return RIGFW_ERR_VERSION;
	m->cmd = f->cmd;
	m->seq = f->seq;
	m->status = RIGFW_OK;
	uint8_t base = f->cmd & (uint8_t)~RIGFW_REPLY;
	if (!known_cmd(base))
		return RIGFW_ERR_CMD;

	if (f->cmd & RIGFW_REPLY) {
		if (len < 1)
			return RIGFW_ERR_BODY;
		m->status = p[0];
		if (m->status >= RIGFW_STATUS_COUNT)
			return RIGFW_ERR_RANGE;
		p++;
		len--;
		if (m->status != RIGFW_OK)
			return len == 0 ? 0 : RIGFW_ERR_BODY;
		switch (base) {
		case RIGFW_CMD_HELLO: {
			struct rigfw_hello_reply *h = &m->u.hello_reply;
			if (len != HELLO_REPLY_LEN - 1)
				return RIGFW_ERR_BODY;
			h->proto = p[0];
			h->fw_major = p[1];
			h->fw_minor = p[2];
			h->nlights = p[3];
			h->backlight = p[4];
			h->max_steps = p[5];
			h->watchdog_ms = get16(p + 6);
			if (h->nlights < 1 || h->nlights > 32 || h->backlight > 1 ||
			    h->max_steps < 1 || h->max_steps > RIGFW_SEQ_MAX ||
			    h->watchdog_ms < RIGFW_WATCHDOG_MIN_MS || h->watchdog_ms > RIGFW_WATCHDOG_MAX_MS)
				return RIGFW_ERR_RANGE;
			return 0;
		}
		case RIGFW_CMD_STATUS: {
			struct rigfw_status_reply *s = &m->u.status;
			if (len != STATUS_REPLY_LEN - 1)
				return RIGFW_ERR_BODY;
			s->state = p[0];
			s->outputs = p[1];
			s->lights = get32(p + 2);
			s->step = p[6];
			s->nsteps = p[7];
			s->uptime_ms = get32(p + 8);
			s->trips = get16(p + 12);
			s->rx_errors = get16(p + 14);
			if (s->state >= RIGFW_STATE_COUNT ||
			    (s->outputs & ~(RIGFW_OUT_BACKLIGHT | RIGFW_OUT_SHUTTER)) ||
			    popcount32(s->lights) > 1 || s->nsteps > RIGFW_SEQ_MAX ||
			    (s->nsteps ? s->step >= s->nsteps : s->step != 0))
				return RIGFW_ERR_RANGE;
			return 0;
		}
		case RIGFW_CMD_HEARTBEAT:
			if (len != HB_REPLY_LEN - 1)
				return RIGFW_ERR_BODY;
			m->u.heartbeat.state = p[0];
			return p[0] < RIGFW_STATE_COUNT ? 0 : RIGFW_ERR_RANGE;
		default: /* SET, ALL_OFF, RUN_SEQ: the status byte alone */
			return len == 0 ? 0 : RIGFW_ERR_BODY;
		}
	}

	switch (base) {
	case RIGFW_CMD_HELLO:
		if (len != HELLO_LEN)
			return RIGFW_ERR_BODY;
		m->u.hello.watchdog_ms = get16(p);
		if (m->u.hello.watchdog_ms < RIGFW_WATCHDOG_MIN_MS ||
		    m->u.hello.watchdog_ms > RIGFW_WATCHDOG_MAX_MS)
			return RIGFW_ERR_RANGE;
		return 0;
	case RIGFW_CMD_SET:
		if (len != SET_LEN)
			return RIGFW_ERR_BODY;
		m->u.set.lights = get32(p);
		m->u.set.flags = p[4];
		return check_set(&m->u.set);
	case RIGFW_CMD_RUN_SEQ: {
		struct rigfw_seq *s = &m->u.seq;
		if (len < SEQ_HDR_LEN)
			return RIGFW_ERR_BODY;
		s->shutter_pulse_ms = get16(p);
		s->nsteps = p[2];
		if (s->nsteps > RIGFW_SEQ_MAX)
			return RIGFW_ERR_RANGE;
		if (len != SEQ_HDR_LEN + (size_t)s->nsteps * SEQ_STEP_LEN)
			return RIGFW_ERR_BODY;
		for (int i = 0; i < s->nsteps; i++) {
			const uint8_t *q = p + SEQ_HDR_LEN + i * SEQ_STEP_LEN;
			s->steps[i].channel = q[0];
			s->steps[i].duration_ms = get16(q + 1);
			s->steps[i].shutter_at_ms = get16(q + 3);
		}
		return check_seq(s);
	}
	default: /* ALL_OFF, STATUS, HEARTBEAT: no body */
		return len == 0 ? 0 : RIGFW_ERR_BODY;
	}
}

int rigfw_encode(const struct rigfw_msg *m, uint8_t *out, size_t cap)
{
	uint8_t body[RIGFW_MAX_PAYLOAD];
	size_t len = 0;
	uint8_t base = m->cmd & (uint8_t)~RIGFW_REPLY;

	if (!known_cmd(base))
		return RIGFW_ERR_CMD;
	if (m->cmd & RIGFW_REPLY) {
		if (m->status >= RIGFW_STATUS_COUNT)
			return RIGFW_ERR_RANGE;
		body[len++] = m->status;
		if (m->status != RIGFW_OK)
			goto build;
		switch (base) {
		case RIGFW_CMD_HELLO: {
			const struct rigfw_hello_reply *h = &m->u.hello_reply;
			if (h->nlights < 1 || h->nlights > 32 || h->backlight > 1 ||
			    h->max_steps < 1 || h->max_steps > RIGFW_SEQ_MAX ||
			    h->watchdog_ms < RIGFW_WATCHDOG_MIN_MS || h->watchdog_ms > RIGFW_WATCHDOG_MAX_MS)
				return RIGFW_ERR_RANGE;
			body[len++] = h->proto;
			body[len++] = h->fw_major;
			body[len++] = h->fw_minor;
			body[len++] = h->nlights;
			body[len++] = h->backlight;
			body[len++] = h->max_steps;
			put16(body + len, h->watchdog_ms);
			len += 2;
			break;
		}
		case RIGFW_CMD_STATUS: {
			const struct rigfw_status_reply *s = &m->u.status;
			if (s->state >= RIGFW_STATE_COUNT ||
			    (s->outputs & ~(RIGFW_OUT_BACKLIGHT | RIGFW_OUT_SHUTTER)) ||
			    popcount32(s->lights) > 1 || s->nsteps > RIGFW_SEQ_MAX ||
			    (s->nsteps ? s->step >= s->nsteps : s->step != 0))
				return RIGFW_ERR_RANGE;
			body[len++] = s->state;
			body[len++] = s->outputs;
			put32(body + len, s->lights);
			len += 4;
			body[len++] = s->step;
			body[len++] = s->nsteps;
			put32(body + len, s->uptime_ms);
			len += 4;
			put16(body + len, s->trips);
			len += 2;
			put16(body + len, s->rx_errors);
			len += 2;
			break;
		}
		case RIGFW_CMD_HEARTBEAT:
			if (m->u.heartbeat.state >= RIGFW_STATE_COUNT)
				return RIGFW_ERR_RANGE;
			body[len++] = m->u.heartbeat.state;
			break;
		default:
			break;
		}
		goto build;
	}

	switch (base) {
	case RIGFW_CMD_HELLO:
		if (m->u.hello.watchdog_ms < RIGFW_WATCHDOG_MIN_MS ||
		    m->u.hello.watchdog_ms > RIGFW_WATCHDOG_MAX_MS)
			return RIGFW_ERR_RANGE;
		put16(body, m->u.hello.watchdog_ms);
		len = HELLO_LEN;
		break;
	case RIGFW_CMD_SET:
		if (check_set(&m->u.set))
			return RIGFW_ERR_RANGE;
		put32(body, m->u.set.lights);
		body[4] = m->u.set.flags;
		len = SET_LEN;
		break;
	case RIGFW_CMD_RUN_SEQ: {
		const struct rigfw_seq *s = &m->u.seq;
		if (check_seq(s))
			return RIGFW_ERR_RANGE;
		put16(body, s->shutter_pulse_ms);
		body[2] = s->nsteps;
		len = SEQ_HDR_LEN;
		for (int i = 0; i < s->nsteps; i++) {
			body[len] = s->steps[i].channel;
			put16(body + len + 1, s->steps[i].duration_ms);
			put16(body + len + 3, s->steps[i].shutter_at_ms);
			len += SEQ_STEP_LEN;
		}
		break;
	}
	default:
		break;
	}
build:
	return rigfw_frame_build(RIGFW_PROTO_VERSION, m->seq, m->cmd, body, len, out, cap);
}

uint8_t rigfw_status_for(int err)
{
	switch (err) {
	case RIGFW_ERR_VERSION: return RIGFW_E_VERSION;
	case RIGFW_ERR_CMD:     return RIGFW_E_CMD;
	case RIGFW_ERR_BODY:    return RIGFW_E_LEN;
	case 0:                 return RIGFW_OK;
	default:                return RIGFW_E_RANGE;
	}
}

/* ---- names ---------------------------------------------------------------------------- */

const char *rigfw_status_name(uint8_t status)
{
	static const char *const names[] = {
		[RIGFW_OK] = "ok",
		[RIGFW_E_VERSION] = "unsupported protocol version",
		[RIGFW_E_CMD] = "unknown command",
		[RIGFW_E_LEN] = "bad payload length",
		[RIGFW_E_RANGE] = "value out of range",
		[RIGFW_E_INTERLOCK] = "interlock: more than one light",
		[RIGFW_E_BUSY] = "busy: a sequence is running",
		[RIGFW_E_TRIPPED] = "watchdog tripped: the board switched everything off",
		[RIGFW_E_HELLO] = "no session: HELLO first",
	};
	return status < RIGFW_STATUS_COUNT ? names[status] : "unknown status";
}

const char *rigfw_state_name(uint8_t state)
{
	static const char *const names[] = {
		[RIGFW_ST_IDLE] = "IDLE", [RIGFW_ST_ON] = "ON",
		[RIGFW_ST_SEQ] = "SEQ", [RIGFW_ST_TRIPPED] = "TRIPPED",
	};
	return state < RIGFW_STATE_COUNT ? names[state] : "UNKNOWN";
}

const char *rigfw_cmd_name(uint8_t cmd)
{
	static const char *const names[] = {
		[RIGFW_CMD_HELLO] = "HELLO", [RIGFW_CMD_SET] = "SET",
		[RIGFW_CMD_ALL_OFF] = "ALL_OFF", [RIGFW_CMD_STATUS] = "STATUS",
		[RIGFW_CMD_HEARTBEAT] = "HEARTBEAT", [RIGFW_CMD_RUN_SEQ] = "RUN_SEQ",
	};
	uint8_t base = cmd & (uint8_t)~RIGFW_REPLY;
	return known_cmd(base) ? names[base] : "UNKNOWN";
}

const char *rigfw_err_name(int err)
{
	switch (err) {
	case 0: return "ok";
	case RIGFW_ERR_TRUNC: return "truncated frame";
	case RIGFW_ERR_SOF: return "no start-of-frame byte";
	case RIGFW_ERR_LEN: return "length field too large";
	case RIGFW_ERR_CRC: return "CRC mismatch";
	case RIGFW_ERR_TRAIL: return "bytes after the frame";
	case RIGFW_ERR_VERSION: return "other protocol version";
	case RIGFW_ERR_CMD: return "unknown command";
	case RIGFW_ERR_BODY: return "payload length wrong for the command";
	case RIGFW_ERR_RANGE: return "field out of range";
	case RIGFW_ERR_SPACE: return "buffer too small";
	default: return "unknown error";
	}
}

/* ---- stream framer -------------------------------------------------------------------- */

void rigfw_framer_init(struct rigfw_framer *fr)
{
	fr->fill = 0;
	fr->pos = 0;
	fr->dropped = 0;
	fr->bad = 0;
}

/* Drops the first `k` held bytes. */
static void framer_shift(struct rigfw_framer *fr, uint16_t k)
{
	for (uint16_t i = k; i < fr->fill; i++)
		fr->buf[i - k] = fr->buf[i];
	fr->fill = (uint16_t)(fr->fill - k);
	fr->pos = 0;
}

/* The candidate at buf[0] is bad: restart at the next SOF among the held bytes. */
static void framer_resync(struct rigfw_framer *fr)
{
	uint16_t k = 1;
	while (k < fr->fill && fr->buf[k] != RIGFW_SOF)
		k++;
	fr->bad++;
	framer_shift(fr, k);
}

size_t rigfw_framer_feed(struct rigfw_framer *fr, const uint8_t *in, size_t n,
			 struct rigfw_frame *f, int *got)
{
	size_t used = 0;
	*got = 0;
	for (;;) {
		if (fr->pos == fr->fill) {
			if (used == n)
				return used;
			fr->buf[fr->fill++] = in[used++];
		}
		uint16_t i = fr->pos++;
		uint8_t b = fr->buf[i];
		if (i == 0) {
			if (b != RIGFW_SOF) {
				fr->dropped++;
				framer_shift(fr, 1);
			}
			continue;
		}
		if (i == 4 && b > RIGFW_MAX_PAYLOAD) {
			framer_resync(fr);
			continue;
		}
		if (i < RIGFW_HDR_LEN)
			continue;
		uint16_t total = (uint16_t)(RIGFW_HDR_LEN + fr->buf[4] + RIGFW_CRC_LEN);
		if (fr->pos < total)
			continue;
		if (rigfw_frame_parse(fr->buf, total, f) != 0) {
			framer_resync(fr);
			continue;
		}
		framer_shift(fr, total);
		*got = 1;
		return used;
	}
}
