/* vcam.c: a virtual PTP/IP camera on 127.0.0.1 that libgphoto2's ptp2 driver talks to. It
 * serves the frames of a swatch scan folder (scan.json) as captured images, one per
 * InitiateCapture, in the order the sequencer shoots them, and injects faults on request
 * (dropped connections, Device Busy, stalls) so the gphoto2 backend is tested against the real
 * library; GetObject's data can be paced like a camera's link and cut halfway. A personality
 * (--personality) shapes its DeviceInfo and device properties like a Canon EOS, a Nikon, a Sony
 * or a bare PTP camera, so that libgphoto2's ptp2 driver builds that camera's settings; the
 * properties can be made odd (no enumeration, a range, no choices, read-only); the Sony one
 * answers libgphoto2's capture preview (its live-view object). Written from the
 * PTP (ISO 15740) and PTP/IP (CIPA DC-005) layouts; one client at a time, single-threaded,
 * poll(2) driven. Run with --help for the flags. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <arpa/inet.h>
#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

/* ---- protocol constants ---------------------------------------------------------------- */

enum {
	PIP_INIT_CMD_REQ = 1, PIP_INIT_CMD_ACK = 2, PIP_INIT_EVT_REQ = 3, PIP_INIT_EVT_ACK = 4,
	PIP_INIT_FAIL = 5, PIP_CMD_REQ = 6, PIP_CMD_RESP = 7, PIP_EVENT = 8, PIP_START_DATA = 9,
	PIP_DATA = 10, PIP_CANCEL = 11, PIP_END_DATA = 12, PIP_PROBE_REQ = 13, PIP_PROBE_RESP = 14,
};

enum {
	OC_GetDeviceInfo = 0x1001, OC_OpenSession = 0x1002, OC_CloseSession = 0x1003,
	OC_GetStorageIDs = 0x1004, OC_GetStorageInfo = 0x1005, OC_GetNumObjects = 0x1006,
	OC_GetObjectHandles = 0x1007, OC_GetObjectInfo = 0x1008, OC_GetObject = 0x1009,
	OC_GetThumb = 0x100A, OC_DeleteObject = 0x100B, OC_InitiateCapture = 0x100E,
	OC_GetDevicePropDesc = 0x1014, OC_GetDevicePropValue = 0x1015,
	OC_SetDevicePropValue = 0x1016, OC_GetPartialObject = 0x101B,
};

enum {
	RC_OK = 0x2001, RC_GeneralError = 0x2002, RC_SessionNotOpen = 0x2003,
	RC_OperationNotSupported = 0x2005, RC_InvalidStorageID = 0x2008,
	RC_InvalidObjectHandle = 0x2009, RC_DevicePropNotSupported = 0x200A,
	RC_NoThumbnailPresent = 0x2010, RC_DeviceBusy = 0x2019,
	RC_InvalidDevicePropFormat = 0x201B, RC_InvalidDevicePropValue = 0x201C,
	RC_SessionAlreadyOpen = 0x201E, RC_AccessDenied = 0x200F,
};

enum { EC_ObjectAdded = 0x4002, EC_DevicePropChanged = 0x4006, EC_CaptureComplete = 0x400D };

enum {
	OFC_Undefined = 0x3000, OFC_JPEG = 0x3801, OFC_TIFF = 0x380D, OFC_PNG = 0x380B,
	OFC_DNG = 0x3811,
};

enum { DTC_UINT16 = 0x0004, DTC_UINT32 = 0x0006, DTC_STR = 0xFFFF };

enum {
	DPC_ImageSize = 0x5003, DPC_WhiteBalance = 0x5005, DPC_FNumber = 0x5007, DPC_ExposureTime = 0x500D,
	DPC_ExposureProgramMode = 0x500E, DPC_ExposureIndex = 0x500F,
	/* Canon EOS */
	DPC_CANON_EOS_Aperture = 0xD101, DPC_CANON_EOS_ShutterSpeed = 0xD102,
	DPC_CANON_EOS_ISOSpeed = 0xD103, DPC_CANON_EOS_AutoExposureMode = 0xD105,
	/* Sony */
	DPC_SONY_ShutterSpeed = 0xD20D, DPC_SONY_ISO = 0xD21E,
	DPC_SONY_StillImageStoreDestination = 0xD222,
};

/* DeviceInfo's VendorExtensionID */
enum { VENDOR_NONE = 0, VENDOR_MICROSOFT = 6, VENDOR_NIKON = 0x0A, VENDOR_SONY = 0x11 };

/* A device property's form: an enumeration (the usual), none (any value), a range */
enum { FORM_NONE = 0, FORM_RANGE = 1, FORM_ENUM = 2 };

#define STORAGE_ID 0x00010001u
#define MAX_OBJS 64
#define MAX_PENDING 4
#define CHUNK 65536

/* ---- state ----------------------------------------------------------------------------- */

struct frame {
	char path[4096];
	unsigned char *data;
	size_t size;
	unsigned char *jpeg;  /* a light frame as a JPEG (the file, or a JPEG in its "also"), or NULL */
	size_t jpeg_size;
};

/* Sony's live-view object: GetObjectInfo, then GetObject of this handle gives the frame */
#define SONY_LIVEVIEW 0xffffc002u

struct obj {
	int live;
	uint32_t handle;
	char name[64];
	uint16_t format;
	const unsigned char *data; /* points into a frame or the pair buffer */
	size_t size;
	uint32_t width, height, depth;
};

struct prop {
	uint16_t code;
	uint16_t type;
	uint32_t def, cur;
	int n;
	uint32_t choices[16];
	int form;            /* FORM_ENUM with n choices; FORM_RANGE from choices[0] to [n-1] */
	int readonly;        /* GetSet 0: the camera does not take a new value */
	int iso;             /* the personality's ISO property (--iso-form applies) */
	char strs[4][32];    /* DTC_STR: the values; def, cur and choices index them */
};

/* What DeviceInfo says the camera is; libgphoto2 picks its vendor's settings from it. */
struct personality {
	const char *name;
	uint32_t vendor_ext;
	uint16_t vendor_ver;
	const char *vendor_desc;
	const char *manufacturer, *model;
};

static const struct personality personalities[] = {
	{ "vcam", VENDOR_NONE, 0, "", "swatch", "vcam" },
	/* an EOS over Wi-Fi says MTP; libgphoto2 makes it Canon from the manufacturer */
	{ "canon", VENDOR_MICROSOFT, 100, "microsoft.com: 1.0; canon.com: 1.0;", "Canon Inc.", "Canon EOS 6D Mark II" },
	{ "nikon", VENDOR_NIKON, 100, "microsoft.com: 1.0;", "Nikon Corporation", "D750" },
	{ "sony", VENDOR_SONY, 100, "sony.net/SEN_PRXUPNP: 1.0;", "Sony Corporation", "ILCE-7M3" },
	{ "bare", VENDOR_NONE, 0, "", "Generic", "PTP Camera" },
};

struct vcam {
	/* options */
	int port;
	const char *scan;
	long drop_at, stall_at, hang_at;
	long busy;
	long latency_ms;
	const char *pair;    /* NULL, "jpeg" or "dng" */
	double object_rate;  /* GetObject's data in MB/s; 0 as fast as the socket takes it */
	long drop_in_object; /* GetObject request (from 0) cut halfway through its data, or -1 */
	long announce_delta; /* GetObjectInfo's size is the object's plus this (may be negative) */
	int no_complete;     /* never send CaptureComplete (files only) */
	int no_file;         /* CaptureComplete without any ObjectAdded */
	long object_format;  /* the format code every object is announced with, or -1 */
	const struct personality *pers;
	int verbose;

	int lfd;
	int pending[MAX_PENDING]; /* accepted, not yet identified */
	int cfd, efd;
	uint32_t conn_id;
	int session;
	int hung;            /* this command connection no longer answers */

