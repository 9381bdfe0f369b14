/* mkcorpus.c: writes the seed inputs in fuzz/corpus/ (`make corpus`): one valid frame of
 * every command and reply, a multi-frame stream, and a few broken ones. */
#include <stdio.h>
#include <string.h>

#include "rigfw_proto.h"

static const char *dir;

static void put(const char *name, const uint8_t *buf, size_t n)
{
	char path[512];
	snprintf(path, sizeof path, "%s/%s", dir, name);
	FILE *f = fopen(path, "wb");
	if (!f || fwrite(buf, 1, n, f) != n) {
		perror(path);
		return;
	}
	fclose(f);
}

static size_t msg(uint8_t *out, const struct rigfw_msg *m)
{
	int n = rigfw_encode(m, out, RIGFW_MAX_FRAME);
	return n > 0 ? (size_t)n : 0;
}

int main(int argc, char **argv)
{
	uint8_t buf[4096];
	size_t n;
	struct rigfw_msg m;
	dir = argc > 1 ? argv[1] : "fuzz/corpus";

	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_HELLO;
	m.u.hello.watchdog_ms = 2000;
	put("hello", buf, msg(buf, &m));
	m.cmd = RIGFW_CMD_SET;
	m.u.set.lights = 1u << 3;
	m.u.set.flags = RIGFW_OUT_BACKLIGHT;
	put("set", buf, msg(buf, &m));
	memset(&m.u, 0, sizeof m.u);
	m.cmd = RIGFW_CMD_ALL_OFF;
	put("all_off", buf, msg(buf, &m));
	m.cmd = RIGFW_CMD_STATUS;
	put("status", buf, msg(buf, &m));
	m.cmd = RIGFW_CMD_HEARTBEAT;
	put("heartbeat", buf, msg(buf, &m));
	m.cmd = RIGFW_CMD_RUN_SEQ;
	m.u.seq.shutter_pulse_ms = 30;
	m.u.seq.nsteps = 8;
	for (int i = 0; i < 6; i++)
		m.u.seq.steps[i] = (struct rigfw_seq_step){ (uint8_t)i, 100, 20 };
	m.u.seq.steps[6] = (struct rigfw_seq_step){ RIGFW_SEQ_BACKLIGHT, 100, 20 };
	m.u.seq.steps[7] = (struct rigfw_seq_step){ RIGFW_SEQ_DARK, 100, RIGFW_SEQ_NO_SHUTTER };
	put("run_seq", buf, msg(buf, &m));

	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_HELLO | RIGFW_REPLY;
	m.u.hello_reply = (struct rigfw_hello_reply){ 1, 0, 1, 6, 1, 16, 2000 };
	put("hello_reply", buf, msg(buf, &m));
	memset(&m.u, 0, sizeof m.u);
	m.cmd = RIGFW_CMD_STATUS | RIGFW_REPLY;
	m.u.status = (struct rigfw_status_reply){ RIGFW_ST_SEQ, RIGFW_OUT_SHUTTER, 4, 2, 6, 1000, 1, 2 };
	put("status_reply", buf, msg(buf, &m));
	memset(&m.u, 0, sizeof m.u);
	m.cmd = RIGFW_CMD_HEARTBEAT | RIGFW_REPLY;
	m.u.heartbeat.state = RIGFW_ST_ON;
	put("heartbeat_reply", buf, msg(buf, &m));
	m.cmd = RIGFW_CMD_SET | RIGFW_REPLY;
	m.status = RIGFW_E_INTERLOCK;
	put("error_reply", buf, msg(buf, &m));

	/* a session as a stream: hello, set, heartbeat, sequence, status, all off */
	memset(&m, 0, sizeof m);
	n = 0;
	m.cmd = RIGFW_CMD_HELLO;
	m.u.hello.watchdog_ms = 100;
	n += msg(buf + n, &m);
	m.cmd = RIGFW_CMD_SET;
	m.seq = 1;
	m.u.set.lights = 1;
	m.u.set.flags = 0;
	n += msg(buf + n, &m);
	memset(&m.u, 0, sizeof m.u);
	m.cmd = RIGFW_CMD_HEARTBEAT;
	m.seq = 2;
	n += msg(buf + n, &m);
	m.cmd = RIGFW_CMD_RUN_SEQ;
	m.seq = 3;
	m.u.seq.shutter_pulse_ms = 5;
	m.u.seq.nsteps = 2;
	m.u.seq.steps[0] = (struct rigfw_seq_step){ 1, 10, 2 };
	m.u.seq.steps[1] = (struct rigfw_seq_step){ 2, 10, 2 };
	n += msg(buf + n, &m);
	memset(&m.u, 0, sizeof m.u);
	m.cmd = RIGFW_CMD_STATUS;
	m.seq = 4;
	n += msg(buf + n, &m);
	m.cmd = RIGFW_CMD_ALL_OFF;
	m.seq = 5;
	n += msg(buf + n, &m);
	put("session_stream", buf, n);

	/* broken: garbage before a frame, a bad CRC, an impossible length, another version */
	memset(&m, 0, sizeof m);
	m.cmd = RIGFW_CMD_STATUS;
	buf[0] = 0x00;
	buf[1] = RIGFW_SOF;
	buf[2] = 0x13;
	n = 3 + msg(buf + 3, &m);
	put("garbage_then_frame", buf, n);
	n = msg(buf, &m);
	buf[n - 1] ^= 0x40;
	put("bad_crc", buf, n);
	const uint8_t badlen[] = { RIGFW_SOF, 1, 0, 2, 0xFF, 0, 0 };
	put("bad_len", badlen, sizeof badlen);
	n = (size_t)rigfw_frame_build(2, 9, RIGFW_CMD_HELLO, (const uint8_t *)"\xd0\x07", 2, buf, sizeof buf);
	put("version2", buf, n);
	return 0;
}
