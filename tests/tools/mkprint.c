/* mkprint.c: prints a pattern that does not repeat on a scan's swatch, for the tile's print
 * rule (tests/integration/test_daemon_print.sh): every light frame's pixels inside the scan's
 * mask are multiplied by one smooth random colour field (a sum of Gaussian blobs, 12 to 30 px,
 * per channel; a factor between 0.35 and 1.65), the same in every frame, as an albedo printed
 * on the fabric would be. Nothing of it comes from the tile code or the synthetic fabric.
 *
 *     mkprint SCANDIR SEED
 *
 * rewrites each light frame's `file` in SCANDIR (any format img_load reads and img_write
 * writes; the scan's other files, the JPEGs in `also` among them, are left as they are: the
 * mock camera replays `file`). The scan must name a mask of the frames' size. Exit 0, or 1
 * with a message; 2 on bad usage. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "img/img.h"
#include "scan/scan.h"

#define BLOBS 160

struct blob {
	double x, y, s, a[3];
};

/* A uniform draw in [0, 1) from a 64-bit LCG (the same field on every machine). */
static double draw(unsigned long long *st)
{
	*st = *st * 6364136223846793005ULL + 1442695040888963407ULL;
	return (double)(*st >> 11) / 9007199254740992.0;
}

/* The field's three factors at every pixel (w x h x 3), from blobs spread over the frame and
 * a little past it. */
static float *make_field(int w, int h, unsigned long long seed)
{
	struct blob b[BLOBS];
	unsigned long long st = seed * 2654435761ULL + 1;
	for (int i = 0; i < BLOBS; i++) {
		b[i].x = -20 + draw(&st) * (w + 40);
		b[i].y = -20 + draw(&st) * (h + 40);
		b[i].s = 12 + 18 * draw(&st);
		for (int c = 0; c < 3; c++)
			b[i].a[c] = 2 * draw(&st) - 1;
	}
	float *f = malloc((size_t)w * h * 3 * sizeof *f);
	if (!f)
		return NULL;
	for (int y = 0; y < h; y++)
		for (int x = 0; x < w; x++) {
			double v[3] = { 0, 0, 0 };
			for (int i = 0; i < BLOBS; i++) {
				double d2 = (x - b[i].x) * (x - b[i].x) + (y - b[i].y) * (y - b[i].y);
				if (d2 > 9 * b[i].s * b[i].s)
					continue;
				double g = exp(-d2 / (2 * b[i].s * b[i].s));
				for (int c = 0; c < 3; c++)
					v[c] += b[i].a[c] * g;
			}
			for (int c = 0; c < 3; c++) {
				double k = 1 + 0.65 * tanh(v[c]);
				f[((size_t)y * w + x) * 3 + c] = (float)k;
			}
		}
	return f;
}

int main(int argc, char **argv)
{
	char *end = NULL;
	unsigned long long seed = argc == 3 ? strtoull(argv[2], &end, 10) : 0;
	if (argc != 3 || !end || *end) {
		fprintf(stderr, "usage: mkprint SCANDIR SEED\n");
		return 2;
	}
	struct sw_err err = { { 0 }, 0 };
	struct scan s;
	if (scan_load(argv[1], &s, 0, &err)) {
		fprintf(stderr, "mkprint: %s\n", err.msg);
		return 1;
	}
	int rc = 1;
	float *field = NULL;
	struct img mask = { 0 }, mf = { 0 };
	char path[4096];
	if (!s.mask[0]) {
		fprintf(stderr, "mkprint: %s/scan.json names no mask: where the swatch is is not known\n", argv[1]);
		goto out;
	}
	if (scan_path(&s, s.mask, path, sizeof path) || img_load(path, &mask, NULL, &err) ||
	    img_to_float(&mask, &mf, &err)) {
		fprintf(stderr, "mkprint: the mask %s: %s\n", s.mask, err.msg[0] ? err.msg : "path too long");
		goto out;
	}
	field = make_field(mf.w, mf.h, seed);
	if (!field) {
		fprintf(stderr, "mkprint: out of memory for the %dx%d field\n", mf.w, mf.h);
		goto out;
	}
	int done = 0;
	for (int i = 0; i < s.nframes; i++) {
		const struct scan_frame *fr = &s.frames[i];
		if (fr->role != ROLE_LIGHT)
			continue;
		struct img in = { 0 }, fl = { 0 }, out = { 0 };
		if (scan_path(&s, fr->file, path, sizeof path) || img_load(path, &in, NULL, &err) ||
		    img_to_float(&in, &fl, &err)) {
			fprintf(stderr, "mkprint: %s: %s\n", fr->file, err.msg[0] ? err.msg : "path too long");
			img_free(&in);
			goto out;
		}
		if (fl.w != mf.w || fl.h != mf.h) {
			fprintf(stderr, "mkprint: %s is %dx%d, the mask %dx%d\n", fr->file, fl.w, fl.h, mf.w, mf.h);
			img_free(&in);
			img_free(&fl);
			goto out;
		}
		float *p = fl.data;
		const float *m = mf.data;
		for (size_t k = 0; k < (size_t)fl.w * fl.h; k++) {
			if (!(m[k * mf.c] > 0.5f))
				continue;
			for (int c = 0; c < fl.c; c++) {
				float v = p[k * fl.c + c] * field[k * 3 + (fl.c >= 3 ? c : 1)];
				p[k * fl.c + c] = v > 1.0f ? 1.0f : v;
			}
		}
		int wr = img_from_float(&fl, in.type, &out, &err) || img_write(path, &out, &err);
		img_free(&in);
		img_free(&fl);
		img_free(&out);
		if (wr) {
			fprintf(stderr, "mkprint: %s: %s\n", fr->file, err.msg);
			goto out;
		}
		done++;
	}
	printf("mkprint: %d light frames printed\n", done);
	rc = done > 0 ? 0 : 1;
	if (!done)
		fprintf(stderr, "mkprint: %s has no light frames\n", argv[1]);
out:
	free(field);
	img_free(&mask);
	img_free(&mf);
	scan_free(&s);
	return rc;
}
