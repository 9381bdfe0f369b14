/* fuzz_proto.c: libFuzzer target for swatchd's socket protocol: the input is what a client
 * sends, framed into lines by the server's own code (line limit, discarding, CR, a last
 * line without newline at end of input), parsed by proto_parse and dispatched to the real
 * command handlers over a minimal daemon context: mock lights, a camera that failed to open
 * (so scan and calibrate are refused without starting a worker), a scan.dir holding a
 * complete scan, a broken one and a stray file. Replies go to a socketpair that is drained.
 * The daemon's sources are included so that static framing code is reached. */
#include "../../daemon/server.c"
#include "../../daemon/loop.c"
#include "../../daemon/jobs.c"
#include "../../daemon/control.c"
#include "../../daemon/protocol.c"
#include "../../daemon/library.c"
#include "../../daemon/resolve.c"

#include <ftw.h>
#include <stdint.h>

static struct swatchd D;
static char tmpdir[] = "/tmp/fuzz-proto.XXXXXX";

static int rm_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	(void)st;
	(void)flag;
	(void)ftw;
	return remove(path);
}

static void cleanup(void)
{
	nftw(tmpdir, rm_one, 16, FTW_DEPTH | FTW_PHYS);
}

static void put(const char *rel, const char *text)
{
	char path[PATH_MAX];
	struct sw_err err;
	snprintf(path, sizeof path, "%s/%s", tmpdir, rel);
	char dir[PATH_MAX];
	snprintf(dir, sizeof dir, "%s", path);
	*strrchr(dir, '/') = '\0';
	if (sw_mkdir_p(dir, 0755, &err) || sw_write_file_atomic(path, text, strlen(text), &err)) {
		fprintf(stderr, "fuzz_proto: %s\n", err.msg);
		abort();
	}
}

static void set(const char *kv)
{
	struct sw_err err;
	if (cfg_override(D.cfg, kv, &err)) {
		fprintf(stderr, "fuzz_proto: %s\n", err.msg);
		abort();
	}
}

static void settle(void);

static void init(void)
{
	struct sw_err err = { 0 };
	/* The journal, not stderr: each refused scan logs the camera's error again. */
	sw_log_init(SW_LOG_JOURNAL, SW_LOG_ERROR, "fuzz_proto");
	if (!mkdtemp(tmpdir))
		abort();
	atexit(cleanup);
	put("scans/2026-01-01T00-00-00-linen/scan.json",
	    "{\"format\": \"swatch-scan/1\", \"id\": \"2026-01-01T00-00-00-linen\", \"status\": \"done\","
	    " \"kind\": \"scan\", \"label\": \"linen\", \"frames\": [{\"role\": \"light\", \"light\": 0,"
	    " \"file\": \"frames/light-0.png\"}]}");
	put("scans/2026-01-01T00-00-00-linen/material/albedo.png", "x");
	put("scans/2026-01-01T00-00-00-linen/material/material.json", "{}");
	put("scans/broken/scan.json", "{\"status\": ");
	put("scans/stray", "not a scan");
	put("outside/scan.json", "{\"status\": \"secret\"}");
	D.cfg = cfg_new();
	char kv[PATH_MAX + 64];
	snprintf(kv, sizeof kv, "scan.dir=%s/scans", tmpdir);
	set(kv);
	snprintf(kv, sizeof kv, "daemon.state_dir=%s/state", tmpdir);
	set(kv);
	snprintf(kv, sizeof kv, "socket.path=%s/sock", tmpdir);
	set(kv);
	set("socket.max_line=1024"); /* long lines reachable within -max_len */
	set("camera.replay=");       /* the camera fails to open: scans are refused */
	D.loop = loop_new(&err);
	D.jobs = D.loop ? jobs_new(D.loop, &err) : NULL;
	D.srv = D.loop ? server_new(D.loop, D.cfg, protocol_line, &D, &err) : NULL;
	if (!D.srv) {
		fprintf(stderr, "fuzz_proto: %s\n", err.msg);
		abort();
	}
	D.started = time(NULL);
	control_rig_open(&D);
	settle();
	if (!D.lights_st.ok || D.camera_st.ok) {
		fprintf(stderr, "fuzz_proto: the context needs mock lights and no camera\n");
		abort();
	}
}

static void stop_soon(struct loop *l, void *user)
{
	(void)user;
	loop_stop(l);
}

/* Runs the loop until no rig task (opening, manual lights: on a worker), no re-solve and no
 * queued request is left, so each input's replies all come back and the next input starts
 * from a free rig. */
static void settle(void)
{
	struct sw_err err;
	for (int i = 0; i < 5000 && (D.task || D.pending || D.resolve); i++) {
		loop_timer(D.loop, 0.001, stop_soon, NULL);
		if (loop_run(D.loop, &err))
			abort();
	}
	if (D.task || D.pending || D.resolve)
		abort();
}

static void drain_peer(int fd)
{
	char buf[65536];
	while (recv(fd, buf, sizeof buf, MSG_DONTWAIT) > 0)
		;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (!D.srv)
		init();
	int sv[2];
	if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0, sv) < 0)
		abort();
	struct server *s = D.srv;
	struct client *c = SW_NEW(struct client);
	c->srv = s;
	c->fd = sv[0];
	c->serial = ++s->serial;
	c->pid = getpid();
	c->next = s->clients;
	if (s->clients)
		s->clients->prev = c;
	s->clients = c;
	s->nclients++;
	c->incap = s->max_line + 2;
	c->in = sw_xrealloc_array(NULL, c->incap, 1);
	/* Arrives in reads of at most 700 bytes (any split point must frame the same). */
	size_t off = 0;
	while (off < size && !c->dead) {
		size_t n = size - off;
		size_t room = c->incap - c->inlen - 1;
		if (n > room)
			n = room;
		if (n > 700)
			n = 700;
		memcpy(c->in + c->inlen, data + off, n);
		c->inlen += n;
		off += n;
		/* A turn serves a bounded number of lines; the server's backlog timer gives the
		 * next turns. */
		while (process_input(c) && !c->dead)
			drain_peer(sv[1]);
		drain_peer(sv[1]);
	}
	/* End of input: a last line without a newline still counts (as in on_client). */
	if (!c->dead && c->inlen && !c->discarding) {
		c->in[c->inlen++] = '\n';
		while (process_input(c) && !c->dead)
			drain_peer(sv[1]);
	}
	settle();
	drain_peer(sv[1]);
	/* Anything left for another client: lights the input switched on are switched off. */
	struct sw_err err;
	if (D.lights.state)
		lights_all_off(&D.lights, &err);
	client_drop(c, "end of input");
	reap(s->loop, s);
	close(sv[1]);
	return 0;
}
