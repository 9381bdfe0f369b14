/* finish.c: what follows the solve of normals and albedo: the alpha matte (perforated scans),
 * the fill under the holes, the height, the seamless tile and its maps, and the material
 * files (material.gltf, material.mtlx), each recorded in material.json. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pipeline/finish.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"
#include "img/cv.h"
#include "maps/gltf.h"
#include "maps/material.h"
#include "maps/mtlx.h"
#include "render/check.h"
#include "solve/height.h"
#include "solve/matte.h"
#include "solve/tile.h"

static int cancelled(const struct solve_opts *o, struct sw_err *err)
{
	if (o->cancel && *o->cancel)
		return sw_err_set(err, "cancelled");
	return 0;
}

static void progress(const struct solve_opts *o, const char *stage, int step, int steps)
{
	if (o->progress)
		o->progress(o->user, stage, step, steps);
}

/* mj[key], created as an object when absent. */
static json_t *obj(json_t *mj, const char *key)
{
	json_t *j = json_object_get(mj, key);
	if (!json_is_object(j)) {
		j = json_object();
		json_object_set_new(mj, key, j);
	}
	return j;
}

static json_t *vec2(const double v[2])
{
	return sw_json_vec(v, 2);
}

static json_t *scaled2(const double v[2], double s)
{
	double t[2] = { v[0] * s, v[1] * s };
	return sw_json_vec(t, 2);
}

static json_t *height_json(const struct img *h, double mm, int threads)
{
	double lo, hi;
	height_range_threads(h, threads, &lo, &hi);
	json_t *j = json_object();
	json_object_set_new(j, "units", json_string("px"));
	json_object_set_new(j, "method", json_string("Frankot-Chellappa"));
	/* height = min + png * (max - min), png in [0, 1] (the 16-bit value over 65535) */
	json_object_set_new(j, "png_min_px", json_real(lo));
	json_object_set_new(j, "png_max_px", json_real(hi));
	json_object_set_new(j, "range_px", json_real(hi - lo));
	if (mm > 0) {
		json_object_set_new(j, "png_min_mm", json_real(lo * mm));
		json_object_set_new(j, "png_max_mm", json_real(hi * mm));
		json_object_set_new(j, "range_mm", json_real((hi - lo) * mm));
	}
	return j;
}

/* Seam, border match and detail of each tile map, into tj. The albedo is scored as its PNG
 * holds it, in [0, 1]: a glint's residue far above white (a shiny fabric's albedo, where the
 * highlight rejection leaves some) is no detail of the fabric, and the map written has none
 * of it; the satin's source detail was 0.053 with it, 0.041 as written. */
static int tile_scores(const struct material *src, const struct material *t, const struct tile_plan *p,
		       int interp, int threads, json_t *tj, struct sw_err *err)
{
	json_t *seam = json_object(), *seam_xy = json_object(), *detail = json_object();
	const char *names[4] = { "albedo", "normal", "alpha", "height" };
	const struct img *ti[4] = { &t->albedo, &t->normal, &t->alpha, &t->height };
	const struct img *si[4] = { &src->albedo, &src->normal, &src->alpha, &src->height };
	/* the source maps' detail away from the mask's edge: the mask eroded once for them all
	 * (else each map's score erodes it again) */
	struct img inner;
	const int eroded = !tile_mask_eroded(&src->mask, 8, threads, &inner);
	for (int i = 0; i < 4; i++) {
		if (!ti[i]->data)
			continue;
		const float lo = i == 0 ? 0.0f : -FLT_MAX, hi = i == 0 ? 1.0f : FLT_MAX;
		struct img tc = { 0 };
		const struct img *tim = ti[i];
		if (i == 0 && !img_copy(ti[i], &tc, NULL)) {
			float *d = tc.data;
			for (size_t k = 0; k < (size_t)tc.w * tc.h * tc.c; k++)
				d[k] = d[k] < lo ? lo : d[k] > hi ? hi : d[k];
			tim = &tc;
		}
		double sx, sy, s = tile_seam(tim, &sx, &sy);
		img_free(&tc);
		json_object_set_new(seam, names[i], json_real(s));
		json_object_set_new(seam_xy, names[i], json_pack("[f, f]", sx, sy));
		if (si[i] && si[i]->data) {
			double ds = tile_detail_clamped(si[i], eroded ? &inner : &src->mask, eroded ? 0 : 8, lo, hi, threads),
			       dt = tile_detail_clamped(ti[i], NULL, 0, lo, hi, threads);
			json_object_set_new(detail, names[i],
					    json_pack("{s:f, s:f, s:f}", "source", ds, "tile", dt, "ratio",
						      ds > 0 ? dt / ds : 1.0));
		}
	}
	img_free(&inner);
	json_object_set_new(tj, "seam", seam);
	json_object_set_new(tj, "seam_xy", seam_xy);
	double ma, mn;
	if (tile_seam_match(src, p, interp, &ma, &mn, err))
		return -1;
	json_object_set_new(tj, "border_match", json_pack("{s:f, s:f}", "albedo", ma, "normal", mn));
	json_object_set_new(tj, "detail", detail);
	return 0;
}

