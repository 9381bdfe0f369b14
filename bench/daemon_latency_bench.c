/* daemon_latency_bench.c: issue 25's "swatchd over the gphoto2 backend with vcam sending JPEGs
 * at 40 MB/s: maps ready within 1 s of the last byte". A JPEG scan from `swatch synth --jpeg`
 * at SWATCH_BENCH_MP megapixels (default 6: what the bench can afford on two cores; written
 * once into BUILD/bench-latency/) is served by BUILD/vcam, the virtual PTP/IP camera, its
 * GetObject data paced at SWATCH_BENCH_RATE MB/s (default 40); swatchd shoots it through the
 * real libgphoto2 over loopback (camera.backend=gphoto2, mock lights, scan.solve on,
 * solve.preview off: the maps and material files). Printed: the time from the last frame's
 * last byte (vcam's "sent" line, CLOCK_MONOTONIC) to the scan's done event (maps and
 * material.json written), the capture's and the solve's stages from material.json, and beside
 * them, in the same run, `swatch solve --no-preview` of the same scan folder offline. Best of
 * SWATCH_BENCH_RUNS (default 1) scans; the load average at the start and the end. Timings
 * only: it never fails on a slow machine. */
#include <errno.h>
#include <ftw.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include "base/fs.h"

#include "benchsolve.h"

static char g_build[PATH_MAX];
static char tmp[] = "/tmp/swatch-latency.XXXXXX";
static char sock[sizeof(((struct sockaddr_un *)0)->sun_path)];

/* ---- vcam: its port, and the time its last object's last byte went ----------------------- */

struct vcam {
	pid_t pid;
	FILE *out;          /* its stdout */
	pthread_t reader;
	pthread_mutex_t lock;
	int port;           /* 0 until "listening on" */
	int sent;           /* "sent" lines so far */
	double last_sent;   /* CLOCK_MONOTONIC of the latest */
	int ended;
};

static void *vcam_reader(void *arg)
{
	struct vcam *v = arg;
	char line[1024];
	while (fgets(line, sizeof line, v->out)) {
		int port;
		double t;
		const char *at = strstr(line, "last byte at ");
		pthread_mutex_lock(&v->lock);
		if (sscanf(line, "listening on %d", &port) == 1)
			v->port = port;
		else if (!strncmp(line, "sent ", 5) && at && sscanf(at, "last byte at %lf", &t) == 1) {
			v->sent++;
			v->last_sent = t;
		}
		pthread_mutex_unlock(&v->lock);
	}
	pthread_mutex_lock(&v->lock);
	v->ended = 1;
	pthread_mutex_unlock(&v->lock);
	return NULL;
}

static int vcam_start(struct vcam *v, const char *scan, double rate)
{
	memset(v, 0, sizeof *v);
	pthread_mutex_init(&v->lock, NULL);
	int p[2];
	if (pipe(p) < 0)
		return -1;
	char exe[PATH_MAX + 16], r[32], log[PATH_MAX + 32];
	snprintf(exe, sizeof exe, "%s/vcam", g_build);
	snprintf(r, sizeof r, "%g", rate);
	snprintf(log, sizeof log, "%s/vcam.err", tmp);
	v->pid = fork();
	if (v->pid == 0) {
		dup2(p[1], 1);
		close(p[0]);
		close(p[1]);
		FILE *f = freopen(log, "w", stderr);
		(void)f;
		execl(exe, exe, "--scan", scan, "--port", "0", "--latency-ms", "5", "--object-rate-mb-s", r, (char *)NULL);
		_exit(127);
	}
	close(p[1]);
	if (v->pid < 0) {
		close(p[0]);
		return -1;
	}
	v->out = fdopen(p[0], "r");
	if (!v->out || pthread_create(&v->reader, NULL, vcam_reader, v)) {
		kill(v->pid, SIGTERM);
		waitpid(v->pid, NULL, 0);
		return -1;
	}
	for (int i = 0; i < 400; i++) {
		pthread_mutex_lock(&v->lock);
		int port = v->port, ended = v->ended;
		pthread_mutex_unlock(&v->lock);
		if (port)
			return 0;
		if (ended)
			break;
		usleep(25000);
	}
	fprintf(stderr, "daemon_latency_bench: vcam did not start (see %s)\n", log);
	return -1;
}

