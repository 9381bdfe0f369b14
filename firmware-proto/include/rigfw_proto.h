/* rigfw_proto.h: the rigfw wire protocol (PROTOCOL.md), shared by the board's firmware, the
 * simulator and the host backend (src/rig/lights_rigfw.c). Frame layout, command, reply and
 * error codes, the typed messages, and a codec that never allocates and rejects every
 * malformed frame. Freestanding C: no libc beyond what a compiler provides. */
#ifndef RIGFW_PROTO_H
#define RIGFW_PROTO_H

#include <stddef.h>
#include <stdint.h>

/* ---- framing -------------------------------------------------------------------------- */

#define RIGFW_PROTO_VERSION 1
#define RIGFW_SOF           0xA5
#define RIGFW_HDR_LEN       5   /* SOF, version, seq, cmd, len */
#define RIGFW_CRC_LEN       2
#define RIGFW_MAX_PAYLOAD   200
#define RIGFW_MAX_FRAME     (RIGFW_HDR_LEN + RIGFW_MAX_PAYLOAD + RIGFW_CRC_LEN)

/* Commands, host to board. A reply carries the command's code with RIGFW_REPLY set. */
enum rigfw_cmd {
	RIGFW_CMD_HELLO     = 0x01,
	RIGFW_CMD_SET       = 0x02,
	RIGFW_CMD_ALL_OFF   = 0x03,
	RIGFW_CMD_STATUS    = 0x04,
	RIGFW_CMD_HEARTBEAT = 0x05,
	RIGFW_CMD_RUN_SEQ   = 0x06,
};
#define RIGFW_REPLY 0x80

/* Status byte of every reply. */
enum rigfw_status {
	RIGFW_OK          = 0,
	RIGFW_E_VERSION   = 1, /* frame's protocol version is not the board's */
	RIGFW_E_CMD       = 2, /* unknown command code */
	RIGFW_E_LEN       = 3, /* payload length wrong for the command */
	RIGFW_E_RANGE     = 4, /* a field out of range (channel, flag bits, timing) */
	RIGFW_E_INTERLOCK = 5, /* more than one light asked for */
	RIGFW_E_BUSY      = 6, /* a sequence is running */
	RIGFW_E_TRIPPED   = 7, /* the watchdog switched everything off; ALL_OFF or HELLO clears */
	RIGFW_E_HELLO     = 8, /* no session: send HELLO first */
	RIGFW_STATUS_COUNT
};

/* Board states, as STATUS and HEARTBEAT report them. */
enum rigfw_state {
	RIGFW_ST_IDLE    = 0, /* everything off */
	RIGFW_ST_ON      = 1, /* outputs on as the host set them */
	RIGFW_ST_SEQ     = 2, /* a timed sequence is running */
	RIGFW_ST_TRIPPED = 3, /* the watchdog fired; everything off until ALL_OFF or HELLO */
	RIGFW_STATE_COUNT
};

/* Output flags (SET.flags, STATUS.outputs). */
#define RIGFW_OUT_BACKLIGHT 0x01
#define RIGFW_OUT_SHUTTER   0x02  /* STATUS only: the shutter release is closed now */

/* Sequence limits. */
#define RIGFW_SEQ_MAX        16
#define RIGFW_SEQ_DARK       0xFF   /* step channel: everything off */
#define RIGFW_SEQ_BACKLIGHT  0xFE   /* step channel: the backlight alone */
#define RIGFW_SEQ_NO_SHUTTER 0xFFFF /* step shutter_at_ms: do not fire */

/* Watchdog range (HELLO.watchdog_ms). */
#define RIGFW_WATCHDOG_MIN_MS 50
#define RIGFW_WATCHDOG_MAX_MS 60000

/* ---- messages ------------------------------------------------------------------------- */

struct rigfw_hello {             /* HELLO */
	uint16_t watchdog_ms;
};

struct rigfw_hello_reply {       /* HELLO reply */
	uint8_t proto;           /* RIGFW_PROTO_VERSION of the board */
	uint8_t fw_major, fw_minor;
	uint8_t nlights;         /* light channels 0..nlights-1 (1..32) */
	uint8_t backlight;       /* 1 when the board has a backlight channel */
	uint8_t max_steps;       /* longest sequence (1..RIGFW_SEQ_MAX) */
	uint16_t watchdog_ms;    /* the watchdog now in force */
};

struct rigfw_set {               /* SET */
	uint32_t lights;         /* bit k: light k; at most one bit */
	uint8_t flags;           /* RIGFW_OUT_BACKLIGHT */
};

struct rigfw_status_reply {      /* STATUS reply */
	uint8_t state;           /* enum rigfw_state */
	uint8_t outputs;         /* RIGFW_OUT_* now on */
	uint32_t lights;         /* light bits now on */
	uint8_t step, nsteps;    /* sequence step running and length (0, 0 when none) */
	uint32_t uptime_ms;
	uint16_t trips;          /* watchdog trips since power-up (saturates) */
	uint16_t rx_errors;      /* frames dropped: bad CRC, bad length, stray bytes (saturates) */
};

struct rigfw_heartbeat_reply {   /* HEARTBEAT reply */
	uint8_t state;
};

struct rigfw_seq_step {
	uint8_t channel;         /* light 0..nlights-1, RIGFW_SEQ_BACKLIGHT or RIGFW_SEQ_DARK */
	uint16_t duration_ms;    /* 1..65535 */
	uint16_t shutter_at_ms;  /* from the step's start, or RIGFW_SEQ_NO_SHUTTER */
};

