/* camera_gphoto2.c: the DSLR backend through libgphoto2: connecting (by model and port or by
 * autodetection), capture target and exposure settings applied and read back, capture with
 * every announced file downloaded (into the shot's sink as it arrives, when it takes the file)
 * and deleted, Device Busy retried, and a lost camera marked absent and reconnected with
 * backoff. One libgphoto2 context per struct camera. */
#include "rig/rig.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

#include <gphoto2/gphoto2.h>

#include "base/alloc.h"
#include "base/flow.h"
#include "base/fs.h"
#include "base/log.h"

#define BUSY_BACKOFF_MS 100
#define BUSY_BACKOFF_MAX_MS 2000
#define RECONNECT_BACKOFF_MS 250
#define RECONNECT_BACKOFF_MAX_MS 8000
#define DRAIN_MS 50

struct gp2 {
	GPContext *ctx;
	Camera *cam;                 /* NULL while absent */
	CameraAbilitiesList *abilities;
	GPPortInfoList *ports;
	char model[128];             /* camera.model, or "" */
	char port[128];              /* camera.port (normalised), or "" */
	char found[256];             /* what we connected to, for status */
	const char *settings[5];     /* camera.iso ... whitebalance, "" to leave */
	char *settings_store[5];
	long timeout_ms, quiet_ms, busy_retries;
	double sensor_width_mm;
	char ctx_msg[256];           /* last error libgphoto2 reported through the context */
	double cancel_at;            /* libgphoto2 operations are cancelled past this; 0 never */
	int reconnect_failures;
	double next_reconnect;       /* sw_now() before which reconnect() does not try */
	char last_reconnect_err[256];
	pthread_t teardown;          /* closing a lost camera, while teardown_running */
	int teardown_running;
	int exposure_warned;         /* the "exposure unchecked" warning was given for this connection */
	int last_w, last_h;          /* the last capture's frame since connecting (0: none yet) */
	double last_bytes;           /* and its files' bytes */
};

/* The exposure keys, in the order of settings[], with the widget names cameras use. */
static const struct {
	const char *key;
	const char *label;
	const char *widgets[4];
} setting_keys[5] = {
	{ "camera.iso", "ISO", { "iso", "isospeed", NULL } },
	{ "camera.shutterspeed", "shutter speed", { "shutterspeed", "shutterspeed2", "exptime", NULL } },
	{ "camera.aperture", "aperture", { "aperture", "f-number", "fnumber", NULL } },
	{ "camera.imageformat", "image format", { "imageformat", "imagequality", NULL } },
	{ "camera.whitebalance", "white balance", { "whitebalance", NULL } },
};

static const char *const mode_widgets[] = { "expprogram", "autoexposuremode", "exposuremode", NULL };

/* ---- small helpers ---------------------------------------------------------------------- */

/* libgphoto2 writes to sockets and USB without MSG_NOSIGNAL: a camera that went away must not
 * kill the daemon with SIGPIPE. Blocks it on this thread and swallows one raised meanwhile. */
struct pipe_guard {
	sigset_t old;
	int was_pending;
};

static void guard_begin(struct pipe_guard *p)
{
	sigset_t s, pend;
	sigemptyset(&s);
	sigaddset(&s, SIGPIPE);
	sigpending(&pend);
	p->was_pending = sigismember(&pend, SIGPIPE);
	pthread_sigmask(SIG_BLOCK, &s, &p->old);
}

static void guard_end(struct pipe_guard *p)
{
	sigset_t s, pend;
	sigemptyset(&s);
	sigaddset(&s, SIGPIPE);
	sigpending(&pend);
	if (!p->was_pending && sigismember(&pend, SIGPIPE)) {
		struct timespec zero = { 0, 0 };
		while (sigtimedwait(&s, NULL, &zero) < 0 && errno == EINTR)
			;
	}
	pthread_sigmask(SIG_SETMASK, &p->old, NULL);
}

static void sleep_ms(long ms)
{
	struct timespec ts = { ms / 1000, (ms % 1000) * 1000000L };
	while (nanosleep(&ts, &ts) < 0 && errno == EINTR)
		;
}

static void on_ctx_error(GPContext *ctx, const char *text, void *data)
{
	(void)ctx;
	struct gp2 *g = data;
	snprintf(g->ctx_msg, sizeof g->ctx_msg, "%s", text);
	for (char *c = g->ctx_msg; *c; c++)
		if (*c == '\n')
			*c = ' ';
}

static GPContextFeedback on_ctx_cancel(GPContext *ctx, void *data)
{
	(void)ctx;
	struct gp2 *g = data;
	return g->cancel_at > 0 && sw_now() > g->cancel_at ? GP_CONTEXT_FEEDBACK_CANCEL
							   : GP_CONTEXT_FEEDBACK_OK;
}

/* err = "WHAT: libgphoto2's result text (the context's message)". Returns -1. */
static int gp_fail(struct gp2 *g, struct sw_err *err, int rc, const char *what)
{
	if (g->ctx_msg[0])
		sw_err_set(err, "%s: %s (%s)", what, gp_result_as_string(rc), g->ctx_msg);
	else
		sw_err_set(err, "%s: %s", what, gp_result_as_string(rc));
	if (err)
		err->code = rc;
	g->ctx_msg[0] = '\0';
	return -1;
}

/* ---- connecting ------------------------------------------------------------------------- */

/* "ptpip:HOST:PORT" means both connections on PORT; libgphoto2 would take 15740 for events. */
static void normalise_port(char *out, size_t size, const char *port)
{
	snprintf(out, size, "%s", port);
	if (strncmp(port, "ptpip:", 6) != 0)
		return;
	const char *host = port + 6;
	const char *c1 = strchr(host, ':');
	if (c1 && !strchr(c1 + 1, ':') && c1[1])
		snprintf(out, size, "%s:%s", port, c1 + 1);
}

/* fd 0 taken again if libgphoto2 closed it. libgphoto2 2.5.30's ptp2 closes fd 0
 * when it lets go of a PTP/IP camera (a descriptor it never opened, left at 0), and the next
 * file or socket opened anywhere in the daemon would get fd 0, to be closed under it by the
 * next exit. With fd 0 held by /dev/null again, only the instant between the two is open. */
static void fd0_back(void)
{
	if (fcntl(0, F_GETFD) < 0 && errno == EBADF) {
		int fd = open("/dev/null", O_RDWR);
		if (fd > 0) /* someone else has 0 already */
			close(fd);
	}
}

static void camera_exit(Camera *cam, GPContext *ctx)
{
	gp_camera_exit(cam, ctx);
	fd0_back();
}

static void *teardown_main(void *arg)
{
	/* SIGPIPE is blocked (inherited); one raised here dies with the thread */
	Camera *cam = arg;
	camera_exit(cam, NULL);
	gp_camera_unref(cam);
	return NULL;
}

/* Waits for the teardown of a lost camera, so its port is free again. */
static void teardown_join(struct gp2 *g)
{
	if (g->teardown_running)
		pthread_join(g->teardown, NULL);
	g->teardown_running = 0;
}

