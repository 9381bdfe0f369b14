/* check_scan.c: `swatch check` over a scan folder: the frames, mask and lights as the
 * solver sees them, the leave-one-out solves through ps_solve, check.json and check.png. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "pipeline/pipeline.h"
#include "render/check.h"
#include "render/render.h"
#include "solve/calib.h"
#include "solve/frames.h"
#include "solve/highlight.h"
#include "solve/lightsrc.h"
#include "solve/lobe_fit.h"
#include "solve/photometric.h"
#include "solve/specfree.h"
#include "solve/swatch_region.h"

struct solver_ctx {
	const struct ps_frames *f;
	const struct img *frames;   /* interleaved copies, one per light, in f's order */
	const float *mask;          /* the solve mask (w*h), or NULL */
	struct ps_opts po;
	int highlights, lobe;       /* as solve.highlights and solve.lobe */
	struct lobe fit;            /* the lobe of the last solve (check_input.lobe) */
	struct img fit_normal;      /* the normals it is evaluated at, lobe_normals of the
				     * plain fit (check_input.lobe_normal; no data without a lobe) */
	long lobes_found, solves;
};

/* check_solve_fn over ps_solve: the frames given are a subset of ctx->frames; their planar
 * originals are handed to the solver without copying. */
static int solve_ps(void *user, const struct img *const *frames, const double (*lights)[3],
		    const double *gains, int n, const struct img *mask, struct img *albedo,
		    struct img *normal, struct sw_err *err)
{
	(void)mask;
	struct solver_ctx *c = user;
	struct ps_frames sub;
	struct ps_lights L;
	memset(&sub, 0, sizeof sub);
	memset(&L, 0, sizeof L);
	sub.n = n;
	sub.w = c->f->w;
	sub.h = c->f->h;
	sub.saturation = c->f->saturation;
	sub.saturation_checked = c->f->saturation_checked;
	sub.unit = c->f->unit;
	sub.q = c->f->q;
	sub.nblocks = c->f->nblocks;
	sub.slots = c->f->slots;
	sub.dark = c->f->dark;
	sub.dark_slot = c->f->dark_slot;
	L.n = n;
	for (int j = 0; j < n; j++) {
		int k = (int)(frames[j] - c->frames);
		if (k < 0 || k >= c->f->n)
			return sw_err_set(err, "check: a frame that is not the scan's");
		sub.slot[j] = c->f->slot[k];
		memcpy(L.dir[j], lights[j], sizeof L.dir[j]);
		L.intensity[j] = gains ? gains[j] : 1.0;
	}
	struct img conf;
	struct ps_stats st;
	if (ps_solve(&sub, &L, c->mask, &c->po, normal, albedo, &conf, &st, err))
		return -1;
	/* the solver's highlight rejection and lobe, from these lights alone */
	memset(&c->fit, 0, sizeof c->fit);
	uint8_t *drop = c->highlights || c->lobe ? sw_xcalloc((size_t)sub.w * (size_t)sub.h, 1) : NULL;
	struct hl_opts ho = { .shadow = c->po.shadow, .threads = c->po.threads };
	struct hl_stats hs;
	struct lobe_fit_opts lo = { .shadow = c->po.shadow, .threads = c->po.threads, .highlights = c->highlights };
	struct lobe_fit_report rep;
	int rc = 0;
	uint8_t *diffuse = NULL;
	if (c->highlights)
		rc = hl_reject(&sub, &L, c->mask, &ho, normal, albedo, &conf, drop, &hs, err);
	/* a shiny swatch's normals and albedo from its colour's part orthogonal to white, as the
	 * solver's (solve/specfree.h); the lobe then from each sample less their diffuse */
	if (!rc && c->highlights) {
		struct sf_opts so = { .shadow = c->po.shadow, .threads = c->po.threads };
		struct sf_stats ss;
		if (c->lobe)
			so.solved = diffuse = sw_xmalloc((size_t)sub.w * (size_t)sub.h);
		rc = sf_solve(&sub, &L, c->mask, &so, normal, albedo, &ss, err);
		lo.diffuse = diffuse;
		lo.albedo = albedo;
	}
	if (!rc && c->lobe)
		rc = lobe_fit(&sub, &L, c->mask, normal, &conf, drop, &lo, &c->fit, &rep, err);
	/* relit with the lobe, the albedo and normals must be the lobe's too: solved again with
	 * the lobe's share out of the samples (the plain fit holds what of it looks Lambertian;
	 * the colour's diffuse holds none of it and is kept) */
	img_free(&c->fit_normal);
	if (!rc && c->lobe && c->fit.found) {
		rc = lobe_normals(normal, &conf, c->mask, diffuse, &c->fit_normal, err);
		if (!rc)
			lobe_resolve(&sub, &L, c->mask, &c->fit, drop, &lo, &c->fit_normal, normal, albedo, &conf);
	}
	free(drop);
	free(diffuse);
	img_free(&conf);
	if (rc) {
		img_free(normal);
		img_free(albedo);
		return -1;
	}
	c->solves++;
	c->lobes_found += c->fit.found;
	return 0;
}

