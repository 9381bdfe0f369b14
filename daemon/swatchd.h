/* swatchd.h: the daemon's context struct, shared by main, control and protocol. One instance
 * per process; nothing else in the daemon is global (but the log sink). */
#ifndef SWD_SWATCHD_H
#define SWD_SWATCHD_H

#include <time.h>

#include "jobs.h"
#include "loop.h"
#include "capture/sequencer.h"
#include "rig/rig.h"
#include "server.h"
#include "base/config.h"
#include "base/version.h"

#define SWATCHD_VERSION SWATCH_VERSION

struct rig_part {
	int ok;                   /* opened */
	int failed;               /* opened, but the last scan or command lost it */
	char error[512];          /* why not, when !ok or failed */
};

struct rig_task;
struct pending;
struct resolve_job;

struct swatchd {
	struct sw_config *cfg;
	const char *cfg_path;     /* -c, or NULL for built-in defaults */
	char **overrides;         /* -o values, in order */
	int noverrides;
	struct loop *loop;
	struct server *srv;
	struct jobs *jobs;
	time_t started;

	/* The rig. */
	struct rig_trace *trace;
	struct lights lights;
	struct camera camera;
	struct button button;
	struct rig_part lights_st, camera_st, button_st;
	/* Blocking rig work outside scans (opening devices, manual lights) runs as a task on a
	 * worker; while one runs, or a scan does, the rig belongs to that worker. Requests that
	 * need the rig wait in a queue and are answered when it is free. */
	struct rig_task *task;
	struct pending *pending, *pending_tail;
	int npending;

	/* The job (scan or calibration) running, or NULL; owned here, ended on the loop. */
	struct seq *seq;
	enum seq_state state;
	char stage[32];
	int step, steps;
	char prompt[160];
	/* The last job that ended. */
	int have_last;
	struct seq_result last;

	/* The scan being re-solved (`resolve`, daemon/resolve.c), or NULL. */
	struct resolve_job *resolve;

	int stopping;             /* SIGTERM/SIGINT seen */
	int reload_pending;       /* SIGHUP while busy */
};

#endif