/* Lets go of a camera that stopped answering: libgphoto2's exit still sends CloseSession and
 * waits for its transport timeout, so that happens on a thread and the error is reported now.
 * Call with SIGPIPE blocked (inside a pipe_guard). */
static void disconnect_async(struct gp2 *g)
{
	if (!g->cam)
		return;
	teardown_join(g);
	if (pthread_create(&g->teardown, NULL, teardown_main, g->cam) == 0) {
		g->teardown_running = 1;
		g->cam = NULL;
		g->ctx_msg[0] = '\0';
		return;
	}
	camera_exit(g->cam, g->ctx);
	gp_camera_unref(g->cam);
	g->cam = NULL;
	g->ctx_msg[0] = '\0';
}

static void disconnect(struct gp2 *g)
{
	teardown_join(g);
	if (!g->cam)
		return;
	struct pipe_guard pg;
	guard_begin(&pg);
	camera_exit(g->cam, g->ctx);
	gp_camera_unref(g->cam);
	guard_end(&pg);
	g->cam = NULL;
	g->ctx_msg[0] = '\0';
}

/* Finds model and port: the configured ones, filled in from autodetection when one or both
 * are empty. Returns 0, or -1 with err. */
static int choose_camera(struct gp2 *g, char *model, size_t msize, char *port, size_t psize,
			 struct sw_err *err)
{
	snprintf(model, msize, "%s", g->model);
	snprintf(port, psize, "%s", g->port);
	if (*model && *port)
		return 0;
	CameraList *list;
	if (gp_list_new(&list) < GP_OK)
		return sw_err_set(err, "out of memory");
	int n = gp_camera_autodetect(list, g->ctx);
	if (n < GP_OK) {
		gp_list_free(list);
		return gp_fail(g, err, n, "autodetecting cameras");
	}
	int pick = -1;
	for (int i = 0; i < n; i++) {
		const char *m = NULL, *p = NULL;
		if (gp_list_get_name(list, i, &m) < GP_OK || gp_list_get_value(list, i, &p) < GP_OK || !m || !p)
			continue;
		if ((*model && strcmp(m, model) != 0) || (*port && strcmp(p, port) != 0))
			continue;
		if (pick < 0)
			pick = i;
		else
			LOG_W("camera: more than one camera found; using the first (set camera.model and camera.port to choose)");
	}
	if (pick < 0) {
		gp_list_free(list);
		if (*port)
			return sw_err_set(err, "no camera detected on %s (set camera.model for ports libgphoto2 cannot probe)", port);
		if (*model)
			return sw_err_set(err, "no '%s' detected: is it switched on, connected by USB and not claimed by another program (gvfs, a file manager)?", model);
		return sw_err_set(err, "no camera detected: is it switched on, connected by USB and not claimed by another program (gvfs, a file manager)?");
	}
	const char *m = "", *p = "";
	gp_list_get_name(list, pick, &m);
	gp_list_get_value(list, pick, &p);
	snprintf(model, msize, "%s", m);
	snprintf(port, psize, "%s", p);
	gp_list_free(list);
	return 0;
}

/* ---- widgets ----------------------------------------------------------------------------- */

/* The camera's setting NAME in *w, NULL unless 0 is returned. libgphoto2 2.5.30's ptp2 answers
 * GP_OK without touching the widget for a name it does not have when the camera lists no
 * device properties at all: that is "no such setting" too. Returns 0, or a libgphoto2 error
 * (GP_ERROR_NOT_SUPPORTED for the answer without a widget). */
static int get_widget(struct gp2 *g, const char *name, CameraWidget **w)
{
	CameraWidget *got = NULL;
	*w = NULL;
	int rc = gp_camera_get_single_config(g->cam, name, &got, g->ctx);
	if (rc < GP_OK)
		return rc;
	if (!got)
		return GP_ERROR_NOT_SUPPORTED;
	*w = got;
	return GP_OK;
}

static const char *widget_kind(CameraWidgetType t)
{
	switch (t) {
	case GP_WIDGET_TEXT: return "text";
	case GP_WIDGET_RADIO: return "list of choices";
	case GP_WIDGET_MENU: return "menu";
	case GP_WIDGET_RANGE: return "range";
	case GP_WIDGET_TOGGLE: return "toggle";
	case GP_WIDGET_DATE: return "date";
	case GP_WIDGET_BUTTON: return "button";
	default: return "section";
	}
}

/* The widget's value as text: text, choices and menus as they are, a range as its number, a
 * toggle as 0 or 1. Returns 0, or -1 when it has none (another kind, or an empty value). */
static int widget_text(CameraWidget *w, char *out, size_t size)
{
	CameraWidgetType t;
	out[0] = '\0';
	if (gp_widget_get_type(w, &t) < GP_OK)
		return -1;
	if (t == GP_WIDGET_TEXT || t == GP_WIDGET_RADIO || t == GP_WIDGET_MENU) {
		const char *v = NULL;
		if (gp_widget_get_value(w, &v) < GP_OK || !v)
			return -1;
		snprintf(out, size, "%s", v);
	} else if (t == GP_WIDGET_RANGE) {
		float f = 0;
		if (gp_widget_get_value(w, &f) < GP_OK || !isfinite(f))
			return -1;
		snprintf(out, size, "%g", (double)f);
	} else if (t == GP_WIDGET_TOGGLE) {
		int on = 0;
		if (gp_widget_get_value(w, &on) < GP_OK)
			return -1;
		snprintf(out, size, "%d", on != 0);
	} else {
		return -1;
	}
	return out[0] ? 0 : -1;
}

/* 1 when the widget says it is read-only. */
static int widget_readonly(CameraWidget *w)
{
	int ro = 0;
	return gp_widget_get_readonly(w, &ro) >= GP_OK && ro;
}

/* Points the camera's capture target at its RAM, so that captures do not fill a card. A camera
 * without the setting, or whose setting is not a writable list with a RAM choice, keeps its
 * files where it puts them (they are deleted after each download): a warning says so. */
static void set_capture_target_ram(struct gp2 *g)
{
	CameraWidget *w;
	int rc = get_widget(g, "capturetarget", &w);
	g->ctx_msg[0] = '\0';
	if (rc < GP_OK) {
		LOG_W("camera: %s has no capture target setting; its files stay where it puts them until downloaded",
		      g->found);
		return;
	}
	CameraWidgetType t = GP_WIDGET_WINDOW;
	const char *ram = NULL;
	char why[96] = "";
	if (gp_widget_get_type(w, &t) < GP_OK || (t != GP_WIDGET_RADIO && t != GP_WIDGET_MENU)) {
		snprintf(why, sizeof why, "is a %s, not a list of choices", widget_kind(t));
	} else if (widget_readonly(w)) {
		snprintf(why, sizeof why, "is read-only");
	} else {
		int n = gp_widget_count_choices(w);
		for (int i = 0; i < n && !ram; i++) {
			const char *choice = NULL;
			if (gp_widget_get_choice(w, i, &choice) >= GP_OK && choice && strcasestr(choice, "ram"))
				ram = choice;
		}
		if (!ram)
			snprintf(why, sizeof why, n > 0 ? "has no RAM choice" : "offers no choices");
	}
	if (ram) {
		char choice[128];
		snprintf(choice, sizeof choice, "%s", ram);
		rc = gp_widget_set_value(w, choice);
		if (rc >= GP_OK)
			rc = gp_camera_set_single_config(g->cam, "capturetarget", w, g->ctx);
		if (rc < GP_OK)
			LOG_W("camera: setting the capture target to %s failed: %s", choice, gp_result_as_string(rc));
		g->ctx_msg[0] = '\0';
	} else {
		LOG_W("camera: the capture target setting of %s %s; its files stay where it puts them until downloaded",
		      g->found, why);
	}
	gp_widget_free(w);
}

