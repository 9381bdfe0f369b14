/* pipeline.c: the solve of one scan folder: load and linearise, lights (scan.json, a
 * calib.json or the sphere), flat field, normals and albedo, flattening, then the stages
 * others own (finish, export, preview), and material.json with timings of every stage. */
#include "pipeline/pipeline.h"
#include "pipeline/page.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"
#include "img/cv.h"
#include "maps/material.h"
#include "pipeline/finish.h"
#include "pipeline/stream.h"
#include "render/render.h"
#include "solve/calib.h"
#include "solve/flatten.h"
#include "solve/frames.h"
#include "solve/lightsrc.h"
#include "solve/nearlight.h"
#include "solve/highlight.h"
#include "solve/specfree.h"
#include "solve/lobe_fit.h"
#include "solve/photometric.h"
#include "solve/swatch_region.h"
#include "solve/tile.h"
#include "solve/twobead.h"

#define MATERIAL_FORMAT "swatch-material/1"

void solve_export_opts(const struct solve_opts *o, unsigned formats, struct export_opts *e)
{
	export_opts_default(e);
	if (formats)
		e->formats = formats;
	if (o->png_bits)
		e->png_bits = o->png_bits;
}

/* The defaults are the config schema's: one place says what they are. */
void solve_opts_default(struct solve_opts *o)
{
	struct sw_config *cfg = cfg_new();
	solve_opts_from_config(o, cfg);
	cfg_free(cfg);
}

void solve_opts_from_config(struct solve_opts *o, const struct sw_config *cfg)
{
	memset(o, 0, sizeof *o);
	o->shadow = cfg_dbl(cfg, "solve.shadow");
	o->saturation = cfg_dbl(cfg, "solve.saturation");
	o->highlights = cfg_bool(cfg, "solve.highlights");
	o->lobe = cfg_bool(cfg, "solve.lobe");
	o->flatten = cfg_bool(cfg, "solve.flatten");
	o->flatten_sigma = cfg_dbl(cfg, "solve.flatten_sigma");
	o->flatten_albedo = cfg_bool(cfg, "solve.flatten_albedo");
	o->tile = cfg_bool(cfg, "solve.tile");
	o->tile_mm = cfg_dbl(cfg, "solve.tile_mm");
	o->tile_px = (int)cfg_int(cfg, "solve.tile_px");
	o->raw_half = cfg_bool(cfg, "solve.raw_half");
	o->roughness = cfg_dbl(cfg, "solve.roughness");
	o->threads = (int)cfg_int(cfg, "solve.threads");
	o->preview = cfg_bool(cfg, "solve.preview");
	o->check = cfg_bool(cfg, "scan.check_relight");
	struct sw_err ferr;
	if (export_formats_parse(cfg_str(cfg, "export.formats"), &o->formats, &ferr))
		o->formats = EXPORT_PNG; /* the schema admits only what parses */
	o->png_bits = (int)cfg_int(cfg, "export.png_bits");
	o->focal_px = cfg_dbl(cfg, "camera.focal_px");
	o->sensor_width_mm = cfg_dbl(cfg, "camera.sensor_width_mm");
	o->bead_diameter_mm = cfg_dbl(cfg, "calibration.bead_diameter_mm");
	o->light_distance_mm = cfg_dbl(cfg, "calibration.light_distance_mm");
}

void solve_result_free(struct solve_result *res)
{
	json_decref(res->material);
	res->material = NULL;
}

/* Reports a stage; fails with "cancelled" when the caller asked to stop. */
static int stage(const struct solve_opts *o, const char *name, int step, int steps, struct sw_err *err)
{
	if (o->cancel && *o->cancel)
		return sw_err_set(err, "cancelled");
	if (o->progress)
		o->progress(o->user, name, step, steps);
	return 0;
}

/* The stages of one solve, known once the manifest is read, so that progress only goes
 * forward: load, calibrate, solve, flatten, matte (scans with backdrop frames), height, tile
 * (solve.tile), export, preview (solve.preview). finish_material reports its parts (matte,
 * height, tile, export) by name through plan_progress; a name reported again, or one not in
 * the list, moves nothing. */
#define PLAN_MAX 12

struct stage_plan {
	const struct solve_opts *o;  /* the caller's: progress and cancel */
	const char *names[PLAN_MAX];
	int n;
	int at;                      /* the last stage reported, 0 none */
};

static void plan_make(struct stage_plan *p, const struct solve_opts *o, const struct scan *s)
{
	memset(p, 0, sizeof *p);
	p->o = o;
	p->names[p->n++] = "load";
	p->names[p->n++] = "calibrate";
	p->names[p->n++] = "solve";
	p->names[p->n++] = "flatten";
	if (scan_role_frame(s, ROLE_BACKDROP, BACKDROP_BLACK) || scan_role_frame(s, ROLE_BACKDROP, BACKDROP_WHITE))
		p->names[p->n++] = "matte";
	p->names[p->n++] = "height";
	if (o->tile)
		p->names[p->n++] = "tile";
	p->names[p->n++] = "export";
	if (o->preview)
		p->names[p->n++] = "preview";
	if (o->check)
		p->names[p->n++] = "check";
}

static void plan_report(struct stage_plan *p, const char *name)
{
	for (int i = p->at; i < p->n; i++)
		if (!strcmp(p->names[i], name)) {
			p->at = i + 1;
			if (p->o->progress)
				p->o->progress(p->o->user, name, p->at, p->n);
			return;
		}
}

/* The pipeline's own stages: cancel, then progress. */
static int plan_stage(struct stage_plan *p, const char *name, struct sw_err *err)
{
	if (p->o->cancel && *p->o->cancel)
		return sw_err_set(err, "cancelled");
	plan_report(p, name);
	return 0;
}

/* finish_material's progress (its own step numbers are ignored). */
static void plan_progress(void *user, const char *name, int step, int steps)
{
	(void)step;
	(void)steps;
	plan_report(user, name);
}

/* What loading the manifest found doubtful (a key that looks like a typo): logged (stderr of
 * `swatch solve`, swatchd's log) and, when warnings is not NULL, added to it (material.json). */
static void scan_warnings(const struct scan *s, json_t *warnings)
{
	for (size_t i = 0; i < json_array_size(s->warnings); i++) {
		json_t *w = json_array_get(s->warnings, i);
		LOG_W("%s: %s", s->dir, json_string_value(w));
		if (warnings)
			json_array_append(warnings, w);
	}
}

