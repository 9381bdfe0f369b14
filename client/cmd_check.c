/* cmd_check.c: `swatch check`: the leave-one-light-out relighting check of a scan folder,
 * writing check.json and the contact sheet check.png. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "render/check.h"
#include "render/render.h"
#include "scan/scan.h"
#include "util/fs.h"
#include "util/json.h"

static void usage(FILE *f)
{
	fprintf(f,
		"usage: swatch check SCANDIR [-o DIR] [--flag-db DB] [--thumb PX]\n"
		"\n"
		"Leave one light out: for each light k, solves normals and albedo from the other\n"
		"lights, renders frame k from them (Lambert, the lights as calibrated) and compares\n"
		"it with the captured frame k inside the swatch. Writes DIR/check.json (RMSE and PSNR\n"
		"per light, flagged lights) and DIR/check.png (captured | predicted | difference x 4\n"
		"per light, flagged rows framed in red). DIR defaults to SCANDIR/check.\n"
		"\n"
		"  -o DIR          output folder\n"
		"  --flag-db DB    flag a light this many dB below the median (default %.0f)\n"
		"  --thumb PX      contact sheet thumbnail width (default 320)\n"
		"  --strict        exit 1 when a light is flagged\n"
		"  -q, --quiet     print nothing on success\n"
		"\n"
		"Exit status: 0 when the check ran (flags are in check.json), 1 on failure (or a\n"
		"flagged light with --strict), 2 usage.\n",
		CHECK_FLAG_DB);
}

/* Loads a frame as linear F32. */
static int load_frame(const struct scan *s, const char *file, struct img *out, struct sw_err *err)
{
	char path[PATH_MAX];
	struct img raw;
	if (scan_path(s, file, path, sizeof path))
		return sw_err_set(err, "%s: path too long", file);
	if (img_load(path, &raw, NULL, err))
		return -1;
	int rc = img_to_float(&raw, out, err);
	img_free(&raw);
	if (rc)
		return -1;
	if (out->c == 4 || out->c == 2) {
		/* drop an alpha channel */
		struct img t;
		int c = out->c == 4 ? 3 : 1;
		if (img_alloc(&t, out->w, out->h, c, IMG_F32, err)) {
			img_free(out);
			return -1;
		}
		for (int y = 0; y < out->h; y++)
			for (int x = 0; x < out->w; x++)
				memcpy(img_f32(&t, x, y), img_f32(out, x, y), (size_t)c * sizeof(float));
		img_free(out);
		*out = t;
	}
	if (s->srgb)
		img_srgb_to_linear(out);
	return 0;
}

struct loaded {
	int n;
	struct img frames[CHECK_MAX_LIGHTS];
	const struct img *fp[CHECK_MAX_LIGHTS];
	int index[CHECK_MAX_LIGHTS];
	double lights[CHECK_MAX_LIGHTS][3];
	struct img mask;
};

static void loaded_free(struct loaded *L)
{
	for (int i = 0; i < L->n; i++)
		img_free(&L->frames[i]);
	img_free(&L->mask);
}

static int load_scan(const char *dir, struct scan *s, struct loaded *L, struct sw_err *err)
{
	memset(L, 0, sizeof *L);
	if (scan_load(dir, s, SCAN_CHECK_FRAMES, err))
		return -1;
	if (!s->has_lights)
		return sw_err_set(err, "%s: scan.json has no \"lights\"; give the light directions "
				  "(or calibrate the scan and add them) to check it", dir);
	if (s->nlights > CHECK_MAX_LIGHTS)
		return sw_err_set(err, "%s: %d lights, at most %d", dir, s->nlights, CHECK_MAX_LIGHTS);
	struct img dark = { 0 };
	const struct scan_frame *df = scan_role_frame(s, ROLE_DARK, BACKDROP_NONE);
	if (df && load_frame(s, df->file, &dark, err))
		return -1;
	for (int k = 0; k < s->nlights; k++) {
		const struct scan_frame *f = scan_light_frame(s, k);
		if (!f) {
			img_free(&dark);
			return sw_err_set(err, "%s: no frame for light %d", dir, k);
		}
		if (load_frame(s, f->file, &L->frames[L->n], err)) {
			img_free(&dark);
			return -1;
		}
		struct img *im = &L->frames[L->n];
		if (dark.data && dark.w == im->w && dark.h == im->h && dark.c == im->c) {
			float *p = im->data;
			const float *q = dark.data;
			for (size_t i = 0; i < (size_t)im->w * im->h * im->c; i++)
				p[i] = p[i] > q[i] ? p[i] - q[i] : 0.0f;
		}
		L->fp[L->n] = im;
		L->index[L->n] = k;
		memcpy(L->lights[L->n], s->lights[k], sizeof L->lights[0]);
		L->n++;
	}
	img_free(&dark);
	if (s->mask[0]) {
		struct img m;
		if (load_frame(s, s->mask, &m, err))
			return -1;
		if (m.w != L->frames[0].w || m.h != L->frames[0].h) {
			img_free(&m);
			return sw_err_set(err, "%s: mask %s is %dx%d, the frames %dx%d", dir, s->mask,
					  m.w, m.h, L->frames[0].w, L->frames[0].h);
		}
		if (img_alloc(&L->mask, m.w, m.h, 1, IMG_F32, err)) {
			img_free(&m);
			return -1;
		}
		for (int y = 0; y < m.h; y++)
			for (int x = 0; x < m.w; x++)
				img_f32(&L->mask, x, y)[0] = img_f32(&m, x, y)[0];
		img_free(&m);
	}
	return 0;
}