static json_t *lattice_json(const struct tile_lattice *l, double mm)
{
	if (!l->found)
		return json_null();
	json_t *j = json_object();
	json_object_set_new(j, "a_px", vec2(l->a));
	json_object_set_new(j, "b_px", vec2(l->b));
	if (mm > 0) {
		json_object_set_new(j, "a_mm", scaled2(l->a, mm));
		json_object_set_new(j, "b_mm", scaled2(l->b, mm));
	}
	json_object_set_new(j, "peak", json_real(l->peak));
	json_t *maps = json_array();
	if (l->groups & TILE_G_ALBEDO)
		json_array_append_new(maps, json_string("albedo"));
	if (l->groups & TILE_G_NORMAL)
		json_array_append_new(maps, json_string("normal"));
	if (l->groups & TILE_G_ALPHA)
		json_array_append_new(maps, json_string("alpha"));
	json_object_set_new(j, "maps", maps);
	json_object_set_new(j, "peaks_fitted", json_integer(l->peaks_fitted));
	return j;
}

/* One group's own repeat (tile.h struct tile_repeat). */
static json_t *repeat_json(const struct tile_repeat *r, double mm)
{
	if (r->dim == 0)
		return json_pack("{s:s, s:b}", "kind", "none", "structured", r->structured);
	json_t *j = json_pack("{s:s, s:o, s:f}", "kind", r->dim == 2 ? "lattice" : "stripes", "a_px", vec2(r->a),
			      "peak", r->peak);
	json_object_set_new(j, r->dim == 2 ? "b_px" : "along", vec2(r->b));
	if (mm > 0)
		json_object_set_new(j, "a_mm", scaled2(r->a, mm));
	if (mm > 0 && r->dim == 2)
		json_object_set_new(j, "b_mm", scaled2(r->b, mm));
	return j;
}

/* Which repeat the tile holds and why, the groups' own repeats and the relief's phase at the
 * seam, into tj. */
