/* lights_hidrelay.c: lights on a dcttech-style USB HID relay board ("USBRelayN", 16c0:05df)
 * through libusb. Owns the libusb context and the board's handle (kernel driver detached,
 * interface 0 claimed). Every write is a HID feature report and is followed by reading the
 * state report back; a relay that did not follow is an error. Light channel k is relay k+1. */
#include <errno.h>
#include <libusb.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/log.h"
#include "rig/rig.h"

#define HR_VID 0x16c0
#define HR_PID 0x05df              /* V-USB's shared HID id: the strings tell the boards apart */
#define HR_MANUFACTURER "www.dcttech.com"
#define HR_PRODUCT "USBRelay"      /* followed by the number of relays */
#define HR_REPORT 8                /* feature report: 5 serial bytes, 2 unused, relay bits */
#define HR_IFACE 0

#define HR_SET_REPORT 0x09
#define HR_GET_REPORT 0x01
#define HR_FEATURE_0 0x0300        /* wValue: report type feature (3), report id 0 */
#define HR_OUT (LIBUSB_REQUEST_TYPE_CLASS | LIBUSB_RECIPIENT_INTERFACE | LIBUSB_ENDPOINT_OUT)
#define HR_IN (LIBUSB_REQUEST_TYPE_CLASS | LIBUSB_RECIPIENT_INTERFACE | LIBUSB_ENDPOINT_IN)

#define HR_ON 0xff                 /* FF n: relay n on */
#define HR_OFF 0xfd                /* FD n: relay n off */
#define HR_ALL_OFF 0xfc            /* FC: every relay off */

struct lights_hidrelay {
	libusb_context *ctx;
	libusb_device_handle *h;
	int claimed;
	int reattach;                /* the kernel driver was detached: give it back at close */
	char serial[6];
	int nrelays;
	unsigned int timeout_ms;
	int relay_of[LIGHTS_MAX];    /* channel -> relay number 1..N, 0 for none */
};

/* ---- one board ------------------------------------------------------------------------ */

static void hr_release(struct lights_hidrelay *p)
{
	if (!p->h)
		return;
	if (p->claimed)
		libusb_release_interface(p->h, HR_IFACE);
	if (p->reattach)
		libusb_attach_kernel_driver(p->h, HR_IFACE);
	libusb_close(p->h);
	p->h = NULL;
	p->claimed = p->reattach = 0;
}

/* err = "board SERIAL: WHAT: <libusb's message>". Returns -1. */
static int hr_usb_err(struct sw_err *err, int r, const char *serial, const char *what)
{
	return sw_err_set(err, "board %s: %s: %s", serial, what, libusb_strerror(r));
}

/* Reads the state report: relay bits and the 5-character serial (sanitised). */
static int hr_get(struct lights_hidrelay *p, unsigned int *bits, char serial[6], const char *after,
		  struct sw_err *err)
{
	unsigned char buf[HR_REPORT] = { 0 };
	int r = libusb_control_transfer(p->h, HR_IN, HR_GET_REPORT, HR_FEATURE_0, HR_IFACE, buf,
					HR_REPORT, p->timeout_ms);
	char what[96];
	snprintf(what, sizeof what, "reading the relay state%s", after);
	if (r < 0)
		return hr_usb_err(err, r, p->serial, what);
	if (r < HR_REPORT)
		return sw_err_set(err, "board %s: %s: short transfer, %d of %d bytes", p->serial, what,
				  r, HR_REPORT);
	if (serial) {
		for (int i = 0; i < 5; i++)
			serial[i] = buf[i] > 0x20 && buf[i] < 0x7f ? (char)buf[i] : '?';
		serial[5] = '\0';
	}
	unsigned int all = p->nrelays >= 8 ? 0xffu : (1u << p->nrelays) - 1;
	*bits = buf[7] & all;
	return 0;
}

/* Sends one command (FF n, FD n or FC), reads the state back and checks it is expect. */
static int hr_cmd(struct lights_hidrelay *p, unsigned char cmd, int relay, unsigned int expect,
		  struct sw_err *err)
{
	char what[48];
	if (cmd == HR_ALL_OFF)
		snprintf(what, sizeof what, "switching every relay off");
	else
		snprintf(what, sizeof what, "switching relay %d %s", relay, cmd == HR_ON ? "on" : "off");
	unsigned char buf[HR_REPORT] = { cmd, (unsigned char)relay };
	int r = libusb_control_transfer(p->h, HR_OUT, HR_SET_REPORT, HR_FEATURE_0, HR_IFACE, buf,
					HR_REPORT, p->timeout_ms);
	if (r < 0)
		return hr_usb_err(err, r, p->serial, what);
	if (r < HR_REPORT)
		return sw_err_set(err, "board %s: %s: short transfer, %d of %d bytes", p->serial, what,
				  r, HR_REPORT);
	char after[64];
	snprintf(after, sizeof after, " after %s", what);
	unsigned int got;
	if (hr_get(p, &got, NULL, after, err))
		return -1;
	if (got != expect)
		return sw_err_set(err, "board %s: relay state 0x%02x after %s, expected 0x%02x (a relay "
				  "did not follow)", p->serial, got, what, expect);
	return 0;
}

