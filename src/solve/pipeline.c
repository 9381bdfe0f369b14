/* pipeline.c: the solve of one scan folder. Not written yet (issue 3): it says so. */
#include "solve/pipeline.h"

#include <string.h>

void solve_opts_default(struct solve_opts *o)
{
	memset(o, 0, sizeof *o);
	o->shadow = 0.1;
	o->saturation = 0.98;
	o->flatten = 1;
	o->flatten_albedo = 1;
	o->tile = 1;
	o->roughness = 0.8;
	o->preview = 1;
}

void solve_opts_from_config(struct solve_opts *o, const struct sw_config *cfg)
{
	solve_opts_default(o);
	o->shadow = cfg_dbl(cfg, "solve.shadow");
	o->saturation = cfg_dbl(cfg, "solve.saturation");
	o->flatten = cfg_bool(cfg, "solve.flatten");
	o->flatten_sigma = cfg_dbl(cfg, "solve.flatten_sigma");
	o->flatten_albedo = cfg_bool(cfg, "solve.flatten_albedo");
	o->tile = cfg_bool(cfg, "solve.tile");
	o->tile_mm = cfg_dbl(cfg, "solve.tile_mm");
	o->tile_px = (int)cfg_int(cfg, "solve.tile_px");
	o->roughness = cfg_dbl(cfg, "solve.roughness");
	o->threads = (int)cfg_int(cfg, "solve.threads");
	o->preview = cfg_bool(cfg, "solve.preview");
}

int solve_scan(const char *scandir, const struct solve_opts *o, struct solve_result *res,
	       struct sw_err *err)
{
	(void)o;
	memset(res, 0, sizeof *res);
	return sw_err_set(err, "%s: the solver is not implemented yet", scandir);
}

void solve_result_free(struct solve_result *res)
{
	json_decref(res->material);
	res->material = NULL;
}

int calibrate_scan(const char *scandir, const char *out, json_t **calib, struct sw_err *err)
{
	(void)out;
	if (calib)
		*calib = NULL;
	return sw_err_set(err, "%s: calibration is not implemented yet", scandir);
}
