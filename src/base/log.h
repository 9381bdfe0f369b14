/* log.h: levelled logging to stderr, or to the journal when started by systemd
 * (JOURNAL_STREAM set, or sw_log_init(SW_LOG_JOURNAL)). */
#ifndef SW_LOG_H
#define SW_LOG_H

enum sw_log_level { SW_LOG_ERROR, SW_LOG_WARN, SW_LOG_INFO, SW_LOG_DEBUG };
enum sw_log_target { SW_LOG_AUTO, SW_LOG_STDERR, SW_LOG_JOURNAL };

void sw_log_init(enum sw_log_target target, enum sw_log_level level, const char *ident);
void sw_log_set_level(enum sw_log_level level);
/* Parses "error|warn|info|debug". Returns 0, or -1 when the name is unknown. */
int sw_log_level_parse(const char *name, enum sw_log_level *out);
void sw_log(enum sw_log_level level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#define LOG_E(...) sw_log(SW_LOG_ERROR, __VA_ARGS__)
#define LOG_W(...) sw_log(SW_LOG_WARN, __VA_ARGS__)
#define LOG_I(...) sw_log(SW_LOG_INFO, __VA_ARGS__)
#define LOG_D(...) sw_log(SW_LOG_DEBUG, __VA_ARGS__)

#endif