/* Light directions and intensities by the solver's rule (solve/lightsrc.h); the sphere's
 * calibration is written to OUTDIR/calib.json. note receives why SCANDIR/calib.json was not
 * used, when it is there and was not. */
static int scan_lights(const char *scandir, const char *outdir, const struct scan *s,
		       const struct check_scan_opts *o, int n, double (*dir)[3], double *gain,
		       struct calib *c, char *from, size_t fromsz, char *note, size_t notesz,
		       struct sw_err *err)
{
	char path[PATH_MAX];
	int src = lightsrc_find(s, o->calib, n, c, path, sizeof path, note, notesz, err);
	if (src < 0)
		return -1;
	if (src == LIGHTSRC_SCAN) {
		for (int k = 0; k < n; k++) {
			memcpy(dir[k], s->lights[k], sizeof dir[k]);
			gain[k] = 1.0;
		}
		snprintf(from, fromsz, "scan.json");
		return 0;
	}
	if (src == LIGHTSRC_SPHERE) {
		/* the solver's own calibration from the chrome sphere, kept beside check.json */
		snprintf(path, sizeof path, "%s/calib.json", outdir);
		struct solve_opts so;
		solve_opts_default(&so);
		so.threads = o->threads;
		if (calibrate_scan_opts(scandir, path, &so, NULL, err))
			return sw_err_prefix(err, "calibrate");
		if (calib_load(path, c, err))
			return -1;
		if (c->n != n)
			return sw_err_set(err, "%s has %d lights but the scan has %d", path, c->n, n);
	}
	for (int k = 0; k < n; k++) {
		memcpy(dir[k], c->lights[k].dir, sizeof dir[k]);
		gain[k] = c->lights[k].intensity > 0 ? c->lights[k].intensity : 1.0;
	}
	snprintf(from, fromsz, "%s %s", src == LIGHTSRC_SPHERE ? "sphere, written to" : "calib.json", path);
	return 0;
}

int check_scan(const char *scandir, const char *outdir, const struct check_scan_opts *o,
	       struct check_result *res, json_t **report, struct sw_err *err)
{
	struct scan s;
	struct ps_frames f;
	struct img frames[SCAN_MAX_LIGHTS], cmask, sheet;
	const struct img *fp[SCAN_MAX_LIGHTS];
	double dir[SCAN_MAX_LIGHTS][3], gain[SCAN_MAX_LIGHTS];
	int index[SCAN_MAX_LIGHTS];
	float *mask = NULL;
	char from[PATH_MAX + 32], path[PATH_MAX + 16], note[PATH_MAX + 160];
	struct calib c;
	int nf = 0, rc = -1;
	memset(&f, 0, sizeof f);
	memset(&cmask, 0, sizeof cmask);
	memset(&sheet, 0, sizeof sheet);
	if (report)
		*report = NULL;
	struct solve_opts so;
	solve_opts_default(&so);
	double saturation = o->saturation > 0 ? o->saturation : so.saturation;
	if (scan_load(scandir, &s, 0, err))
		return -1;
	if (sw_mkdir_p(outdir, 0755, err))
		goto out;
	if (frames_load(&s, saturation, &f, err))
		goto out;
	if (f.n > CHECK_MAX_LIGHTS) {
		sw_err_set(err, "%s: %d lights, at most %d", scandir, f.n, CHECK_MAX_LIGHTS);
		goto out;
	}
	if (s.mask[0] && frames_load_mask(&s, s.mask, f.w, f.h, &mask, err))
		goto out;
	if (scan_lights(scandir, outdir, &s, o, f.n, dir, gain, &c, from, sizeof from, note,
			sizeof note, err))
		goto out;

	/* interleaved frames and the comparison mask */
	size_t np = (size_t)f.w * f.h;
	if (img_alloc(&cmask, f.w, f.h, 1, IMG_F32, err))
		goto out;
	float *cm = cmask.data;
	for (size_t i = 0; i < np; i++)
		cm[i] = mask ? (mask[i] > 0.5f) : 1.0f;
	long saturated = 0, sphere = 0;
	for (int k = 0; k < f.n; k++, nf++) {
		if (img_alloc(&frames[k], f.w, f.h, 3, IMG_F32, err))
			goto out;
		float *d = frames[k].data;
		for (size_t i = 0; i < np; i++) {
			int sat = ps_sample_sat(&f, k, i);
			for (int ch = 0; ch < 3; ch++)
				d[3 * i + ch] = sat ? 1.0f : ps_sample(&f, k, ch, i);
			if (sat && cm[i] > 0) {
				cm[i] = 0;
				saturated++;
			}
		}
		fp[k] = &frames[k];
		index[k] = k;
	}
	double cx = c.radius > 0 ? c.center[0] : s.sphere_center[0];
	double cy = c.radius > 0 ? c.center[1] : s.sphere_center[1];
	double r = c.radius > 0 ? c.radius : s.has_sphere ? s.sphere_radius : 0;
	if (r > 0)
		for (int y = 0; y < f.h; y++)
			for (int x = 0; x < f.w; x++) {
				double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
				size_t i = (size_t)y * f.w + x;
				if (dx * dx + dy * dy < 1.69 * r * r && cm[i] > 0) {
					cm[i] = 0;
					sphere++;
				}
			}

