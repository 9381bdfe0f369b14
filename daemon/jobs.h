/* jobs.h: worker threads for blocking work (capture, solve) and the way back to the event
 * loop: a worker posts messages into a queue and wakes the loop through an eventfd; the loop
 * runs each message's callback and, when a job's thread ends, joins it and runs its done
 * callback. */
#ifndef SWD_JOBS_H
#define SWD_JOBS_H

#include <jansson.h>

#include "loop.h"
#include "base/err.h"

struct jobs;

typedef void (*job_fn)(void *arg);                      /* on the worker */
typedef void (*job_msg_fn)(void *ctx, json_t *msg);     /* on the loop; msg is stolen */

struct jobs *jobs_new(struct loop *l, struct sw_err *err);
/* Joins every thread still running (their done callbacks run), then frees. */
void jobs_free(struct jobs *j);
/* Starts run(arg) on a new thread; when it returns, done(arg) runs on the loop. */
int jobs_start(struct jobs *j, job_fn run, job_fn done, void *arg, struct sw_err *err);
/* From any thread: fn(ctx, msg) will run on the loop. Takes the reference to msg. */
void jobs_post(struct jobs *j, job_msg_fn fn, void *ctx, json_t *msg);
/* Threads started and not yet joined. */
int jobs_running(const struct jobs *j);

#endif
