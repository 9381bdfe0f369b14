/* lights_mock.c: the mock lights backend: keeps the mask it was given and nothing else. The
 * generic lights_set (rig.c) writes the `lights MASK` trace line tests read. */
#include "rig/rig.h"

#include <stdlib.h>

struct lights_mock {
	uint32_t mask;
	int sets;
};

static int lights_mock_open(struct lights *l, const struct sw_config *cfg, struct sw_err *err)
{
	(void)cfg;
	(void)err;
	l->priv = calloc(1, sizeof(struct lights_mock));
	if (!l->priv)
		return sw_err_set(err, "out of memory");
	return 0;
}

static int lights_mock_set(struct lights *l, uint32_t mask, struct sw_err *err)
{
	(void)err;
	struct lights_mock *m = l->priv;
	m->mask = mask;
	m->sets++;
	return 0;
}

static void lights_mock_close(struct lights *l)
{
	free(l->priv);
	l->priv = NULL;
}

const struct lights_ops lights_mock_ops = {
	.name = "mock",
	.open = lights_mock_open,
	.set = lights_mock_set,
	.close = lights_mock_close,
};