static int connect_camera(struct camera *c, struct gp2 *g, struct sw_err *err)
{
	char model[128], port[128];
	g->ctx_msg[0] = '\0';
	if (choose_camera(g, model, sizeof model, port, sizeof port, err))
		return -1;
	int mi = gp_abilities_list_lookup_model(g->abilities, model);
	if (mi < GP_OK)
		return sw_err_set(err, "camera.model '%s' is not a camera libgphoto2 knows (see gphoto2 --list-cameras)", model);
	CameraAbilities a;
	int pi = gp_port_info_list_lookup_path(g->ports, port);
	if (pi < GP_OK)
		return sw_err_set(err, "camera.port '%s' is not a port libgphoto2 knows (e.g. usb:001,004 or ptpip:127.0.0.1:15740)", port);
	GPPortInfo info;
	int rc = gp_abilities_list_get_abilities(g->abilities, mi, &a);
	if (rc >= GP_OK)
		rc = gp_port_info_list_get_info(g->ports, pi, &info);
	if (rc < GP_OK)
		return gp_fail(g, err, rc, "camera lookup");
	Camera *cam;
	if ((rc = gp_camera_new(&cam)) < GP_OK)
		return gp_fail(g, err, rc, "gp_camera_new");
	rc = gp_camera_set_abilities(cam, a);
	if (rc >= GP_OK)
		rc = gp_camera_set_port_info(cam, info);
	if (rc >= GP_OK)
		rc = gp_camera_init(cam, g->ctx);
	if (rc < GP_OK) {
		char what[320];
		snprintf(what, sizeof what, "connecting to '%s' on %s", model, port);
		gp_fail(g, err, rc, what);
		gp_camera_unref(cam); /* (a failed init exits the camlib too) */
		fd0_back();
		return -1;
	}
	g->cam = cam;
	g->exposure_warned = 0; /* a camera connected (again) is told about once more */
	g->last_w = g->last_h = 0; /* (it may be another camera, or set otherwise) */
	g->last_bytes = 0;
	snprintf(g->found, sizeof g->found, "%s on %s", model, port);
	snprintf(c->model, sizeof c->model, "%s", model);
	set_capture_target_ram(g);
	LOG_I("camera: connected to %s", g->found);
	return 0;
}

/* libgphoto2 keeps its settings (the PTP/IP GUID among them) in $HOME/.gphoto; the daemon's
 * home is its state directory. Process-wide, and read once by libgphoto2: the first camera
 * opened decides. */
static void point_home_at(const char *state_dir)
{
	if (!*state_dir)
		return;
	const char *home = getenv("HOME");
	if (home && strcmp(home, state_dir) == 0)
		return;
	struct sw_err e;
	if (sw_mkdir_p(state_dir, 0750, &e))
		LOG_W("camera: %s; libgphoto2 cannot keep its settings", e.msg);
	setenv("HOME", state_dir, 1);
}

static void gp2_free(struct gp2 *g)
{
	disconnect(g);
	if (g->abilities)
		gp_abilities_list_free(g->abilities);
	if (g->ports)
		gp_port_info_list_free(g->ports);
	if (g->ctx)
		gp_context_unref(g->ctx);
	for (int i = 0; i < 5; i++)
		free(g->settings_store[i]);
	free(g);
}

static void camera_gphoto2_close(struct camera *c)
{
	if (c->priv)
		gp2_free(c->priv);
	c->priv = NULL;
	json_decref(c->scene);
	c->scene = NULL;
}

/* Opens the camera. A camera that is not there is not fatal: -1 with err, and the struct stays
 * set up so that reconnect() can find it later. Configuration errors are -1 too. */
static int camera_gphoto2_open(struct camera *c, const struct sw_config *cfg, struct sw_err *err)
{
	point_home_at(cfg_str(cfg, "daemon.state_dir"));
	struct gp2 *g = SW_NEW(struct gp2);
	c->priv = g;
	snprintf(g->model, sizeof g->model, "%s", cfg_str(cfg, "camera.model"));
	normalise_port(g->port, sizeof g->port, cfg_str(cfg, "camera.port"));
	for (int i = 0; i < 5; i++)
		g->settings[i] = g->settings_store[i] = sw_xstrdup(cfg_str(cfg, setting_keys[i].key));
	g->timeout_ms = cfg_int(cfg, "camera.timeout_ms");
	g->quiet_ms = cfg_int(cfg, "camera.quiet_ms");
	g->busy_retries = cfg_int(cfg, "camera.busy_retries");
	g->sensor_width_mm = cfg_dbl(cfg, "camera.sensor_width_mm");
	snprintf(c->model, sizeof c->model, "%s", *g->model ? g->model : "(autodetect)");

	g->ctx = gp_context_new();
	if (!g->ctx)
		return sw_err_set(err, "out of memory");
	gp_context_set_error_func(g->ctx, on_ctx_error, g);
	gp_context_set_cancel_func(g->ctx, on_ctx_cancel, g);
	int rc = gp_abilities_list_new(&g->abilities);
	if (rc >= GP_OK)
		rc = gp_abilities_list_load(g->abilities, g->ctx);
	if (rc < GP_OK)
		return gp_fail(g, err, rc, "loading libgphoto2's camera drivers");
	rc = gp_port_info_list_new(&g->ports);
	if (rc >= GP_OK)
		rc = gp_port_info_list_load(g->ports);
	if (rc < GP_OK)
		return gp_fail(g, err, rc, "loading libgphoto2's port drivers");

	struct pipe_guard pg;
	guard_begin(&pg);
	rc = connect_camera(c, g, err);
	guard_end(&pg);
	return rc;
}

/* Marks the camera gone after a failure that leaves its state unknown (I/O error, timeout,
 * unplugged): the connection is dropped and reconnect() starts afresh. Returns -1. */
static int lost(struct camera *c, struct gp2 *g)
{
	LOG_W("camera: %s lost; marking it absent", g->found);
	g->cancel_at = 0;
	disconnect_async(g);
	c->state = CAM_ABSENT;
	g->reconnect_failures = 0;
	g->next_reconnect = 0;
	return -1;
}

/* Tries once to connect again; after a failed try the next one waits (250 ms, doubling to
 * 8 s), and calls before then fail at once with the last error. */