static void tile_choice_json(const struct tile_plan *p, double mm, json_t *tj)
{
	json_object_set_new(tj, "chosen", json_string(p->chosen ? p->chosen : "?"));
	json_object_set_new(tj, "why", json_string(p->why));
	json_object_set_new(tj, "repeats", json_pack("{s:o, s:o, s:o}", "colour", repeat_json(&p->lattice.colour, mm),
						     "relief", repeat_json(&p->lattice.relief, mm), "holes",
						     repeat_json(&p->lattice.holes, mm)));
	json_t *ph = json_pack("{s:[f, f], s:[f, f]}", "px", p->phase_px[0], p->phase_px[1], "relief_periods",
			       p->phase_rel[0], p->phase_rel[1]);
	/* in threads: over the relief's thread pitch along each edge (null where it has none) */
	json_t *th = json_array(), *tp = json_array();
	for (int e = 0; e < 2; e++) {
		json_array_append_new(th, p->thread_px[e] > 0 ? json_real(p->phase_threads[e]) : json_null());
		json_array_append_new(tp, p->thread_px[e] > 0 ? json_real(p->thread_px[e]) : json_null());
	}
	json_object_set_new(ph, "threads", th);
	json_object_set_new(ph, "thread_px", tp);
	if (mm > 0)
		json_object_set_new(ph, "mm", json_pack("[f, f]", p->phase_px[0] * mm, p->phase_px[1] * mm));
	json_object_set_new(tj, "relief_phase_error", ph);
}

/* The tile: plan, warp, integrate its height, score, write tile/. Returns 0; 1 when the maps
 * cannot be tiled (err says why; t is empty); -1 when tile/ cannot be written. */
static int make_tile(const struct material *m, const struct solve_opts *o, const char *outdir, double mm,
		     struct material *t, json_t *mj, json_t *files, struct sw_err *err)
{
	struct tile_opts to;
	tile_opts_default(&to);
	to.threads = o->threads;
	if (o->tile_px > 0)
		to.size_px = o->tile_px;
	else if (o->tile_mm > 0) {
		if (mm > 0)
			to.size_px = (int)lround(o->tile_mm / mm);
		else
			LOG_W("tile: solve.tile_mm is set but the scan has no mm_per_px: finding the repeat instead");
	}
	struct tile_plan p;
	if (tile_make_plan(m, &to, &p, err) || tile_apply(m, &p, to.interp, t, err))
		return 1;
	if (t->normal.data && height_from_normals_threads(&t->normal, o->threads, &t->height, err)) {
		material_free(t);
		return 1;
	}
	json_t *tj = json_object();
	json_object_set_new(mj, "tile", tj);
	json_object_set_new(tj, "method", json_string(p.method));
	tile_choice_json(&p, mm, tj);
	json_object_set_new(tj, "axes", json_string("pixels of the full-frame maps: x along columns, y along rows (down)"));
	json_object_set_new(tj, "lattice", lattice_json(&p.lattice, mm));
	json_object_set_new(tj, "edges_px", json_pack("{s:o, s:o}", "A", vec2(p.A), "B", vec2(p.B)));
	json_object_set_new(tj, "origin_px", vec2(p.origin));
	json_object_set_new(tj, "size_px", json_pack("[i, i]", p.w, p.h));
	double la = hypot(p.A[0], p.A[1]), lb = hypot(p.B[0], p.B[1]);
	if (mm > 0)
		json_object_set_new(tj, "size_mm", json_pack("[f, f]", la * mm, lb * mm));
	else
		json_object_set_new(tj, "size_mm", json_null());
	/* how far the tile's edges turn from the image axes (the warp makes them the axes) */
	json_object_set_new(tj, "skew_deg", json_pack("[f, f]", atan2(p.A[1], p.A[0]) * 180 / M_PI,
						      atan2(-p.B[0], p.B[1]) * 180 / M_PI));
	json_object_set_new(tj, "border_ncc", json_pack("[f, f]", p.ncc[0], p.ncc[1]));
	json_object_set_new(tj, "resampling", json_string(to.interp == CVW_CUBIC ? "bicubic" : to.interp == CVW_LANCZOS ? "lanczos" : "bilinear"));
	if (tile_scores(m, t, &p, to.interp, o->threads, tj, err)) {
		material_free(t);
		return 1;
	}
	if (t->height.data)
		json_object_set_new(tj, "height", height_json(&t->height, t->mm_per_px, o->threads));
	char dir[4096];
	snprintf(dir, sizeof dir, "%s/tile", outdir);
	json_t *tf = json_object();
	json_object_set_new(files, "tile", tf);
	struct export_opts eo;
	solve_export_opts(o, EXPORT_PNG, &eo);
	if (export_maps_as(dir, t, &eo, tf, err))
		goto fail;
	if (t->alpha.data) {
		if (gltf_write_basecolor(dir, &t->albedo, &t->alpha, err))
			goto fail;
		json_object_set_new(tf, "basecolor", json_pack("{s:s}", "png", "basecolor.png"));
	}
	LOG_I("tile: %dx%d px, seam albedo %.3f normal %.3f", p.w, p.h,
	      json_real_value(json_object_get(json_object_get(tj, "seam"), "albedo")),
	      json_real_value(json_object_get(json_object_get(tj, "seam"), "normal")));
	return 0;
fail:
	material_free(t);
	return -1;
}