static void vcam_stop(struct vcam *v)
{
	if (v->pid <= 0)
		return;
	kill(v->pid, SIGTERM);
	waitpid(v->pid, NULL, 0);
	pthread_join(v->reader, NULL);
	fclose(v->out);
	pthread_mutex_destroy(&v->lock);
	v->pid = 0;
}

/* ---- swatchd -------------------------------------------------------------------------------- */

static int dial(void)
{
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	snprintf(a.sun_path, sizeof a.sun_path, "%s", sock);
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd >= 0 && connect(fd, (struct sockaddr *)&a, sizeof a) == 0)
		return fd;
	if (fd >= 0)
		close(fd);
	return -1;
}

static pid_t daemon_start(int port)
{
	char exe[PATH_MAX + 16], o[6][PATH_MAX + 48], log[PATH_MAX + 16];
	snprintf(exe, sizeof exe, "%s/swatchd", g_build);
	snprintf(o[0], sizeof o[0], "socket.path=%s", sock);
	snprintf(o[1], sizeof o[1], "scan.dir=%s/scans", tmp);
	snprintf(o[2], sizeof o[2], "camera.replay=%s/none", tmp);
	snprintf(o[3], sizeof o[3], "daemon.state_dir=%s/state", tmp);
	snprintf(o[4], sizeof o[4], "camera.port=ptpip:127.0.0.1:%d", port);
	snprintf(o[5], sizeof o[5], "rig.trace=%s/trace", tmp);
	snprintf(log, sizeof log, "%s/log", tmp);
	pid_t pid = fork();
	if (pid == 0) {
		FILE *f = freopen(log, "w", stderr);
		(void)f;
		execl(exe, exe, "--foreground", "-o", o[0], "-o", o[1], "-o", o[2], "-o", o[3], "-o", o[4], "-o", o[5],
		      "-o", "camera.backend=gphoto2", "-o", "camera.model=PTP/IP Camera", "-o", "camera.quiet_ms=150",
		      "-o", "scan.dark_frame=true", "-o", "scan.settle_ms=0", "-o", "scan.solve=true",
		      "-o", "solve.preview=false", "-o", "daemon.log_level=warn", (char *)NULL);
		_exit(127);
	}
	for (int i = 0; pid > 0 && i < 400; i++) {
		int fd = dial();
		if (fd >= 0) {
			close(fd);
			return pid;
		}
		if (waitpid(pid, NULL, WNOHANG) == pid)
			break;
		usleep(25000);
	}
	fprintf(stderr, "daemon_latency_bench: swatchd did not listen (see %s)\n", log);
	if (pid > 0) {
		kill(pid, SIGTERM);
		waitpid(pid, NULL, 0);
	}
	return -1;
}

/* ---- one scan --------------------------------------------------------------------------------- */

struct scan_run {
	int ok;
	double wall;        /* swatchctl scan --wait, start to done */
	double latency;     /* the last byte to the done event */
	int objects;        /* vcam's objects sent */
	char dir[PATH_MAX]; /* the scan folder */
	double load, calibrate, solve, finish, export_maps, total;
	int streamed;
};

static double jnum(json_t *o, const char *k)
{
	json_t *v = json_object_get(o, k);
	return json_is_number(v) ? json_number_value(v) : NAN;
}