static int camera_gphoto2_reconnect(struct camera *c, struct sw_err *err)
{
	struct gp2 *g = c->priv;
	if (!g || !g->ctx)
		return sw_err_set(err, "camera was not set up");
	if (g->cam)
		return 0;
	double now = sw_now();
	if (now < g->next_reconnect)
		return sw_err_set(err, "camera absent (%s); next try in %.1f s",
				  g->last_reconnect_err, g->next_reconnect - now);
	struct pipe_guard pg;
	guard_begin(&pg);
	teardown_join(g);
	int rc = connect_camera(c, g, err);
	guard_end(&pg);
	if (rc == 0) {
		g->reconnect_failures = 0;
		g->next_reconnect = 0;
		return 0;
	}
	long wait = RECONNECT_BACKOFF_MS;
	for (int i = 0; i < g->reconnect_failures && wait < RECONNECT_BACKOFF_MAX_MS; i++)
		wait *= 2;
	if (wait > RECONNECT_BACKOFF_MAX_MS)
		wait = RECONNECT_BACKOFF_MAX_MS;
	g->reconnect_failures++;
	g->next_reconnect = sw_now() + wait / 1000.0;
	snprintf(g->last_reconnect_err, sizeof g->last_reconnect_err, "%s", err ? err->msg : "");
	return -1;
}

/* ---- settings ---------------------------------------------------------------------------- */

/* The number in a setting's text: "1/60" 0.0167, "f/8" 8, "0.0167s", "ISO 400", "8.0". */
static int parse_number(const char *s, double *out)
{
	while (*s && !(*s >= '0' && *s <= '9') && *s != '.')
		s++;
	if (!*s)
		return -1;
	char *end;
	double x = strtod(s, &end);
	if (end == s)
		return -1;
	if (*end == '/') {
		char *e2;
		double d = strtod(end + 1, &e2);
		if (e2 == end + 1 || d == 0)
			return -1;
		x /= d;
		end = e2;
	}
	while (*end == ' ')
		end++;
	if (*end && strcasecmp(end, "s") != 0 && strcasecmp(end, "sec") != 0)
		return -1;
	*out = x;
	return 0;
}

/* The choice of w that means want: the same text, or the same number within 3 %. */
static const char *match_choice(CameraWidget *w, const char *want)
{
	int n = gp_widget_count_choices(w);
	const char *best = NULL;
	double want_x, best_d = 0.03;
	int numeric = parse_number(want, &want_x) == 0 && want_x > 0;
	for (int i = 0; i < n; i++) {
		const char *ch = NULL;
		if (gp_widget_get_choice(w, i, &ch) < GP_OK || !ch)
			continue;
		if (strcasecmp(ch, want) == 0)
			return ch;
		double x;
		if (numeric && parse_number(ch, &x) == 0) {
			double d = fabs(x - want_x) / want_x;
			if (d <= best_d) {
				best_d = d;
				best = ch;
			}
		}
	}
	return best;
}

/* Reads setting NAME's value as text into out; with text_only, only a text, choice or menu
 * setting has one (a mode is a word, not a number or a switch). Returns 0; 1 when the camera has
 * no such setting or it holds no value (err says which); -1 with err (and its code) when
 * libgphoto2 failed. */
static int read_setting(struct gp2 *g, const char *name, int text_only, char *out, size_t size,
			struct sw_err *err)
{
	CameraWidget *w;
	out[0] = '\0';
	int rc = get_widget(g, name, &w);
	if (rc == GP_ERROR_NOT_SUPPORTED || rc == GP_ERROR_BAD_PARAMETERS) {
		g->ctx_msg[0] = '\0';
		sw_err_set(err, "the camera has no %s setting", name);
		return 1;
	}
	if (rc < GP_OK)
		return gp_fail(g, err, rc, name);
	CameraWidgetType t = GP_WIDGET_WINDOW;
	gp_widget_get_type(w, &t);
	int text = t == GP_WIDGET_TEXT || t == GP_WIDGET_RADIO || t == GP_WIDGET_MENU;
	int got = text_only && !text ? -1 : widget_text(w, out, size);
	gp_widget_free(w);
	if (got) {
		sw_err_set(err, "the camera's %s (a %s) holds no value", name, widget_kind(t));
		return 1;
	}
	return 0;
}

/* 1 when the two texts are the same value: the same text, or numbers within 0.1 %. */
static int same_value(const char *a, const char *b)
{
	double x, y;
	if (strcmp(a, b) == 0)
		return 1;
	if (parse_number(a, &x) || parse_number(b, &y))
		return 0;
	return fabs(x - y) <= 0.001 * fmax(fabs(x), fabs(y));
}

/* Applies one exposure setting and reads it back. Returns 0, or -1 with err naming the key (and
 * a code when a libgphoto2 call failed). */
static int apply_setting(struct gp2 *g, int k, struct sw_err *err)
{
	const char *want = g->settings[k];
	const char *key = setting_keys[k].key;
	CameraWidget *w = NULL;
	const char *name = NULL;
	for (int i = 0; setting_keys[k].widgets[i] && !name; i++)
		if (get_widget(g, setting_keys[k].widgets[i], &w) >= GP_OK)
			name = setting_keys[k].widgets[i];
	g->ctx_msg[0] = '\0';
	if (!name)
		return sw_err_set(err, "%s: the camera has no %s setting", key, setting_keys[k].label);
	CameraWidgetType t = GP_WIDGET_WINDOW;
	gp_widget_get_type(w, &t);
	char chosen[128];
	snprintf(chosen, sizeof chosen, "%s", want);
	int rc = GP_OK;
	if (widget_readonly(w)) {
		gp_widget_free(w);
		return sw_err_set(err, "%s: the camera's %s is read-only (a mode dial or lens that fixes it?)", key, name);
	}
	if (t == GP_WIDGET_RADIO || t == GP_WIDGET_MENU) {
		int n = gp_widget_count_choices(w);
		const char *value = n > 0 ? match_choice(w, want) : NULL;
		if (!value) {
			char list[256] = "";
			size_t len = 0;
			for (int i = 0; i < n && len + 2 < sizeof list; i++) {
				const char *ch = NULL;
				if (gp_widget_get_choice(w, i, &ch) >= GP_OK && ch)
					len += (size_t)snprintf(list + len, sizeof list - len, "%s%s", len ? ", " : "", ch);
			}
			gp_widget_free(w);
			if (n <= 0)
				return sw_err_set(err, "%s: the camera's %s offers no values to choose from", key, name);
			return sw_err_set(err, "%s: '%s' is not one of the camera's values (%s)", key, want, list);
		}
		snprintf(chosen, sizeof chosen, "%s", value);
		rc = gp_widget_set_value(w, chosen);
	} else if (t == GP_WIDGET_TEXT) {
		rc = gp_widget_set_value(w, chosen);
	} else if (t == GP_WIDGET_RANGE) {
		double x;
		float lo = 0, hi = 0, step = 0;
		gp_widget_get_range(w, &lo, &hi, &step);
		if (parse_number(want, &x) || x < lo || x > hi) {
			gp_widget_free(w);
			return sw_err_set(err, "%s: '%s' is not a number from %g to %g (the camera's %s is a range)",
					  key, want, (double)lo, (double)hi, name);
		}
		float f = (float)x;
		snprintf(chosen, sizeof chosen, "%g", (double)f);
		rc = gp_widget_set_value(w, &f);
	} else {
		gp_widget_free(w);
		return sw_err_set(err, "%s: the camera's %s is a %s, not a setting that takes a value", key, name,
				  widget_kind(t));
	}
	if (rc >= GP_OK)
		rc = gp_camera_set_single_config(g->cam, name, w, g->ctx);
	gp_widget_free(w);
	if (rc < GP_OK) {
		char what[256];
		snprintf(what, sizeof what, "%s: setting %s to '%s'", key, name, chosen);
		return gp_fail(g, err, rc, what);
	}
	char now[128];
	rc = read_setting(g, name, 0, now, sizeof now, err);
	if (rc)
		return sw_err_prefix(err, "%s: reading back", key);
	if (!same_value(now, chosen))
		return sw_err_set(err, "%s: set '%s' but the camera reports '%s' (a mode dial or lens that does not allow it?)",
				  key, chosen, now);
	LOG_I("camera: %s = %s", name, now);
	return 0;
}