static int write_material_files(const struct material *shown, int tiled, const struct solve_opts *o,
				const char *outdir, double mm, json_t *files, json_t *mj, struct sw_err *err)
{
	const char *pre = tiled ? "tile/" : "";
	char albedo[64], normal[64], alpha[64], basecolor[64], specular[64], path[4096];
	snprintf(albedo, sizeof albedo, "%salbedo.png", pre);
	snprintf(normal, sizeof normal, "%snormal.png", pre);
	snprintf(alpha, sizeof alpha, "%salpha.png", pre);
	snprintf(basecolor, sizeof basecolor, "%sbasecolor.png", pre);
	snprintf(specular, sizeof specular, "%sspecular.png", pre);
	const char *spec = shown->specular.data && shown->lobe.map_scale > 0 ? specular : NULL;
	const char *mode = gltf_alpha_mode(&shown->alpha);
	int has_alpha = strcmp(mode, "OPAQUE") != 0;
	/* the physical size; without mm_per_px a nominal 0.1 mm per pixel */
	double pmm = shown->mm_per_px > 0 ? shown->mm_per_px : mm > 0 ? mm : 0.1;
	const struct img *ref = shown->normal.data ? &shown->normal : &shown->albedo;
	struct gltf_material g = {
		.name = "swatch",
		.basecolor = has_alpha ? basecolor : albedo,
		.normal = normal,
		.alpha_mode = mode,
		.alpha_cutoff = 0.5,
		.roughness = o->roughness,
		.width_m = ref->w * pmm / 1000.0,
		.lobe = &shown->lobe,
		.specular = spec,
		.height_m = ref->h * pmm / 1000.0,
	};
	snprintf(path, sizeof path, "%s/material.gltf", outdir);
	if (gltf_write(path, &g, err))
		return -1;
	struct mtlx_material x = {
		.name = "swatch",
		.albedo = albedo,
		.normal = normal,
		.alpha = has_alpha ? alpha : NULL,
		.roughness = o->roughness,
		.specular = spec,
		.lobe = &shown->lobe,
	};
	snprintf(path, sizeof path, "%s/material.mtlx", outdir);
	if (mtlx_write(path, &x, err))
		return -1;
	json_object_set_new(files, "gltf", json_string("material.gltf"));
	json_object_set_new(files, "mtlx", json_string("material.mtlx"));
	json_object_set_new(mj, "gltf", json_pack("{s:s, s:s, s:f, s:[f, f], s:b, s:s}", "maps", tiled ? "tile" : "full frame",
						 "alpha_mode", mode, "roughness", o->roughness, "size_m", g.width_m,
						 g.height_m, "size_assumed", shown->mm_per_px <= 0 && mm <= 0,
						 "base_color", g.basecolor));
	return 0;
}