	struct frame *frames;
	int nframes;
	long frame_pos;      /* next frame to serve, restarts with each session */
	long captures;       /* accepted InitiateCapture requests since start */
	long busy_left;
	long getobjects;     /* GetObject requests since start */
	long previews;       /* live-view frames given */
	long preview_at;     /* the frame the next live-view frame is looked for from */
	uint32_t image_w, image_h; /* --image-size: the ImageSize said, 0: the frames' */

	struct obj objs[MAX_OBJS];
	uint32_t next_handle;
	unsigned char *pair_buf;
	size_t pair_size;

	/* events queued for the event connection */
	struct { double due; uint16_t code; uint32_t param; int nparam; uint32_t tid; } q[16];
	int nq;

	/* a host-to-device data phase under way */
	int dp_active;
	uint16_t dp_code;
	uint32_t dp_tid, dp_params[5];
	int dp_nparams;
	unsigned char *dp_buf;
	size_t dp_len, dp_cap;

	struct prop props[16];
	int nprops;
};

static void vlog(struct vcam *v, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void vlog(struct vcam *v, const char *fmt, ...)
{
	if (!v->verbose)
		return;
	va_list ap;
	va_start(ap, fmt);
	fputs("vcam: ", stderr);
	vfprintf(stderr, fmt, ap);
	fputc('\n', stderr);
	va_end(ap);
}

static void die(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));
static void die(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fputs("vcam: ", stderr);
	vfprintf(stderr, fmt, ap);
	fputc('\n', stderr);
	va_end(ap);
	exit(2);
}

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + ts.tv_nsec / 1e9;
}

/* ---- little-endian buffer building ----------------------------------------------------- */

struct buf {
	unsigned char *p;
	size_t len, cap;
};

static void b_need(struct buf *b, size_t n)
{
	if (b->len + n <= b->cap)
		return;
	size_t cap = b->cap ? b->cap : 256;
	while (cap < b->len + n)
		cap *= 2;
	b->p = realloc(b->p, cap);
	if (!b->p)
		die("out of memory");
	b->cap = cap;
}

static void b_u8(struct buf *b, uint8_t x)
{
	b_need(b, 1);
	b->p[b->len++] = x;
}

static void b_u16(struct buf *b, uint16_t x)
{
	b_u8(b, x & 0xff);
	b_u8(b, x >> 8);
}

static void b_u32(struct buf *b, uint32_t x)
{
	b_u16(b, x & 0xffff);
	b_u16(b, x >> 16);
}

static void b_u64(struct buf *b, uint64_t x)
{
	b_u32(b, (uint32_t)x);
	b_u32(b, (uint32_t)(x >> 32));
}

static void b_bytes(struct buf *b, const void *p, size_t n)
{
	b_need(b, n);
	memcpy(b->p + b->len, p, n);
	b->len += n;
}

/* A PTP string: a count of UCS-2 units including the terminator, then the units. */
static void b_str(struct buf *b, const char *s)
{
	size_t n = strlen(s);
	if (n == 0) {
		b_u8(b, 0);
		return;
	}
	if (n > 254)
		n = 254;
	b_u8(b, (uint8_t)(n + 1));
	for (size_t i = 0; i < n; i++)
		b_u16(b, (unsigned char)s[i]);
	b_u16(b, 0);
}

static void b_u16_array(struct buf *b, const uint16_t *a, uint32_t n)
{
	b_u32(b, n);
	for (uint32_t i = 0; i < n; i++)
		b_u16(b, a[i]);
}