/* 1 when a mode widget's value means manual exposure. */
static int is_manual(const char *mode)
{
	return strcasecmp(mode, "M") == 0 || strcasestr(mode, "manual") != NULL;
}

/* Reads the first of names[] the camera has a value for into out. Returns the name, or NULL
 * when the camera reports none of them. */
static const char *read_first(struct gp2 *g, const char *const *names, int text_only, char *out, size_t size)
{
	for (int i = 0; names[i]; i++) {
		struct sw_err e;
		if (read_setting(g, names[i], text_only, out, size, &e) == 0)
			return names[i];
		LOG_D("camera: %s", e.msg);
	}
	g->ctx_msg[0] = '\0';
	return NULL;
}

/* What the scan records of a camera whose exposure could not be checked: scene key "exposure"
 * = "unchecked" (copied into scan.json), and one warning per connection. */
static void note_exposure(struct camera *c, struct gp2 *g, int have_mode, int have_iso)
{
	json_decref(c->scene);
	c->scene = NULL;
	if (have_mode && have_iso)
		return;
	c->scene = json_pack("{s:s}", "exposure", "unchecked");
	if (g->exposure_warned)
		return;
	g->exposure_warned = 1;
	LOG_W("camera: %s reports %s: the exposure is unchecked (scans record \"exposure\": \"unchecked\"); "
	      "make sure it is in manual mode with a fixed ISO",
	      g->found, !have_mode && !have_iso ? "no exposure program and no ISO" : !have_mode ? "no exposure program" : "no ISO");
}

/* Before a scan: settings applied and read back, the exposure manual (a camera that reports no
 * exposure program or ISO is unchecked, not refused). A camera that stopped answering is marked
 * absent. Returns 0, or -1 with err. */
static int camera_gphoto2_prepare(struct camera *c, struct sw_err *err)
{
	struct gp2 *g = c->priv;
	if (!g->cam) {
		c->state = CAM_ABSENT;
		return sw_err_set(err, "camera is absent");
	}
	struct pipe_guard pg;
	guard_begin(&pg);
	int rc = 0;
	struct sw_err e = { .code = 0 };
	for (int k = 0; k < 5 && !rc; k++)
		if (*g->settings[k])
			rc = apply_setting(g, k, &e);
	if (rc) {
		/* a libgphoto2 call failed (gp_fail sets a code): the camera's state is unknown */
		if (e.code)
			lost(c, g);
		sw_err_set(err, "%s", e.msg);
		guard_end(&pg);
		return -1;
	}
	char mode[128], iso[64];
	const char *mode_name = read_first(g, mode_widgets, 1, mode, sizeof mode);
	const char *iso_name = read_first(g, setting_keys[0].widgets, 0, iso, sizeof iso);
	if (mode_name && !is_manual(mode))
		rc = sw_err_set(err, "the camera is in exposure program '%s', not manual: every frame of a scan needs the same exposure; set the mode dial to M",
				mode);
	else if (iso_name && strcasestr(iso, "auto"))
		rc = sw_err_set(err, "the camera's ISO is '%s': set camera.iso to a fixed value so every frame has the same exposure", iso);
	else
		note_exposure(c, g, mode_name != NULL, iso_name != NULL);
	if (mode_name)
		LOG_D("camera: %s = %s", mode_name, mode);
	g->ctx_msg[0] = '\0';
	guard_end(&pg);
	return rc;
}

/* ---- EXIF -------------------------------------------------------------------------------- */

struct tiff {
	const unsigned char *p;
	size_t n;
	int be;
};

static unsigned t16(const struct tiff *t, size_t o)
{
	if (o + 2 > t->n)
		return 0;
	return t->be ? (unsigned)(t->p[o] << 8 | t->p[o + 1]) : (unsigned)(t->p[o] | t->p[o + 1] << 8);
}

static uint32_t t32(const struct tiff *t, size_t o)
{
	if (o + 4 > t->n)
		return 0;
	return t->be ? (uint32_t)t16(t, o) << 16 | t16(t, o + 2) : t16(t, o) | (uint32_t)t16(t, o + 2) << 16;
}

struct exif_info {
	double focal_mm, exposure_s;
	uint32_t width, height;
};

static double t_rational(const struct tiff *t, size_t entry)
{
	uint32_t off = t32(t, entry + 8);
	uint32_t num = t32(t, off), den = t32(t, off + 4);
	return den ? (double)num / den : 0;
}

static void tiff_ifd(const struct tiff *t, size_t off, struct exif_info *x, int depth)
{
	unsigned n = t16(t, off);
	if (depth > 2 || off == 0 || off + 2 + n * 12u > t->n)
		return;
	for (unsigned i = 0; i < n; i++) {
		size_t e = off + 2 + i * 12u;
		unsigned tag = t16(t, e), type = t16(t, e + 2);
		if (tag == 0x8769)
			tiff_ifd(t, t32(t, e + 8), x, depth + 1);
		else if (tag == 0x920A && type == 5 && !x->focal_mm)
			x->focal_mm = t_rational(t, e);
		else if (tag == 0x829A && type == 5 && !x->exposure_s)
			x->exposure_s = t_rational(t, e);
		else if (tag == 0xA002 && !x->width)
			x->width = type == 3 ? t16(t, e + 8) : t32(t, e + 8);
		else if (tag == 0xA003 && !x->height)
			x->height = type == 3 ? t16(t, e + 8) : t32(t, e + 8);
	}
}

static void parse_tiff(const unsigned char *p, size_t n, struct exif_info *x)
{
	if (n < 8)
		return;
	struct tiff t = { p, n, p[0] == 'M' };
	if (!((p[0] == 'I' && p[1] == 'I') || (p[0] == 'M' && p[1] == 'M')) || t16(&t, 2) != 42)
		return;
	tiff_ifd(&t, t32(&t, 4), x, 0);
}