/* The focal length in pixels and where it came from; 0 when unknown. */
static double pick_focal(const struct scan *s, const struct ps_frames *f, const struct solve_opts *o,
			 const char **from)
{
	if (s->focal_px > 0) {
		*from = "scan.json";
		return s->focal_px;
	}
	if (o && o->focal_px > 0) {
		*from = "config";
		return o->focal_px;
	}
	if (o && f->focal_mm > 0 && o->sensor_width_mm > 0) {
		*from = "EXIF";
		return f->focal_mm / o->sensor_width_mm * f->w;
	}
	*from = "none";
	return 0;
}

/* The white card's scan named by s's flatfield: its frames (n of w x h) and its mask (NULL
 * when it has none); dir receives its folder. */
static int flatfield_frames(const struct scan *s, double saturation, int n, int w, int h, int half,
			    struct ps_frames *wf, float **wmask, char *dir, size_t dirsz, struct sw_err *err)
{
	if (wmask)
		*wmask = NULL;
	if (s->flatfield[0] == '/')
		snprintf(dir, dirsz, "%s", s->flatfield);
	else if (scan_path(s, s->flatfield, dir, dirsz))
		return sw_err_set(err, "flatfield: path too long");
	struct scan ws;
	if (scan_load(dir, &ws, 0, err))
		return sw_err_prefix(err, "flatfield");
	/* the card's RAW frames at the size the scan's were developed at */
	if (frames_load_opts(&ws, saturation, 0, half && frames_all_raw(&ws), wf, err)) {
		scan_free(&ws);
		return sw_err_prefix(err, "flatfield %s", dir);
	}
	int rc = 0;
	if (wf->n != n || wf->w != w || wf->h != h)
		rc = sw_err_set(err, "flatfield %s: %d lights of %dx%d, but the scan has %d of %dx%d", dir, wf->n,
				wf->w, wf->h, n, w, h);
	else if (wmask && ws.mask[0] && frames_load_mask(&ws, ws.mask, w, h, wmask, err))
		rc = sw_err_prefix(err, "flatfield %s", dir);
	if (rc)
		frames_free(wf);
	scan_free(&ws);
	return rc;
}

/* The white card's frames and mask, read once a solve however many stages use them (placing
 * the lamps, their powers, the gains): a RAW card is developed once. */
struct card {
	int have;
	struct ps_frames wf;
	float *wmask;
	char dir[PATH_MAX];
};

static int card_get(struct card *cd, const struct scan *s, double saturation, const struct ps_frames *f,
		    struct sw_err *err)
{
	if (cd->have)
		return 0;
	if (flatfield_frames(s, saturation, f->n, f->w, f->h, f->half, &cd->wf, &cd->wmask, cd->dir, sizeof cd->dir,
			     err))
		return -1;
	cd->have = 1;
	return 0;
}

static void card_free(struct card *cd)
{
	if (cd->have) {
		frames_free(&cd->wf);
		free(cd->wmask);
	}
	memset(cd, 0, sizeof *cd);
}

/* The lights as points (solve/nearlight.h): the bead in 3D, each lamp on its ray from the
 * bead, where its ray from a second bead (c2, NULL none) meets it (solve/twobead.h), else at
 * the configured distance or where the shading of the white card (the scan's flat field) or
 * of the swatch puts it; the powers from that shading. What cannot be done leaves distant
 * lights and says why in c->model_note (a second bead that cannot place the lamps: why in
 * c->beads_note); only a white card that cannot be read is an error. */
static int place_lights(const struct scan *s, const struct ps_frames *f, const float *mask,
			const struct solve_opts *o, struct card *cd, struct calib *c, struct calib *c2,
			struct sw_err *err)
{
	struct nl_geom g;
	struct sw_err e = { { 0 }, 0 };
	double dia = o ? o->bead_diameter_mm : 0;
	if (nl_geom_init(&g, f->w, f->h, c->focal_px, s->mm_per_px, mask, &e) ||
	    calib_bead(c, dia, g.plane_z, &e)) {
		snprintf(c->model_note, sizeof c->model_note, "distant lights: %s", e.msg);
		return 0;
	}
	struct nl_fit_opts fo = { o ? o->light_distance_mm : 0, "shading", NULL };
	if (c2) {
		char why[200];
		if (calib_bead(c2, dia, g.plane_z, &e))
			snprintf(c->beads_note, sizeof c->beads_note, "a second bead at (%.1f, %.1f), but %s: one bead",
				 c2->center[0], c2->center[1], e.msg);
		else if (tb_place(c, c2, why, sizeof why))
			snprintf(c->beads_note, sizeof c->beads_note, "two beads, but %s: the lamps placed from one bead",
				 why);
		else {
			fo.positions_from = "two-beads";
			if (fo.distance_mm > 0)
				snprintf(c->beads_note, sizeof c->beads_note, "calibration.light_distance_mm (%.0f) not used: "
					 "two beads place the lamps", fo.distance_mm);
			fo.distance_mm = 0;
		}
	}
	if (!(fo.distance_mm > 0) && s->flatfield[0]) {
		if (card_get(cd, s, o ? o->saturation : 0.98, f, err))
			return -1;
		fo.from = "white card";
		return nl_place_lights(c, &g, &cd->wf, cd->wmask, &fo, err);
	}
	if (!(fo.distance_mm > 0) && (scan_role_frame(s, ROLE_BACKDROP, BACKDROP_BLACK) ||
				      scan_role_frame(s, ROLE_BACKDROP, BACKDROP_WHITE))) {
		snprintf(c->model_note, sizeof c->model_note, "distant lights: a perforated swatch shows its backdrop "
			 "through its holes, so its shading cannot place the lamps; set calibration.light_distance_mm "
			 "or give the scan a white card (flatfield)");
		return 0;
	}
	return nl_place_lights(c, &g, f, mask, &fo, err);
}

