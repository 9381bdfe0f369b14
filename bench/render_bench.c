/* render_bench.c: times the preview renderer: each shape at 1280x720 with 4 samples per
 * pixel over a procedural weave tile (with alpha holes), best and median of a few runs,
 * and the megapixels (output pixels) per second. Run by bench/run.sh; no assertions. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "render/render.h"
#include "render_fixture.h"

static int cmp(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static int run(const struct render_material *m, enum render_shape shape, enum render_model model,
	       int threads, int reps)
{
	struct render_opts o;
	render_opts_default(&o);
	o.shape = shape;
	o.threads = threads;
	struct render_shading sh = m->shading;
	sh.model = model;
	double t[16];
	struct render_stats st;
	struct sw_err err;
	for (int i = 0; i <= reps; i++) {
		struct img out;
		if (render_image(m, &sh, &o, &out, &st, &err)) {
			fprintf(stderr, "render_bench: %s\n", err.msg);
			return -1;
		}
		img_free(&out);
		if (i > 0)
			t[i - 1] = st.seconds;  /* the first run warms the caches */
	}
	qsort(t, (size_t)reps, sizeof *t, cmp);
	double mp = (double)o.width * o.height / 1e6;
	printf("render %-6s %-7s %dx%d %d spp  %2d thr  %6d tris | best %.3f s  median %.3f s | %5.2f MP/s\n",
	       render_shape_name(shape), render_model_name(model), o.width, o.height, o.spp,
	       st.threads, st.triangles, t[0], t[reps / 2], mp / t[reps / 2]);
	return 0;
}

int main(int argc, char **argv)
{
	int reps = argc > 1 ? atoi(argv[1]) : 5;
	reps = reps < 1 ? 1 : reps > 16 ? 16 : reps;
	struct sw_err err;
	struct img a, n, al;
	struct render_material m;
	if (rf_weave(512, 16, &a, &n, &al, &err) ||
	    render_material_from_maps(&m, &a, &n, &al, 8.0, 8.0, &err)) {
		fprintf(stderr, "render_bench: %s\n", err.msg);
		return 1;
	}
	img_free(&a);
	img_free(&n);
	img_free(&al);
	int rc = 0;
	rc |= run(&m, RENDER_DRAPE, RENDER_BLINN, 0, reps);
	rc |= run(&m, RENDER_DRAPE, RENDER_WARD, 0, reps);
	rc |= run(&m, RENDER_SPHERE, RENDER_BLINN, 0, reps);
	rc |= run(&m, RENDER_PLANE, RENDER_BLINN, 0, reps);
	rc |= run(&m, RENDER_DRAPE, RENDER_BLINN, 1, reps);
	render_material_free(&m);
	return rc ? 1 : 0;
}
