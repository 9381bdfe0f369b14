/* benchgen.h: the benches' synthetic rig (solve_bench.c, decode_bench.c): six lights at 40
 * degrees elevation and the thread phase of a weave along the columns and rows, from which
 * each bench makes its frames. Include after defining NL (the lights) and after <math.h>,
 * <stdlib.h> and base/alloc.h. */
#ifndef SW_BENCHGEN_H
#define SW_BENCHGEN_H

struct gen {
	int w, h;
	double L[NL][3];
	float *cx, *sx, *cy, *sy;  /* cos, sin of the thread phase per column / row */
};

static void gen_init(struct gen *g, int w, int h)
{
	g->w = w;
	g->h = h;
	for (int k = 0; k < NL; k++) {
		double az = (60.0 * k + 15.0) * M_PI / 180.0, el = 40.0 * M_PI / 180.0;
		g->L[k][0] = cos(el) * cos(az);
		g->L[k][1] = cos(el) * sin(az);
		g->L[k][2] = sin(el);
	}
	g->cx = sw_xmalloc((size_t)w * sizeof(float));
	g->sx = sw_xmalloc((size_t)w * sizeof(float));
	g->cy = sw_xmalloc((size_t)h * sizeof(float));
	g->sy = sw_xmalloc((size_t)h * sizeof(float));
	const double pitch = 23.0;
	for (int x = 0; x < w; x++) {
		g->cx[x] = (float)cos(2 * M_PI * x / pitch);
		g->sx[x] = (float)sin(2 * M_PI * x / pitch);
	}
	for (int y = 0; y < h; y++) {
		g->cy[y] = (float)cos(2 * M_PI * y / (pitch * 1.1));
		g->sy[y] = (float)sin(2 * M_PI * y / (pitch * 1.1));
	}
}

static void gen_fini(struct gen *g)
{
	free(g->cx);
	free(g->sx);
	free(g->cy);
	free(g->sy);
}

#endif
