/* test_lights_hidrelay.c: the USB HID relay backend against wrapped libusb calls that model
 * dcttech boards: every call and every control transfer's bytes are logged and compared, and
 * the model asserts after each write that no two lights are on together. */
#include <libusb.h>
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "base/config.h"
#include "rig/rig.h"

/* ---- fake libusb: a bus of boards ----------------------------------------------------- */

#define NB 4

struct fake_board {
	uint16_t vid, pid;
	const char *manufacturer, *product;
	char serial[6];
	int nrelays;
	unsigned int state;   /* relay bits, bit r-1 = relay r */
	int open_error;       /* libusb_open fails with this */
	int detach_error;
	int driver;           /* the kernel's usbhid is bound */
	int stuck;            /* this relay never moves (0 none) */
	int opened, claimed;
	char dev_tag, h_tag;
};

struct fake_usb {
	char log[16384];
	struct fake_board b[NB];
	int nb;
	int ctrl_count;
	int short_at;         /* control transfer number (from 1) that moves only 3 bytes */
	int error_at;         /* control transfer number that fails with error_code */
	int error_code;
	unsigned int lights;  /* relays that are lights: at most one on at any time */
	int inited;
	int list_out;
};

static struct fake_usb F;
static char fake_ctx;

static void flog(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void flog(const char *fmt, ...)
{
	size_t n = strlen(F.log);
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(F.log + n, sizeof F.log - n, fmt, ap);
	va_end(ap);
	n = strlen(F.log);
	if (n + 1 < sizeof F.log) {
		F.log[n] = '\n';
		F.log[n + 1] = '\0';
	}
}

static struct fake_board *by_dev(libusb_device *d)
{
	for (int i = 0; i < F.nb; i++)
		if ((char *)d == &F.b[i].dev_tag)
			return &F.b[i];
	fail_msg("unknown device %p", (void *)d);
	return NULL;
}

static struct fake_board *by_handle(libusb_device_handle *h)
{
	for (int i = 0; i < F.nb; i++)
		if ((char *)h == &F.b[i].h_tag) {
			assert_true(F.b[i].opened);
			return &F.b[i];
		}
	fail_msg("unknown handle %p", (void *)h);
	return NULL;
}

int __wrap_libusb_init(libusb_context **ctx)
{
	flog("init");
	F.inited = 1;
	*ctx = (libusb_context *)&fake_ctx;
	return 0;
}

void __wrap_libusb_exit(libusb_context *ctx)
{
	assert_ptr_equal(ctx, &fake_ctx);
	assert_true(F.inited);
	F.inited = 0;
	flog("exit");
}

ssize_t __wrap_libusb_get_device_list(libusb_context *ctx, libusb_device ***list)
{
	assert_ptr_equal(ctx, &fake_ctx);
	libusb_device **l = calloc((size_t)F.nb + 1, sizeof *l);
	for (int i = 0; i < F.nb; i++)
		l[i] = (libusb_device *)&F.b[i].dev_tag;
	*list = l;
	F.list_out = 1;
	flog("get_device_list %d", F.nb);
	return F.nb;
}

void __wrap_libusb_free_device_list(libusb_device **list, int unref)
{
	assert_true(F.list_out);
	F.list_out = 0;
	flog("free_device_list unref=%d", unref);
	free(list);
}

int __wrap_libusb_get_device_descriptor(libusb_device *dev, struct libusb_device_descriptor *d)
{
	struct fake_board *b = by_dev(dev);
	memset(d, 0, sizeof *d);
	d->idVendor = b->vid;
	d->idProduct = b->pid;
	d->iManufacturer = 1;
	d->iProduct = 2;
	return 0;
}

uint8_t __wrap_libusb_get_bus_number(libusb_device *dev)
{
	(void)by_dev(dev);
	return 1;
}

uint8_t __wrap_libusb_get_device_address(libusb_device *dev)
{
	return (uint8_t)(10 + (by_dev(dev) - F.b));
}

int __wrap_libusb_open(libusb_device *dev, libusb_device_handle **h)
{
	struct fake_board *b = by_dev(dev);
	flog("open %d", (int)(b - F.b));
	if (b->open_error)
		return b->open_error;
	assert_false(b->opened);
	b->opened = 1;
	*h = (libusb_device_handle *)&b->h_tag;
	return 0;
}

void __wrap_libusb_close(libusb_device_handle *h)
{
	struct fake_board *b = by_handle(h);
	assert_false(b->claimed);
	b->opened = 0;
	flog("close %d", (int)(b - F.b));
}

int __wrap_libusb_get_string_descriptor_ascii(libusb_device_handle *h, uint8_t idx,
					      unsigned char *data, int length)
{
	struct fake_board *b = by_handle(h);
	const char *s = idx == 1 ? b->manufacturer : idx == 2 ? b->product : NULL;
	if (!s)
		return LIBUSB_ERROR_INVALID_PARAM;
	snprintf((char *)data, (size_t)length, "%s", s);
	return (int)strlen((char *)data);
}

int __wrap_libusb_kernel_driver_active(libusb_device_handle *h, int iface)
{
	struct fake_board *b = by_handle(h);
	assert_int_equal(iface, 0);
	return b->driver;
}

int __wrap_libusb_detach_kernel_driver(libusb_device_handle *h, int iface)
{
	struct fake_board *b = by_handle(h);
	flog("detach %d iface=%d", (int)(b - F.b), iface);
	if (b->detach_error)
		return b->detach_error;
	assert_true(b->driver);
	b->driver = 0;
	return 0;
}

int __wrap_libusb_attach_kernel_driver(libusb_device_handle *h, int iface)
{
	struct fake_board *b = by_handle(h);
	flog("attach %d iface=%d", (int)(b - F.b), iface);
	assert_false(b->driver);
	b->driver = 1;
	return 0;
}

int __wrap_libusb_claim_interface(libusb_device_handle *h, int iface)
{
	struct fake_board *b = by_handle(h);
	flog("claim %d iface=%d", (int)(b - F.b), iface);
	assert_false(b->driver); /* usbhid would hold it */
	b->claimed = 1;
	return 0;
}

int __wrap_libusb_release_interface(libusb_device_handle *h, int iface)
{
	struct fake_board *b = by_handle(h);
	flog("release %d iface=%d", (int)(b - F.b), iface);
	assert_true(b->claimed);
	b->claimed = 0;
	return 0;
}

int __wrap_libusb_control_transfer(libusb_device_handle *h, uint8_t type, uint8_t req,
				   uint16_t value, uint16_t index, unsigned char *data,
				   uint16_t len, unsigned int timeout)
{
	struct fake_board *b = by_handle(h);
	assert_true(b->claimed);
	F.ctrl_count++;
	char head[64];
	snprintf(head, sizeof head, "ctrl %02x %02x %04x %04x %u t=%u", type, req, value, index, len,
		 timeout);
	if (F.error_at == F.ctrl_count) {
		flog("%s -> error", head);
		return F.error_code;
	}
	int n = F.short_at == F.ctrl_count ? 3 : len;
	if (type & LIBUSB_ENDPOINT_IN) {
		assert_int_equal(len, 8);
		memset(data, 0, len);
		memcpy(data, b->serial, 5);
		data[7] = (unsigned char)b->state;
		flog("%s -> %02x %02x %02x %02x %02x %02x %02x %02x", head, data[0], data[1], data[2],
		     data[3], data[4], data[5], data[6], data[7]);
		return n;
	}
	flog("%s: %02x %02x %02x %02x %02x %02x %02x %02x", head, data[0], data[1], data[2], data[3],
	     data[4], data[5], data[6], data[7]);
	if (n < len)
		return n;
	int r = data[1];
	if (data[0] == 0xfc)
		b->state &= b->stuck ? 1u << (b->stuck - 1) : 0;
	else if (data[0] == 0xfe)
		b->state = (1u << b->nrelays) - 1;
	else if ((data[0] == 0xff || data[0] == 0xfd) && r >= 1 && r <= b->nrelays && r != b->stuck) {
		if (data[0] == 0xff)
			b->state |= 1u << (r - 1);
		else
			b->state &= ~(1u << (r - 1));
	}
	unsigned int on = b->state & F.lights;
	if (on & (on - 1))
		fail_msg("two lights on together: relay bits 0x%02x", b->state);
	return n;
}

/* ---- helpers -------------------------------------------------------------------------- */

static struct fake_board *add_board(const char *serial, int nrelays)
{
	struct fake_board *b = &F.b[F.nb++];
	static char products[NB][16];
	snprintf(products[b - F.b], sizeof products[0], "USBRelay%d", nrelays);
	b->vid = 0x16c0;
	b->pid = 0x05df;
	b->manufacturer = "www.dcttech.com";
	b->product = products[b - F.b];
	snprintf(b->serial, sizeof b->serial, "%s", serial);
	b->nrelays = nrelays;
	b->driver = 1;
	return b;
}

static int setup(void **state)
{
	(void)state;
	memset(&F, 0, sizeof F);
	F.lights = 0x3f; /* relays 1..6 */
	return 0;
}

static struct sw_config *mkcfg(const char *key, ...)
{
	struct sw_config *cfg = cfg_new();
	struct sw_err err = { 0 };
	assert_int_equal(cfg_set(cfg, "lights.backend", "hidrelay", &err), 0);
	va_list ap;
	va_start(ap, key);
	for (const char *k = key; k; k = va_arg(ap, const char *)) {
		const char *v = va_arg(ap, const char *);
		if (cfg_set(cfg, k, v, &err))
			fail_msg("cfg_set %s=%s: %s", k, v, err.msg);
	}
	va_end(ap);
	return cfg;
}

static void expect_log(const char *want)
{
	if (strcmp(F.log, want) != 0)
		fail_msg("calls differ.\n--- want\n%s--- got\n%s", want, F.log);
	F.log[0] = '\0';
}

static void expect_err(const char *msg, const char *want)
{
	if (!strstr(msg, want))
		fail_msg("error '%s' does not contain '%s'", msg, want);
}

/* The exact transfers: SET_REPORT (class, interface, out; 0x09; feature report 0) with the
 * command bytes, and GET_REPORT (0xa1, 0x01) returning serial "AAAAA" and the relay bits. */
#define SET(c, n) "ctrl 21 09 0300 0000 8 t=1000: " c " " n " 00 00 00 00 00 00\n"
#define GET(st) "ctrl a1 01 0300 0000 8 t=1000 -> 41 41 41 41 41 00 00 " st "\n"
#define OPEN0 "init\nget_device_list 1\nopen 0\ndetach 0 iface=0\nclaim 0 iface=0\n" GET("00") \
	"free_device_list unref=1\n" SET("fc", "00") GET("00")
#define CLOSE0 "release 0 iface=0\nattach 0 iface=0\nclose 0\nexit\n"

/* ---- tests ---------------------------------------------------------------------------- */

static void test_open_set_close(void **state)
{
	(void)state;
	struct fake_board *b = add_board("AAAAA", 8);
	b->state = 0x81; /* left on by someone: open switches everything off */
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	expect_log("init\nget_device_list 1\nopen 0\ndetach 0 iface=0\nclaim 0 iface=0\n" GET("81")
		   "free_device_list unref=1\n" SET("fc", "00") GET("00"));
	assert_false(b->driver);

	assert_int_equal(lights_only(&l, 2, &err), 0);      /* relay 3 */
	expect_log(GET("00") SET("ff", "03") GET("04"));
	assert_int_equal(lights_only(&l, 4, &err), 0);      /* relay 5: 3 goes off first */
	expect_log(GET("04") SET("fd", "03") GET("00") SET("ff", "05") GET("10"));
	assert_int_equal(lights_only(&l, 4, &err), 0);      /* no change: read, no write */
	expect_log(GET("10"));
	assert_int_equal(lights_all_off(&l, &err), 0);
	expect_log(GET("10") SET("fc", "00") GET("00"));
	assert_int_equal(lights_only(&l, 0, &err), 0);
	expect_log(GET("00") SET("ff", "01") GET("01"));

	lights_close(&l);
	expect_log(GET("01") SET("fc", "00") GET("00") CLOSE0);
	assert_int_equal(b->state, 0);
	assert_true(b->driver); /* usbhid is back */
	assert_false(b->opened);
	cfg_free(cfg);
}

static void test_backlight(void **state)
{
	(void)state;
	add_board("AAAAA", 8);
	struct sw_config *cfg = mkcfg("lights.backlight", "7", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	expect_log(OPEN0);
	assert_int_equal(lights_set(&l, (1u << 1) | (1u << 7), &err), 0); /* relays 2 and 8 */
	expect_log(GET("00") SET("ff", "02") GET("02") SET("ff", "08") GET("82"));
	assert_int_equal(lights_set(&l, (1u << 3) | (1u << 7), &err), 0); /* 2 off, then 4 on */
	expect_log(GET("82") SET("fd", "02") GET("80") SET("ff", "04") GET("88"));
	assert_int_equal(lights_set(&l, 1u << 6, &err), -1);               /* channel 6: nothing */
	expect_err(err.msg, "channel 6 has no relay");
	expect_log("");
	lights_close(&l);
	cfg_free(cfg);
}

static void test_too_few_relays(void **state)
{
	(void)state;
	add_board("AAAAA", 4);
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (hidrelay): board AAAAA has 4 relays; lights.count=6 "
				     "needs 6");
	assert_non_null(strstr(F.log, CLOSE0));
	cfg_free(cfg);
}

static void test_serial_selects(void **state)
{
	(void)state;
	add_board("AAAAA", 8);
	add_board("BBBBB", 8);
	struct sw_config *cfg = mkcfg("lights.serial", "BBBBB", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	expect_log("init\nget_device_list 2\n"
		   "open 0\ndetach 0 iface=0\nclaim 0 iface=0\n" GET("00")
		   "release 0 iface=0\nattach 0 iface=0\nclose 0\n"
		   "open 1\ndetach 1 iface=0\nclaim 1 iface=0\n"
		   "ctrl a1 01 0300 0000 8 t=1000 -> 42 42 42 42 42 00 00 00\n"
		   "free_device_list unref=1\n" SET("fc", "00")
		   "ctrl a1 01 0300 0000 8 t=1000 -> 42 42 42 42 42 00 00 00\n");
	assert_int_equal(lights_only(&l, 5, &err), 0);
	assert_int_equal(F.b[1].state, 0x20);
	assert_int_equal(F.b[0].state, 0);
	lights_close(&l);
	assert_true(F.b[0].driver && F.b[1].driver);
	cfg_free(cfg);
}

static void test_two_boards_no_serial(void **state)
{
	(void)state;
	add_board("AAAAA", 8);
	add_board("BBBBB", 8);
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (hidrelay): 2 USB relay boards found (serials AAAAA, "
				     "BBBBB): set lights.serial to choose one");
	for (int i = 0; i < 2; i++) {
		assert_false(F.b[i].opened);
		assert_true(F.b[i].driver);
		assert_int_equal(F.b[i].state, 0); /* nothing was switched */
	}
	assert_false(F.inited);
	cfg_free(cfg);
}

static void test_serial_not_found(void **state)
{
	(void)state;
	add_board("AAAAA", 8);
	add_board("BBBBB", 2);
	struct sw_config *cfg = mkcfg("lights.serial", "ZZZZZ", NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (hidrelay): no USB relay board with serial 'ZZZZZ' "
				     "(found: AAAAA, BBBBB)");
	assert_false(F.b[0].opened || F.b[1].opened);
	assert_false(F.inited);
	cfg_free(cfg);

	cfg = mkcfg("lights.serial", "ABC", NULL);
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	expect_err(err.msg, "lights.serial 'ABC' is not 5 characters");
	cfg_free(cfg);
}

static void test_no_board(void **state)
{
	(void)state;
	/* another V-USB device behind the same id, and a mouse */
	struct fake_board *o = add_board("XXXXX", 8);
	o->manufacturer = "obdev.at";
	o->product = "HIDKeys";
	struct fake_board *m = add_board("", 1);
	m->vid = 0x046d;
	m->pid = 0xc077;
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	assert_string_equal(err.msg, "lights (hidrelay): no USB relay board (16c0:05df, "
				     "'www.dcttech.com' 'USBRelayN') is plugged in");
	/* the other device was opened to read its strings, never claimed nor detached */
	expect_log("init\nget_device_list 2\nopen 0\nclose 0\nfree_device_list unref=1\nexit\n");
	assert_true(o->driver);
	cfg_free(cfg);
}

static void test_access_denied(void **state)
{
	(void)state;
	struct fake_board *b = add_board("AAAAA", 8);
	b->open_error = LIBUSB_ERROR_ACCESS;
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	expect_err(err.msg, "no usable USB relay board: USB device 001/010 (16c0:05df): Access denied");
	expect_err(err.msg, "is this user in group swatch?");
	cfg_free(cfg);
}

static void test_detach_fails(void **state)
{
	(void)state;
	struct fake_board *b = add_board("AAAAA", 8);
	b->detach_error = LIBUSB_ERROR_NOT_SUPPORTED;
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), -1);
	expect_err(err.msg, "USB device 001/010 (USBRelay8): detaching the kernel driver: ");
	assert_false(b->opened);
	cfg_free(cfg);
}