/* EXIF of a JPEG (APP1), a PNG (eXIf chunk) or a TIFF-based RAW (CR2, NEF, ARW, DNG). */
static void read_exif(const unsigned char *p, size_t n, struct exif_info *x)
{
	if (n > 4 && p[0] == 0xff && p[1] == 0xd8) {
		size_t o = 2;
		while (o + 4 <= n && p[o] == 0xff) {
			unsigned marker = p[o + 1];
			size_t len = (size_t)p[o + 2] << 8 | p[o + 3];
			if (marker == 0xda || marker == 0xd9 || len < 2)
				break;
			if (marker == 0xe1 && len >= 8 && o + 2 + len <= n && memcmp(p + o + 4, "Exif\0\0", 6) == 0) {
				parse_tiff(p + o + 10, len - 8, x);
				return;
			}
			o += 2 + len;
		}
	} else if (n > 8 && memcmp(p, "\x89PNG\r\n\x1a\n", 8) == 0) {
		size_t o = 8;
		while (o + 12 <= n) {
			size_t len = (size_t)p[o] << 24 | p[o + 1] << 16 | p[o + 2] << 8 | p[o + 3];
			if (len > n - o - 12)
				break;
			if (!x->width && memcmp(p + o + 4, "IHDR", 4) == 0 && len >= 8)
				x->width = (uint32_t)p[o + 8] << 24 | p[o + 9] << 16 | p[o + 10] << 8 | p[o + 11];
			if (memcmp(p + o + 4, "eXIf", 4) == 0) {
				parse_tiff(p + o + 8, len, x);
				return;
			}
			o += 12 + len;
		}
	} else {
		parse_tiff(p, n, x);
	}
}

/* A frame file's size in pixels: a PNG's IHDR, a JPEG's start of frame, else the EXIF
 * pixel dimensions (a TIFF-based RAW). 0 when it cannot tell. */
static int file_dims(const unsigned char *p, size_t n, int *w, int *h)
{
	*w = *h = 0;
	if (n >= 24 && memcmp(p, "\x89PNG\r\n\x1a\n", 8) == 0 && memcmp(p + 12, "IHDR", 4) == 0) {
		*w = (int)((uint32_t)p[16] << 24 | p[17] << 16 | p[18] << 8 | p[19]);
		*h = (int)((uint32_t)p[20] << 24 | p[21] << 16 | p[22] << 8 | p[23]);
	} else if (n > 4 && p[0] == 0xff && p[1] == 0xd8) {
		size_t o = 2;
		while (o + 9 <= n && p[o] == 0xff) {
			unsigned m = p[o + 1];
			size_t len = (size_t)p[o + 2] << 8 | p[o + 3];
			if (m >= 0xc0 && m <= 0xcf && m != 0xc4 && m != 0xc8 && m != 0xcc) {
				*h = p[o + 5] << 8 | p[o + 6];
				*w = p[o + 7] << 8 | p[o + 8];
				break;
			}
			if (m == 0xda || m == 0xd9 || len < 2)
				break;
			o += 2 + len;
		}
	} else {
		struct exif_info x = { 0 };
		read_exif(p, n, &x);
		*w = (int)x.width;
		*h = (int)x.height;
	}
	if (*w <= 0 || *h <= 0)
		*w = *h = 0;
	return *w > 0;
}

/* The scan's color from one file: RAW and 16-bit PNG/TIFF are linear, JPEG and 8-bit PNG sRGB.
 * NULL when it cannot tell. */
static const char *file_color(const struct cam_file *f)
{
	const unsigned char *p = f->data;
	if (f->size > 25 && memcmp(p, "\x89PNG\r\n\x1a\n", 8) == 0)
		return p[24] == 16 ? "linear" : "srgb";
	if (f->size > 2 && p[0] == 0xff && p[1] == 0xd8)
		return "srgb";
	if (strstr(f->mime, "jpeg"))
		return "srgb";
	if (strncmp(f->mime, "image/x-", 8) == 0 || strstr(f->mime, "dng") || strstr(f->mime, "raw"))
		return "linear";
	const char *dot = strrchr(f->name, '.');
	static const char *const raws[] = { ".cr2", ".cr3", ".nef", ".arw", ".dng", ".raf", ".orf", ".rw2", ".pef", NULL };
	for (int i = 0; dot && raws[i]; i++)
		if (strcasecmp(dot, raws[i]) == 0)
			return "linear";
	return NULL;
}

/* ---- capture ----------------------------------------------------------------------------- */

/* A download into the shot's sink: libgphoto2 hands each chunk it receives to write(), which
 * puts it at the running offset of the flow and tells the readers. */
struct stream {
	struct sw_flow *fl;
	size_t got;
	int overflow;    /* the camera sent more than it announced: refused */
};

static int stream_write(void *priv, unsigned char *data, uint64_t *len)
{
	struct stream *s = priv;
	if (s->overflow || *len > s->fl->cap - s->got) {
		s->overflow = 1;
		*len = 0;
		return GP_ERROR_CORRUPTED_DATA;
	}
	memcpy(s->fl->data + s->got, data, (size_t)*len);
	s->got += (size_t)*len;
	sw_flow_arrived(s->fl, s->got);
	return GP_OK;
}

static int stream_size(void *priv, uint64_t *size)
{
	*size = ((struct stream *)priv)->got;
	return GP_OK;
}

static int stream_read(void *priv, unsigned char *data, uint64_t *len)
{
	(void)priv;
	(void)data;
	*len = 0;
	return GP_ERROR_NOT_SUPPORTED;
}

static CameraFileHandler stream_handler = { stream_size, stream_read, stream_write };

/* The file's size and MIME type as the camera announces them. 1 when the size is known (and
 * not 0), 0 when not: then the file downloads as usual. */
static int announced(struct gp2 *g, const CameraFilePath *path, size_t *size, char *mime, size_t msize)
{
	CameraFileInfo info;
	memset(&info, 0, sizeof info);
	if (gp_camera_file_get_info(g->cam, path->folder, path->name, &info, g->ctx) < GP_OK) {
		g->ctx_msg[0] = '\0';
		return 0;
	}
	if (!(info.file.fields & GP_FILE_INFO_SIZE) || info.file.size == 0 || info.file.size > SIZE_MAX)
		return 0;
	*size = (size_t)info.file.size;
	info.file.type[sizeof info.file.type - 1] = '\0';
	int typed = (info.file.fields & GP_FILE_INFO_TYPE) && info.file.type[0];
	snprintf(mime, msize, "%s", typed ? info.file.type : GP_MIME_UNKNOWN);
	return 1;
}

/* Downloads FOLDER/NAME into cf through the sink's flow. Returns 0, 1 when the file was not
 * streamed (size unknown, or the sink declined: nothing done), or -1 with err (the flow ended
 * failed, cf untouched). */
