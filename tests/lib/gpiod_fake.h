/* gpiod_fake.h: one fake libgpiod 1.6 for the tests of the gpiod backends (lights and button),
 * through the linker's --wrap (both tests' .ldflags wrap the same calls: every one below). Every call is logged, one line each, into gpiod_fake.log; the fields below make a
 * call fail or answer as a board would. With .real set every call goes through to libgpiod
 * (the gpio-sim test). Included by exactly one file of a test binary: it defines the wraps. */
#ifndef SW_GPIOD_FAKE_H
#define SW_GPIOD_FAKE_H

#include <errno.h>
#include <gpiod.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

#define FAKE_LINES 64
#define FAKE_QMAX 256

struct fake_gpiod {
	char log[8192];          /* one line per call */
	int real;                /* pass every call through to libgpiod */
	int path_errno;          /* gpiod_chip_open fails with this */
	int name_errno;          /* gpiod_chip_open_by_name fails with this */
	int label_errno;         /* gpiod_chip_open_by_label fails with this */
	unsigned int num_lines;  /* gpiod_chip_get_line fails for offsets >= this */
	int request_errno;       /* gpiod_line_request(_bulk) fails with this */
	int used_offset;         /* gpiod_line_is_used says yes for this offset (-1 none) */
	const char *used_by;
	int set_errno;           /* gpiod_line_set_value_bulk fails with this */
	int active_low;          /* from the request flags */
	int level[FAKE_LINES];   /* physical level of each line: what the relay sees (-1 not driven) */
	int read_errno;          /* the next gpiod_line_event_read_multiple fails with this */
	int pipefd[2];           /* the "event fd" handed out */
	struct gpiod_line_event q[FAKE_QMAX]; /* queued events */
	int qhead, qtail;
	int reads;               /* gpiod_line_event_read_multiple calls */
	int chip_open, requested;
};

static struct fake_gpiod F;
static char fake_chip;
static char fake_line[FAKE_LINES];

/* The fake as a test starts: nothing fails, 54 lines, none used or driven. */
__attribute__((unused)) static void fake_gpiod_reset(void)
{
	memset(&F, 0, sizeof F);
	F.num_lines = 54;
	F.used_offset = -1;
	F.pipefd[0] = F.pipefd[1] = -1;
	for (int i = 0; i < FAKE_LINES; i++)
		F.level[i] = -1;
}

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

/* Fails the test unless the calls logged since the last look are want; then forgets them. */
__attribute__((unused)) static void expect_log(const char *want)
{
	if (strcmp(F.log, want) != 0)
		fail_msg("calls differ.\n--- want\n%s--- got\n%s", want, F.log);
	F.log[0] = '\0';
}

static unsigned int line_off(struct gpiod_line *l)
{
	return (unsigned int)((char *)l - fake_line);
}

struct gpiod_chip *__real_gpiod_chip_open(const char *path);
struct gpiod_chip *__real_gpiod_chip_open_by_name(const char *name);
struct gpiod_chip *__real_gpiod_chip_open_by_label(const char *label);
void __real_gpiod_chip_close(struct gpiod_chip *chip);
struct gpiod_line *__real_gpiod_chip_get_line(struct gpiod_chip *chip, unsigned int offset);
int __real_gpiod_line_request(struct gpiod_line *line, const struct gpiod_line_request_config *c,
			      int default_val);
void __real_gpiod_line_release(struct gpiod_line *line);
int __real_gpiod_line_request_bulk(struct gpiod_line_bulk *bulk,
				   const struct gpiod_line_request_config *config, const int *vals);
void __real_gpiod_line_release_bulk(struct gpiod_line_bulk *bulk);
int __real_gpiod_line_set_value_bulk(struct gpiod_line_bulk *bulk, const int *values);
int __real_gpiod_line_event_get_fd(struct gpiod_line *line);
int __real_gpiod_line_event_read_multiple(struct gpiod_line *line, struct gpiod_line_event *ev,
					  unsigned int num);
bool __real_gpiod_line_is_used(struct gpiod_line *line);
const char *__real_gpiod_line_consumer(struct gpiod_line *line);

static struct gpiod_chip *fake_open(const char *how, const char *what, int fail_errno)
{
	flog("%s %s", how, what);
	if (fail_errno) {
		errno = fail_errno;
		return NULL;
	}
	F.chip_open = 1;
	return (struct gpiod_chip *)&fake_chip;
}

struct gpiod_chip *__wrap_gpiod_chip_open(const char *path)
{
	return F.real ? __real_gpiod_chip_open(path) : fake_open("chip_open", path, F.path_errno);
}

struct gpiod_chip *__wrap_gpiod_chip_open_by_name(const char *name)
{
	return F.real ? __real_gpiod_chip_open_by_name(name) : fake_open("chip_open_by_name", name, F.name_errno);
}

struct gpiod_chip *__wrap_gpiod_chip_open_by_label(const char *label)
{
	return F.real ? __real_gpiod_chip_open_by_label(label)
		      : fake_open("chip_open_by_label", label, F.label_errno);
}

void __wrap_gpiod_chip_close(struct gpiod_chip *chip)
{
	if (F.real) {
		__real_gpiod_chip_close(chip);
		return;
	}
	assert_ptr_equal(chip, &fake_chip);
	assert_true(F.chip_open);
	F.chip_open = 0;
	flog("chip_close");
}