static void test_short_transfer(void **state)
{
	(void)state;
	add_board("AAAAA", 8);
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0); /* transfers 1..3 */
	F.short_at = 5;                                        /* the FF 02 */
	assert_int_equal(lights_only(&l, 1, &err), -1);
	assert_string_equal(err.msg, "board AAAAA: switching relay 2 on: short transfer, 3 of 8 bytes");
	assert_int_equal(l.state, 0);
	F.short_at = 8;                                        /* the read-back after FF 03 */
	assert_int_equal(lights_only(&l, 2, &err), -1);
	assert_string_equal(err.msg, "board AAAAA: reading the relay state after switching relay 3 "
				     "on: short transfer, 3 of 8 bytes");
	F.short_at = 0;
	lights_close(&l);
	assert_int_equal(F.b[0].state, 0);
	cfg_free(cfg);
}

static void test_state_mismatch(void **state)
{
	(void)state;
	struct fake_board *b = add_board("AAAAA", 8);
	b->stuck = 4; /* relay 4 never moves */
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	F.log[0] = '\0';
	assert_int_equal(lights_only(&l, 3, &err), -1);
	assert_string_equal(err.msg, "board AAAAA: relay state 0x00 after switching relay 4 on, "
				     "expected 0x08 (a relay did not follow)");
	expect_log(GET("00") SET("ff", "04") GET("00"));
	/* a relay welded on: FC leaves it on */
	b->stuck = 0;
	assert_int_equal(lights_only(&l, 0, &err), 0);
	b->stuck = 1;
	F.log[0] = '\0';
	assert_int_equal(lights_all_off(&l, &err), -1);
	assert_string_equal(err.msg, "board AAAAA: relay state 0x01 after switching every relay off, "
				     "expected 0x00 (a relay did not follow)");
	b->stuck = 0;
	lights_close(&l);
	cfg_free(cfg);
}

