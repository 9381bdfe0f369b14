/* test_codec.c: the codec: CRC, round trips of every message, rejection of malformed
 * frames and bodies, and the stream framer's resynchronisation. */
#include <string.h>

#include "fwtest.h"
#include "rigfw_proto.h"

static int enc(const struct rigfw_msg *m, uint8_t *buf)
{
	return rigfw_encode(m, buf, RIGFW_MAX_FRAME);
}

/* Encodes, parses, decodes and re-encodes m; checks both directions agree. */
static int roundtrip(const struct rigfw_msg *m, struct rigfw_msg *back)
{
	uint8_t a[RIGFW_MAX_FRAME], b[RIGFW_MAX_FRAME];
	int n = enc(m, a);
	if (n < 0)
		return n;
	struct rigfw_frame f;
	int e = rigfw_frame_parse(a, (size_t)n, &f);
	if (e)
		return e;
	if ((e = rigfw_decode(&f, back)))
		return e;
	int k = enc(back, b);
	if (k != n || memcmp(a, b, (size_t)n))
		return -100;
	return 0;
}

static void test_crc(void)
{
	CHECK_EQ(rigfw_crc16(0xFFFF, (const uint8_t *)"123456789", 9), 0x29B1);
	CHECK_EQ(rigfw_crc16(0xFFFF, NULL, 0), 0xFFFF);
	/* incremental equals one pass */
	uint16_t c = rigfw_crc16(0xFFFF, (const uint8_t *)"1234", 4);
	CHECK_EQ(rigfw_crc16(c, (const uint8_t *)"56789", 5), 0x29B1);
}

static void test_frame_bytes(void)
{
	/* HELLO seq 7 watchdog 2000: the example in PROTOCOL.md */
	struct rigfw_msg m = { .cmd = RIGFW_CMD_HELLO, .seq = 7, .u.hello.watchdog_ms = 2000 };
	uint8_t buf[RIGFW_MAX_FRAME];
	int n = enc(&m, buf);
	CHECK_EQ(n, 9);
	const uint8_t head[] = { 0xA5, 0x01, 0x07, 0x01, 0x02, 0xD0, 0x07 };
	CHECK(memcmp(buf, head, sizeof head) == 0);
	uint16_t crc = rigfw_crc16(0xFFFF, buf + 1, 6);
	CHECK_EQ(buf[7], crc & 0xFF);
	CHECK_EQ(buf[8], crc >> 8);
}

static void test_roundtrip_commands(void)
{
	struct rigfw_msg m, b;
	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_HELLO;
	m.seq = 1;
	m.u.hello.watchdog_ms = RIGFW_WATCHDOG_MIN_MS;
	CHECK_EQ(roundtrip(&m, &b), 0);
	CHECK_EQ(b.u.hello.watchdog_ms, RIGFW_WATCHDOG_MIN_MS);
	m.u.hello.watchdog_ms = RIGFW_WATCHDOG_MAX_MS;
	CHECK_EQ(roundtrip(&m, &b), 0);

	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_SET;
	m.seq = 255;
	m.u.set.lights = 1u << 31;
	m.u.set.flags = RIGFW_OUT_BACKLIGHT;
	CHECK_EQ(roundtrip(&m, &b), 0);
	CHECK_EQ(b.u.set.lights, 1u << 31);
	CHECK_EQ(b.u.set.flags, RIGFW_OUT_BACKLIGHT);
	CHECK_EQ(b.seq, 255);
	m.u.set.lights = 0x3; /* two lights: a valid frame the board refuses */
	CHECK_EQ(roundtrip(&m, &b), 0);

	const uint8_t nobody[] = { RIGFW_CMD_ALL_OFF, RIGFW_CMD_STATUS, RIGFW_CMD_HEARTBEAT };
	for (size_t i = 0; i < sizeof nobody; i++) {
		memset(&m, 0, sizeof m);
		m.cmd = nobody[i];
		m.seq = (uint8_t)i;
		CHECK_EQ(roundtrip(&m, &b), 0);
		CHECK_EQ(b.cmd, nobody[i]);
	}

	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_RUN_SEQ;
	m.u.seq.shutter_pulse_ms = 30;
	m.u.seq.nsteps = RIGFW_SEQ_MAX;
	for (int i = 0; i < RIGFW_SEQ_MAX; i++) {
		m.u.seq.steps[i].channel = i < 14 ? (uint8_t)i : (i == 14 ? RIGFW_SEQ_BACKLIGHT : RIGFW_SEQ_DARK);
		m.u.seq.steps[i].duration_ms = (uint16_t)(100 + i);
		m.u.seq.steps[i].shutter_at_ms = i % 2 ? RIGFW_SEQ_NO_SHUTTER : 70;
	}
	CHECK_EQ(roundtrip(&m, &b), 0);
	CHECK_EQ(b.u.seq.nsteps, RIGFW_SEQ_MAX);
	for (int i = 0; i < RIGFW_SEQ_MAX; i++) {
		CHECK_EQ(b.u.seq.steps[i].channel, m.u.seq.steps[i].channel);
		CHECK_EQ(b.u.seq.steps[i].duration_ms, m.u.seq.steps[i].duration_ms);
		CHECK_EQ(b.u.seq.steps[i].shutter_at_ms, m.u.seq.steps[i].shutter_at_ms);
	}
}