struct gpiod_line *__wrap_gpiod_chip_get_line(struct gpiod_chip *chip, unsigned int offset)
{
	if (F.real)
		return __real_gpiod_chip_get_line(chip, offset);
	assert_ptr_equal(chip, &fake_chip);
	flog("get_line %u", offset);
	if (offset >= F.num_lines || offset >= FAKE_LINES) {
		errno = EINVAL;
		return NULL;
	}
	return (struct gpiod_line *)&fake_line[offset];
}

/* ---- one line with events (the button) ---- */

int __wrap_gpiod_line_request(struct gpiod_line *line, const struct gpiod_line_request_config *c,
			      int default_val)
{
	if (F.real)
		return __real_gpiod_line_request(line, c, default_val);
	flog("request line=%u consumer=%s type=%d flags=%d default=%d", line_off(line), c->consumer,
	     c->request_type, c->flags, default_val);
	if (F.request_errno) {
		errno = F.request_errno;
		return -1;
	}
	F.requested = 1;
	return 0;
}

void __wrap_gpiod_line_release(struct gpiod_line *line)
{
	if (F.real) {
		__real_gpiod_line_release(line);
		return;
	}
	assert_true(F.requested);
	F.requested = 0;
	flog("release %u", line_off(line));
}

int __wrap_gpiod_line_event_get_fd(struct gpiod_line *line)
{
	if (F.real)
		return __real_gpiod_line_event_get_fd(line);
	flog("event_get_fd %u", line_off(line));
	return F.pipefd[0];
}

int __wrap_gpiod_line_event_read_multiple(struct gpiod_line *line, struct gpiod_line_event *ev,
					  unsigned int num)
{
	if (F.real)
		return __real_gpiod_line_event_read_multiple(line, ev, num);
	assert_true(F.requested);
	assert_true(line_off(line) < F.num_lines);
	F.reads++;
	if (F.read_errno) {
		errno = F.read_errno;
		F.read_errno = 0;
		return -1;
	}
	if (F.qhead == F.qtail) {
		errno = EAGAIN; /* the fd is non-blocking */
		return -1;
	}
	int n = 0;
	while (F.qhead != F.qtail && (unsigned int)n < num)
		ev[n++] = F.q[F.qhead++];
	return n;
}

/* Queues an edge at t_ms milliseconds ('R' rising = pressed, 'F' falling = released). */
__attribute__((unused)) static void fake_gpiod_edge(char kind, double t_ms)
{
	assert_true(F.qtail < FAKE_QMAX);
	struct gpiod_line_event *e = &F.q[F.qtail++];
	long long ns = (long long)(t_ms * 1e6);
	e->ts.tv_sec = ns / 1000000000;
	e->ts.tv_nsec = ns % 1000000000;
	e->event_type = kind == 'R' ? GPIOD_LINE_EVENT_RISING_EDGE : GPIOD_LINE_EVENT_FALLING_EDGE;
}

/* ---- lines driven together (the lights) ---- */

static void log_values(const char *what, struct gpiod_line_bulk *bulk, const int *vals)
{
	char buf[512] = "";
	size_t n = 0;
	for (unsigned int i = 0; i < bulk->num_lines; i++)
		n += (size_t)snprintf(buf + n, sizeof buf - n, "%s%d", i ? "," : "", vals[i]);
	flog("%s %s", what, buf);
}

int __wrap_gpiod_line_request_bulk(struct gpiod_line_bulk *bulk,
				   const struct gpiod_line_request_config *config, const int *vals)
{
	if (F.real)
		return __real_gpiod_line_request_bulk(bulk, config, vals);
	char offs[512] = "";
	size_t n = 0;
	for (unsigned int i = 0; i < bulk->num_lines; i++)
		n += (size_t)snprintf(offs + n, sizeof offs - n, "%s%u", i ? "," : "",
				      line_off(bulk->lines[i]));
	flog("request_bulk lines=%s consumer=%s type=%d flags=%d", offs, config->consumer,
	     config->request_type, config->flags);
	assert_non_null(vals);
	log_values("  defaults", bulk, vals);
	if (F.request_errno) {
		errno = F.request_errno;
		return -1;
	}
	F.requested = 1;
	F.active_low = !!(config->flags & GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW);
	for (unsigned int i = 0; i < bulk->num_lines; i++)
		F.level[line_off(bulk->lines[i])] = F.active_low ? !vals[i] : !!vals[i];
	return 0;
}

void __wrap_gpiod_line_release_bulk(struct gpiod_line_bulk *bulk)
{
	if (F.real) {
		__real_gpiod_line_release_bulk(bulk);
		return;
	}
	assert_true(F.requested);
	F.requested = 0;
	flog("release_bulk n=%u", bulk->num_lines);
}

int __wrap_gpiod_line_set_value_bulk(struct gpiod_line_bulk *bulk, const int *values)
{
	if (F.real)
		return __real_gpiod_line_set_value_bulk(bulk, values);
	assert_true(F.requested);
	assert_non_null(values);
	log_values("set", bulk, values);
	if (F.set_errno) {
		errno = F.set_errno;
		return -1;
	}
	for (unsigned int i = 0; i < bulk->num_lines; i++)
		F.level[line_off(bulk->lines[i])] = F.active_low ? !values[i] : !!values[i];
	return 0;
}

/* ---- who holds a line ---- */

bool __wrap_gpiod_line_is_used(struct gpiod_line *line)
{
	if (F.real)
		return __real_gpiod_line_is_used(line);
	flog("is_used %u", line_off(line));
	return (int)line_off(line) == F.used_offset;
}

const char *__wrap_gpiod_line_consumer(struct gpiod_line *line)
{
	if (F.real)
		return __real_gpiod_line_consumer(line);
	flog("consumer %u", line_off(line));
	return F.used_by;
}

#endif