static void test_unplugged(void **state)
{
	(void)state;
	add_board("AAAAA", 8);
	struct sw_config *cfg = mkcfg(NULL);
	struct lights l;
	struct sw_err err = { 0 };
	assert_int_equal(lights_open(&l, cfg, NULL, &err), 0);
	F.error_at = 4;
	F.error_code = LIBUSB_ERROR_NO_DEVICE;
	assert_int_equal(lights_only(&l, 0, &err), -1);
	expect_err(err.msg, "board AAAAA: reading the relay state: No such device");
	F.error_at = 0;
	lights_close(&l);
	cfg_free(cfg);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup(test_open_set_close, setup),
		cmocka_unit_test_setup(test_backlight, setup),
		cmocka_unit_test_setup(test_too_few_relays, setup),
		cmocka_unit_test_setup(test_serial_selects, setup),
		cmocka_unit_test_setup(test_two_boards_no_serial, setup),
		cmocka_unit_test_setup(test_serial_not_found, setup),
		cmocka_unit_test_setup(test_no_board, setup),
		cmocka_unit_test_setup(test_access_denied, setup),
		cmocka_unit_test_setup(test_detach_fails, setup),
		cmocka_unit_test_setup(test_short_transfer, setup),
		cmocka_unit_test_setup(test_state_mismatch, setup),
		cmocka_unit_test_setup(test_unplugged, setup),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