static void test_roundtrip_replies(void)
{
	struct rigfw_msg m, b;
	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_HELLO | RIGFW_REPLY;
	m.u.hello_reply = (struct rigfw_hello_reply){ 1, 0, 1, 6, 1, 16, 2000 };
	CHECK_EQ(roundtrip(&m, &b), 0);
	CHECK_EQ(b.u.hello_reply.proto, 1);
	CHECK_EQ(b.u.hello_reply.fw_minor, 1);
	CHECK_EQ(b.u.hello_reply.nlights, 6);
	CHECK_EQ(b.u.hello_reply.backlight, 1);
	CHECK_EQ(b.u.hello_reply.max_steps, 16);
	CHECK_EQ(b.u.hello_reply.watchdog_ms, 2000);

	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_STATUS | RIGFW_REPLY;
	m.u.status = (struct rigfw_status_reply){ RIGFW_ST_SEQ, RIGFW_OUT_SHUTTER, 1u << 4, 3, 6,
						  123456789, 2, 65535 };
	CHECK_EQ(roundtrip(&m, &b), 0);
	CHECK_EQ(b.u.status.uptime_ms, 123456789);
	CHECK_EQ(b.u.status.lights, 1u << 4);
	CHECK_EQ(b.u.status.rx_errors, 65535);

	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_HEARTBEAT | RIGFW_REPLY;
	m.u.heartbeat.state = RIGFW_ST_ON;
	CHECK_EQ(roundtrip(&m, &b), 0);
	CHECK_EQ(b.u.heartbeat.state, RIGFW_ST_ON);

	/* every error status, on every command, is the status byte alone */
	for (uint8_t c = RIGFW_CMD_HELLO; c <= RIGFW_CMD_RUN_SEQ; c++)
		for (uint8_t s = 1; s < RIGFW_STATUS_COUNT; s++) {
			memset(&m, 0, sizeof m);
			m.cmd = c | RIGFW_REPLY;
			m.status = s;
			uint8_t buf[RIGFW_MAX_FRAME];
			CHECK_EQ(enc(&m, buf), RIGFW_HDR_LEN + 1 + RIGFW_CRC_LEN);
			CHECK_EQ(roundtrip(&m, &b), 0);
			CHECK_EQ(b.status, s);
		}
}