/* Sphere and lights from the frames. */
static int calibrate_frames(const struct scan *s, const struct ps_frames *f, const float *mask,
			    const struct solve_opts *o, struct card *cd, struct calib *c, const char **focal_from,
			    struct sw_err *err)
{
	memset(c, 0, sizeof *c);
	double focal = pick_focal(s, f, o, focal_from);
	if (calib_find_sphere(f, s, mask, focal, c, err))
		return -1;
	/* a second bead (under perspective: it serves only to place the lamps in 3D), found
	 * before the highlights: each bead mirrors the other, lit */
	struct calib c2;
	int two = 1;
	if (c->perspective) {
		two = calib_find_second_bead(f, mask, c, &c2, c->beads_note, sizeof c->beads_note, err);
		if (two < 0)
			return -1;
	}
	if (calib_lights(f, focal, c, err))
		return -1;
	if (!c->perspective)
		return 0;
	struct sw_err e2 = { { 0 }, 0 };
	if (two == 0 && calib_lights(f, focal, &c2, &e2)) {
		snprintf(c->beads_note, sizeof c->beads_note, "a second bead at (%.1f, %.1f) r %.1f, but %s: one bead",
			 c2.center[0], c2.center[1], c2.radius, e2.msg);
		two = 1;
	}
	return place_lights(s, f, mask, o, cd, c, two == 0 ? &c2 : NULL, err);
}

int calibrate_scan_opts(const char *scandir, const char *out, const struct solve_opts *o,
			json_t **calib, struct sw_err *err)
{
	if (calib)
		*calib = NULL;
	struct solve_opts def;
	if (!o) {
		solve_opts_default(&def);
		o = &def;
	}
	struct scan s;
	struct ps_frames f;
	float *mask = NULL;
	if (stage(o, "load", 1, 2, err))
		return -1;
	if (scan_load(scandir, &s, 0, err))
		return -1;
	scan_warnings(&s, NULL);
	int rc = -1;
	if (frames_load(&s, o->saturation, &f, err))
		goto out_scan;
	if (s.mask[0] && frames_load_mask(&s, s.mask, f.w, f.h, &mask, err))
		goto out;
	if (stage(o, "calibrate", 2, 2, err))
		goto out;
	struct calib c;
	const char *focal_from;
	struct card cd = { 0 };
	rc = calibrate_frames(&s, &f, mask, o, &cd, &c, &focal_from, err);
	card_free(&cd);
	if (rc)
		goto out;
	rc = -1;
	json_t *j = calib_to_json(&c);
	json_object_set_new(j, "focal_from", json_string(focal_from));
	json_object_set_new(j, "scan", json_string(scandir));
	if (s.warnings)
		json_object_set(j, "warnings", s.warnings);
	char path[PATH_MAX];
	if (!out) {
		snprintf(path, sizeof path, "%s/calib.json", scandir);
		out = path;
	}
	if (sw_json_write_atomic(out, j, err)) {
		json_decref(j);
		goto out;
	}
	if (calib)
		*calib = j;
	else
		json_decref(j);
	rc = 0;
out:
	free(mask);
	frames_free(&f);
out_scan:
	scan_free(&s);
	return rc;
}

int calibrate_scan(const char *scandir, const char *out, json_t **calib, struct sw_err *err)
{
	return calibrate_scan_opts(scandir, out, NULL, calib, err);
}

/* Per-light gain maps from a white-card scan: gain_k = c * L_kz / W_k, so every corrected
 * light acts as a unit light at infinity over the card. Sets intensity[k] to the lights'
 * relative mean strengths (recorded; the corrected frames are equal). */
static int load_flatfield(const struct scan *s, const struct ps_frames *f, struct ps_lights *L,
			  double saturation, struct card *cd, float ***gain_out, json_t *info, struct sw_err *err)
{
	if (card_get(cd, s, saturation, f, err))
		return -1;
	const char *dir = cd->dir;
	const struct ps_frames *wf = &cd->wf;
	int rc = -1;
	size_t np = (size_t)f->w * (size_t)f->h;
	float **gain = sw_xcalloc((size_t)f->n, sizeof *gain);
	double mean[SCAN_MAX_LIGHTS], all = 0;
	for (int k = 0; k < f->n; k++) {
		struct img lum, bl;
		if (img_alloc(&lum, f->w, f->h, 1, IMG_F32, err))
			goto out;
		float *d = lum.data;
		for (size_t i = 0; i < np; i++)
			d[i] = ps_lum(wf, k, i);
		int r = cvw_gaussian_blur(&lum, &bl, 2.0, 0, err);
		img_free(&lum);
		if (r)
			goto out;
		gain[k] = bl.data; /* steal */
		double lz = L->dir[k][2] > 0.05 ? L->dir[k][2] : 0.05, sum = 0;
		for (size_t i = 0; i < np; i++)
			sum += gain[k][i];
		mean[k] = sum / (double)np / lz;
		all += mean[k] / f->n;
		if (!(mean[k] > 1e-6)) {
			sw_err_set(err, "flatfield %s: light %d's white-card frame is black", dir, k);
			goto out;
		}
	}
	for (int k = 0; k < f->n; k++) {
		double lz = L->dir[k][2] > 0.05 ? L->dir[k][2] : 0.05;
		float floor_v = (float)(1e-3 * mean[k] * lz);
		for (size_t i = 0; i < np; i++) {
			float wv = gain[k][i] > floor_v ? gain[k][i] : floor_v;
			gain[k][i] = (float)(all * lz) / wv;
		}
		L->intensity[k] = 1.0;
	}
	json_t *ii = json_array();
	for (int k = 0; k < f->n; k++)
		json_array_append_new(ii, json_real(mean[k] / all));
	json_object_set_new(info, "flatfield", json_string(dir));
	json_object_set_new(info, "flatfield_intensities", ii);
	*gain_out = gain;
	gain = NULL;
	rc = 0;
out:
	if (gain) {
		for (int k = 0; k < f->n; k++)
			free(gain[k]);
		free(gain);
	}
	return rc;
}

static json_t *lights_json(const struct ps_lights *L, const struct calib *c)
{
	json_t *a = json_array();
	for (int k = 0; k < L->n; k++) {
		json_t *o = json_object();
		json_object_set_new(o, "index", json_integer(k));
		/* point lights: the direction and relative irradiance at the swatch centre (the
		 * solve's own are those scaled by nl_apply) */
		json_object_set_new(o, "direction", sw_json_vec(c && c->point ? c->lights[k].dir : L->dir[k], 3));
		json_object_set_new(o, "intensity", json_real(c && c->point ? c->lights[k].intensity : L->intensity[k]));
		if (c && (c->lights[k].highlight[0] != 0 || c->lights[k].highlight[1] != 0))
			json_object_set_new(o, "highlight", sw_json_vec(c->lights[k].highlight, 2));
		if (c && c->point) {
			json_object_set_new(o, "position", sw_json_vec(c->lights[k].position, 3));
			json_object_set_new(o, "power", json_real(c->lights[k].power));
		}
		json_array_append_new(a, o);
	}
	return a;
}

