/* scan.c: reading, validating and writing scan.json (swatch-scan/1). */
#include "scan/scan.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"

static const char *const role_names[] = { "light", "dark", "backdrop", "clean" };
static const char *const backdrop_names[] = { "", "black", "white" };

const char *scan_role_name(enum frame_role r)
{
	return role_names[r];
}

const char *scan_backdrop_name(enum backdrop b)
{
	return backdrop_names[b];
}

int scan_path(const struct scan *s, const char *file, char *out, size_t size)
{
	return sw_path_join(out, size, s->dir, file);
}

const struct scan_frame *scan_light_frame(const struct scan *s, int k)
{
	for (int i = 0; i < s->nframes; i++)
		if (s->frames[i].role == ROLE_LIGHT && s->frames[i].light == k)
			return &s->frames[i];
	return NULL;
}

const struct scan_frame *scan_role_frame(const struct scan *s, enum frame_role role, enum backdrop bd)
{
	for (int i = 0; i < s->nframes; i++)
		if (s->frames[i].role == role && s->frames[i].backdrop == bd)
			return &s->frames[i];
	return NULL;
}

/* Copies a string member into out; missing is fine (out stays ""), wrong type is not. */
static int opt_string(const json_t *root, const char *key, char *out, size_t size,
		      const char *where, struct sw_err *err)
{
	const json_t *v = json_object_get(root, key);
	out[0] = '\0';
	if (!v || json_is_null(v))
		return 0;
	if (!json_is_string(v))
		return sw_err_set(err, "%s: '%s' must be a string", where, key);
	if (json_string_length(v) >= size)
		return sw_err_set(err, "%s: '%s' is too long", where, key);
	snprintf(out, size, "%s", json_string_value(v));
	return 0;
}

static int opt_number(const json_t *obj, const char *key, double *out, const char *where,
		      struct sw_err *err)
{
	const json_t *v = json_object_get(obj, key);
	*out = 0;
	if (!v || json_is_null(v))
		return 0;
	if (!json_is_number(v) || !(json_number_value(v) > 0) || !isfinite(json_number_value(v)))
		return sw_err_set(err, "%s: '%s' must be a positive number", where, key);
	*out = json_number_value(v);
	return 0;
}

static int parse_frame(const json_t *f, int i, struct scan_frame *out, const char *where,
		       struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	out->light = -1;
	if (!json_is_object(f))
		return sw_err_set(err, "%s: frame %d is not an object", where, i);
	const char *role = json_string_value(json_object_get(f, "role"));
	if (!role)
		return sw_err_set(err, "%s: frame %d has no 'role'", where, i);
	int r = -1;
	for (int k = 0; k < 4; k++)
		if (strcmp(role, role_names[k]) == 0)
			r = k;
	if (r < 0)
		return sw_err_set(err, "%s: frame %d: unknown role '%s' (light, dark, backdrop or clean)",
				  where, i, role);
	out->role = (enum frame_role)r;
	const char *file = json_string_value(json_object_get(f, "file"));
	if (!file || !*file)
		return sw_err_set(err, "%s: frame %d (%s) has no 'file'", where, i, role);
	if (strlen(file) >= sizeof out->file)
		return sw_err_set(err, "%s: frame %d: file name too long", where, i);
	snprintf(out->file, sizeof out->file, "%s", file);
	if (out->role == ROLE_LIGHT) {
		const json_t *l = json_object_get(f, "light");
		if (!json_is_integer(l) || json_integer_value(l) < 0 || json_integer_value(l) >= SCAN_MAX_LIGHTS)
			return sw_err_set(err, "%s: frame %d (%s): 'light' must be an integer 0..%d", where,
					  i, file, SCAN_MAX_LIGHTS - 1);
		out->light = (int)json_integer_value(l);
	}
	if (out->role == ROLE_BACKDROP || out->role == ROLE_CLEAN) {
		const char *bd = json_string_value(json_object_get(f, "backdrop"));
		if (bd && strcmp(bd, "black") == 0)
			out->backdrop = BACKDROP_BLACK;
		else if (bd && strcmp(bd, "white") == 0)
			out->backdrop = BACKDROP_WHITE;
		else
			return sw_err_set(err, "%s: frame %d (%s): 'backdrop' must be \"black\" or \"white\"",
					  where, i, file);
	}
	return 0;
}