struct rigfw_seq {               /* RUN_SEQ */
	uint16_t shutter_pulse_ms; /* how long the release stays closed, 1..65535 */
	uint8_t nsteps;          /* 1..RIGFW_SEQ_MAX */
	struct rigfw_seq_step steps[RIGFW_SEQ_MAX];
};

/* One decoded message, command or reply. */
struct rigfw_msg {
	uint8_t cmd;             /* enum rigfw_cmd, with RIGFW_REPLY for a reply */
	uint8_t seq;             /* echoed by the reply */
	uint8_t status;          /* replies: enum rigfw_status; a reply other than RIGFW_OK
	                          * carries no body */
	union {
		struct rigfw_hello hello;
		struct rigfw_hello_reply hello_reply;
		struct rigfw_set set;
		struct rigfw_status_reply status;
		struct rigfw_heartbeat_reply heartbeat;
		struct rigfw_seq seq;
	} u;
};

/* A frame as received: header fields and the payload, CRC already checked. */
struct rigfw_frame {
	uint8_t version;
	uint8_t seq;
	uint8_t cmd;
	uint8_t len;
	uint8_t payload[RIGFW_MAX_PAYLOAD];
};

/* ---- codec ---------------------------------------------------------------------------- */

/* Codec results: 0, or one of these (negative). */
enum rigfw_err {
	RIGFW_ERR_TRUNC   = -1, /* fewer bytes than the frame needs */
	RIGFW_ERR_SOF     = -2, /* first byte is not RIGFW_SOF */
	RIGFW_ERR_LEN     = -3, /* length field above RIGFW_MAX_PAYLOAD */
	RIGFW_ERR_CRC     = -4, /* checksum mismatch */
	RIGFW_ERR_TRAIL   = -5, /* bytes after the frame */
	RIGFW_ERR_VERSION = -6, /* frame is well formed but another protocol version */
	RIGFW_ERR_CMD     = -7, /* unknown command or reply code */
	RIGFW_ERR_BODY    = -8, /* payload length wrong for the command */
	RIGFW_ERR_RANGE   = -9, /* a field holds a value the protocol never allows */
	RIGFW_ERR_SPACE   = -10, /* output buffer too small */
};

/* CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor); pass
 * 0xFFFF as crc to start. "123456789" gives 0x29B1. */
uint16_t rigfw_crc16(uint16_t crc, const uint8_t *buf, size_t n);

/* Builds one frame from header fields and payload into out[cap]. Returns the frame's
 * length, or RIGFW_ERR_LEN / RIGFW_ERR_SPACE. */
int rigfw_frame_build(uint8_t version, uint8_t seq, uint8_t cmd, const uint8_t *payload,
		      size_t len, uint8_t *out, size_t cap);

/* Parses exactly one whole frame buf[n] (no leading or trailing bytes). Returns 0 with *f
 * filled, or a negative enum rigfw_err. A frame of another version parses (the header is
 * the same in every version); the caller checks f->version. */
int rigfw_frame_parse(const uint8_t *buf, size_t n, struct rigfw_frame *f);

/* Decodes a frame's payload by its command code. Returns 0 with *m filled, or
 * RIGFW_ERR_VERSION, RIGFW_ERR_CMD, RIGFW_ERR_BODY or RIGFW_ERR_RANGE. Only checks what
 * holds on every board (lengths, flag bits, counts); the board checks its own limits. */
int rigfw_decode(const struct rigfw_frame *f, struct rigfw_msg *m);

/* Encodes *m (command or reply) as a whole frame into out[cap]. Returns the frame's length,
 * or RIGFW_ERR_CMD, RIGFW_ERR_RANGE or RIGFW_ERR_SPACE. Decoding the result gives *m back;
 * encoding a decoded frame gives the same bytes. */
int rigfw_encode(const struct rigfw_msg *m, uint8_t *out, size_t cap);

/* The status a board answers to a frame that failed rigfw_decode with err. */
uint8_t rigfw_status_for(int err);

/* Short names for logs and error messages ("interlock", "IDLE", ...); never NULL. */
const char *rigfw_status_name(uint8_t status);
const char *rigfw_state_name(uint8_t state);
const char *rigfw_cmd_name(uint8_t cmd);
const char *rigfw_err_name(int err);

/* ---- stream framer -------------------------------------------------------------------- */

/* Cuts frames out of a byte stream (the board's USB bulk OUT, the simulator's socket, the
 * host's reads). Stray bytes, bad lengths and bad CRCs are dropped and counted; after a
 * bad frame it resynchronises on the next SOF inside the bytes it already holds, so a
 * good frame right after garbage is not lost. */
struct rigfw_framer {
	uint8_t buf[RIGFW_MAX_FRAME];
	uint16_t fill;           /* bytes held */
	uint16_t pos;            /* bytes of the held ones checked as the current candidate */
	uint32_t dropped;        /* stray bytes skipped outside any candidate frame */
	uint32_t bad;            /* candidate frames rejected (length or CRC) */
};

void rigfw_framer_init(struct rigfw_framer *fr);

/* Consumes bytes from in[n] until one frame is complete. Returns the number of bytes
 * consumed. *got is 1 when *f holds a frame: call again with the rest of the input (even
 * when that is empty: after a resync the held bytes may hold another frame). *got is 0 only
 * when all of in[n] and every held byte have been used. */
size_t rigfw_framer_feed(struct rigfw_framer *fr, const uint8_t *in, size_t n,
			 struct rigfw_frame *f, int *got);

#endif