/* One solve in progress: what the stages hand each other. */
struct solve_run {
	const char *scandir;
	const struct solve_opts *o;  /* the caller's, or o_half */
	struct solve_opts o_half;    /* solve.raw_half: the options in pixels halved */
	int half;                    /* the RAW frames developed at half size */
	struct card card;            /* the white card's frames, once read */
	struct stage_plan plan;
	struct scan s;
	int have_scan;
	struct ps_frames f;
	int streamed;
	float *mask, *weight, **gain;
	struct material m;
	struct img region;     /* the swatch found from the relief when the scan has no mask */
	struct ps_lights L;
	struct calib c;
	int have_sphere;
	int point;             /* point lights: the frames scaled by nl_apply, normals by nl_correct */
	struct nl_geom g;
	double nl_scale;
	char outdir[PATH_MAX];
	char mj_path[PATH_MAX + 16];
	json_t *mj, *inputs, *timings, *warnings;
	json_t *cpu;           /* material.json "cpu_timings": each stage's CPU seconds, every thread */
};

/* Full-frame pixel coordinates (pixel centres at integers) on the half-size grid, where pixel
 * j covers the full frame's pixels 2j and 2j + 1. */
static double half_coord(double v)
{
	return (v - 0.5) / 2.0;
}

/* The frames were developed at half size: every length in the scan's pixels halves (focal
 * length, the sphere), mm_per_px doubles, and the options given in pixels halve (tile_px,
 * flatten_sigma, camera.focal_px), so that the maps describe the same swatch in mm. */
static void halve_run(struct solve_run *r)
{
	r->half = 1;
	struct scan *s = &r->s;
	if (s->focal_px > 0)
		s->focal_px /= 2.0;
	if (s->mm_per_px > 0)
		s->mm_per_px *= 2.0;
	if (s->has_sphere) {
		s->sphere_center[0] = half_coord(s->sphere_center[0]);
		s->sphere_center[1] = half_coord(s->sphere_center[1]);
		s->sphere_radius /= 2.0;
	}
	r->o_half = *r->o;
	struct solve_opts *h = &r->o_half;
	if (h->tile_px > 0)
		h->tile_px = h->tile_px / 2 > 1 ? h->tile_px / 2 : 1;
	if (h->flatten_sigma > 0)
		h->flatten_sigma /= 2.0;
	if (h->focal_px > 0)
		h->focal_px /= 2.0;
	r->o = h;
}

/* A calib.json made on full-size frames, for frames developed at half size: its circle, its
 * highlights, its focal length and its frame on the half grid (positions in mm stay). */
static void halve_calib(struct calib *c, int w, int h)
{
	if (c->w == w && c->h == h)
		return; /* made on half-size frames already */
	c->center[0] = half_coord(c->center[0]);
	c->center[1] = half_coord(c->center[1]);
	c->radius /= 2.0;
	c->focal_px /= 2.0;
	for (int k = 0; k < c->n; k++) {
		double *hl = c->lights[k].highlight;
		if (hl[0] != 0 || hl[1] != 0) {
			hl[0] = half_coord(hl[0]);
			hl[1] = half_coord(hl[1]);
		}
	}
	c->w = w;
	c->h = h;
}

/* load: the manifest, the frames (from the capture's stream when they match, else from disk),
 * the mask and the outputs; material.json's inputs. Makes the plan, so reports itself. */
static int st_load(struct solve_run *r, struct sw_err *err)
{
	const struct solve_opts *o = r->o;
	if (scan_load(r->scandir, &r->s, 0, err))
		return -1;
	r->have_scan = 1;
	scan_warnings(&r->s, r->warnings);
	plan_make(&r->plan, o, &r->s);
	if (plan_stage(&r->plan, "load", err))
		return -1;
	if (o->outdir)
		snprintf(r->outdir, sizeof r->outdir, "%s", o->outdir);
	else
		snprintf(r->outdir, sizeof r->outdir, "%s/material", r->scandir);
	snprintf(r->mj_path, sizeof r->mj_path, "%s/material.json", r->outdir);
	int has_dark = scan_role_frame(&r->s, ROLE_DARK, BACKDROP_NONE) != NULL;
	/* solve.raw_half: RAW frames developed at half size (one pixel a Bayer quad) */
	int half = o->raw_half && frames_all_raw(&r->s);
	if (o->raw_half && !half)
		json_array_append_new(r->warnings, json_string("solve.raw_half: the scan's frames are not all RAW "
							       "files: solved at their full size"));
	struct solve_prepared *prep = o->prepared;
	r->streamed = prep && prep->f.n == r->s.nlights && frames_complete(&prep->f, has_dark) &&
		      prep->f.saturation == o->saturation && prep->f.half == half;
	if (r->streamed) {
		r->f = prep->f;
		memset(&prep->f, 0, sizeof prep->f);
	} else if (frames_load_opts(&r->s, o->saturation, 0, half, &r->f, err)) {
		return sw_err_prefix(err, "load");
	}
	if (r->f.half)
		halve_run(r);
	o = r->o;
	if (r->s.mask[0] && frames_load_mask(&r->s, r->s.mask, r->f.w, r->f.h, &r->mask, err))
		return sw_err_prefix(err, "load");
	/* the outputs: faulted in while capturing (streamed), else now, so that the solve pays
	 * no page faults */
	struct material *m = &r->m;
	if (prep && prep->normal.data && prep->normal.w == r->f.w && prep->normal.h == r->f.h) {
		m->normal = prep->normal;
		m->albedo = prep->albedo;
		m->confidence = prep->conf;
		memset(&prep->normal, 0, sizeof prep->normal);
		memset(&prep->albedo, 0, sizeof prep->albedo);
		memset(&prep->conf, 0, sizeof prep->conf);
	} else if (ps_outputs_alloc(r->f.w, r->f.h, &m->normal, &m->albedo, &m->confidence, 1, err)) {
		return sw_err_prefix(err, "load");
	}
	const struct scan *s = &r->s;
	json_object_set_new(r->mj, "format", json_string(MATERIAL_FORMAT));
	json_object_set_new(r->mj, "scan", json_string(s->id[0] ? s->id : r->scandir));
	r->inputs = json_object();
	json_object_set_new(r->inputs, "dir", json_string(r->scandir));
	json_object_set_new(r->inputs, "color", json_string(s->srgb ? "srgb" : "linear"));
	json_object_set_new(r->inputs, "lights", json_integer(r->f.n));
	double size[2] = { r->f.w, r->f.h };
	json_object_set_new(r->inputs, "size", sw_json_vec(size, 2));
	json_object_set_new(r->inputs, "dark", json_boolean(r->f.dark_present));
	json_object_set_new(r->inputs, "streamed", json_boolean(r->streamed));
	json_object_set_new(r->inputs, "raw_half", json_boolean(r->half));
	json_object_set_new(r->inputs, "mask", s->mask[0] ? json_string(s->mask) : json_null());
	if (s->mm_per_px > 0)
		json_object_set_new(r->inputs, "mm_per_px", json_real(s->mm_per_px));
	json_object_set_new(r->mj, "inputs", r->inputs);
	return 0;
}