/* The keys of a frame object other than the ones parse_frame reads (kept on save), or NULL. */
static json_t *frame_extra(const json_t *f)
{
	static const char *const known[] = { "role", "light", "backdrop", "file" };
	json_t *x = NULL;
	const char *key;
	json_t *v;
	json_object_foreach((json_t *)f, key, v) {
		int k = 0;
		for (size_t i = 0; i < sizeof known / sizeof *known; i++)
			k |= !strcmp(key, known[i]);
		if (k)
			continue;
		if (!x)
			x = json_object();
		json_object_set(x, key, v);
	}
	return x;
}

/* ---- near misses of known keys -------------------------------------------------------- */

/* The keys a manifest may hold (docs/SCAN-FORMAT.md: the base keys and what swatchd
 * records), those of a frame object, of "camera" and of "sphere". Other keys are kept,
 * unread; one that looks like a typo of a known key is a warning. */
static const char *const top_keys[] = { "format", "id", "color", "frames", "camera", "mm_per_px",
	"mask", "sphere", "lights", "calibration", "flatfield", "status", "error", "kind", "label",
	"perforated", "rig", "started", "finished", "calibration_from", "material", "backdrop", NULL };
static const char *const frame_keys[] = { "role", "light", "backdrop", "file", "also", NULL };
static const char *const camera_keys[] = { "focal_px", NULL };
static const char *const sphere_keys[] = { "center", "radius", NULL };

/* The optimal string alignment distance (Damerau-Levenshtein with adjacent transpositions),
 * ignoring case; more than 3 is reported as 4. */
static int key_distance(const char *a, const char *b)
{
	size_t n = strlen(a), m = strlen(b);
	if (n > 63 || m > 63 || (n > m ? n - m : m - n) > 3)
		return 4;
	int d[64][64];
	for (size_t i = 0; i <= n; i++)
		d[i][0] = (int)i;
	for (size_t j = 0; j <= m; j++)
		d[0][j] = (int)j;
	for (size_t i = 1; i <= n; i++)
		for (size_t j = 1; j <= m; j++) {
			int ca = tolower((unsigned char)a[i - 1]), cb = tolower((unsigned char)b[j - 1]);
			int v = d[i - 1][j - 1] + (ca != cb);
			if (d[i - 1][j] + 1 < v)
				v = d[i - 1][j] + 1;
			if (d[i][j - 1] + 1 < v)
				v = d[i][j - 1] + 1;
			if (i > 1 && j > 1 && ca == tolower((unsigned char)b[j - 2]) &&
			    tolower((unsigned char)a[i - 2]) == cb && d[i - 2][j - 2] + 1 < v)
				v = d[i - 2][j - 2] + 1;
			d[i][j] = v;
		}
	return d[n][m] > 3 ? 4 : d[n][m];
}

/* 1 when unknown is a prefix of known, at least 3 characters and half of it long ("focal"
 * for "focal_px"), ignoring case. */
static int key_prefix(const char *unknown, const char *known)
{
	size_t n = strlen(unknown), m = strlen(known);
	return n >= 3 && n < m && 2 * n >= m && strncasecmp(unknown, known, n) == 0;
}

/* The known key unknown is a near miss of, or NULL: the same but for case, an edit distance
 * of 1 for keys of 4 to 7 characters and 2 for longer ones (at most a quarter of the length),
 * or a prefix of one. */
