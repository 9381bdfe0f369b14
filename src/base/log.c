/* log.c: the process-wide log sink. The sink is the one deliberate global: every module logs
 * through it, and it is set once from main before threads start. */
#include "base/log.h"

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <syslog.h>
#include <systemd/sd-journal.h>
#include <time.h>

static struct {
	enum sw_log_target target;
	enum sw_log_level level;
	char ident[32];
	pthread_mutex_t lock;
} L = { SW_LOG_STDERR, SW_LOG_INFO, "swatch", PTHREAD_MUTEX_INITIALIZER };

static const char *const names[] = { "error", "warn", "info", "debug" };

void sw_log_init(enum sw_log_target target, enum sw_log_level level, const char *ident)
{
	if (target == SW_LOG_AUTO)
		target = getenv("JOURNAL_STREAM") ? SW_LOG_JOURNAL : SW_LOG_STDERR;
	L.target = target;
	L.level = level;
	if (ident)
		snprintf(L.ident, sizeof L.ident, "%s", ident);
}

void sw_log_set_level(enum sw_log_level level)
{
	L.level = level;
}

int sw_log_level_parse(const char *name, enum sw_log_level *out)
{
	for (int i = 0; i < 4; i++)
		if (strcmp(name, names[i]) == 0) {
			*out = (enum sw_log_level)i;
			return 0;
		}
	return -1;
}

void sw_log(enum sw_log_level level, const char *fmt, ...)
{
	if (level > L.level)
		return;
	char msg[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	if (L.target == SW_LOG_JOURNAL) {
		static const int prio[] = { LOG_ERR, LOG_WARNING, LOG_INFO, LOG_DEBUG };
		sd_journal_send("MESSAGE=%s", msg, "PRIORITY=%d", prio[level],
				"SYSLOG_IDENTIFIER=%s", L.ident, NULL);
		return;
	}
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	struct tm tm;
	localtime_r(&ts.tv_sec, &tm);
	pthread_mutex_lock(&L.lock);
	fprintf(stderr, "%02d:%02d:%02d.%03ld %s[%s] %s\n", tm.tm_hour, tm.tm_min, tm.tm_sec,
		ts.tv_nsec / 1000000, L.ident, names[level], msg);
	pthread_mutex_unlock(&L.lock);
}