static int fetch_streamed(struct gp2 *g, const CameraFilePath *path, struct cam_sink *sink, int index,
			  struct cam_file *cf, const char *what, struct sw_err *err)
{
	size_t size;
	char mime[64];
	if (!announced(g, path, &size, mime, sizeof mime))
		return 1;
	struct stream s = { .fl = sink->begin(sink, index, path->name, mime, size) };
	if (!s.fl)
		return 1;
	CameraFile *f;
	int rc = gp_file_new_from_handler(&f, &stream_handler, &s);
	if (rc < GP_OK) {
		sw_flow_end(s.fl, 0);
		return gp_fail(g, err, rc, "gp_file_new_from_handler");
	}
	rc = gp_camera_file_get(g->cam, path->folder, path->name, GP_FILE_TYPE_NORMAL, f, g->ctx);
	const char *got_mime = NULL;
	if (rc >= GP_OK && gp_file_get_mime_type(f, &got_mime) >= GP_OK && got_mime && *got_mime)
		snprintf(mime, sizeof mime, "%s", got_mime); /* what the usual path gives */
	gp_file_unref(f);
	if (s.overflow) {
		sw_flow_end(s.fl, 0);
		g->ctx_msg[0] = '\0';
		sw_err_set(err, "%s: the camera sent more than the %zu bytes it announced", what, size);
		if (err)
			err->code = GP_ERROR_CORRUPTED_DATA;
		return -1;
	}
	if (rc < GP_OK) {
		sw_flow_end(s.fl, 0);
		return gp_fail(g, err, rc, what);
	}
	sw_flow_end(s.fl, 1);
	cf->data = s.fl->data; /* lent: the sink's to free */
	cf->flow = s.fl;
	cf->size = s.got;
	snprintf(cf->name, sizeof cf->name, "%s", path->name);
	snprintf(cf->mime, sizeof cf->mime, "%s", mime);
	return 0;
}

/* Downloads FOLDER/NAME into cf in one piece (cf NULL: downloaded and dropped). Returns 0, or
 * -1 with err. */
static int fetch_whole(struct gp2 *g, const CameraFilePath *path, struct cam_file *cf, const char *what,
		       struct sw_err *err)
{
	CameraFile *f;
	int rc = gp_file_new(&f);
	if (rc < GP_OK)
		return gp_fail(g, err, rc, "gp_file_new");
	rc = gp_camera_file_get(g->cam, path->folder, path->name, GP_FILE_TYPE_NORMAL, f, g->ctx);
	if (rc < GP_OK) {
		gp_file_unref(f);
		return gp_fail(g, err, rc, what);
	}
	const char *data = NULL;
	unsigned long size = 0;
	const char *mime = NULL;
	rc = gp_file_get_data_and_size(f, &data, &size);
	if (rc < GP_OK || (!data && size)) {
		gp_file_unref(f);
		return rc < GP_OK ? gp_fail(g, err, rc, what) : sw_err_set(err, "%s: the camera gave no data", what);
	}
	if (gp_file_get_mime_type(f, &mime) < GP_OK || (mime && !*mime))
		mime = NULL;
	if (cf) {
		cf->data = sw_try_malloc_array(size ? size : 1, 1);
		if (!cf->data) {
			gp_file_unref(f);
			return sw_err_set(err, "%s: out of memory for %lu bytes", what, size);
		}
		memcpy(cf->data, data, size);
		cf->size = size;
		snprintf(cf->name, sizeof cf->name, "%s", path->name);
		snprintf(cf->mime, sizeof cf->mime, "%s", mime ? mime : "application/octet-stream");
	}
	gp_file_unref(f);
	return 0;
}

/* Downloads FOLDER/NAME into out (when there is room; through the sink when it takes the
 * file), then deletes it on the camera. Returns 0, or -1 with err. */
static int fetch_file(struct gp2 *g, const CameraFilePath *path, struct cam_sink *sink, struct cam_capture *out,
		      struct sw_err *err)
{
	char what[320];
	snprintf(what, sizeof what, "downloading %s/%s", path->folder, path->name);
	struct cam_file *cf = NULL;
	if (out->nfiles < CAM_FILES_MAX)
		cf = &out->files[out->nfiles];
	else
		LOG_W("camera: more than %d files in one capture; dropping %s", CAM_FILES_MAX, path->name);
	int rc = cf && sink ? fetch_streamed(g, path, sink, out->nfiles, cf, what, err) : 1;
	if (rc > 0)
		rc = fetch_whole(g, path, cf, what, err);
	if (rc)
		return -1;
	if (cf)
		out->nfiles++;
	rc = gp_camera_file_delete(g->cam, path->folder, path->name, g->ctx);
	if (rc < GP_OK) {
		snprintf(what, sizeof what, "deleting %s/%s on the camera", path->folder, path->name);
		return gp_fail(g, err, rc, what);
	}
	return 0;
}

/* Fires the shutter, retrying Device Busy with backoff. Returns 0, 1 when the camera stayed
 * busy (err set, still there), or -1 with err. */
static int trigger(struct gp2 *g, double deadline, struct sw_err *err)
{
	long backoff = BUSY_BACKOFF_MS;
	for (long tries = 0;; tries++) {
		int rc = gp_camera_trigger_capture(g->cam, g->ctx);
		if (rc >= GP_OK)
			return 0;
		if (rc != GP_ERROR_CAMERA_BUSY)
			return gp_fail(g, err, rc, "firing the shutter");
		if (tries >= g->busy_retries || sw_now() + backoff / 1000.0 > deadline) {
			sw_err_set(err, "camera stayed busy: %ld retries over %.1f s (camera.busy_retries)",
				   tries, sw_now() - (deadline - g->timeout_ms / 1000.0));
			if (err)
				err->code = GP_ERROR_CAMERA_BUSY;
			g->ctx_msg[0] = '\0';
			return 1;
		}
		LOG_I("camera: busy; retry %ld of %ld in %ld ms", tries + 1, g->busy_retries, backoff);
		sleep_ms(backoff);
		backoff = backoff * 2 > BUSY_BACKOFF_MAX_MS ? BUSY_BACKOFF_MAX_MS : backoff * 2;
	}
}

/* Collects the files of one capture: every FILE_ADDED until CAPTURE_COMPLETE (and the events
 * already queued behind it), or camera.quiet_ms after the last file, within the deadline. */
static int collect(struct gp2 *g, double deadline, struct cam_sink *sink, struct cam_capture *out,
		   struct sw_err *err)
{
	double last_file = 0, completed = 0;
	for (;;) {
		double now = sw_now();
		double until = deadline;
		if (completed)
			until = completed + (out->nfiles ? DRAIN_MS / 1000.0 : g->quiet_ms / 1000.0);
		else if (out->nfiles)
			until = last_file + g->quiet_ms / 1000.0;
		if (until > deadline)
			until = deadline;
		if (now >= until) {
			if (out->nfiles)
				return 0;
			if (completed)
				return sw_err_set(err, "the camera completed the capture but announced no file");
			return sw_err_set(err, "no picture from the camera within %ld ms (camera.timeout_ms)", g->timeout_ms);
		}
		int wait = (int)((until - now) * 1000.0) + 1;
		CameraEventType type;
		void *data = NULL;
		int rc = gp_camera_wait_for_event(g->cam, wait, &type, &data, g->ctx);
		if (rc < GP_OK)
			return gp_fail(g, err, rc, "waiting for the capture");
		switch (type) {
		case GP_EVENT_FILE_ADDED:
			if (!data) { /* a file announced without its path: nothing to fetch */
				LOG_W("camera: the camera announced a file without naming it; ignored");
				break;
			}
			rc = fetch_file(g, data, sink, out, err);
			free(data);
			if (rc)
				return -1;
			last_file = sw_now();
			break;
		case GP_EVENT_CAPTURE_COMPLETE:
			if (!completed)
				completed = sw_now();
			break;
		case GP_EVENT_TIMEOUT:
			if (completed && out->nfiles)
				return 0;
			break;
		default:
			free(data);
			break;
		}
	}
}

