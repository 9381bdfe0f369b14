/* flow.h: a file's bytes as they arrive. One thread (a camera's download) fills a buffer of
 * the file's announced size in order and says how far it got; others read what has arrived,
 * waiting for more. swatchd decodes and writes a frame while the camera is still sending it.
 * A complete buffer can be wrapped in a flow that has already ended, so one reader serves
 * both. */
#ifndef SW_FLOW_H
#define SW_FLOW_H

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>

#include "base/err.h"

enum sw_flow_state { SW_FLOW_ARRIVING, SW_FLOW_COMPLETE, SW_FLOW_FAILED };

#define SW_FLOW_READERS_MAX 4

struct sw_flow {
	unsigned char *data;   /* cap bytes; bytes [0, avail) have arrived (and stay, unless given
	                        * back: sw_flow_readers) */
	size_t cap;            /* the size announced */
	_Atomic size_t avail;
	_Atomic int state;     /* enum sw_flow_state */
	int owned;             /* data is the flow's: sw_flow_destroy frees it unless taken */
	pthread_mutex_t lock;  /* for waiting readers, and releasing */
	pthread_cond_t cond;
	/* readers that give back what they are done with (sw_flow_readers; 0: none) */
	int nreaders;
	atomic_int claimed;
	_Atomic size_t mark[SW_FLOW_READERS_MAX];
	size_t released;       /* under lock: the buffer's pages below this are given back */
};

/* A flow of size bytes (at least one is allocated), arriving. 0, or -1 with err (memory). */
int sw_flow_init(struct sw_flow *f, size_t size, struct sw_err *err);
/* A flow over len bytes that are all there (not copied, not owned): complete from the start. */
void sw_flow_wrap(struct sw_flow *f, const void *data, size_t len);
/* The producer: bytes [0, avail) are in data (avail grows; at most cap). */
void sw_flow_arrived(struct sw_flow *f, size_t avail);
/* The producer, once: ok 1 when the file is whole (then it is the avail bytes that arrived,
 * which may be fewer than announced), 0 when the download failed. Wakes every reader. */
void sw_flow_end(struct sw_flow *f, int ok);
/* Waits until need bytes have arrived or the flow has ended; returns the bytes there are then:
 * at least need, or fewer once it ended (a file shorter than need, a failed download). *state
 * (may be NULL) gets the state seen. */
size_t sw_flow_wait(struct sw_flow *f, size_t need, enum sw_flow_state *state);
/* Readers that give back memory: n readers (at most SW_FLOW_READERS_MAX) will each claim a
 * slot and say how far they are done (sw_flow_done); the buffer's pages below every one's
 * mark go back to the system as the file arrives, so a frame of 100 MB or more is never held
 * whole. Given-back bytes read as zeros, except the first 4 KiB (the header, which callers
 * may still look at). Set before any reader starts; without it nothing is given back. */
void sw_flow_readers(struct sw_flow *f, int n);
/* A reader's slot, or -1 when the flow gives nothing back (or every slot is taken). */
int sw_flow_claim(struct sw_flow *f);
/* Reader `slot` (-1: ignored) needs no byte below upto any more (SIZE_MAX: none). */
void sw_flow_done(struct sw_flow *f, int slot, size_t upto);
/* 1 when bytes past the first 4 KiB have been given back: the file is then no longer whole
 * in memory (a reader that needs it again must read it from elsewhere). */
int sw_flow_released(struct sw_flow *f);
/* Gives up the buffer to the caller (who frees it) and returns it; the flow keeps pointing at
 * it for readers, who must be done before the caller frees it. */
unsigned char *sw_flow_take(struct sw_flow *f);
/* Frees the buffer (unless taken or wrapped) and the flow's lock. Readers must be done. */
void sw_flow_destroy(struct sw_flow *f);

#endif