	struct solver_ctx ctx = { &f, frames, mask, { o->shadow > 0 ? o->shadow : so.shadow, saturation, o->threads, 0 },
				  so.highlights && !o->no_highlights, (so.lobe || o->lobe) && !o->no_lobe, { 0 }, { 0 }, 0, 0 };
	/* without a mask (a swatchd scan) the frame holds the table, the bead and the swatch's
	 * shadows and edges beside it, which no model of the swatch predicts: the frames are
	 * compared where the swatch is, found from the relief of every light's normals as the
	 * solve finds it for its tile (solve/swatch_region.h) */
	struct swatch_region sr;
	long outside = 0;
	memset(&sr, 0, sizeof sr);
	if (!mask) {
		struct img an, aa, reg;
		memset(&reg, 0, sizeof reg);
		if (solve_ps(&ctx, fp, (const double (*)[3])dir, gain, f.n, NULL, &aa, &an, err))
			goto out;
		const double bead[3] = { cx, cy, r };
		int rrc = swatch_region_of(&an, bead, o->threads, &reg, &sr, err);
		img_free(&an);
		img_free(&aa);
		if (rrc)
			goto out;
		const float *rg = reg.data;
		if (rg)
			for (size_t i = 0; i < np; i++)
				if (cm[i] > 0 && !(rg[i] > 0.5f)) {
					cm[i] = 0;
					outside++;
				}
		img_free(&reg);
		ctx.solves = ctx.lobes_found = 0; /* the check's own solves are counted, not this one */
	}
	struct check_input in = {
		.n = f.n, .frames = fp, .index = index, .lights = (const double (*)[3])dir,
		.gains = gain, .mask = &cmask, .flag_db = o->flag_db, .lobe = &ctx.fit, .lobe_normal = &ctx.fit_normal,
	};
	int crc = check_run(&in, solve_ps, &ctx, res, &sheet, o->thumb, err);
	img_free(&ctx.fit_normal);
	if (crc)
		goto out;
	json_t *j = check_result_json(res, o->flag_db);
	json_object_set_new(j, "scan", json_string(s.id[0] ? s.id : scandir));
	json_object_set_new(j, "lights_from", json_string(from));
	json_t *cmp = json_object();
	json_object_set_new(cmp, "mask", s.mask[0] ? json_string(s.mask) : json_null());
	json_object_set_new(cmp, "excluded_saturated", json_integer(saturated));
	json_object_set_new(cmp, "excluded_sphere", json_integer(sphere));
	if (!mask) {
		json_object_set_new(cmp, "swatch_region", swatch_region_json(&sr));
		json_object_set_new(cmp, "excluded_outside_swatch", json_integer(outside));
	}
	json_object_set_new(cmp, "dark", json_boolean(f.dark_present));
	json_object_set_new(j, "compared", cmp);
	json_object_set_new(j, "model", json_string(ctx.lobe ? "lambert plus the lobe fitted from the other lights (albedo and normals solved again with its share "
							"out where not from the colour): intensity * "
							"(albedo * max(0, n.l) + lobe), distant lights"
						      : "lambert: albedo * intensity * max(0, n.l), distant lights"));
	json_object_set_new(j, "highlights_rejected", json_boolean(ctx.highlights));
	json_object_set_new(j, "lobe", json_pack("{s:b, s:I, s:I}", "fitted", ctx.lobe, "found_in", (json_int_t)ctx.lobes_found,
						 "solves", (json_int_t)ctx.solves));
	json_t *warn = json_array();
	if (note[0])
		json_array_append_new(warn, json_string(note));
	if (s.flatfield[0])
		json_array_append_new(warn, json_string("the scan's flatfield is not applied by the check: "
							"unequal light falloff lowers every light's PSNR"));
	json_object_set_new(j, "warnings", warn);
	snprintf(path, sizeof path, "%s/check.json", outdir);
	int w = sw_json_write_atomic(path, j, err);
	if (!w) {
		snprintf(path, sizeof path, "%s/check.png", outdir);
		w = render_write_png(path, &sheet, err);
	}
	if (w || !report)
		json_decref(j);
	else
		*report = j;
	if (w)
		goto out;
	rc = 0;
out:
	for (int k = 0; k < nf; k++)
		img_free(&frames[k]);
	img_free(&cmask);
	img_free(&sheet);
	free(mask);
	frames_free(&f);
	scan_free(&s);
	return rc;
}