static int camera_gphoto2_capture(struct camera *c, const struct cam_shot *shot, struct cam_capture *out,
				  struct sw_err *err)
{
	struct gp2 *g = c->priv;
	if (!g->cam) {
		c->state = CAM_ABSENT;
		return sw_err_set(err, "camera is absent");
	}
	struct pipe_guard pg;
	guard_begin(&pg);
	double t0 = sw_now();
	double deadline = t0 + g->timeout_ms / 1000.0;
	g->cancel_at = deadline + 1.0; /* a stuck transfer is cancelled a little past the deadline */
	g->ctx_msg[0] = '\0';
	c->state = CAM_BUSY;
	int rc = trigger(g, deadline, err);
	if (rc == 0)
		rc = collect(g, deadline, shot->sink, out, err);
	g->cancel_at = 0;
	if (rc > 0) {
		c->state = CAM_READY;  /* busy to the end, but there */
		rc = -1;
	} else if (rc < 0) {
		sw_err_prefix(err, "capture %d", shot->index);
		lost(c, g);
	} else {
		c->state = CAM_READY;
		struct exif_info x = { 0 };
		for (int i = 0; i < out->nfiles && !x.focal_mm; i++)
			read_exif(out->files[i].data, out->files[i].size, &x);
		out->focal_mm = x.focal_mm;
		out->exposure_s = x.exposure_s;
		const char *color = NULL;
		for (int i = 0; i < out->nfiles; i++) {
			const char *fc = file_color(&out->files[i]);
			if (fc && (!color || strcmp(fc, "linear") == 0))
				color = fc;
		}
		double focal_px = 0;
		if (x.focal_mm > 0 && g->sensor_width_mm > 0 && x.width > 0)
			focal_px = x.focal_mm / g->sensor_width_mm * x.width;
		out->focal_px = focal_px;
		snprintf(out->color, sizeof out->color, "%s", color ? color : "");
		/* the frame's size and the shot's bytes, for the next pre-flight's free-space check */
		double bytes = 0;
		int fw = 0, fh = 0;
		for (int i = 0; i < out->nfiles; i++) {
			bytes += (double)out->files[i].size;
			if (!fw)
				file_dims(out->files[i].data, out->files[i].size, &fw, &fh);
		}
		if (fw) {
			g->last_w = fw;
			g->last_h = fh;
			g->last_bytes = bytes;
		}
		LOG_D("camera: capture %d: %d file(s) in %.0f ms, color %s, focal %.1f mm (%.1f px)",
		      shot->index, out->nfiles, (sw_now() - t0) * 1000.0, color ? color : "?",
		      x.focal_mm, focal_px);
	}
	guard_end(&pg);
	return rc;
}

/* Live view: libgphoto2's capture preview (the viewfinder image; no shutter, nothing stored). */
static int camera_gphoto2_preview(struct camera *c, struct cam_file *out, struct sw_err *err)
{
	struct gp2 *g = c->priv;
	if (!g->cam) {
		c->state = CAM_ABSENT;
		return sw_err_set(err, "camera is absent");
	}
	CameraFile *f;
	int rc = gp_file_new(&f);
	if (rc < GP_OK)
		return gp_fail(g, err, rc, "gp_file_new");
	g->cancel_at = sw_now() + g->timeout_ms / 1000.0;
	rc = gp_camera_capture_preview(g->cam, f, g->ctx);
	g->cancel_at = 0;
	if (rc == GP_ERROR_NOT_SUPPORTED) {
		gp_file_unref(f);
		sw_err_set(err, "%s has none through libgphoto2 (its capture preview is not supported%s%s)",
			   g->found, g->ctx_msg[0] ? ": " : "", g->ctx_msg);
		g->ctx_msg[0] = '\0';
		return -1;
	}
	if (rc < GP_OK) {
		gp_file_unref(f);
		return gp_fail(g, err, rc, "live view (capture preview)");
	}
	const char *data = NULL, *mime = NULL;
	unsigned long size = 0;
	rc = gp_file_get_data_and_size(f, &data, &size);
	if (rc < GP_OK || !data || !size) {
		gp_file_unref(f);
		return rc < GP_OK ? gp_fail(g, err, rc, "live view") : sw_err_set(err, "live view: the camera gave no image");
	}
	out->data = malloc(size);
	if (!out->data) {
		gp_file_unref(f);
		return sw_err_set(err, "live view: out of memory for %lu bytes", size);
	}
	memcpy(out->data, data, size);
	out->size = size;
	if (gp_file_get_mime_type(f, &mime) < GP_OK || !mime || !*mime)
		mime = "image/jpeg";
	snprintf(out->mime, sizeof out->mime, "%s", mime);
	snprintf(out->name, sizeof out->name, "preview.jpg");
	gp_file_unref(f);
	return 0;
}

/* The frames a shot brings, for the free-space pre-flight: their size from the camera's
 * "imagesize" setting when it reads WIDTHxHEIGHT (PTP's ImageSize, e.g. a Nikon's
 * "6016x4016"), with the last capture's bytes when that capture was of that size; else the
 * last capture's size and bytes since the camera connected; else an error saying why not
 * (no such setting, or one that names sizes as words, like Sony's and Canon's "Large"). */
static int camera_gphoto2_frame_info(struct camera *c, struct cam_frame_info *fi, struct sw_err *err)
{
	struct gp2 *g = c->priv;
	memset(fi, 0, sizeof *fi);
	if (!g->cam)
		return sw_err_set(err, "camera is absent");
	struct pipe_guard pg;
	guard_begin(&pg);
	char v[64], why[300];
	struct sw_err e = { { 0 }, 0 };
	int rc = read_setting(g, "imagesize", 1, v, sizeof v, &e), w = 0, h = 0;
	char tail = 0;
	g->ctx_msg[0] = '\0';
	guard_end(&pg);
	if (rc == 0 && sscanf(v, "%dx%d%c", &w, &h, &tail) == 2 && w > 0 && h > 0) {
		fi->w = w;
		fi->h = h;
		fi->file_bytes = g->last_w == w && g->last_h == h ? g->last_bytes : 0;
		return 0;
	}
	if (rc == 0)
		snprintf(why, sizeof why, "the camera's imagesize is \"%s\", not WIDTHxHEIGHT", v);
	else
		snprintf(why, sizeof why, "%s", e.msg);
	if (g->last_w) {
		fi->w = g->last_w;
		fi->h = g->last_h;
		fi->file_bytes = g->last_bytes;
		LOG_D("camera: %s: the frames' size from the last capture, %dx%d", why, fi->w, fi->h);
		return 0;
	}
	return sw_err_set(err, "%s, and nothing was captured since it connected: its frames' size is not known "
			  "(it is after the first capture)", why);
}

const struct camera_ops camera_gphoto2_ops = {
	.preview = camera_gphoto2_preview,
	.frame_info = camera_gphoto2_frame_info,
	.name = "gphoto2",
	.open = camera_gphoto2_open,
	.prepare = camera_gphoto2_prepare,
	.capture = camera_gphoto2_capture,
	.reconnect = camera_gphoto2_reconnect,
	.close = camera_gphoto2_close,
};