static int one_scan(struct vcam *v, struct scan_run *r)
{
	memset(r, 0, sizeof *r);
	char cmd[PATH_MAX * 2 + 64];
	snprintf(cmd, sizeof cmd, "'%s/swatchctl' -s '%s' --json scan --label latency --wait 2>&1", g_build, sock);
	double t0 = sw_now(), t_done = NAN;
	FILE *p = popen(cmd, "r");
	if (!p)
		return -1;
	static char line[1 << 16];
	while (fgets(line, sizeof line, p)) {
		if (strstr(line, "\"event\":\"done\"")) {
			t_done = sw_now();
			json_t *j = json_loads(line, 0, NULL);
			const char *d = json_string_value(json_object_get(j, "dir"));
			if (!d)
				d = json_string_value(json_object_get(json_object_get(j, "paths"), "dir"));
			if (d)
				snprintf(r->dir, sizeof r->dir, "%s", d);
			json_decref(j);
		} else if (strstr(line, "\"event\":\"error\"")) {
			fprintf(stderr, "daemon_latency_bench: the scan failed: %s", line);
		}
	}
	int st = pclose(p);
	if (st != 0 || isnan(t_done))
		return -1;
	pthread_mutex_lock(&v->lock);
	double last = v->last_sent;
	r->objects = v->sent;
	pthread_mutex_unlock(&v->lock);
	r->wall = t_done - t0;
	r->latency = t_done - last;
	/* the scan folder: the newest in scans/ when the event did not name it */
	if (!r->dir[0]) {
		char cmd2[PATH_MAX + 64];
		snprintf(cmd2, sizeof cmd2, "ls -1d '%s/scans'/*/ 2>/dev/null | sort | tail -n 1", tmp);
		FILE *l = popen(cmd2, "r");
		if (l && fgets(r->dir, sizeof r->dir, l))
			r->dir[strcspn(r->dir, "\n")] = 0;
		if (l)
			pclose(l);
	}
	char mj[PATH_MAX + 64];
	snprintf(mj, sizeof mj, "%s/material/material.json", r->dir);
	json_t *m = json_load_file(mj, 0, NULL);
	if (!m) {
		fprintf(stderr, "daemon_latency_bench: %s: not readable\n", mj);
		return -1;
	}
	json_t *t = json_object_get(m, "timings");
	r->load = jnum(t, "load");
	r->calibrate = jnum(t, "calibrate");
	r->solve = jnum(t, "solve");
	r->finish = jnum(t, "finish");
	r->export_maps = jnum(t, "export");
	r->total = jnum(t, "total");
	r->streamed = json_is_true(json_object_get(json_object_get(m, "inputs"), "streamed"));
	json_decref(m);
	r->ok = 1;
	return 0;
}

static int rm_entry(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	return remove(path);
}

static void load_average(char *la, size_t n)
{
	snprintf(la, n, "?");
	FILE *lf = fopen("/proc/loadavg", "r");
	if (!lf)
		return;
	if (!fgets(la, (int)n, lf))
		snprintf(la, n, "?");
	fclose(lf);
	la[strcspn(la, "\n")] = 0;
}