/* Opens dev if it is a relay board; fills p->h, the serial and the relay count. Returns 1
 * for a board, 0 for another device (skipped), -1 with err when it cannot be used. */
static int hr_probe(struct lights_hidrelay *p, libusb_device *dev, struct sw_err *err)
{
	struct libusb_device_descriptor d;
	if (libusb_get_device_descriptor(dev, &d) != 0 || d.idVendor != HR_VID || d.idProduct != HR_PID)
		return 0;
	char where[32];
	snprintf(where, sizeof where, "USB device %03u/%03u", libusb_get_bus_number(dev),
		 libusb_get_device_address(dev));
	int r = libusb_open(dev, &p->h);
	if (r) {
		p->h = NULL;
		if (r == LIBUSB_ERROR_ACCESS)
			return sw_err_set(err, "%s (16c0:05df): %s: is this user in group swatch? see the "
					  "udev rule in docs/HARDWARE.md", where, libusb_strerror(r));
		return sw_err_set(err, "%s (16c0:05df): %s", where, libusb_strerror(r));
	}
	unsigned char man[128] = "", prod[128] = "";
	if (libusb_get_string_descriptor_ascii(p->h, d.iManufacturer, man, sizeof man) < 0 ||
	    libusb_get_string_descriptor_ascii(p->h, d.iProduct, prod, sizeof prod) < 0 ||
	    strcmp((char *)man, HR_MANUFACTURER) != 0 ||
	    strncmp((char *)prod, HR_PRODUCT, strlen(HR_PRODUCT)) != 0) {
		hr_release(p);
		return 0; /* another V-USB device */
	}
	char *end;
	long n = strtol((char *)prod + strlen(HR_PRODUCT), &end, 10);
	if (*end || n < 1 || n > 8) {
		hr_release(p);
		return sw_err_set(err, "%s: product '%s' does not say how many relays it has", where,
				  (char *)prod);
	}
	p->nrelays = (int)n;
	r = libusb_kernel_driver_active(p->h, HR_IFACE);
	if (r == 1) {
		r = libusb_detach_kernel_driver(p->h, HR_IFACE);
		if (r) {
			hr_release(p);
			return sw_err_set(err, "%s (%s): detaching the kernel driver: %s", where,
					  (char *)prod, libusb_strerror(r));
		}
		p->reattach = 1;
	}
	r = libusb_claim_interface(p->h, HR_IFACE);
	if (r) {
		hr_release(p);
		return sw_err_set(err, "%s (%s): claiming interface 0: %s", where, (char *)prod,
				  libusb_strerror(r));
	}
	p->claimed = 1;
	unsigned int bits;
	snprintf(p->serial, sizeof p->serial, "?????");
	if (hr_get(p, &bits, p->serial, "", err)) {
		hr_release(p);
		return sw_err_prefix(err, "%s", where);
	}
	return 1;
}

/* ---- the backend ---------------------------------------------------------------------- */

static void hr_free(struct lights_hidrelay *p)
{
	hr_release(p);
	if (p->ctx)
		libusb_exit(p->ctx);
	free(p);
}

/* Finds the board: the one with serial want, or the only one when want is "". Fills p, or
 * returns -1 with err (nothing left open). */