static uint32_t rd32(const unsigned char *p)
{
	return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint16_t rd16(const unsigned char *p)
{
	return (uint16_t)(p[0] | p[1] << 8);
}

/* ---- socket I/O ------------------------------------------------------------------------ */

static int write_all(int fd, const void *p, size_t n)
{
	const unsigned char *c = p;
	while (n) {
		ssize_t w = send(fd, c, n, MSG_NOSIGNAL);
		if (w < 0 && errno == EINTR)
			continue;
		if (w <= 0)
			return -1;
		c += w;
		n -= (size_t)w;
	}
	return 0;
}

static int read_all(int fd, void *p, size_t n)
{
	unsigned char *c = p;
	while (n) {
		ssize_t r = read(fd, c, n);
		if (r < 0 && errno == EINTR)
			continue;
		if (r <= 0)
			return -1;
		c += r;
		n -= (size_t)r;
	}
	return 0;
}

/* Reads one packet: *type and a malloc'd body (the bytes after the 8-byte header). */
static int read_packet(int fd, uint32_t *type, unsigned char **body, size_t *len)
{
	unsigned char hdr[8];
	if (read_all(fd, hdr, 8))
		return -1;
	uint32_t l = rd32(hdr);
	*type = rd32(hdr + 4);
	if (l < 8 || l > 64u * 1024 * 1024)
		return -1;
	*len = l - 8;
	*body = malloc(*len + 1);
	if (!*body)
		return -1;
	if (*len && read_all(fd, *body, *len)) {
		free(*body);
		return -1;
	}
	return 0;
}

static int send_packet(int fd, uint32_t type, const void *body, size_t len)
{
	unsigned char hdr[8];
	uint32_t l = (uint32_t)(len + 8);
	for (int i = 0; i < 4; i++) {
		hdr[i] = (unsigned char)(l >> (8 * i));
		hdr[4 + i] = (unsigned char)(type >> (8 * i));
	}
	if (write_all(fd, hdr, 8))
		return -1;
	return len ? write_all(fd, body, len) : 0;
}

static void close_session(struct vcam *v, const char *why)
{
	if (v->cfd >= 0 || v->efd >= 0)
		vlog(v, "closing connections: %s", why);
	if (v->cfd >= 0)
		close(v->cfd);
	if (v->efd >= 0)
		close(v->efd);
	v->cfd = v->efd = -1;
	v->session = 0;
	v->hung = 0;
	v->nq = 0;
	v->dp_active = 0;
	/* a camera that went away loses what was in its RAM */
	for (int i = 0; i < MAX_OBJS; i++)
		v->objs[i].live = 0;
}

static void send_response(struct vcam *v, uint16_t code, uint32_t tid, int n, const uint32_t *params)
{
	struct buf b = { 0 };
	b_u16(&b, code);
	b_u32(&b, tid);
	for (int i = 0; i < n; i++)
		b_u32(&b, params[i]);
	vlog(v, "  -> response 0x%04x", code);
	if (send_packet(v->cfd, PIP_CMD_RESP, b.p, b.len))
		close_session(v, "write failed");
	free(b.p);
}

/* Sleeps until t0 + bytes at rate MB/s. */
static void pace(double t0, size_t bytes, double rate)
{
	double wait = t0 + (double)bytes / (rate * 1e6) - now_s();
	if (wait <= 0)
		return;
	struct timespec ts = { (time_t)wait, (long)((wait - (double)(time_t)wait) * 1e9) };
	while (nanosleep(&ts, &ts) < 0 && errno == EINTR)
		;
}

/* A data phase of n bytes in CHUNK packets, at rate MB/s (0: unpaced). With cut, only the
 * start and the first half of the packets go out, then both connections close (a camera
 * that went away mid-transfer). Returns 0, or -1 when the connections are gone. */
static int send_data_paced(struct vcam *v, uint32_t tid, const unsigned char *p, size_t n, double rate,
			   int cut)
{
	struct buf b = { 0 };
	b_u32(&b, tid);
	b_u64(&b, n);
	int rc = send_packet(v->cfd, PIP_START_DATA, b.p, b.len);
	size_t off = 0, cut_at = n / 2 / CHUNK * CHUNK;
	double t0 = now_s();
	do {
		if (cut && off >= cut_at) {
			free(b.p);
			printf("drop in object after %zu of %zu bytes\n", off, n);
			fflush(stdout);
			close_session(v, "fault: drop in object");
			return -1;
		}
		size_t chunk = n - off > CHUNK ? CHUNK : n - off;
		int last = off + chunk == n;
		b.len = 0;
		b_u32(&b, tid);
		b_bytes(&b, p + off, chunk);
		if (!rc)
			rc = send_packet(v->cfd, last ? PIP_END_DATA : PIP_DATA, b.p, b.len);
		off += chunk;
		if (!rc && rate > 0)
			pace(t0, off, rate);
	} while (off < n && !rc);
	free(b.p);
	if (rc)
		close_session(v, "write failed");
	return rc;
}

static int send_data(struct vcam *v, uint32_t tid, const unsigned char *p, size_t n)
{
	return send_data_paced(v, tid, p, n, 0, 0);
}

static void queue_event(struct vcam *v, double due, uint16_t code, int nparam, uint32_t param, uint32_t tid)
{
	if (v->nq >= (int)(sizeof v->q / sizeof *v->q))
		return;
	v->q[v->nq].due = due;
	v->q[v->nq].code = code;
	v->q[v->nq].nparam = nparam;
	v->q[v->nq].param = param;
	v->q[v->nq].tid = tid;
	v->nq++;
}

static void flush_events(struct vcam *v)
{
	double t = now_s();
	int i = 0;
	while (i < v->nq) {
		if (v->q[i].due > t) {
			i++;
			continue;
		}
		if (v->efd >= 0) {
			struct buf b = { 0 };
			b_u16(&b, v->q[i].code);
			b_u32(&b, v->q[i].tid);
			if (v->q[i].nparam)
				b_u32(&b, v->q[i].param);
			vlog(v, "  -> event 0x%04x 0x%x", v->q[i].code, v->q[i].param);
			int rc = send_packet(v->efd, PIP_EVENT, b.p, b.len);
			free(b.p);
			if (rc) {
				close_session(v, "event write failed");
				return;
			}
		}
		memmove(&v->q[i], &v->q[i + 1], (size_t)(v->nq - i - 1) * sizeof v->q[0]);
		v->nq--;
	}
}

/* ---- the camera's content ---------------------------------------------------------------- */

static void png_dims(const unsigned char *p, size_t n, uint32_t *w, uint32_t *h, uint32_t *depth)
{
	*w = *h = *depth = 0;
	if (n >= 26 && memcmp(p, "\x89PNG\r\n\x1a\n", 8) == 0 && memcmp(p + 12, "IHDR", 4) == 0) {
		*w = (uint32_t)p[16] << 24 | p[17] << 16 | p[18] << 8 | p[19];
		*h = (uint32_t)p[20] << 24 | p[21] << 16 | p[22] << 8 | p[23];
		*depth = p[24];
	}
}

static uint16_t format_of(const char *path, const char **ext)
{
	const char *dot = strrchr(path, '.');
	*ext = dot ? dot + 1 : "BIN";
	if (!dot)
		return OFC_Undefined;
	if (!strcasecmp(dot, ".png"))
		return OFC_PNG;
	if (!strcasecmp(dot, ".jpg") || !strcasecmp(dot, ".jpeg"))
		return OFC_JPEG;
	if (!strcasecmp(dot, ".tif") || !strcasecmp(dot, ".tiff"))
		return OFC_TIFF;
	if (!strcasecmp(dot, ".dng"))
		return OFC_DNG;
	return OFC_Undefined;
}

static unsigned char *slurp(const char *path, size_t *n)
{
	FILE *f = fopen(path, "rb");
	if (!f)
		die("%s: %s", path, strerror(errno));
	struct buf b = { 0 };
	unsigned char tmp[65536];
	size_t r;
	while ((r = fread(tmp, 1, sizeof tmp, f)) > 0)
		b_bytes(&b, tmp, r);
	if (ferror(f))
		die("%s: read error", path);
	fclose(f);
	*n = b.len;
	if (!b.p)
		b.p = malloc(1);
	return b.p;
}

/* The sequencer's order: dark, light 0..n-1, backdrop black, white, clean black, white. */
static int frame_rank(json_t *fr)
{
	const char *role = json_string_value(json_object_get(fr, "role"));
	const char *bd = json_string_value(json_object_get(fr, "backdrop"));
	int white = bd && !strcmp(bd, "white");
	if (!role)
		return -1;
	if (!strcmp(role, "dark"))
		return 0;
	if (!strcmp(role, "light")) {
		json_int_t k = json_integer_value(json_object_get(fr, "light"));
		return k >= 0 && k < 1000 ? 1 + (int)k : -1;
	}
	if (!strcmp(role, "backdrop"))
		return 2000 + white;
	if (!strcmp(role, "clean"))
		return 3000 + white;
	return -1;
}

static void load_scan(struct vcam *v)
{
	char path[4096];
	snprintf(path, sizeof path, "%s/scan.json", v->scan);
	json_error_t je;
	json_t *root = json_load_file(path, 0, &je);
	if (!root)
		die("%s:%d: %s", path, je.line, je.text);
	json_t *frames = json_object_get(root, "frames");
	if (!json_is_array(frames) || json_array_size(frames) == 0)
		die("%s: no frames", path);
	size_t n = json_array_size(frames);
	int *rank = calloc(n, sizeof *rank);
	v->frames = calloc(n, sizeof *v->frames);
	for (size_t i = 0; i < n; i++) {
		json_t *fr = json_array_get(frames, i);
		rank[i] = frame_rank(fr);
		const char *file = json_string_value(json_object_get(fr, "file"));
		if (rank[i] < 0 || !file)
			die("%s: frame %zu has no known role or no file", path, i);
	}
	/* selection sort by rank: a handful of frames */
	for (size_t k = 0; k < n; k++) {
		size_t best = n;
		for (size_t i = 0; i < n; i++)
			if (rank[i] >= 0 && (best == n || rank[i] < rank[best]))
				best = i;
		json_t *fr = json_array_get(frames, best);
		struct frame *f = &v->frames[v->nframes++];
		snprintf(f->path, sizeof f->path, "%s/%s", v->scan,
			 json_string_value(json_object_get(fr, "file")));
		f->data = slurp(f->path, &f->size);
		int lit = rank[best] >= 1 && rank[best] < 1001; /* a light frame: live view's */
		const char *dot = strrchr(f->path, '.');
		if (lit && dot && (!strcasecmp(dot, ".jpg") || !strcasecmp(dot, ".jpeg"))) {
			f->jpeg = f->data;
			f->jpeg_size = f->size;
		}
		json_t *also = json_object_get(fr, "also");
		for (size_t a = 0; lit && !f->jpeg && a < json_array_size(also); a++) {
			const char *af = json_string_value(json_array_get(also, a));
			const char *ad = af ? strrchr(af, '.') : NULL;
			if (ad && (!strcasecmp(ad, ".jpg") || !strcasecmp(ad, ".jpeg"))) {
				char ap[8192];
				snprintf(ap, sizeof ap, "%s/%s", v->scan, af);
				f->jpeg = slurp(ap, &f->jpeg_size);
			}
		}
		rank[best] = -1;
	}
	free(rank);
	json_decref(root);
}

/* A small stand-in for the second file of a RAW+JPEG pair: a JPEG (SOI, APP1 Exif with a
 * focal length of 35 mm, EOI) or a tiny TIFF-structured "DNG" with the same EXIF. Neither
 * decodes as an image: they exercise the two-files path. */
static void make_pair(struct vcam *v)
{
	struct buf t = { 0 }; /* TIFF: header, IFD0 {ExifIFD}, Exif IFD {FocalLength} */
	b_bytes(&t, "II*\0", 4);
	b_u32(&t, 8);
	b_u16(&t, 1);                       /* IFD0 at 8: one entry */
	b_u16(&t, 0x8769); b_u16(&t, 4); b_u32(&t, 1); b_u32(&t, 26);
	b_u32(&t, 0);
	b_u16(&t, 1);                       /* Exif IFD at 26 */
	b_u16(&t, 0x920A); b_u16(&t, 5); b_u32(&t, 1); b_u32(&t, 44);
	b_u32(&t, 0);
	b_u32(&t, 35); b_u32(&t, 1);        /* rational at 44 */
	struct buf b = { 0 };
	if (!strcmp(v->pair, "jpeg")) {
		b_bytes(&b, "\xff\xd8\xff\xe1", 4);
		b_u8(&b, (uint8_t)((t.len + 8) >> 8));
		b_u8(&b, (uint8_t)((t.len + 8) & 0xff));
		b_bytes(&b, "Exif\0\0", 6);
		b_bytes(&b, t.p, t.len);
		b_bytes(&b, "\xff\xd9", 2);
	} else {
		b_bytes(&b, t.p, t.len);
	}
	free(t.p);
	v->pair_buf = b.p;
	v->pair_size = b.len;
}

static struct obj *obj_find(struct vcam *v, uint32_t h)
{
	for (int i = 0; i < MAX_OBJS; i++)
		if (v->objs[i].live && v->objs[i].handle == h)
			return &v->objs[i];
	return NULL;
}

static struct obj *obj_new(struct vcam *v)
{
	for (int i = 0; i < MAX_OBJS; i++)
		if (!v->objs[i].live) {
			memset(&v->objs[i], 0, sizeof v->objs[i]);
			v->objs[i].live = 1;
			v->objs[i].handle = v->next_handle++;
			return &v->objs[i];
		}
	return NULL;
}

/* ---- device properties ----------------------------------------------------------------- */

static void add_prop(struct vcam *v, uint16_t code, uint16_t type, uint32_t def, uint32_t cur,
		     int n, const uint32_t *choices)
{
	if (v->nprops >= (int)(sizeof v->props / sizeof *v->props) || n > 16)
		die("too many properties");
	struct prop *p = &v->props[v->nprops++];
	memset(p, 0, sizeof *p);
	p->form = FORM_ENUM;
	p->code = code;
	p->type = type;
	p->def = def;
	p->cur = cur;
	p->n = n;
	memcpy(p->choices, choices, (size_t)n * sizeof *choices);
}

static struct prop *prop_find(struct vcam *v, uint16_t code)
{
	for (int i = 0; i < v->nprops; i++)
		if (v->props[i].code == code)
			return &v->props[i];
	return NULL;
}

static void b_propval(struct buf *b, const struct prop *p, uint32_t x)
{
	if (p->type == DTC_STR)
		b_str(b, p->strs[x < 4 ? x : 0]);
	else if (p->type == DTC_UINT16)
		b_u16(b, (uint16_t)x);
	else
		b_u32(b, x);
}

/* ---- operations ------------------------------------------------------------------------- */

static const uint16_t ops_supported[] = {
	OC_GetDeviceInfo, OC_OpenSession, OC_CloseSession, OC_GetStorageIDs, OC_GetStorageInfo,
	OC_GetNumObjects, OC_GetObjectHandles, OC_GetObjectInfo, OC_GetObject, OC_DeleteObject,
	OC_InitiateCapture, OC_GetDevicePropDesc, OC_GetDevicePropValue, OC_SetDevicePropValue,
};

static void op_device_info(struct vcam *v, uint32_t tid)
{
	static const uint16_t events[] = { EC_ObjectAdded, EC_DevicePropChanged, EC_CaptureComplete };
	static const uint16_t formats[] = { OFC_PNG, OFC_JPEG, OFC_TIFF, OFC_DNG };
	uint16_t props[16];
	for (int i = 0; i < v->nprops; i++)
		props[i] = v->props[i].code;
	struct buf b = { 0 };
	b_u16(&b, 100);          /* PTP 1.00 */
	b_u32(&b, v->pers->vendor_ext);
	b_u16(&b, v->pers->vendor_ver);
	b_str(&b, v->pers->vendor_desc);
	b_u16(&b, 0);            /* functional mode: standard */
	b_u16_array(&b, ops_supported, sizeof ops_supported / sizeof *ops_supported);
	b_u16_array(&b, events, 3);
	b_u16_array(&b, props, (uint32_t)v->nprops);
	b_u16_array(&b, formats, 1);   /* capture formats */
	b_u16_array(&b, formats, 4);   /* image formats */
	b_str(&b, v->pers->manufacturer);
	b_str(&b, v->pers->model);
	b_str(&b, "1.0");
	b_str(&b, "VCAM0001");
	if (!send_data(v, tid, b.p, b.len))
		send_response(v, RC_OK, tid, 0, NULL);
	free(b.p);
}

static void op_storage_info(struct vcam *v, uint32_t tid, uint32_t sid)
{
	if (sid != STORAGE_ID) {
		send_response(v, RC_InvalidStorageID, tid, 0, NULL);
		return;
	}
	struct buf b = { 0 };
	b_u16(&b, 4);            /* removable RAM (a card) */
	b_u16(&b, 2);            /* generic hierarchical */
	b_u16(&b, 0);            /* read-write */
	b_u64(&b, 32ull << 30);
	b_u64(&b, 16ull << 30);
	b_u32(&b, 0xffffffffu);
	b_str(&b, "SD");
	b_str(&b, "VCAM");
	if (!send_data(v, tid, b.p, b.len))
		send_response(v, RC_OK, tid, 0, NULL);
	free(b.p);
}

static void op_handles(struct vcam *v, uint32_t tid, int count_only, uint32_t sid, uint32_t fmt)
{
	if (sid != STORAGE_ID && sid != 0xffffffffu) {
		send_response(v, RC_InvalidStorageID, tid, 0, NULL);
		return;
	}
	uint32_t n = 0;
	struct buf b = { 0 };
	b_u32(&b, 0);
	for (int i = 0; i < MAX_OBJS; i++) {
		struct obj *o = &v->objs[i];
		if (!o->live || (fmt && fmt != 0xffffffffu && fmt != o->format))
			continue;
		b_u32(&b, o->handle);
		n++;
	}
	for (int i = 0; i < 4; i++)
		b.p[i] = (unsigned char)(n >> (8 * i));
	if (count_only) {
		send_response(v, RC_OK, tid, 1, &n);
	} else if (!send_data(v, tid, b.p, b.len)) {
		send_response(v, RC_OK, tid, 0, NULL);
	}
	free(b.p);
}

static void op_object_info(struct vcam *v, uint32_t tid, uint32_t h)
{
	struct obj *o = obj_find(v, h);
	if (!o) {
		send_response(v, RC_InvalidObjectHandle, tid, 0, NULL);
		return;
	}
	struct buf b = { 0 };
	b_u32(&b, STORAGE_ID);
	b_u16(&b, o->format);
	b_u16(&b, 0);
	long long announced = (long long)o->size + v->announce_delta;
	b_u32(&b, announced < 0 ? 0 : (uint32_t)announced);
	b_u16(&b, 0);            /* no thumbnail */
	b_u32(&b, 0);
	b_u32(&b, 0);
	b_u32(&b, 0);
	b_u32(&b, o->width);
	b_u32(&b, o->height);
	b_u32(&b, o->depth);
	b_u32(&b, 0);            /* parent: the storage's root */
	b_u16(&b, 0);
	b_u32(&b, 0);
	b_u32(&b, 0);
	b_str(&b, o->name);
	b_str(&b, "20261213T194000");
	b_str(&b, "20261213T194000");
	b_str(&b, "");
	if (!send_data(v, tid, b.p, b.len))
		send_response(v, RC_OK, tid, 0, NULL);
	free(b.p);
}

/* Sony's live view (libgphoto2's camera_capture_preview for PTP_VENDOR_SONY): the object
 * 0xffffc002's info, then its data: an offset to the JPEG (8), the JPEG's size, the JPEG, of
 * the scan's light frames in turn (those that are or have a JPEG). Other personalities have no such
 * object (a Nikon without StartLiveView, a bare PTP camera: libgphoto2 says it has none). */
static int op_liveview(struct vcam *v, uint32_t tid, int info_only)
{
	if (strcmp(v->pers->name, "sony"))
		return 0;
	struct frame *f = NULL;
	long at = 0;
	for (int i = 0; i < v->nframes && !f; i++) {
		at = (v->preview_at + i) % v->nframes;
		f = v->frames[at].jpeg ? &v->frames[at] : NULL;
	}
	if (!f) {
		vlog(v, "  live view: no light frame of the scan is or has a JPEG");
		send_response(v, RC_GeneralError, tid, 0, NULL);
		return 1;
	}
	struct buf b = { 0 };
	if (info_only) {
		b_u32(&b, STORAGE_ID);
		b_u16(&b, OFC_JPEG);
		b_u16(&b, 0);
		b_u32(&b, (uint32_t)(f->jpeg_size + 8));
		b_u16(&b, 0);            /* no thumbnail */
		for (int i = 0; i < 7; i++)
			b_u32(&b, 0);    /* thumb size and dims, dims, depth, parent: none */
		b_u16(&b, 0);
		b_u32(&b, 0);
		b_u32(&b, 0);
		b_str(&b, "liveview.jpg");
		b_str(&b, "");
		b_str(&b, "");
		b_str(&b, "");
	} else {
		b_u32(&b, 8);
		b_u32(&b, (uint32_t)f->jpeg_size);
		b_bytes(&b, f->jpeg, f->jpeg_size);
		printf("live view %ld: %s\n", v->previews, f->path);
		fflush(stdout);
		v->previews++;
		v->preview_at = at + 1;
	}
	if (!send_data(v, tid, b.p, b.len))
		send_response(v, RC_OK, tid, 0, NULL);
	free(b.p);
	return 1;
}

static void op_prop_desc(struct vcam *v, uint32_t tid, uint16_t code, int value_only)
{
	struct prop *p = prop_find(v, code);
	if (!p) {
		send_response(v, RC_DevicePropNotSupported, tid, 0, NULL);
		return;
	}
	struct buf b = { 0 };
	if (value_only) {
		b_propval(&b, p, p->cur);
	} else {
		b_u16(&b, p->code);
		b_u16(&b, p->type);
		b_u8(&b, p->readonly ? 0 : 1); /* get, or get/set */
		b_propval(&b, p, p->def);
		b_propval(&b, p, p->cur);
		b_u8(&b, (uint8_t)p->form);
		if (p->form == FORM_ENUM) {
			b_u16(&b, (uint16_t)p->n);
			for (int i = 0; i < p->n; i++)
				b_propval(&b, p, p->choices[i]);
		} else if (p->form == FORM_RANGE) { /* min, max, step */
			b_propval(&b, p, p->n ? p->choices[0] : 0);
			b_propval(&b, p, p->n ? p->choices[p->n - 1] : 0);
			b_propval(&b, p, 1);
		}
	}
	if (!send_data(v, tid, b.p, b.len))
		send_response(v, RC_OK, tid, 0, NULL);
	free(b.p);
}

static void op_set_prop(struct vcam *v, uint32_t tid, uint16_t code, const unsigned char *d, size_t n)
{
	struct prop *p = prop_find(v, code);
	if (!p) {
		send_response(v, RC_DevicePropNotSupported, tid, 0, NULL);
		return;
	}
	if (p->type == DTC_STR) { /* a PTP string: its UCS-2 units' count, the units */
		char got[32] = "";
		size_t units = n ? d[0] : 0;
		if (n < 1 + 2 * units || units > sizeof got) {
			send_response(v, RC_InvalidDevicePropFormat, tid, 0, NULL);
			return;
		}
		for (size_t i = 0; i + 1 < units; i++)
			got[i] = (char)d[1 + 2 * i];
		for (int i = 0; i < p->n && !p->readonly; i++)
			if (!strcmp(p->strs[i], got)) {
				p->cur = (uint32_t)i;
				printf("property 0x%04x = %s\n", code, got);
				fflush(stdout);
				send_response(v, RC_OK, tid, 0, NULL);
				return;
			}
		send_response(v, p->readonly ? RC_AccessDenied : RC_InvalidDevicePropValue, tid, 0, NULL);
		return;
	}
	size_t want = p->type == DTC_UINT16 ? 2 : 4;
	if (n != want) {
		send_response(v, RC_InvalidDevicePropFormat, tid, 0, NULL);
		return;
	}
	uint32_t x = want == 2 ? rd16(d) : rd32(d);
	if (p->readonly) {
		send_response(v, RC_AccessDenied, tid, 0, NULL);
		return;
	}
	if (p->form != FORM_ENUM && (p->form == FORM_NONE || (p->n && x >= p->choices[0] && x <= p->choices[p->n - 1]))) {
		p->cur = x;
		printf("property 0x%04x = %u\n", code, x);
		fflush(stdout);
		send_response(v, RC_OK, tid, 0, NULL);
		return;
	}
	for (int i = 0; i < p->n; i++) {
		if (p->choices[i] == x) {
			p->cur = x;
			printf("property 0x%04x = %u\n", code, x);
			fflush(stdout);
			send_response(v, RC_OK, tid, 0, NULL);
			return;
		}
	}
	send_response(v, RC_InvalidDevicePropValue, tid, 0, NULL);
}

static void op_capture(struct vcam *v, uint32_t tid)
{
	if (v->busy_left > 0) {
		v->busy_left--;
		vlog(v, "  busy (%ld more)", v->busy_left);
		send_response(v, RC_DeviceBusy, tid, 0, NULL);
		return;
	}
	long n = v->captures++;
	if (n == v->drop_at) {
		printf("drop at capture %ld\n", n);
		fflush(stdout);
		close_session(v, "fault: drop");
		return;
	}
	if (n == v->hang_at) {
		printf("hang at capture %ld\n", n);
		fflush(stdout);
		v->hung = 1;
		return;
	}
	if (v->no_file) { /* a capture that yields nothing */
		send_response(v, RC_OK, tid, 0, NULL);
		printf("capture %ld: no file\n", n);
		fflush(stdout);
		queue_event(v, now_s() + v->latency_ms / 1000.0, EC_CaptureComplete, 0, 0, tid);
		return;
	}
	struct frame *f = &v->frames[v->frame_pos++ % v->nframes];
	struct obj *o = obj_new(v);
	struct obj *o2 = v->pair ? obj_new(v) : NULL;
	if (!o || (v->pair && !o2)) {
		send_response(v, RC_GeneralError, tid, 0, NULL); /* store full: never deleted */
		return;
	}
	const char *ext;
	o->format = format_of(f->path, &ext);
	if (v->object_format >= 0)
		o->format = (uint16_t)v->object_format;
	snprintf(o->name, sizeof o->name, "IMG_%04u.%s", o->handle, ext);
	for (char *c = o->name; *c; c++)
		if (*c >= 'a' && *c <= 'z')
			*c = (char)(*c - 'a' + 'A');
	o->data = f->data;
	o->size = f->size;
	png_dims(f->data, f->size, &o->width, &o->height, &o->depth);
	if (o2) {
		int jpeg = !strcmp(v->pair, "jpeg");
		o2->format = jpeg ? OFC_JPEG : OFC_DNG;
		snprintf(o2->name, sizeof o2->name, "IMG_%04u.%s", o->handle, jpeg ? "JPG" : "DNG");
		o2->data = v->pair_buf;
		o2->size = v->pair_size;
	}
	send_response(v, RC_OK, tid, 0, NULL);
	printf("capture %ld: %s\n", n, f->path);
	fflush(stdout);
	if (n == v->stall_at) {
		printf("stall at capture %ld\n", n);
		fflush(stdout);
		return;
	}
	double t = now_s() + v->latency_ms / 1000.0;
	queue_event(v, t, EC_ObjectAdded, 1, o->handle, 0);
	if (o2)
		queue_event(v, t + 0.01, EC_ObjectAdded, 1, o2->handle, 0);
	if (!v->no_complete)
		queue_event(v, t + 0.02, EC_CaptureComplete, 0, 0, tid);
}

static void dispatch(struct vcam *v, uint16_t code, uint32_t tid, const uint32_t *p, int np,
		     const unsigned char *data, size_t dlen)
{
	uint32_t p0 = np > 0 ? p[0] : 0, p1 = np > 1 ? p[1] : 0;
	vlog(v, "op 0x%04x tid %u p1 0x%x p2 0x%x", code, tid, p0, p1);
	if (!v->session && code != OC_GetDeviceInfo && code != OC_OpenSession) {
		send_response(v, RC_SessionNotOpen, tid, 0, NULL);
		return;
	}
	switch (code) {
	case OC_GetDeviceInfo:
		op_device_info(v, tid);
		break;
	case OC_OpenSession:
		if (v->session) {
			send_response(v, RC_SessionAlreadyOpen, tid, 0, NULL);
			break;
		}
		v->session = 1;
		v->frame_pos = 0;
		send_response(v, RC_OK, tid, 0, NULL);
		break;
	case OC_CloseSession:
		v->session = 0;
		send_response(v, RC_OK, tid, 0, NULL);
		break;
	case OC_GetStorageIDs: {
		struct buf b = { 0 };
		b_u32(&b, 1);
		b_u32(&b, STORAGE_ID);
		if (!send_data(v, tid, b.p, b.len))
			send_response(v, RC_OK, tid, 0, NULL);
		free(b.p);
		break;
	}
	case OC_GetStorageInfo:
		op_storage_info(v, tid, p0);
		break;
	case OC_GetNumObjects:
	case OC_GetObjectHandles:
		op_handles(v, tid, code == OC_GetNumObjects, p0, p1);
		break;
	case OC_GetObjectInfo:
		if (p0 != SONY_LIVEVIEW || !op_liveview(v, tid, 1))
			op_object_info(v, tid, p0);
		break;
	case OC_GetObject: {
		if (p0 == SONY_LIVEVIEW && op_liveview(v, tid, 0))
			break;
		struct obj *o = obj_find(v, p0);
		if (!o) {
			send_response(v, RC_InvalidObjectHandle, tid, 0, NULL);
			break;
		}
		int cut = v->getobjects++ == v->drop_in_object;
		if (!send_data_paced(v, tid, o->data, o->size, v->object_rate, cut)) {
			/* when the last byte went (CLOCK_MONOTONIC, as a bench on this machine reads it) */
			printf("sent %s: %zu bytes, last byte at %.6f\n", o->name, o->size, now_s());
			fflush(stdout);
			send_response(v, RC_OK, tid, 0, NULL);
		}
		break;
	}
	case OC_GetThumb:
		send_response(v, RC_NoThumbnailPresent, tid, 0, NULL);
		break;
	case OC_DeleteObject: {
		struct obj *o = obj_find(v, p0);
		if (!o) {
			send_response(v, RC_InvalidObjectHandle, tid, 0, NULL);
			break;
		}
		o->live = 0;
		printf("deleted %s\n", o->name);
		fflush(stdout);
		send_response(v, RC_OK, tid, 0, NULL);
		break;
	}
	case OC_InitiateCapture:
		op_capture(v, tid);
		break;
	case OC_GetDevicePropDesc:
	case OC_GetDevicePropValue:
		op_prop_desc(v, tid, (uint16_t)p0, code == OC_GetDevicePropValue);
		break;
	case OC_SetDevicePropValue:
		op_set_prop(v, tid, (uint16_t)p0, data, dlen);
		break;
	default:
		send_response(v, RC_OperationNotSupported, tid, 0, NULL);
		break;
	}
}

/* ---- connections ------------------------------------------------------------------------ */

static void on_init_cmd(struct vcam *v, int fd)
{
	close_session(v, "new client");
	v->cfd = fd;
	v->conn_id++;
	struct buf b = { 0 };
	b_u32(&b, v->conn_id);
	static const unsigned char guid[16] = { 's', 'w', 'a', 't', 'c', 'h', '-', 'v',
						'c', 'a', 'm', 0, 0, 0, 0, 1 };
	b_bytes(&b, guid, 16);
	const char *name = "swatch vcam";
	for (const char *c = name; *c; c++)
		b_u16(&b, (unsigned char)*c);
	b_u16(&b, 0);
	b_u32(&b, 0x00010000);  /* protocol version 1.0 */
	vlog(v, "init command request: connection %u", v->conn_id);
	if (send_packet(fd, PIP_INIT_CMD_ACK, b.p, b.len))
		close_session(v, "write failed");
	free(b.p);
}

static void on_init_evt(struct vcam *v, int fd, uint32_t conn)
{
	if (v->cfd < 0 || conn != v->conn_id) {
		uint32_t reason = 1;
		send_packet(fd, PIP_INIT_FAIL, &reason, 4);
		close(fd);
		return;
	}
	if (v->efd >= 0)
		close(v->efd);
	v->efd = fd;
	vlog(v, "init event request: connection %u", conn);
	if (send_packet(fd, PIP_INIT_EVT_ACK, NULL, 0))
		close_session(v, "write failed");
}

static void on_pending(struct vcam *v, int slot)
{
	int fd = v->pending[slot];
	v->pending[slot] = -1;
	uint32_t type;
	unsigned char *body;
	size_t len;
	if (read_packet(fd, &type, &body, &len)) {
		close(fd);
		return;
	}
	if (type == PIP_INIT_CMD_REQ)
		on_init_cmd(v, fd);
	else if (type == PIP_INIT_EVT_REQ && len >= 4)
		on_init_evt(v, fd, rd32(body));
	else
		close(fd);
	free(body);
}

static void on_command(struct vcam *v)
{
	uint32_t type;
	unsigned char *body;
	size_t len;
	if (read_packet(v->cfd, &type, &body, &len)) {
		close_session(v, "client closed the command connection");
		return;
	}
	if (v->hung) {            /* fault: reads everything, answers nothing */
		free(body);
		return;
	}
	if (type == PIP_CMD_REQ && len >= 10) {
		uint32_t dataphase = rd32(body);
		uint16_t code = rd16(body + 4);
		uint32_t tid = rd32(body + 6);
		uint32_t params[5] = { 0 };
		int np = (int)((len - 10) / 4);
		if (np > 5)
			np = 5;
		for (int i = 0; i < np; i++)
			params[i] = rd32(body + 10 + 4 * i);
		if (dataphase == 2) {
			v->dp_active = 1;
			v->dp_code = code;
			v->dp_tid = tid;
			v->dp_nparams = np;
			memcpy(v->dp_params, params, sizeof params);
			v->dp_len = 0;
		} else {
			dispatch(v, code, tid, params, np, NULL, 0);
		}
	} else if ((type == PIP_START_DATA || type == PIP_DATA || type == PIP_END_DATA) && v->dp_active) {
		if (type != PIP_START_DATA && len >= 4) {
			size_t n = len - 4;
			if (v->dp_len + n > v->dp_cap) {
				v->dp_cap = (v->dp_len + n) * 2;
				v->dp_buf = realloc(v->dp_buf, v->dp_cap);
				if (!v->dp_buf)
					die("out of memory");
			}
			memcpy(v->dp_buf + v->dp_len, body + 4, n);
			v->dp_len += n;
		}
		if (type == PIP_END_DATA) {
			v->dp_active = 0;
			dispatch(v, v->dp_code, v->dp_tid, v->dp_params, v->dp_nparams, v->dp_buf, v->dp_len);
		}
	} else if (type == PIP_PROBE_REQ) {
		send_packet(v->cfd, PIP_PROBE_RESP, NULL, 0);
	} else {
		vlog(v, "ignoring packet type %u on the command connection", type);
	}
	free(body);
}

static void on_event_conn(struct vcam *v)
{
	uint32_t type;
	unsigned char *body;
	size_t len;
	if (read_packet(v->efd, &type, &body, &len)) {
		close_session(v, "client closed the event connection");
		return;
	}
	if (type == PIP_PROBE_REQ)
		send_packet(v->efd, PIP_PROBE_RESP, NULL, 0);
	free(body);
}

/* The personality's device properties. mode is the exposure program (manual, auto, aperture,
 * shutter: 0..3); iso_form the form of its ISO property; readonly makes every one get-only. */
static void setup_props(struct vcam *v, int mode, int iso_form, int readonly)
{
	static const uint32_t isos[] = { 100, 200, 400, 800, 1600, 3200 };
	/* exposure time in 1/10000 s: 1, 1/2, 1/4, 1/8, 1/15, 1/30, 1/60, 1/125, 1/250 s */
	static const uint32_t times[] = { 10000, 5000, 2500, 1250, 667, 333, 167, 80, 40 };
	static const uint32_t fnums[] = { 280, 400, 560, 800, 1100, 1600 };
	static const uint32_t progs[] = { 1, 2, 3, 4 };
	static const uint32_t wbs[] = { 1, 2, 4, 6 };
	const char *name = v->pers->name;
	int iso_at = -1;
	if (!strcmp(name, "vcam") || !strcmp(name, "nikon")) {
		/* the standard PTP properties (a Nikon's capture target is libgphoto2's own) */
		iso_at = v->nprops;
		add_prop(v, DPC_ExposureIndex, DTC_UINT16, 100, 400, 6, isos);
		add_prop(v, DPC_ExposureTime, DTC_UINT32, 167, 167, 9, times);
		add_prop(v, DPC_FNumber, DTC_UINT16, 560, 560, 6, fnums);
		add_prop(v, DPC_ExposureProgramMode, DTC_UINT16, 1, progs[mode], 4, progs);
		add_prop(v, DPC_WhiteBalance, DTC_UINT16, 2, 2, 4, wbs);
		/* ImageSize: the scan's frames' size (what a capture gives), half and a quarter of it */
		uint32_t fw = v->image_w, fh = v->image_h, depth = 0;
		for (int i = 0; i < v->nframes && !fw; i++)
			png_dims(v->frames[i].data, v->frames[i].size, &fw, &fh, &depth);
		if (fw) {
			static const uint32_t idx[] = { 0, 1, 2 };
			add_prop(v, DPC_ImageSize, DTC_STR, 0, 0, 3, idx);
			struct prop *p = &v->props[v->nprops - 1];
			for (int i = 0; i < 3; i++)
				snprintf(p->strs[i], sizeof p->strs[i], "%ux%u", fw >> i, fh >> i);
		}
	} else if (!strcmp(name, "canon")) {
		/* EOS property codes and Canon's value codes: ISO 100..3200, 1 s..1/125 s, f/2.8..16,
		 * auto exposure mode P, TV, AV, Manual, Bulb */
		static const uint32_t c_isos[] = { 0x48, 0x50, 0x58, 0x60, 0x68, 0x70 };
		static const uint32_t c_times[] = { 0x38, 0x58, 0x60, 0x68, 0x70 };
		static const uint32_t c_fnums[] = { 0x20, 0x28, 0x30, 0x38, 0x40, 0x48 };
		static const uint32_t c_modes[] = { 0, 1, 2, 3, 4 };
		static const uint32_t c_mode_of[] = { 3, 0, 2, 1 };
		iso_at = v->nprops;
		add_prop(v, DPC_CANON_EOS_ISOSpeed, DTC_UINT16, 0x48, 0x58, 6, c_isos);
		add_prop(v, DPC_CANON_EOS_ShutterSpeed, DTC_UINT16, 0x68, 0x68, 5, c_times);
		add_prop(v, DPC_CANON_EOS_Aperture, DTC_UINT16, 0x30, 0x30, 6, c_fnums);
		add_prop(v, DPC_CANON_EOS_AutoExposureMode, DTC_UINT16, 3, c_mode_of[mode], 5, c_modes);
	} else if (!strcmp(name, "sony")) {
		/* Sony's store destination (1 RAM, 0x10 card, 0x11 both), ISO as 32 bits, shutter
		 * speed as numerator << 16 | denominator */
		static const uint32_t s_dest[] = { 0x1, 0x10, 0x11 };
		static const uint32_t s_isos[] = { 100, 200, 400, 800, 1600 };
		static const uint32_t s_times[] = { 1u << 16 | 30, 1u << 16 | 60, 1u << 16 | 125 };
		add_prop(v, DPC_SONY_StillImageStoreDestination, DTC_UINT16, 0x11, 0x11, 3, s_dest);
		iso_at = v->nprops;
		add_prop(v, DPC_SONY_ISO, DTC_UINT32, 400, 400, 5, s_isos);
		add_prop(v, DPC_SONY_ShutterSpeed, DTC_UINT32, s_times[1], s_times[1], 3, s_times);
		add_prop(v, DPC_FNumber, DTC_UINT16, 560, 560, 6, fnums);
		add_prop(v, DPC_ExposureProgramMode, DTC_UINT16, 1, progs[mode], 4, progs);
	} /* bare: no device properties at all */
	if (iso_at >= 0) {
		v->props[iso_at].iso = 1;
		if (iso_form >= 0)
			v->props[iso_at].form = iso_form;
		if (iso_form == FORM_ENUM + 1) { /* "empty": an enumeration of nothing */
			v->props[iso_at].form = FORM_ENUM;
			v->props[iso_at].n = 0;
		}
	} else if (iso_form >= 0) {
		die("--iso-form: personality %s has no ISO property", name);
	}
	for (int i = 0; i < v->nprops; i++)
		v->props[i].readonly = readonly;
}

static void usage(FILE *f)
{
	fputs("usage: vcam --scan DIR [options]\n"
	      "Serves the frames of scan folder DIR as a PTP/IP camera on 127.0.0.1 and prints\n"
	      "\"listening on PORT\" once it accepts connections. Captures are counted from 0.\n"
	      "  --port N        TCP port (default 15740; 0 picks a free one)\n"
	      "  --pair jpeg|dng also announce a second small file per capture (RAW+JPEG path)\n"
	      "  --drop-at N     close both connections on the N-th capture\n"
	      "  --busy K        answer Device Busy to the first K InitiateCapture requests\n"
	      "  --stall-at N    accept the N-th capture but never announce files or completion\n"
	      "  --hang-at N     never answer the N-th capture (nor anything after, on that connection)\n"
	      "  --no-complete   announce the files but never CaptureComplete (as some cameras do)\n"
	      "  --mode MODE     exposure program: manual (default), auto, aperture, shutter\n"
	      "  --personality P the camera's DeviceInfo and properties, which decide the settings\n"
	      "                  libgphoto2 builds: vcam (default: standard PTP ISO, exposure time,\n"
	      "                  f-number, exposure program, white balance, image size: the scan's\n"
	      "                  PNG frames' WxH, half, a quarter; no vendor), canon (an\n"
	      "                  EOS: MTP vendor id, manufacturer \"Canon Inc.\", EOS ISO, shutter\n"
	      "                  speed, aperture and auto exposure mode codes), nikon (Nikon's\n"
	      "                  vendor id and the standard properties, but no StartLiveView: no\n"
	      "                  live view), sony (Sony's vendor id, store destination, ISO and\n"
	      "                  shutter speed codes, f-number, exposure program, no image size;\n"
	      "                  live view: the object 0xffffc002, the scan's light frames in turn as\n"
	      "                  JPEGs, a frame's file or the JPEG in its \"also\") or bare (no\n"
	      "                  device properties at all). All capture with the standard\n"
	      "                  InitiateCapture and events; only sony has live view.\n"
	      "  --iso-form F    the ISO property's form: enum (default), none (any value: a text\n"
	      "                  setting), range (from the lowest to the highest value) or empty\n"
	      "                  (an enumeration of no values)\n"
	      "  --read-only     every device property is get-only (sets are refused)\n"
	      "  --image-size WxH  the ImageSize property's current value (vcam, nikon: a camera\n"
	      "                  set to a size other than the frames it serves)\n"
	      "  --no-file       every capture completes without announcing a file\n"
	      "  --object-format CODE  announce every object with this PTP format code (e.g.\n"
	      "                  0xb999, one nobody knows); the name keeps the frame's extension\n"
	      "  --latency-ms N  delay between a capture and its events (default 30)\n"
	      "  --object-rate-mb-s R  pace GetObject's data to R MB/s, a packet of 64 KiB at a\n"
	      "                  time (default: as fast as the socket takes it)\n"
	      "  --drop-in-object N  close both connections halfway through the data of the N-th\n"
	      "                  GetObject (counted from 0 since start), after whole packets\n"
	      "  --announce-delta D  GetObjectInfo announces each object's size plus D bytes (D\n"
	      "                  may be negative); GetObject still sends the whole object\n"
	      "  -v              log every operation to stderr\n"
	      "Output lines: \"capture N: FILE\", \"sent NAME: N bytes, last byte at T\" (a GetObject's\n"
	      "data all written; T CLOCK_MONOTONIC seconds), \"deleted NAME\", \"property 0xCODE =\n"
	      "VALUE\" (a set accepted), \"live view N: FILE\", and one per fault injected.\n"
	      "The frame order restarts with every session; faults count captures since start\n"
	      "(--drop-in-object counts GetObject requests).\n", f);
}

int main(int argc, char **argv)
{
	struct vcam v = { .port = 15740, .drop_at = -1, .stall_at = -1, .hang_at = -1,
			  .drop_in_object = -1, .latency_ms = 30, .cfd = -1, .efd = -1, .next_handle = 1,
			  .object_format = -1, .pers = &personalities[0] };
	const char *mode = "manual", *pers = "vcam", *iso_form = NULL;
	int readonly = 0;
	static const struct option lo[] = {
		{ "scan", 1, 0, 's' }, { "port", 1, 0, 'p' }, { "pair", 1, 0, 'P' },
		{ "drop-at", 1, 0, 'd' }, { "busy", 1, 0, 'b' }, { "stall-at", 1, 0, 't' },
		{ "hang-at", 1, 0, 'H' }, { "mode", 1, 0, 'm' }, { "latency-ms", 1, 0, 'l' },
		{ "no-complete", 0, 0, 'n' }, { "object-rate-mb-s", 1, 0, 'r' },
		{ "drop-in-object", 1, 0, 'D' }, { "announce-delta", 1, 0, 'A' },
		{ "personality", 1, 0, 'C' }, { "iso-form", 1, 0, 'I' }, { "read-only", 0, 0, 'R' },
		{ "no-file", 0, 0, 'N' }, { "object-format", 1, 0, 'F' }, { "image-size", 1, 0, 'S' },
		{ "help", 0, 0, 'h' }, { 0, 0, 0, 0 },
	};
	int c;
	while ((c = getopt_long(argc, argv, "vh", lo, NULL)) != -1) {
		switch (c) {
		case 's': v.scan = optarg; break;
		case 'p': v.port = atoi(optarg); break;
		case 'P': v.pair = optarg; break;
		case 'd': v.drop_at = atol(optarg); break;
		case 'b': v.busy = atol(optarg); break;
		case 't': v.stall_at = atol(optarg); break;
		case 'H': v.hang_at = atol(optarg); break;
		case 'm': mode = optarg; break;
		case 'l': v.latency_ms = atol(optarg); break;
		case 'n': v.no_complete = 1; break;
		case 'r': v.object_rate = atof(optarg); break;
		case 'D': v.drop_in_object = atol(optarg); break;
		case 'A': v.announce_delta = atol(optarg); break;
		case 'C': pers = optarg; break;
		case 'I': iso_form = optarg; break;
		case 'R': readonly = 1; break;
		case 'N': v.no_file = 1; break;
		case 'F': v.object_format = strtol(optarg, NULL, 0); break;
		case 'S':
			if (sscanf(optarg, "%ux%u", &v.image_w, &v.image_h) != 2 || !v.image_w || !v.image_h)
				die("--image-size takes WIDTHxHEIGHT");
			break;
		case 'v': v.verbose = 1; break;
		case 'h': usage(stdout); return 0;
		default: usage(stderr); return 2;
		}
	}
	if (!v.scan || optind != argc) {
		usage(stderr);
		return 2;
	}
	if (v.pair && strcmp(v.pair, "jpeg") && strcmp(v.pair, "dng"))
		die("--pair takes jpeg or dng");
	int prog;
	if (!strcmp(mode, "manual"))
		prog = 0;
	else if (!strcmp(mode, "auto"))
		prog = 1;
	else if (!strcmp(mode, "aperture"))
		prog = 2;
	else if (!strcmp(mode, "shutter"))
		prog = 3;
	else
		die("--mode takes manual, auto, aperture or shutter");
	v.pers = NULL;
	for (size_t i = 0; i < sizeof personalities / sizeof *personalities; i++)
		if (!strcmp(pers, personalities[i].name))
			v.pers = &personalities[i];
	if (!v.pers)
		die("--personality takes vcam, canon, nikon, sony or bare");
	int form = -1;
	if (iso_form && !strcmp(iso_form, "enum"))
		form = FORM_ENUM;
	else if (iso_form && !strcmp(iso_form, "none"))
		form = FORM_NONE;
	else if (iso_form && !strcmp(iso_form, "range"))
		form = FORM_RANGE;
	else if (iso_form && !strcmp(iso_form, "empty"))
		form = FORM_ENUM + 1;
	else if (iso_form)
		die("--iso-form takes enum, none, range or empty");
	if (v.object_format > 0xffff)
		die("--object-format takes a 16-bit code");
	v.busy_left = v.busy;
	signal(SIGPIPE, SIG_IGN);
	load_scan(&v);
	if (v.pair)
		make_pair(&v);

	setup_props(&v, prog, form, readonly);

	for (int i = 0; i < MAX_PENDING; i++)
		v.pending[i] = -1;
	v.lfd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	int one = 1;
	setsockopt(v.lfd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)v.port) };
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	if (bind(v.lfd, (struct sockaddr *)&sa, sizeof sa) || listen(v.lfd, 8))
		die("127.0.0.1:%d: %s", v.port, strerror(errno));
	socklen_t sl = sizeof sa;
	getsockname(v.lfd, (struct sockaddr *)&sa, &sl);
	printf("listening on %d\n", ntohs(sa.sin_port));
	fflush(stdout);

	for (;;) {
		struct pollfd pf[3 + MAX_PENDING];
		int n = 0;
		pf[n++] = (struct pollfd){ .fd = v.lfd, .events = POLLIN };
		pf[n++] = (struct pollfd){ .fd = v.cfd, .events = POLLIN };
		pf[n++] = (struct pollfd){ .fd = v.efd, .events = POLLIN };
		for (int i = 0; i < MAX_PENDING; i++)
			pf[n++] = (struct pollfd){ .fd = v.pending[i], .events = POLLIN };
		int timeout = -1;
		if (v.nq) {
			double due = v.q[0].due;
			for (int i = 1; i < v.nq; i++)
				if (v.q[i].due < due)
					due = v.q[i].due;
			double ms = (due - now_s()) * 1000.0;
			timeout = ms < 0 ? 0 : (int)ms + 1;
		}
		if (poll(pf, (nfds_t)n, timeout) < 0) {
			if (errno == EINTR)
				continue;
			die("poll: %s", strerror(errno));
		}
		if (pf[0].revents & POLLIN) {
			int fd = accept4(v.lfd, NULL, NULL, SOCK_CLOEXEC);
			if (fd >= 0) {
				setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
				int slot = -1;
				for (int i = 0; i < MAX_PENDING; i++)
					if (v.pending[i] < 0)
						slot = i;
				if (slot < 0)
					close(fd);
				else
					v.pending[slot] = fd;
			}
		}
		if (pf[1].fd >= 0 && pf[1].revents)
			on_command(&v);
		if (pf[2].fd >= 0 && v.efd == pf[2].fd && pf[2].revents)
			on_event_conn(&v);
		for (int i = 0; i < MAX_PENDING; i++)
			if (pf[3 + i].fd >= 0 && pf[3 + i].revents && v.pending[i] == pf[3 + i].fd)
				on_pending(&v, i);
		if (!v.hung)
			flush_events(&v);
	}
}