static int near_calibrate(struct solve_run *r, struct sw_err *err);

/* calibrate: the light directions by lightsrc's rule (scan.json, a calib.json, or the sphere
 * in the frames), the sphere's circle, the flat field applied to the frames. */
static int calibrate_stage(struct solve_run *r, struct sw_err *err)
{
	const struct solve_opts *o = r->o;
	const struct scan *s = &r->s;
	struct ps_frames *f = &r->f;
	struct calib *c = &r->c;
	const char *lights_from;
	char from_buf[PATH_MAX + 32];
	r->L.n = f->n;
	char calib_path[PATH_MAX], note[PATH_MAX + 160];
	int src = lightsrc_find(s, o->calib, f->n, c, calib_path, sizeof calib_path, note, sizeof note, err);
	if (src < 0)
		return sw_err_prefix(err, "calibrate");
	if (note[0])
		json_array_append_new(r->warnings, json_string(note));
	if (src == LIGHTSRC_SCAN) {
		lights_from = "scan.json";
		for (int k = 0; k < f->n; k++) {
			memcpy(r->L.dir[k], s->lights[k], sizeof r->L.dir[k]);
			r->L.intensity[k] = 1.0;
		}
	} else if (src == LIGHTSRC_FILE || src == LIGHTSRC_FOUND) {
		if (r->half)
			halve_calib(c, f->w, f->h);
		snprintf(from_buf, sizeof from_buf, "calib.json %s", calib_path);
		lights_from = from_buf;
		r->have_sphere = c->radius > 0;
	} else {
		const char *focal_from;
		if (calibrate_frames(s, f, r->mask, o, &r->card, c, &focal_from, err))
			return sw_err_prefix(err, "calibrate");
		lights_from = "sphere";
		r->have_sphere = 1;
		json_object_set_new(r->mj, "projection", json_string(c->perspective ? "perspective" : "orthographic"));
		json_object_set_new(r->mj, "focal_from", json_string(focal_from));
		if (!c->perspective)
			json_array_append_new(r->warnings, json_string("no focal length known: light directions "
								       "assume an orthographic view"));
	}
	if (!s->has_lights)
		for (int k = 0; k < f->n; k++) {
			memcpy(r->L.dir[k], c->lights[k].dir, sizeof r->L.dir[k]);
			r->L.intensity[k] = c->lights[k].intensity > 0 ? c->lights[k].intensity : 1.0;
		}
	if (!r->have_sphere && s->has_sphere) {
		c->center[0] = s->sphere_center[0];
		c->center[1] = s->sphere_center[1];
		c->radius = s->sphere_radius;
		snprintf(c->sphere_from, sizeof c->sphere_from, "scan.json");
		r->have_sphere = 1;
	}
	json_object_set_new(r->mj, "lights_from", json_string(lights_from));
	if (r->have_sphere) {
		json_t *sp = json_object();
		json_object_set_new(sp, "center", sw_json_vec(c->center, 2));
		json_object_set_new(sp, "radius", json_real(c->radius));
		json_object_set_new(sp, "from", json_string(c->sphere_from));
		json_object_set_new(r->mj, "sphere", sp);
	}
	if (!s->has_lights && c->point && near_calibrate(r, err))
		return sw_err_prefix(err, "calibrate");
	if (!r->point && s->flatfield[0]) {
		if (load_flatfield(s, f, &r->L, o->saturation, &r->card, &r->gain, r->inputs, err))
			return sw_err_prefix(err, "calibrate");
		frames_apply_gain(f, r->gain);
	}
	json_object_set_new(r->mj, "light_model", json_string(r->point ? "point" : "distant"));
	if (!s->has_lights && c->model_note[0])
		json_object_set_new(r->mj, "light_model_note", json_string(c->model_note));
	if (r->point) {
		json_object_set_new(r->mj, "light_positions_from", json_string(c->position_from));
		json_object_set_new(r->mj, "light_powers_from", json_string(c->power_from[0] ? c->power_from : "file"));
		if (c->power_note[0])
			json_object_set_new(r->mj, "light_powers_note", json_string(c->power_note));
	}
	json_object_set_new(r->mj, "lights", lights_json(&r->L, r->have_sphere && !s->has_lights ? c : NULL));
	return 0;
}

/* calibrate, then the white card's frames go: nothing after the calibration reads them */
static int st_calibrate(struct solve_run *r, struct sw_err *err)
{
	int rc = calibrate_stage(r, err);
	card_free(&r->card);
	return rc;
}

/* calibrate with point lights: the geometry of this scan (its plane and centre), the powers
 * (the white card's when the scan has a flat field, which then corrects only what the point
 * lights leave: lamp anisotropy, vignetting), the frames scaled, the solve's lights. 0 with
 * r->point 0 when this scan lacks what point lights need (a warning says so). */