static const char *near_miss(const char *unknown, const char *const *known)
{
	const char *best = NULL;
	int bestd = 4;
	for (int i = 0; known[i]; i++) {
		if (!strcmp(unknown, known[i]))
			return NULL;
		size_t m = strlen(known[i]);
		int dist = key_distance(unknown, known[i]);
		int limit = m < 4 ? 0 : m < 8 ? 1 : 2;
		if (dist == 0 || dist > limit) /* 0: a key differing in case only is a miss too */
			dist = dist == 0 ? 1 : key_prefix(unknown, known[i]) ? 3 : 4;
		if (dist < bestd) {
			bestd = dist;
			best = known[i];
		}
	}
	return best;
}

static void warn_keys(struct scan *s, const json_t *obj, const char *const *known, const char *in)
{
	const char *key;
	json_t *v;
	json_object_foreach((json_t *)obj, key, v) {
		const char *m = near_miss(key, known);
		if (!m)
			continue;
		char msg[512];
		snprintf(msg, sizeof msg, "scan.json: unknown key '%s%s': did you mean '%s%s'?", in, key, in, m);
		if (!s->warnings)
			s->warnings = json_array();
		/* one line per spelling, however many frames repeat it */
		int seen = 0;
		for (size_t i = 0; i < json_array_size(s->warnings) && !seen; i++)
			seen = !strcmp(json_string_value(json_array_get(s->warnings, i)), msg);
		if (!seen)
			json_array_append_new(s->warnings, json_string(msg));
	}
}

static void warn_near_misses(struct scan *s)
{
	const json_t *root = s->root;
	warn_keys(s, root, top_keys, "");
	const json_t *cam = json_object_get(root, "camera");
	if (json_is_object(cam))
		warn_keys(s, cam, camera_keys, "camera.");
	const json_t *sp = json_object_get(root, "sphere");
	if (json_is_object(sp))
		warn_keys(s, sp, sphere_keys, "sphere.");
	const json_t *frames = json_object_get(root, "frames");
	for (size_t i = 0; i < json_array_size(frames); i++)
		if (json_is_object(json_array_get(frames, i)))
			warn_keys(s, json_array_get(frames, i), frame_keys, "frames[].");
}

