/* finish.c: matte, height, tile and material files after the solve. Not written yet
 * (issue 4): it records that in material.json and does nothing else. */
#include "solve/material.h"

int finish_material(const struct scan *s, struct material *m, const struct solve_opts *o,
		    const char *outdir, json_t *mj, struct sw_err *err)
{
	(void)s;
	(void)m;
	(void)o;
	(void)outdir;
	(void)err;
	json_object_set_new(mj, "finish", json_string("not implemented yet: no matte, height, tile or glTF"));
	return 0;
}