int finish_material(const struct scan *s, struct material *m, const json_t *alpha_info, const struct img *region,
		    const struct solve_opts *o, const char *outdir, json_t *mj, struct sw_err *err)
{
	if (!m->normal.data)
		return sw_err_set(err, "finish: no normal map");
	double mm = m->mm_per_px > 0 ? m->mm_per_px : s ? s->mm_per_px : 0;
	if (m->mm_per_px <= 0)
		m->mm_per_px = mm;
	/* stage times under our own key: the pipeline owns "timings" */
	json_t *timings = json_object(), *cpu = json_object();
	json_object_set_new(obj(mj, "finish"), "timings", timings);
	json_object_set_new(obj(mj, "finish"), "timings_cpu", cpu);
	json_t *files = obj(mj, "files");
	double t0 = sw_now(), c0 = sw_cpu_now();
	struct material t;
	memset(&t, 0, sizeof t);

	/* alpha matte: perforated scans have backdrop frames */
	if (cancelled(o, err))
		return -1;
	progress(o, "matte", 0, 4);
	json_t *aj;
	int r;
	if (alpha_info) {
		/* made already: what is left is the fill under it */
		aj = json_deep_copy(alpha_info);
		r = m->alpha.data ? 1 : 0;
		if (r && matte_fill_threads(m, o->threads, err))
			r = -1;
	} else {
		aj = json_object();
		r = s ? matte_from_scan_threads(s, m, o->threads, aj, err) : 0;
	}
	if (r < 0) {
		json_decref(aj);
		return sw_err_prefix(err, "matte");
	}
	if (r == 0 && s && scan_role_frame(s, ROLE_BACKDROP, BACKDROP_WHITE))
		json_object_set_new(aj, "opaque", json_true());
	if (m->alpha.data && r == 0 && matte_fill_threads(m, o->threads, err)) {
		/* an alpha the solver brought along: fill under it all the same */
		json_decref(aj);
		return -1;
	}
	if (m->alpha.data)
		json_object_set_new(aj, "file", json_string("alpha.png"));
	if (json_object_size(aj))
		json_object_set_new(mj, "alpha", aj);
	else
		json_decref(aj);
	double t1 = sw_now(), c1 = sw_cpu_now();
	json_object_set_new(timings, "matte_s", json_real(t1 - t0));
	json_object_set_new(cpu, "matte_s", json_real(c1 - c0));

	/* height of the full frame */
	if (cancelled(o, err))
		return -1;
	progress(o, "height", 1, 4);
	img_free(&m->height);
	if (height_from_normals_threads(&m->normal, o->threads, &m->height, err))
		return -1;
	json_object_set_new(mj, "height", height_json(&m->height, mm, o->threads));
	double t2 = sw_now(), c2 = sw_cpu_now();
	json_object_set_new(timings, "height_s", json_real(t2 - t1));
	json_object_set_new(cpu, "height_s", json_real(c2 - c1));

	/* the seamless tile */
	if (cancelled(o, err))
		return -1;
	progress(o, "tile", 2, 4);
	int tiled = 0;
	if (o->tile) {
		/* Maps that do not tile are no reason to lose the full-frame material: the error
		 * goes into material.json and its warnings, and the material files show the frame. */
		struct sw_err terr = { { 0 }, 0 };
		/* the maps as the tiler sees them: with the swatch's region as their mask when the
		 * scan had none (a view: nothing is copied, m keeps no mask) */
		struct material view = *m;
		if (!m->mask.data && region && region->data && region->w == m->normal.w && region->h == m->normal.h)
			view.mask = *region;
		int tr = make_tile(&view, o, outdir, mm, &t, mj, files, &terr);
		if (tr < 0) {
			*err = terr;
			return sw_err_prefix(err, "tile");
		}
		if (tr > 0) {
			json_object_del(files, "tile");
			json_object_set_new(mj, "tile", json_pack("{s:b, s:s}", "enabled", 1, "error", terr.msg));
			json_t *w = json_object_get(mj, "warnings");
			if (!json_is_array(w)) {
				w = json_array();
				json_object_set_new(mj, "warnings", w);
			}
			char msg[sizeof terr.msg + 64];
			snprintf(msg, sizeof msg, "no seamless tile (%s): the material files use the full frame", terr.msg);
			json_array_append_new(w, json_string(msg));
		} else {
			tiled = 1;
			/* a tile that does not hold the whole pattern says so among the warnings */
			const char *ch = json_string_value(json_object_get(json_object_get(mj, "tile"), "chosen"));
			if (ch && (!strcmp(ch, "colour") || !strcmp(ch, "none"))) {
				json_t *w = json_object_get(mj, "warnings");
				if (!json_is_array(w)) {
					w = json_array();
					json_object_set_new(mj, "warnings", w);
				}
				char msg[512];
				snprintf(msg, sizeof msg, "tile: %s",
					 json_string_value(json_object_get(json_object_get(mj, "tile"), "why")));
				json_array_append_new(w, json_string(msg));
			}
		}
	} else {
		json_object_set_new(mj, "tile", json_pack("{s:b}", "enabled", 0));
	}
	double t3 = sw_now(), c3 = sw_cpu_now();
	json_object_set_new(timings, "tile_s", json_real(t3 - t2));
	json_object_set_new(cpu, "tile_s", json_real(c3 - c2));

	/* material files: the glTF and MaterialX show the tile (what repeats), else the frame */
	int rc = -1;
	if (cancelled(o, err))
		goto out;
	progress(o, "export", 3, 4);
	if (sw_mkdir_p(outdir, 0755, err))
		goto out;
	if (!tiled && m->alpha.data && strcmp(gltf_alpha_mode(&m->alpha), "OPAQUE") != 0) {
		if (gltf_write_basecolor(outdir, &m->albedo, &m->alpha, err))
			goto out;
		json_object_set_new(files, "basecolor", json_pack("{s:s}", "png", "basecolor.png"));
	}
	if (write_material_files(tiled ? &t : m, tiled, o, outdir, mm, files, mj, err))
		goto out;
	json_object_set_new(timings, "export_s", json_real(sw_now() - t3));
	json_object_set_new(cpu, "export_s", json_real(sw_cpu_now() - c3));
	rc = 0;
out:
	material_free(&t);
	return rc;
}

