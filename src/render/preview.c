/* preview.c: the default preview render. Not written yet (issue 5): it says so. */
#include "solve/material.h"

int render_preview(const char *material_dir, const char *out, struct sw_err *err)
{
	(void)out;
	return sw_err_set(err, "%s: the preview renderer is not implemented yet", material_dir);
}