static void test_encode_rejects(void)
{
	struct rigfw_msg m;
	uint8_t buf[RIGFW_MAX_FRAME];
	memset(&m, 0, sizeof m);
	m.cmd = 0x42;
	CHECK_EQ(enc(&m, buf), RIGFW_ERR_CMD);
	m.cmd = RIGFW_CMD_HELLO;
	m.u.hello.watchdog_ms = 10;
	CHECK_EQ(enc(&m, buf), RIGFW_ERR_RANGE);
	m.u.hello.watchdog_ms = 1000;
	CHECK_EQ(rigfw_encode(&m, buf, 8), RIGFW_ERR_SPACE);
	CHECK_EQ(rigfw_encode(&m, buf, 9), 9);
	m.cmd = RIGFW_CMD_SET;
	m.u.set.flags = 0x80;
	CHECK_EQ(enc(&m, buf), RIGFW_ERR_RANGE);
	m.cmd = RIGFW_CMD_RUN_SEQ;
	m.u.seq.nsteps = 0;
	m.u.seq.shutter_pulse_ms = 10;
	CHECK_EQ(enc(&m, buf), RIGFW_ERR_RANGE);
	m.u.seq.nsteps = 1;
	m.u.seq.steps[0] = (struct rigfw_seq_step){ 0, 100, 95 }; /* pulse past the step's end */
	CHECK_EQ(enc(&m, buf), RIGFW_ERR_RANGE);
	m.u.seq.steps[0].shutter_at_ms = 90;
	CHECK(enc(&m, buf) > 0);
	m.cmd = RIGFW_CMD_STATUS | RIGFW_REPLY;
	m.status = RIGFW_STATUS_COUNT;
	CHECK_EQ(enc(&m, buf), RIGFW_ERR_RANGE);
	CHECK_EQ(rigfw_frame_build(1, 0, 1, buf, RIGFW_MAX_PAYLOAD + 1, buf, sizeof buf), RIGFW_ERR_LEN);
}

static void test_parse_rejects(void)
{
	struct rigfw_msg m = { .cmd = RIGFW_CMD_SET, .seq = 9, .u.set = { 1u << 2, 0 } };
	uint8_t buf[RIGFW_MAX_FRAME + 1];
	struct rigfw_frame f;
	int n = enc(&m, buf);
	CHECK(n > 0);
	CHECK_EQ(rigfw_frame_parse(buf, (size_t)n, &f), 0);
	for (int k = 0; k < n; k++)
		CHECK_EQ(rigfw_frame_parse(buf, (size_t)k, &f), k == 0 || buf[0] == RIGFW_SOF ? RIGFW_ERR_TRUNC : RIGFW_ERR_SOF);
	buf[n] = 0;
	CHECK_EQ(rigfw_frame_parse(buf, (size_t)n + 1, &f), RIGFW_ERR_TRAIL);
	/* every single-bit error is caught */
	for (int i = 0; i < n; i++)
		for (int b = 0; b < 8; b++) {
			buf[i] ^= (uint8_t)(1 << b);
			CHECK(rigfw_frame_parse(buf, (size_t)n, &f) != 0);
			buf[i] ^= (uint8_t)(1 << b);
		}
	buf[0] = 0x5A;
	CHECK_EQ(rigfw_frame_parse(buf, (size_t)n, &f), RIGFW_ERR_SOF);
	buf[0] = RIGFW_SOF;
	buf[4] = RIGFW_MAX_PAYLOAD + 1;
	CHECK_EQ(rigfw_frame_parse(buf, sizeof buf, &f), RIGFW_ERR_LEN);
}

/* Builds a frame from raw fields and decodes it. */
static int decode_raw(uint8_t version, uint8_t cmd, const uint8_t *p, size_t len, struct rigfw_msg *m)
{
	uint8_t buf[RIGFW_MAX_FRAME];
	struct rigfw_frame f;
	int n = rigfw_frame_build(version, 3, cmd, p, len, buf, sizeof buf);
	if (n < 0)
		return n;
	int e = rigfw_frame_parse(buf, (size_t)n, &f);
	return e ? e : rigfw_decode(&f, m);
}