int main(int argc, char **argv)
{
	(void)argc;
	ssize_t sl = readlink("/proc/self/exe", g_build, sizeof g_build - 1);
	if (sl <= 0) {
		fprintf(stderr, "%s: cannot find its own path\n", argv[0]);
		return 1;
	}
	g_build[sl] = 0;
	*strrchr(g_build, '/') = 0;
	*strrchr(g_build, '/') = 0;
	const char *mp_s = getenv("SWATCH_BENCH_MP"), *rate_s = getenv("SWATCH_BENCH_RATE"),
		   *runs_s = getenv("SWATCH_BENCH_RUNS");
	double mp = mp_s && atof(mp_s) > 0 ? atof(mp_s) : 6;
	double rate = rate_s && atof(rate_s) > 0 ? atof(rate_s) : 40;
	int runs = runs_s && atoi(runs_s) > 0 ? atoi(runs_s) : 1;
	int h = (int)lround(sqrt(mp * 1e6 / 1.5) / 2) * 2, w = (int)lround(h * 1.5 / 2) * 2;
	char vcam_exe[PATH_MAX + 16];
	snprintf(vcam_exe, sizeof vcam_exe, "%s/vcam", g_build);
	if (access(vcam_exe, X_OK) != 0) {
		printf("daemon_latency_bench: %s is not built (make %s): skipped\n", vcam_exe, vcam_exe);
		return 0;
	}
	/* the scan vcam serves, once per size */
	char scan[PATH_MAX + 64], probe[PATH_MAX + 96];
	snprintf(scan, sizeof scan, "%s/bench-latency/synth-%dx%d", g_build, w, h);
	snprintf(probe, sizeof probe, "%s/scan.json", scan);
	if (access(probe, R_OK) != 0) {
		char cmd[PATH_MAX * 3 + 160];
		printf("writing the scan into %s (once)\n", scan);
		fflush(stdout);
		/* written aside and renamed whole: an interrupted run leaves no half scan */
		snprintf(cmd, sizeof cmd, "rm -rf '%s.new' && '%s/swatch' synth --jpeg --size %dx%d -o '%s.new' >/dev/null 2>&1 && "
			 "mv '%s.new' '%s'", scan, g_build, w, h, scan, scan, scan);
		if (system(cmd) != 0) {
			printf("daemon_latency_bench: swatch synth failed: skipped\n");
			return 0;
		}
	}
	if (!mkdtemp(tmp)) {
		fprintf(stderr, "daemon_latency_bench: mkdtemp: %s\n", strerror(errno));
		return 0;
	}
	snprintf(sock, sizeof sock, "%s/s.sock", tmp);
	char la0[128], la1[128];
	load_average(la0, sizeof la0);
	printf("daemon_latency_bench: swatchd, gphoto2 backend, vcam over PTP/IP loopback at %.0f MB/s, %.1f MP "
	       "(%dx%d) JPEG, 6 lights and a dark frame, solve.preview off; best of %d\n"
	       "load average at the start: %s\n",
	       rate, mp, w, h, runs, la0);
	struct vcam v;
	struct scan_run best = { 0 };
	pid_t d = -1;
	if (vcam_start(&v, scan, rate) == 0 && (d = daemon_start(v.port)) > 0) {
		for (int i = 0; i < runs; i++) {
			struct scan_run r;
			if (one_scan(&v, &r)) {
				printf("the scan failed (see %s/log)\n", tmp);
				break;
			}
			if (!best.ok || r.latency < best.latency)
				best = r;
		}
	}
	if (d > 0) {
		kill(d, SIGTERM);
		waitpid(d, NULL, 0);
	}
	vcam_stop(&v);
	struct run off = { 0 };
	if (best.ok) {
		char out[PATH_MAX + 32];
		snprintf(out, sizeof out, "%s/offline", tmp);
		run_solve_exe_with(g_build, best.dir, out, 0, NULL, &off);
	}
	load_average(la1, sizeof la1);
	if (best.ok) {
		printf("\n%-34s %8s\n", "", "s");
		printf("%-34s %8.2f  (%d objects sent)\n", "scan, start to done", best.wall, best.objects);
		printf("%-34s %8.2f  (target <= 1.00: %s)\n", "last byte to maps written (done)", best.latency,
		       best.latency <= 1.0 ? "met" : "not met");
		printf("  its solve (material.json): load %.2f calibrate %.2f solve %.2f finish %.2f export %.2f, total %.2f;"
		       " %s\n",
		       best.load, best.calibrate, best.solve, best.finish, best.export_maps, best.total,
		       best.streamed ? "the frames streamed while captured" : "the frames read from disk");
		if (off.ok)
			printf("%-34s %8.2f  (load %.2f, total %.2f)\n", "offline swatch solve --no-preview", off.wall, off.load,
			       off.total);
	}
	printf("load average at the end: %s\n", la1);
	nftw(tmp, rm_entry, 16, FTW_DEPTH | FTW_PHYS);
	return 0;
}
