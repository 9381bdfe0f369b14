/* button_mock.c: the mock scan button: a FIFO (button.fifo) where each write is a press.
 * Tests press it with `printf x > FIFO`. The FIFO is opened read-write so that it never
 * reports end-of-file when the last writer goes away. */
#include "rig/rig.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base/fs.h"

struct button_mock {
	int fd;
	double debounce_s;
	double last;     /* sw_now() of the last press, or 0 */
};

static int button_mock_open(struct button *b, const struct sw_config *cfg, struct sw_err *err)
{
	const char *path = cfg_str(cfg, "button.fifo");
	if (!*path)
		return sw_err_set(err, "button.fifo is not set");
	char dir[4096];
	snprintf(dir, sizeof dir, "%s", path);
	char *slash = strrchr(dir, '/');
	if (slash && slash != dir) {
		*slash = '\0';
		if (sw_mkdir_p(dir, 0755, err))
			return sw_err_prefix(err, "button.fifo");
	}
	struct stat st;
	if (stat(path, &st) < 0) {
		if (errno != ENOENT || mkfifo(path, 0660) < 0)
			return sw_err_errno(err, "button.fifo %s", path);
	} else if (!S_ISFIFO(st.st_mode)) {
		return sw_err_set(err, "button.fifo %s: exists and is not a FIFO", path);
	}
	int fd = open(path, O_RDWR | O_NONBLOCK | O_CLOEXEC);
	if (fd < 0)
		return sw_err_errno(err, "button.fifo %s", path);
	struct button_mock *m = calloc(1, sizeof *m);
	if (!m) {
		close(fd);
		return sw_err_set(err, "out of memory");
	}
	m->fd = fd;
	m->debounce_s = (double)cfg_int(cfg, "button.debounce_ms") / 1000.0;
	b->priv = m;
	return 0;
}

static int button_mock_fd(struct button *b)
{
	return ((struct button_mock *)b->priv)->fd;
}

static int button_mock_read(struct button *b, struct sw_err *err)
{
	struct button_mock *m = b->priv;
	char buf[256];
	int got = 0;
	for (;;) {
		ssize_t n = read(m->fd, buf, sizeof buf);
		if (n > 0) {
			got = 1;
			continue;
		}
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0 && errno != EAGAIN)
			return sw_err_errno(err, "reading the button FIFO");
		break;
	}
	if (!got)
		return 0;
	double now = sw_now();
	if (m->last > 0 && now - m->last < m->debounce_s)
		return 0;
	m->last = now;
	return 1;
}

static void button_mock_close(struct button *b)
{
	struct button_mock *m = b->priv;
	if (!m)
		return;
	close(m->fd);
	free(m);
	b->priv = NULL;
}

const struct button_ops button_mock_ops = {
	.name = "mock",
	.open = button_mock_open,
	.fd = button_mock_fd,
	.read = button_mock_read,
	.close = button_mock_close,
};