static void test_decode_rejects(void)
{
	struct rigfw_msg m;
	uint8_t p[RIGFW_MAX_PAYLOAD] = { 0 };
	CHECK_EQ(decode_raw(2, RIGFW_CMD_STATUS, p, 0, &m), RIGFW_ERR_VERSION);
	CHECK_EQ(decode_raw(0, RIGFW_CMD_STATUS, p, 0, &m), RIGFW_ERR_VERSION);
	CHECK_EQ(decode_raw(1, 0x00, p, 0, &m), RIGFW_ERR_CMD);
	CHECK_EQ(decode_raw(1, 0x07, p, 0, &m), RIGFW_ERR_CMD);
	CHECK_EQ(decode_raw(1, 0x7F, p, 0, &m), RIGFW_ERR_CMD);
	CHECK_EQ(decode_raw(1, 0x87, p, 1, &m), RIGFW_ERR_CMD);
	/* body lengths: exact, nothing trailing */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_STATUS, p, 1, &m), RIGFW_ERR_BODY);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_ALL_OFF, p, 1, &m), RIGFW_ERR_BODY);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HEARTBEAT, p, 2, &m), RIGFW_ERR_BODY);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_SET, p, 4, &m), RIGFW_ERR_BODY);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_SET, p, 6, &m), RIGFW_ERR_BODY);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HELLO, p, 1, &m), RIGFW_ERR_BODY);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, p, 2, &m), RIGFW_ERR_BODY);
	/* values */
	p[0] = 10; /* watchdog 10 ms */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HELLO, p, 2, &m), RIGFW_ERR_RANGE);
	p[0] = 0x61; p[1] = 0xEA; /* 60001 */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HELLO, p, 2, &m), RIGFW_ERR_RANGE);
	memset(p, 0, sizeof p);
	p[4] = 0x02; /* SET flag bit that does not exist */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_SET, p, 5, &m), RIGFW_ERR_RANGE);
	/* RUN_SEQ: count against length, count range, timing */
	uint8_t s[3 + 5 * 2] = { 10, 0, 2, 0, 100, 0, 0, 0, 1, 50, 0, 0xFF, 0xFF };
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s, &m), 0);
	CHECK_EQ(m.u.seq.nsteps, 2);
	CHECK_EQ(m.u.seq.steps[1].shutter_at_ms, RIGFW_SEQ_NO_SHUTTER);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s - 1, &m), RIGFW_ERR_BODY);
	s[2] = 1;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s, &m), RIGFW_ERR_BODY);
	s[2] = 0;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, 3, &m), RIGFW_ERR_RANGE);
	s[2] = 17;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, 3, &m), RIGFW_ERR_RANGE);
	s[2] = 2;
	s[0] = 0; /* zero-length pulse */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s, &m), RIGFW_ERR_RANGE);
	s[0] = 10;
	s[4] = 0; /* zero-length step */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s, &m), RIGFW_ERR_RANGE);
	s[4] = 100;
	s[3] = 32; /* channel beyond any board */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s, &m), RIGFW_ERR_RANGE);
	s[3] = 0;
	s[6] = 91; /* shutter at 91 + 10 > 100 */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s, &m), RIGFW_ERR_RANGE);
	s[6] = 90;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_RUN_SEQ, s, sizeof s, &m), 0);
	/* replies */
	uint8_t r[20] = { 0 };
	CHECK_EQ(decode_raw(1, RIGFW_CMD_SET | RIGFW_REPLY, r, 0, &m), RIGFW_ERR_BODY);
	r[0] = RIGFW_E_BUSY;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_SET | RIGFW_REPLY, r, 1, &m), 0);
	CHECK_EQ(m.status, RIGFW_E_BUSY);
	CHECK_EQ(decode_raw(1, RIGFW_CMD_SET | RIGFW_REPLY, r, 2, &m), RIGFW_ERR_BODY);
	r[0] = RIGFW_STATUS_COUNT;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_SET | RIGFW_REPLY, r, 1, &m), RIGFW_ERR_RANGE);
	r[0] = RIGFW_OK;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HEARTBEAT | RIGFW_REPLY, r, 1, &m), RIGFW_ERR_BODY);
	r[1] = RIGFW_STATE_COUNT;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HEARTBEAT | RIGFW_REPLY, r, 2, &m), RIGFW_ERR_RANGE);
	/* HELLO reply with 0 lights */
	uint8_t h[9] = { 0, 1, 0, 1, 0, 1, 16, 0xD0, 0x07 };
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HELLO | RIGFW_REPLY, h, 9, &m), RIGFW_ERR_RANGE);
	h[4] = 6;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_HELLO | RIGFW_REPLY, h, 9, &m), 0);
	CHECK_EQ(m.u.hello_reply.nlights, 6);
	CHECK_EQ(m.u.hello_reply.watchdog_ms, 2000);
	/* STATUS reply claiming two lights on */
	uint8_t st[17] = { 0, RIGFW_ST_ON, 0, 3, 0, 0, 0 };
	CHECK_EQ(decode_raw(1, RIGFW_CMD_STATUS | RIGFW_REPLY, st, 17, &m), RIGFW_ERR_RANGE);
	st[3] = 2;
	CHECK_EQ(decode_raw(1, RIGFW_CMD_STATUS | RIGFW_REPLY, st, 17, &m), 0);
	st[7] = 1; /* step 1 of 0 */
	CHECK_EQ(decode_raw(1, RIGFW_CMD_STATUS | RIGFW_REPLY, st, 17, &m), RIGFW_ERR_RANGE);
}