void finish_check(const char *scandir, const struct solve_opts *o, json_t *mj, json_t *warnings)
{
	char dir[PATH_MAX];
	struct sw_err err = { { 0 }, 0 };
	struct check_scan_opts co;
	memset(&co, 0, sizeof co);
	co.calib = o->calib;
	co.shadow = o->shadow;
	co.saturation = o->saturation;
	co.threads = o->threads;
	co.no_highlights = !o->highlights;
	co.no_lobe = !o->lobe;
	co.lobe = o->lobe;
	struct check_result res;
	double t0 = sw_now();
	if (sw_path_join(dir, sizeof dir, scandir, "check") || check_scan(scandir, dir, &co, &res, NULL, &err)) {
		if (!err.msg[0])
			sw_err_set(&err, "%s/check: path too long", scandir);
		json_object_set_new(mj, "check", json_pack("{s:s}", "error", err.msg));
		json_array_append_new(warnings, json_sprintf("relighting check not made: %s", err.msg));
		LOG_W("relighting check of %s: %s", scandir, err.msg);
		return;
	}
	json_t *flagged = json_array();
	for (int k = 0; k < res.n; k++)
		if (res.lights[k].flagged)
			json_array_append_new(flagged, json_integer(res.lights[k].index));
	json_object_set_new(mj, "check", json_pack("{s:s, s:f, s:f, s:i, s:o, s:b, s:f}", "dir", "../check",
						  "median_psnr", res.median_psnr, "min_psnr", res.min_psnr,
						  "worst", res.lights[res.worst].index, "flagged", flagged,
						  "ok", res.nflagged == 0, "seconds", sw_now() - t0));
	if (res.nflagged)
		json_array_append_new(warnings, json_sprintf("relighting check: %d light(s) flagged (%s/check/check.json)",
							     res.nflagged, scandir));
}