static int parse_manifest(struct scan *s, const char *where, unsigned flags, struct sw_err *err)
{
	json_t *root = s->root;
	if (!json_is_object(root))
		return sw_err_set(err, "%s: not a JSON object", where);
	const char *fmt = json_string_value(json_object_get(root, "format"));
	if (!fmt)
		return sw_err_set(err, "%s: no 'format' (expected \"%s\")", where, SCAN_FORMAT);
	if (strcmp(fmt, SCAN_FORMAT) != 0)
		return sw_err_set(err, "%s: format '%s' is not supported (expected \"%s\")", where, fmt, SCAN_FORMAT);
	if (opt_string(root, "id", s->id, sizeof s->id, where, err))
		return -1;
	const char *color = json_string_value(json_object_get(root, "color"));
	if (!color || strcmp(color, "linear") == 0)
		s->srgb = 0;
	else if (strcmp(color, "srgb") == 0)
		s->srgb = 1;
	else
		return sw_err_set(err, "%s: color '%s' must be \"linear\" or \"srgb\"", where, color);
	const json_t *frames = json_object_get(root, "frames");
	if (!json_is_array(frames))
		return sw_err_set(err, "%s: 'frames' must be an array", where);
	size_t n = json_array_size(frames);
	if (n > 4096)
		return sw_err_set(err, "%s: too many frames (%zu)", where, n);
	s->frames = sw_xcalloc(n ? n : 1, sizeof *s->frames);
	s->nframes = 0;
	int seen[SCAN_MAX_LIGHTS];
	for (int k = 0; k < SCAN_MAX_LIGHTS; k++)
		seen[k] = -1;
	int maxlight = -1;
	for (size_t i = 0; i < n; i++) {
		struct scan_frame *f = &s->frames[s->nframes];
		if (parse_frame(json_array_get(frames, i), (int)i, f, where, err))
			return -1;
		if (f->role == ROLE_LIGHT) {
			if (seen[f->light] >= 0)
				return sw_err_set(err, "%s: frames %d and %zu are both light %d", where,
						  seen[f->light], i, f->light);
			seen[f->light] = (int)i;
			if (f->light > maxlight)
				maxlight = f->light;
		} else {
			for (int j = 0; j < s->nframes; j++)
				if (s->frames[j].role == f->role && s->frames[j].backdrop == f->backdrop)
					return sw_err_set(err, "%s: frames %d and %zu are both %s%s%s", where, j, i,
							  role_names[f->role], f->backdrop ? " " : "",
							  backdrop_names[f->backdrop]);
		}
		f->extra = frame_extra(json_array_get(frames, i));
		s->nframes++;
	}
	s->nlights = maxlight + 1;
	for (int k = 0; k <= maxlight; k++)
		if (seen[k] < 0)
			return sw_err_set(err, "%s: light indices must run 0..%d without gaps: light %d has no frame",
					  where, maxlight, k);
	if (s->nlights < 3 && !(flags & SCAN_PARTIAL))
		return sw_err_set(err, "%s: %d light frame%s: photometric stereo needs at least 3 lights",
				  where, s->nlights, s->nlights == 1 ? "" : "s");

	const json_t *cam = json_object_get(root, "camera");
	if (cam && !json_is_object(cam))
		return sw_err_set(err, "%s: 'camera' must be an object", where);
	if (cam && opt_number(cam, "focal_px", &s->focal_px, where, err))
		return sw_err_prefix(err, "camera");
	if (opt_number(root, "mm_per_px", &s->mm_per_px, where, err))
		return -1;
	if (opt_string(root, "mask", s->mask, sizeof s->mask, where, err) ||
	    opt_string(root, "calibration", s->calibration, sizeof s->calibration, where, err) ||
	    opt_string(root, "flatfield", s->flatfield, sizeof s->flatfield, where, err) ||
	    opt_string(root, "status", s->status, sizeof s->status, where, err))
		return -1;
	const json_t *sphere = json_object_get(root, "sphere");
	if (sphere && !json_is_null(sphere)) {
		const json_t *r = json_object_get(sphere, "radius");
		if (!json_is_object(sphere) || sw_json_numbers(json_object_get(sphere, "center"), s->sphere_center, 2) ||
		    !json_is_number(r) || !(json_number_value(r) > 0))
			return sw_err_set(err, "%s: 'sphere' must be {\"center\": [u, v], \"radius\": r > 0}", where);
		s->sphere_radius = json_number_value(r);
		s->has_sphere = 1;
	}
	const json_t *lights = json_object_get(root, "lights");
	if (lights && !json_is_null(lights)) {
		if (!json_is_array(lights) || (int)json_array_size(lights) != s->nlights)
			return sw_err_set(err, "%s: 'lights' must be an array of %d directions, one per light frame",
					  where, s->nlights);
		for (int k = 0; k < s->nlights; k++) {
			double *v = s->lights[k];
			if (sw_json_numbers(json_array_get(lights, (size_t)k), v, 3))
				return sw_err_set(err, "%s: lights[%d] must be [x, y, z]", where, k);
			double len = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
			if (!(len > 1e-6) || !isfinite(len))
				return sw_err_set(err, "%s: lights[%d] is not a direction (zero length)", where, k);
			for (int j = 0; j < 3; j++)
				v[j] /= len;
		}
		s->has_lights = 1;
	}
	warn_near_misses(s);
	return 0;
}