static int near_calibrate(struct solve_run *r, struct sw_err *err)
{
	const struct scan *s = &r->s;
	struct ps_frames *f = &r->f;
	struct calib *c = &r->c;
	struct sw_err e = { { 0 }, 0 };
	const char *focal_from;
	double focal = pick_focal(s, f, r->o, &focal_from);
	if (nl_geom_init(&r->g, f->w, f->h, focal > 0 ? focal : c->focal_px, s->mm_per_px, r->mask, &e)) {
		char msg[sizeof e.msg + 64];
		snprintf(msg, sizeof msg, "the calibration's point lights taken as distant: %s", e.msg);
		json_array_append_new(r->warnings, json_string(msg));
		c->point = 0;
		return 0;
	}
	nl_at_ref(c, r->g.ref);
	double power[SCAN_MAX_LIGHTS];
	for (int k = 0; k < f->n; k++)
		power[k] = c->lights[k].power;
	if (s->flatfield[0]) {
		double irr[SCAN_MAX_LIGHTS];
		if (card_get(&r->card, s, r->o->saturation, f, err))
			return -1;
		const char *dir = r->card.dir;
		int rc = nl_card_residual(c, &r->g, &r->card.wf, r->card.wmask, &r->gain, irr, err);
		if (rc)
			return sw_err_prefix(err, "flatfield %s", dir);
		json_t *ii = json_array();
		double pm = 0;
		for (int k = 0; k < f->n; k++) {
			double v[3];
			for (int i = 0; i < 3; i++)
				v[i] = c->lights[k].position[i] - r->g.ref[i];
			power[k] = irr[k] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
			pm += power[k] / f->n;
			json_array_append_new(ii, json_real(irr[k]));
		}
		for (int k = 0; k < f->n; k++)
			c->lights[k].power = power[k] / pm;
		nl_at_ref(c, r->g.ref);
		snprintf(c->power_from, sizeof c->power_from, "white card");
		c->power_note[0] = '\0';
		json_object_set_new(r->inputs, "flatfield", json_string(dir));
		json_object_set_new(r->inputs, "flatfield_intensities", ii);
		json_object_set_new(r->inputs, "flatfield_model", json_string("point lights: the card's powers, its gains "
									       "what the point lights leave"));
	}
	nl_apply(f, c, &r->g, power, r->gain, r->mask, r->o->threads, &r->nl_scale);
	nl_solve_lights(c, &r->L);
	r->point = 1;
	return 0;
}

/* highlights and lobe: glints out of the normals and albedo (solve/highlight.h) and the
 * reflectance lobe fitted to what is left (solve/lobe_fit.h); material.json's "highlights"
 * and "reflectance" (and "shading", for the preview, when a lobe is found). */
static int st_highlights(struct solve_run *r, struct sw_err *err)
{
	struct material *m = &r->m;
	size_t np = (size_t)r->f.w * (size_t)r->f.h;
	uint8_t *drop = sw_xmalloc(np);
	struct hl_opts ho = { .shadow = r->o->shadow, .threads = r->o->threads };
	struct hl_stats hs;
	memset(drop, 0, np);
	memset(&hs, 0, sizeof hs);
	if (r->o->highlights &&
	    hl_reject(&r->f, &r->L, r->mask, &ho, &m->normal, &m->albedo, &m->confidence, drop, &hs, err)) {
		free(drop);
		return -1;
	}
	json_t *h = json_object();
	json_object_set_new(h, "pixels_tested", json_integer(hs.pixels));
	json_object_set_new(h, "pixels_rejected", json_integer(hs.rejected));
	json_object_set_new(h, "pixels_unshadowed", json_integer(hs.unshadowed));
	json_object_set_new(h, "samples_rejected", json_integer(hs.samples));
	json_t *pl = json_array();
	for (int k = 0; k < r->f.n; k++)
		json_array_append_new(pl, json_integer(hs.per_light[k]));
	json_object_set_new(h, "per_light", pl);
	json_object_set_new(h, "enabled", json_boolean(r->o->highlights));
	if (r->o->highlights) {
		/* a shiny swatch: normals and albedo again from its colour's part orthogonal to
		 * white, which the specular lobe does not reach (solve/specfree.h) */
		struct sf_opts so = { .shadow = r->o->shadow, .threads = r->o->threads };
		struct sf_stats ss;
		if (sf_solve(&r->f, &r->L, r->mask, &so, &m->normal, &m->albedo, &ss, err)) {
			json_decref(h);
			free(drop);
			return -1;
		}
		json_t *sf = json_object();
		json_object_set_new(sf, "white_share", json_real(ss.white_share));
		json_object_set_new(sf, "blocks", json_integer(ss.blocks));
		json_object_set_new(sf, "gate", json_real(SF_GATE));
		json_object_set_new(sf, "applied", json_boolean(ss.shiny));
		json_object_set_new(sf, "pixels", json_integer(ss.pixels));
		json_object_set_new(sf, "note", json_string(ss.shiny ? "shiny: normals and albedo from the colour's part orthogonal to white where the colour holds enough of it"
							    : ss.white_share < 0 ? "too little colour to tell: normals from the luminance"
										 : "not shiny: normals from the luminance"));
		json_object_set_new(h, "specular_free", sf);
	}
	json_object_set_new(r->mj, "highlights", h);
	if (!r->o->lobe) {
		free(drop);
		return 0;
	}
	struct lobe_fit_opts lo = { .shadow = r->o->shadow, .threads = r->o->threads, .highlights = r->o->highlights };
	struct lobe_fit_report rep;
	if (lobe_fit(&r->f, &r->L, r->mask, &m->normal, &m->confidence, drop, &lo, &m->lobe, &rep, err)) {
		free(drop);
		return -1;
	}
	free(drop);
	json_object_set_new(r->mj, "reflectance", lobe_report_json(&m->lobe, &rep));
	if (m->lobe.found)
		json_object_set_new(r->mj, "shading", lobe_shading_json(&m->lobe));
	return 0;
}

/* solve: normals, albedo and confidence; the frames are given back after it. */
static int st_solve(struct solve_run *r, struct sw_err *err)
{
	const struct solve_opts *o = r->o;
	struct material *m = &r->m;
	struct ps_opts po = { o->shadow, o->saturation, o->threads, 0 };
	struct ps_stats st;
	if (ps_solve_into(&r->f, &r->L, r->mask, &po, &m->normal, &m->albedo, &m->confidence, &st, err))
		return sw_err_prefix(err, "solve");
	/* glints out, in the kernel's own model (each light at the reference point), before the
	 * point lights' per-pixel correction below */
	if ((o->highlights || o->lobe) && st_highlights(r, err))
		return sw_err_prefix(err, "solve");
	if (r->point)
		nl_correct(&r->g, &r->L, nl_mean_distance(&r->c), &m->normal, &m->albedo, r->mask, r->nl_scale, o->threads);
	frames_free(&r->f);
	json_t *th = json_object();
	json_object_set_new(th, "shadow", json_real(o->shadow));
	json_object_set_new(th, "saturation", json_real(o->saturation));
	json_object_set_new(r->mj, "thresholds", th);
	json_t *rs = json_object();
	json_object_set_new(rs, "pixels", json_integer(st.pixels));
	json_object_set_new(rs, "unsolved", json_integer(st.fallback));
	json_object_set_new(rs, "mean_lights_used", json_real(st.mean_lights));
	json_object_set_new(rs, "relative_rms_mean", json_real(st.resid_mean));
	json_object_set_new(rs, "relative_rms_median", json_real(st.resid_median));
	json_object_set_new(rs, "relative_rms_p90", json_real(st.resid_p90));
	json_object_set_new(rs, "threads", json_integer(st.threads));
	json_object_set_new(r->mj, "residual", rs);
	return 0;
}