static int hr_find(struct lights_hidrelay *p, const char *want, struct sw_err *err)
{
	libusb_device **list;
	ssize_t n = libusb_get_device_list(p->ctx, &list);
	if (n < 0)
		return sw_err_set(err, "listing USB devices: %s", libusb_strerror((int)n));
	struct sw_err perr = { 0 }; /* why a device that may be a board could not be used */
	char seen[160] = "";
	int boards = 0;
	for (ssize_t i = 0; i < n; i++) {
		struct lights_hidrelay cand = *p;
		cand.h = NULL;
		cand.claimed = cand.reattach = 0;
		if (hr_probe(&cand, list[i], &perr) <= 0)
			continue;
		boards++;
		size_t len = strlen(seen);
		snprintf(seen + len, sizeof seen - len, "%s%s", len ? ", " : "", cand.serial);
		if (*want ? strcmp(cand.serial, want) == 0 && !p->h : !p->h)
			*p = cand;
		else
			hr_release(&cand);
	}
	libusb_free_device_list(list, 1);
	if (!boards) {
		if (perr.msg[0])
			return sw_err_set(err, "no usable USB relay board: %s", perr.msg);
		return sw_err_set(err, "no USB relay board (16c0:05df, '%s' '%sN') is plugged in",
				  HR_MANUFACTURER, HR_PRODUCT);
	}
	if (!*want && boards > 1) {
		hr_release(p);
		return sw_err_set(err, "%d USB relay boards found (serials %s): set lights.serial to "
				  "choose one", boards, seen);
	}
	if (!p->h)
		return sw_err_set(err, "no USB relay board with serial '%s' (found: %s)%s%s", want, seen,
				  perr.msg[0] ? "; also: " : "", perr.msg);
	return 0;
}

static int lights_hidrelay_open(struct lights *l, const struct sw_config *cfg, struct sw_err *err)
{
	const char *want = cfg_str(cfg, "lights.serial");
	if (*want && strlen(want) != 5)
		return sw_err_set(err, "lights.serial '%s' is not 5 characters (the board's serial, "
				  "as usbrelay or hidusb-relay-cmd show it)", want);
	struct lights_hidrelay *p = calloc(1, sizeof *p);
	if (!p)
		return sw_err_set(err, "out of memory");
	p->timeout_ms = (unsigned int)cfg_int(cfg, "lights.timeout_ms");
	int r = libusb_init(&p->ctx);
	if (r) {
		p->ctx = NULL;
		sw_err_set(err, "libusb: %s", libusb_strerror(r));
		goto fail;
	}
	if (hr_find(p, want, err))
		goto fail;
	int need = l->count;
	if (l->backlight >= 0)
		need = l->backlight + 1;
	if (need > p->nrelays) {
		sw_err_set(err, "board %s has %d relays; lights.count=%d%s needs %d", p->serial,
			   p->nrelays, l->count, l->backlight >= 0 ? " and lights.backlight" : "", need);
		goto fail;
	}
	for (int k = 0; k < l->count; k++)
		p->relay_of[k] = k + 1;
	if (l->backlight >= 0)
		p->relay_of[l->backlight] = l->backlight + 1;
	/* a known state: everything off (relays beyond the lights too) */
	if (hr_cmd(p, HR_ALL_OFF, 0, 0, err))
		goto fail;
	l->priv = p;
	LOG_D("lights: USB relay board %s, %d relays", p->serial, p->nrelays);
	return 0;
fail:
	hr_free(p);
	return -1;
}

/* Off before on: first the relays that go off, each read back, then the ones that go on. */
static int lights_hidrelay_set(struct lights *l, uint32_t mask, struct sw_err *err)
{
	struct lights_hidrelay *p = l->priv;
	unsigned int want = 0;
	for (int c = 0; c < 32; c++) {
		if (!(mask >> c & 1u))
			continue;
		if (c >= LIGHTS_MAX || !p->relay_of[c])
			return sw_err_set(err, "lights: channel %d has no relay", c);
		want |= 1u << (p->relay_of[c] - 1);
	}
	unsigned int cur;
	if (hr_get(p, &cur, NULL, "", err))
		return -1;
	if (want == 0 && cur != 0)
		return hr_cmd(p, HR_ALL_OFF, 0, 0, err);
	for (int r = 1; r <= p->nrelays; r++) {
		unsigned int bit = 1u << (r - 1);
		if ((cur & bit) && !(want & bit)) {
			cur &= ~bit;
			if (hr_cmd(p, HR_OFF, r, cur, err))
				return -1;
		}
	}
	for (int r = 1; r <= p->nrelays; r++) {
		unsigned int bit = 1u << (r - 1);
		if (!(cur & bit) && (want & bit)) {
			cur |= bit;
			if (hr_cmd(p, HR_ON, r, cur, err))
				return -1;
		}
	}
	return 0;
}

static void lights_hidrelay_close(struct lights *l)
{
	struct lights_hidrelay *p = l->priv;
	if (!p)
		return;
	struct sw_err err;
	if (l->state != 0 && hr_cmd(p, HR_ALL_OFF, 0, 0, &err))
		LOG_W("lights: %s", err.msg);
	hr_free(p);
	l->priv = NULL;
}

const struct lights_ops lights_hidrelay_ops = {
	.name = "hidrelay",
	.open = lights_hidrelay_open,
	.set = lights_hidrelay_set,
	.heartbeat = NULL,
	.close = lights_hidrelay_close,
};