static int check_frames(const struct scan *s, struct sw_err *err)
{
	int w = 0, h = 0;
	const char *first = NULL;
	for (int i = 0; i < s->nframes; i++) {
		char path[PATH_MAX];
		if (scan_path(s, s->frames[i].file, path, sizeof path))
			return sw_err_set(err, "%s: path too long", s->frames[i].file);
		struct img im;
		if (img_load(path, &im, NULL, err))
			return -1;
		if (!first) {
			w = im.w;
			h = im.h;
			first = s->frames[i].file;
		} else if (im.w != w || im.h != h) {
			sw_err_set(err, "%s is %dx%d but %s is %dx%d: all frames of a scan must have one size",
				   s->frames[i].file, im.w, im.h, first, w, h);
			img_free(&im);
			return -1;
		}
		img_free(&im);
	}
	return 0;
}

int scan_validate(const struct scan *s, unsigned flags, struct sw_err *err)
{
	struct scan copy = { 0 };
	snprintf(copy.dir, sizeof copy.dir, "%s", s->dir);
	copy.root = s->root;
	char where[PATH_MAX + 16];
	snprintf(where, sizeof where, "%s/scan.json", s->dir);
	int rc = parse_manifest(&copy, where, flags, err);
	if (rc == 0 && (flags & SCAN_CHECK_FRAMES))
		rc = check_frames(&copy, err);
	for (int i = 0; i < copy.nframes; i++)
		json_decref(copy.frames[i].extra);
	json_decref(copy.warnings);
	free(copy.frames);
	return rc;
}

/* Parses a manifest's text as if read from dir/scan.json. */
int scan_load_text(const char *dir, const char *text, size_t len, struct scan *s, unsigned flags,
		   struct sw_err *err)
{
	memset(s, 0, sizeof *s);
	if (strlen(dir) >= sizeof s->dir)
		return sw_err_set(err, "%s: path too long", dir);
	snprintf(s->dir, sizeof s->dir, "%s", dir);
	char where[PATH_MAX + 16];
	snprintf(where, sizeof where, "%s/scan.json", dir);
	json_error_t je;
	s->root = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
	if (!s->root)
		return sw_err_set(err, "%s:%d:%d: %s", where, je.line, je.column, je.text);
	if (parse_manifest(s, where, flags, err) ||
	    ((flags & SCAN_CHECK_FRAMES) && check_frames(s, err))) {
		scan_free(s);
		return -1;
	}
	return 0;
}

int scan_load(const char *dir, struct scan *s, unsigned flags, struct sw_err *err)
{
	char where[PATH_MAX + 16];
	snprintf(where, sizeof where, "%s/scan.json", dir);
	char *text;
	size_t len;
	memset(s, 0, sizeof *s);
	if (sw_read_file(where, 16u << 20, &text, &len, err))
		return -1;
	int rc = scan_load_text(dir, text, len, s, flags, err);
	free(text);
	return rc;
}

void scan_free(struct scan *s)
{
	for (int i = 0; i < s->nframes; i++)
		json_decref(s->frames[i].extra);
	json_decref(s->warnings);
	json_decref(s->root);
	free(s->frames);
	memset(s, 0, sizeof *s);
}

void scan_init(struct scan *s, const char *dir, const char *id)
{
	memset(s, 0, sizeof *s);
	snprintf(s->dir, sizeof s->dir, "%s", dir);
	snprintf(s->id, sizeof s->id, "%s", id);
	snprintf(s->status, sizeof s->status, "capturing");
	s->root = json_object();
	json_object_set_new(s->root, "format", json_string(SCAN_FORMAT));
	json_object_set_new(s->root, "id", json_string(id));
	json_object_set_new(s->root, "color", json_string("linear"));
	json_object_set_new(s->root, "frames", json_array());
}