/* flatten: the low frequencies out of the normals (and albedo), weighted by confidence and
 * the mask, the bead kept out; the mask joins the material. Without a mask, and with the
 * tile on, the swatch's region found from the flattened relief (r->region, for the tile). */
static int st_flatten(struct solve_run *r, struct sw_err *err)
{
	const struct solve_opts *o = r->o;
	struct material *m = &r->m;
	const struct calib *c = &r->c;
	size_t np = (size_t)m->normal.w * (size_t)m->normal.h;
	r->weight = flatten_weight(m->confidence.data, r->mask, np, o->threads);
	if (!r->weight)
		return sw_err_set(err, "flatten: out of memory");
	if (r->have_sphere) {
		/* the bead is no fabric: keep it out of every blur */
		double rad = c->radius * 1.2 + 2;
		for (int y = (int)fmax(0, c->center[1] - rad); y <= (int)fmin(m->normal.h - 1, c->center[1] + rad); y++)
			for (int x = (int)fmax(0, c->center[0] - rad); x <= (int)fmin(m->normal.w - 1, c->center[0] + rad); x++)
				if (hypot(x - c->center[0], y - c->center[1]) <= rad)
					r->weight[(size_t)y * (size_t)m->normal.w + (size_t)x] = 0;
	}
	double period = 0, sigma = o->flatten_sigma;
	json_t *fl = json_object();
	/* point lights put the falloff in the model: what the albedo keeps at low frequencies is
	 * the swatch's own colour (a plaid's), not illumination, so it is not flattened */
	int fl_albedo = o->flatten_albedo && !r->point;
	if ((o->flatten || fl_albedo) && !(sigma > 0)) {
		period = flatten_weave_period(&m->normal, r->weight);
		sigma = flatten_auto_sigma(m->normal.w, m->normal.h, period);
		json_object_set_new(fl, "weave_period_px", json_real(period));
	}
	json_object_set_new(fl, "normals", json_boolean(o->flatten));
	json_object_set_new(fl, "albedo", json_boolean(fl_albedo));
	if (o->flatten_albedo && !fl_albedo)
		json_object_set_new(fl, "albedo_note", json_string("point lights: the falloff is in the light model, "
								   "the albedo's low frequencies are the swatch's"));
	json_object_set_new(fl, "sigma_px", json_real(sigma));
	json_object_set_new(fl, "sigma_from", json_string(o->flatten_sigma > 0 ? "options" : "auto"));
	json_object_set_new(r->mj, "flatten", fl);
	if ((o->flatten || fl_albedo) &&
	    flatten_maps(o->flatten ? &m->normal : NULL, fl_albedo ? &m->albedo : NULL, r->weight, sigma,
			 o->threads, err))
		return -1;
	SW_FREE(r->weight); /* nothing after flattening reads it */
	if (r->mask) {
		/* nothing after this reads r->mask: the material takes it, no copy */
		m->mask = (struct img){ m->normal.w, m->normal.h, 1, IMG_F32, r->mask };
		r->mask = NULL;
	}
	json_t *sj = NULL;
	if (!o->tile) {
		/* no tile: nothing reads the region */
	} else if (m->mask.data) {
		sj = json_pack("{s:s}", "from", "mask");
	} else {
		/* no mask (a swatchd scan): the tile is searched and cut where the relief says
		 * the swatch is, not over the table and the bead beside it */
		double t0 = sw_now(), bead[3] = { c->center[0], c->center[1], r->have_sphere ? c->radius : 0 };
		/* the relief's lattice over the whole frame (the table is flat: it adds nothing to
		 * the normals' autocorrelation), to tell the weave from what merely has relief */
		struct material nm;
		memset(&nm, 0, sizeof nm);
		nm.normal = m->normal;
		struct tile_opts to;
		tile_opts_default(&to);
		to.threads = o->threads;
		struct tile_lattice lat;
		if (tile_find_lattice(&nm, &to, &lat, err))
			return sw_err_prefix(err, "swatch region");
		const double lv[2][2] = { { lat.relief.a[0], lat.relief.a[1] }, { lat.relief.b[0], lat.relief.b[1] } };
		struct swatch_region sr;
		if (swatch_region_find(&m->normal, bead, lv, lat.relief.dim == 2 ? 2 : 0, o->threads, &r->region, &sr, err))
			return -1;
		sj = json_pack("{s:s, s:s, s:f, s:f, s:b, s:f}", "from", sr.found ? "relief" : sr.fills ? "frame" : "none", "why", sr.why,
			       "decades", sr.decades, "cell_px", sr.cell_px, "repeat", sr.lattice_vectors > 0, "seconds",
			       sw_now() - t0);
		if (sr.found || sr.fills) {
			json_object_set_new(sj, "box_px", json_pack("[i, i, i, i]", sr.box[0], sr.box[1], sr.box[2], sr.box[3]));
			json_object_set_new(sj, "fraction", json_real(sr.fraction));
		}
		LOG_I("swatch region: %s", sr.why);
	}
	if (sj)
		json_object_set_new(r->mj, "swatch_region", sj);
	m->mm_per_px = r->s.mm_per_px;
	return 0;
}

/* finish: the stages others own (matte, height, tile, the tile's exports, the material
 * files), which report their parts into the plan and time themselves: their times are listed
 * beside the others, as "matte", "height", "tile", "export_tile". */