/* Feeds bytes in chunks of `chunk` and collects the frames' seq numbers. */
static int feed_all(struct rigfw_framer *fr, const uint8_t *in, size_t n, size_t chunk,
		    uint8_t *seqs, int max)
{
	int count = 0;
	for (size_t off = 0; off < n;) {
		size_t k = n - off < chunk ? n - off : chunk;
		size_t used = 0;
		for (;;) {
			struct rigfw_frame f;
			int got;
			used += rigfw_framer_feed(fr, in + off + used, k - used, &f, &got);
			if (!got)
				break;
			if (count < max)
				seqs[count] = f.seq;
			count++;
		}
		off += k;
	}
	return count;
}

static int put_frame(uint8_t *out, uint8_t seq)
{
	struct rigfw_msg m = { .cmd = RIGFW_CMD_SET, .seq = seq, .u.set = { 1u << (seq % 6), 0 } };
	return rigfw_encode(&m, out, RIGFW_MAX_FRAME);
}

static void test_framer_chunks(void)
{
	uint8_t stream[4096];
	size_t n = 0;
	for (int i = 0; i < 20; i++)
		n += (size_t)put_frame(stream + n, (uint8_t)i);
	for (size_t chunk = 1; chunk <= 64; chunk++) {
		struct rigfw_framer fr;
		uint8_t seqs[32];
		rigfw_framer_init(&fr);
		CHECK_EQ(feed_all(&fr, stream, n, chunk, seqs, 32), 20);
		for (int i = 0; i < 20; i++)
			CHECK_EQ(seqs[i], i);
		CHECK_EQ(fr.dropped, 0);
		CHECK_EQ(fr.bad, 0);
		CHECK_EQ(fr.fill, 0);
	}
}

static void test_framer_resync(void)
{
	uint8_t stream[4096];
	size_t n = 0;
	struct rigfw_framer fr;
	uint8_t seqs[16];

	/* garbage, then a good frame */
	const uint8_t junk[] = { 0x00, 0x13, 0xFF, 0xA4 };
	memcpy(stream, junk, sizeof junk);
	n = sizeof junk;
	n += (size_t)put_frame(stream + n, 1);
	/* a frame cut short, then a good one: the good one sits inside the bad candidate */
	int k = put_frame(stream + n, 2);
	n += (size_t)k - 3;
	n += (size_t)put_frame(stream + n, 3);
	/* a frame with a broken CRC, then a good one */
	k = put_frame(stream + n, 4);
	stream[n + (size_t)k - 1] ^= 0x55;
	n += (size_t)k;
	n += (size_t)put_frame(stream + n, 5);
	/* a header with an impossible length, then a good one */
	const uint8_t badlen[] = { RIGFW_SOF, 1, 0, 2, 0xFF };
	memcpy(stream + n, badlen, sizeof badlen);
	n += sizeof badlen;
	n += (size_t)put_frame(stream + n, 6);
	/* a lone SOF, then a good one */
	stream[n++] = RIGFW_SOF;
	n += (size_t)put_frame(stream + n, 7);

	for (size_t chunk = 1; chunk <= 40; chunk += 3) {
		rigfw_framer_init(&fr);
		int got = feed_all(&fr, stream, n, chunk, seqs, 16);
		CHECK_EQ(got, 5);
		const uint8_t want[] = { 1, 3, 5, 6, 7 };
		/* seq 2's truncated frame must be lost, seq 3 found inside it */
		for (int i = 0; i < 5; i++)
			CHECK_EQ(seqs[i], want[i]);
		CHECK(fr.bad >= 4);
		CHECK(fr.dropped >= sizeof junk);
	}
}

void codec_tests(void)
{
	RUN(test_crc);
	RUN(test_frame_bytes);
	RUN(test_roundtrip_commands);
	RUN(test_roundtrip_replies);
	RUN(test_encode_rejects);
	RUN(test_parse_rejects);
	RUN(test_decode_rejects);
	RUN(test_framer_chunks);
	RUN(test_framer_resync);
}