int cmd_check(int argc, char **argv)
{
	static const struct option longopts[] = {
		{ "help", no_argument, NULL, 'h' },
		{ "quiet", no_argument, NULL, 'q' },
		{ "flag-db", required_argument, NULL, 'f' },
		{ "thumb", required_argument, NULL, 't' },
		{ "strict", no_argument, NULL, 's' },
		{ NULL, 0, NULL, 0 },
	};
	const char *outdir = NULL;
	double flag_db = CHECK_FLAG_DB;
	int thumb = 320, quiet = 0, strict = 0, c;
	char *end;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, "ho:q", longopts, NULL)) != -1) {
		switch (c) {
		case 'h':
			usage(stdout);
			return 0;
		case 'o':
			outdir = optarg;
			break;
		case 'q':
			quiet = 1;
			break;
		case 's':
			strict = 1;
			break;
		case 'f':
			flag_db = strtod(optarg, &end);
			if (*end || !(flag_db > 0)) {
				fprintf(stderr, "swatch check: --flag-db wants a number > 0, not '%s'\n", optarg);
				return 2;
			}
			break;
		case 't':
			thumb = (int)strtol(optarg, &end, 10);
			if (*end || thumb < 16 || thumb > 4096) {
				fprintf(stderr, "swatch check: --thumb wants 16..4096, not '%s'\n", optarg);
				return 2;
			}
			break;
		default:
			fprintf(stderr, "swatch check: unknown or incomplete option '%s'\n", argv[optind - 1]);
			usage(stderr);
			return 2;
		}
	}
	if (optind != argc - 1) {
		fprintf(stderr, "swatch check: give one SCANDIR\n");
		usage(stderr);
		return 2;
	}
	const char *dir = argv[optind];
	char out[PATH_MAX], path[PATH_MAX];
	snprintf(out, sizeof out, outdir ? "%s" : "%s/check", outdir ? outdir : dir);
	struct sw_err err = { 0 };
	struct scan s;
	struct loaded L;
	memset(&s, 0, sizeof s);
	int rc = 1;
	if (load_scan(dir, &s, &L, &err))
		goto fail;
	struct check_input in = {
		.n = L.n, .frames = L.fp, .index = L.index,
		.lights = (const double (*)[3])L.lights, .mask = L.mask.data ? &L.mask : NULL,
		.flag_db = flag_db,
	};
	struct check_result res;
	struct img sheet;
	if (check_run(&in, check_solve_lstsq, NULL, &res, &sheet, thumb, &err))
		goto fail;
	json_t *j = check_result_json(&res, flag_db);
	json_object_set_new(j, "scan", json_string(s.id));
	json_object_set_new(j, "solve", json_string("least squares, all pixels of the mask"));
	int wrc = sw_mkdir_p(out, 0755, &err);
	if (!wrc) {
		snprintf(path, sizeof path, "%s/check.json", out);
		wrc = sw_json_write_atomic(path, j, &err);
	}
	if (!wrc) {
		snprintf(path, sizeof path, "%s/check.png", out);
		wrc = render_write_png(path, &sheet, &err);
	}
	json_decref(j);
	img_free(&sheet);
	if (wrc)
		goto fail;
	if (!quiet) {
		for (int k = 0; k < res.n; k++)
			printf("light %2d  rmse %.5f  psnr %6.2f dB%s\n", res.lights[k].index,
			       res.lights[k].rmse, res.lights[k].psnr,
			       res.lights[k].flagged ? "  FLAGGED" : "");
		printf("median %.2f dB; %d flagged; wrote %s/check.json and check.png (%.2f s)\n",
		       res.median_psnr, res.nflagged, out, res.seconds);
	}
	rc = res.nflagged && strict ? 1 : 0;
	if (rc)
		fprintf(stderr, "swatch check: %d light(s) flagged\n", res.nflagged);
	loaded_free(&L);
	scan_free(&s);
	return rc;
fail:
	fprintf(stderr, "swatch check: %s\n", err.msg);
	loaded_free(&L);
	scan_free(&s);
	return 1;
}