static int st_finish(struct solve_run *r, struct sw_err *err)
{
	if (sw_mkdir_p(r->outdir, 0755, err))
		return -1;
	/* the same array: finish adds its warnings (a material with no seamless tile) to it */
	json_object_set(r->mj, "warnings", r->warnings);
	struct solve_opts fo = *r->o;
	fo.progress = plan_progress;
	fo.user = &r->plan;
	if (finish_material(&r->s, &r->m, r->region.data ? &r->region : NULL, &fo, r->outdir, r->mj, err))
		return sw_err_prefix(err, "finish");
	json_t *ft = json_object_get(json_object_get(r->mj, "finish"), "timings");
	const char *fk;
	json_t *fv;
	json_object_foreach(ft, fk, fv) {
		char name[64];
		snprintf(name, sizeof name, "%s", fk);
		size_t n = strlen(name);
		if (n > 2 && strcmp(name + n - 2, "_s") == 0)
			name[n - 2] = '\0';
		if (strcmp(name, "export") == 0)
			snprintf(name, sizeof name, "export_tile");
		json_object_set(r->timings, name, fv);
	}
	return 0;
}

/* export: the full-frame maps, then material.json (before the preview, which reads it: tile
 * size, shading; written again at the end with the preview's time and any warning). */
static int st_export(struct solve_run *r, struct sw_err *err)
{
	json_t *files = json_object();
	json_object_set_new(r->mj, "maps", files);
	struct export_opts eo;
	solve_export_opts(r->o, r->o->formats, &eo);
	if (export_maps_as(r->outdir, &r->m, &eo, files, err))
		return sw_err_prefix(err, "export");
	json_object_set(r->mj, "timings", r->timings);
	json_object_set(r->mj, "warnings", r->warnings);
	return sw_json_write_atomic(r->mj_path, r->mj, err);
}

/* preview: the default render of the material folder; a failure is a warning, not an error. */
static int st_preview(struct solve_run *r, struct sw_err *err)
{
	(void)err;
	char prev[PATH_MAX + 16];
	snprintf(prev, sizeof prev, "%s/preview.png", r->outdir);
	struct sw_err perr = { { 0 }, 0 };
	if (render_preview(r->outdir, prev, &perr)) {
		char msg[sizeof perr.msg + 16];
		snprintf(msg, sizeof msg, "preview: %s", perr.msg);
		json_array_append_new(r->warnings, json_string(msg));
	}
	return 0;
}

/* check: the leave-one-light-out relighting check (scan.check_relight), for the results
 * page; the solve's frames are let go first (the check loads its own). Not an error when it
 * cannot run: a warning. */
static int st_check(struct solve_run *r, struct sw_err *err)
{
	(void)err;
	frames_free(&r->f);
	finish_check(r->scandir, r->o, r->mj, r->warnings);
	return 0;
}

/* The solve's stages in order. Before each: cancel, then its progress (load reports itself,
 * once the plan is known; finish's parts report through the plan); each is timed under its
 * name in material.json's timings. */
static const struct solve_stage {
	const char *name;
	int (*run)(struct solve_run *r, struct sw_err *err);
	int reports;   /* the driver reports the stage by name in the plan */
} solve_stages[] = {
	{ "load", st_load, 0 },
	{ "calibrate", st_calibrate, 1 },
	{ "solve", st_solve, 1 },
	{ "flatten", st_flatten, 1 },
	{ "finish", st_finish, 0 },
	{ "export", st_export, 1 },
	{ "preview", st_preview, 1 },
	{ "check", st_check, 1 },
};

int solve_scan(const char *scandir, const struct solve_opts *o, struct solve_result *res,
	       struct sw_err *err)
{
	memset(res, 0, sizeof *res);
	struct solve_run r;
	memset(&r, 0, sizeof r);
	r.scandir = scandir;
	r.o = o;
	r.timings = json_object();
	r.cpu = json_object();
	r.mj = json_object();
	r.warnings = json_array();
	double t_start = sw_now();
	int rc = -1;
	for (size_t i = 0; i < sizeof solve_stages / sizeof solve_stages[0]; i++) {
		const struct solve_stage *st = &solve_stages[i];
		if ((st->run == st_preview && !o->preview) || (st->run == st_check && !o->check))
			continue;
		if (o->cancel && *o->cancel) {
			sw_err_set(err, "cancelled");
			goto out;
		}
		if (st->reports)
			plan_report(&r.plan, st->name);
		double t = sw_now(), c = sw_cpu_now();
		if (st->run(&r, err))
			goto out;
		json_object_set_new(r.timings, st->name, json_real(sw_now() - t));
		json_object_set_new(r.cpu, st->name, json_real(sw_cpu_now() - c));
	}
	json_object_set_new(r.timings, "total", json_real(sw_now() - t_start));
	/* every file in the folder but material.json itself, as it is now (preview included) */
	json_object_set_new(r.mj, "folder_bytes", json_integer((json_int_t)export_folder_bytes(r.outdir, "material.json")));
	json_object_set(r.mj, "timings", r.timings);
	json_object_set(r.mj, "warnings", r.warnings);
	/* the results page before material.json, which says the folder is complete (its time
	 * under timings.page, outside "total", which the page shows) */
	{
		double tp = sw_now(), cp = sw_cpu_now();
		struct sw_err pe = { { 0 }, 0 };
		if (page_write_maps(r.outdir, r.mj, scandir, &r.m, o->threads, &pe) == 0)
			json_object_set_new(json_object_get(r.mj, "files"), "page", json_string("index.html"));
		else
			json_array_append_new(r.warnings, json_sprintf("results page not written: %s", pe.msg));
		json_object_set_new(r.timings, "page", json_real(sw_now() - tp));
		json_object_set_new(r.cpu, "page", json_real(sw_cpu_now() - cp));
		json_object_set(r.mj, "cpu_timings", r.cpu);
	}
	if (sw_json_write_atomic(r.mj_path, r.mj, err))
		goto out;
	if (!realpath(r.outdir, res->material_dir))
		snprintf(res->material_dir, sizeof res->material_dir, "%s", r.outdir);
	res->material = r.mj;
	r.mj = NULL;
	rc = 0;
out:
	if (r.gain) {
		for (int k = 0; k < r.s.nlights; k++)
			free(r.gain[k]);
		free(r.gain);
	}
	free(r.weight);
	free(r.mask);
	card_free(&r.card);
	img_free(&r.region);
	frames_free(&r.f);
	material_free(&r.m);
	if (r.have_scan)
		scan_free(&r.s);
	json_decref(r.timings);
	json_decref(r.cpu);
	json_decref(r.warnings);
	json_decref(r.mj);
	return rc;
}