int scan_add_frame(struct scan *s, enum frame_role role, int light, enum backdrop bd,
		   const char *file, struct sw_err *err)
{
	for (int i = 0; i < s->nframes; i++) {
		const struct scan_frame *f = &s->frames[i];
		if (f->role == role && (role == ROLE_LIGHT ? f->light == light : f->backdrop == bd))
			return sw_err_set(err, "scan %s: %s %s is already recorded", s->id, role_names[role],
					  role == ROLE_LIGHT ? "frame" : backdrop_names[bd]);
	}
	if (role == ROLE_LIGHT && (light < 0 || light >= SCAN_MAX_LIGHTS))
		return sw_err_set(err, "scan %s: light %d out of range", s->id, light);
	s->frames = sw_xrealloc_array(s->frames, (size_t)s->nframes + 1, sizeof *s->frames);
	struct scan_frame *f = &s->frames[s->nframes++];
	memset(f, 0, sizeof *f);
	f->role = role;
	f->light = role == ROLE_LIGHT ? light : -1;
	f->backdrop = bd;
	snprintf(f->file, sizeof f->file, "%s", file);
	if (role == ROLE_LIGHT && light + 1 > s->nlights)
		s->nlights = light + 1;
	return 0;
}

void scan_frame_set(struct scan *s, int i, const char *key, json_t *value)
{
	if (i < 0 || i >= s->nframes) {
		json_decref(value);
		return;
	}
	if (!s->frames[i].extra)
		s->frames[i].extra = json_object();
	json_object_set_new(s->frames[i].extra, key, value);
}

void scan_set(struct scan *s, const char *key, json_t *value)
{
	json_object_set_new(s->root, key, value);
}

int scan_save(struct scan *s, struct sw_err *err)
{
	json_t *root = s->root;
	json_object_set_new(root, "format", json_string(SCAN_FORMAT));
	if (s->id[0])
		json_object_set_new(root, "id", json_string(s->id));
	json_object_set_new(root, "color", json_string(s->srgb ? "srgb" : "linear"));
	json_t *frames = json_array();
	for (int i = 0; i < s->nframes; i++) {
		const struct scan_frame *f = &s->frames[i];
		json_t *o = json_object();
		json_object_set_new(o, "role", json_string(role_names[f->role]));
		if (f->role == ROLE_LIGHT)
			json_object_set_new(o, "light", json_integer(f->light));
		if (f->backdrop)
			json_object_set_new(o, "backdrop", json_string(backdrop_names[f->backdrop]));
		json_object_set_new(o, "file", json_string(f->file));
		if (f->extra)
			json_object_update_missing(o, f->extra);
		json_array_append_new(frames, o);
	}
	json_object_set_new(root, "frames", frames);
	if (s->focal_px > 0) {
		json_t *cam = json_object_get(root, "camera");
		if (!json_is_object(cam)) {
			cam = json_object();
			json_object_set_new(root, "camera", cam);
		}
		json_object_set_new(cam, "focal_px", json_real(s->focal_px));
	}
	if (s->mm_per_px > 0)
		json_object_set_new(root, "mm_per_px", json_real(s->mm_per_px));
	if (s->mask[0])
		json_object_set_new(root, "mask", json_string(s->mask));
	if (s->has_sphere) {
		json_t *sp = json_object();
		json_object_set_new(sp, "center", sw_json_vec(s->sphere_center, 2));
		json_object_set_new(sp, "radius", json_real(s->sphere_radius));
		json_object_set_new(root, "sphere", sp);
	}
	if (s->has_lights) {
		json_t *a = json_array();
		for (int k = 0; k < s->nlights; k++)
			json_array_append_new(a, sw_json_vec(s->lights[k], 3));
		json_object_set_new(root, "lights", a);
	}
	if (s->calibration[0])
		json_object_set_new(root, "calibration", json_string(s->calibration));
	if (s->flatfield[0])
		json_object_set_new(root, "flatfield", json_string(s->flatfield));
	if (s->status[0])
		json_object_set_new(root, "status", json_string(s->status));
	char path[PATH_MAX + 16];
	snprintf(path, sizeof path, "%s/scan.json", s->dir);
	return sw_json_write_atomic(path, root, err);
}
