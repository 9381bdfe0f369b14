/* rigfw_core.h: the board's firmware core over a small HAL. It owns the protocol session,
 * the output state machine with its interlock (never two lights on at once, not even for a
 * moment), the host watchdog and the timed sequences. Time comes in as an argument from the
 * target's free-running microsecond timer (wrapping at 2^32), so the same core runs on the
 * board, in the simulator and under a test's simulated clock. Freestanding C, no
 * allocation; one struct rigfw_core per board. */
#ifndef RIGFW_CORE_H
#define RIGFW_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "rigfw_proto.h"

#define RIGFW_FW_MAJOR 0
#define RIGFW_FW_MINOR 1

/* Watchdog in force from power-up until the host's HELLO sets its own. */
#define RIGFW_WATCHDOG_DEFAULT_MS 1000

/* A partial frame whose next byte is this late is dropped: a host writes a frame in one
 * go, so a gap means the rest was lost, and waiting would swallow the frames after it. */
#define RIGFW_RX_GAP_US ((uint32_t)50000)

/* What a target (or the simulator, or a test) provides. */
struct rigfw_hal {
	void *ctx;
	/* Drives every output to the given state: lights (bit k = light channel k; the core
	 * never passes more than one bit) and RIGFW_OUT_BACKLIGHT / RIGFW_OUT_SHUTTER in
	 * flags. When a light goes off and another comes on the core makes two calls, the
	 * first with no light at all: break before make. */
	void (*outputs)(void *ctx, uint32_t lights, uint8_t flags);
	/* Queues one whole reply frame to the host. Returns 0, or -1 when it could not (the
	 * core counts it; the host will time out and retry or fail). */
	int (*tx)(void *ctx, const uint8_t *frame, size_t len);
};

struct rigfw_board {
	uint8_t nlights;         /* 1..32 */
	uint8_t backlight;       /* 1 when there is a backlight channel */
};

struct rigfw_core {
	struct rigfw_hal hal;
	struct rigfw_board board;
	struct rigfw_framer framer;

	uint8_t state;           /* enum rigfw_state */
	uint8_t session;         /* 1 after HELLO */
	uint32_t lights;         /* outputs as last driven */
	uint8_t flags;

	uint32_t now;            /* last time seen, us */
	uint32_t uptime_us;      /* remainder below one ms */
	uint32_t uptime_ms;

	uint32_t watchdog_us;
	uint32_t last_rx;        /* time of the last good frame from the host */
	uint32_t last_byte;      /* time of the last byte from the host */

	struct rigfw_seq seq;    /* the running sequence */
	uint8_t step;            /* index of the step running */
	uint32_t step_start;     /* its start (us), on the sequence's own schedule */
	uint8_t shutter_done;    /* the step's shutter pulse has ended (or none) */

	uint16_t trips;
	uint16_t rx_errors;
	uint32_t tx_errors;
};

/* Starts the core at time now with everything off. The HAL's outputs() is called once to
 * drive the outputs to off. */
void rigfw_core_init(struct rigfw_core *c, const struct rigfw_hal *hal,
		     const struct rigfw_board *board, uint32_t now);

/* Bytes from the host (any split: a USB packet, a socket read). Every complete frame is
 * answered through hal.tx before this returns. Runs rigfw_core_tick(now) first. */
void rigfw_core_rx(struct rigfw_core *c, const uint8_t *buf, size_t n, uint32_t now);

/* Advances timers to now: sequence steps and shutter, then the watchdog. Call at least at
 * every deadline rigfw_core_next() gives; calling more often is harmless. */
void rigfw_core_tick(struct rigfw_core *c, uint32_t now);

/* When the core next needs a tick: returns 1 with *when (us) set, or 0 when nothing is
 * pending (everything off). *when may already be past. */
int rigfw_core_next(const struct rigfw_core *c, uint32_t *when);

#endif
