/* resample.c: the weights of OpenCV's cv::resize along one axis (resample.h). */
#include "math/resample.h"

#include <math.h>
#include <stdlib.h>

#include "base/alloc.h"

int area_axis_init(struct area_axis *ax, int n, int cells)
{
	ax->c = sw_try_malloc_array((size_t)n * 2, sizeof *ax->c);
	ax->a = sw_try_malloc_array((size_t)n * 2, sizeof *ax->a);
	if (!ax->c || !ax->a)
		return -1;
	for (int i = 0; i < 2 * n; i++) {
		ax->c[i] = -1;
		ax->a[i] = 0;
	}
	double scale = 1.0 / ((double)cells / n);
	for (int d = 0; d < cells; d++) {
		double f1 = d * scale, f2 = f1 + scale, cw = fmin(scale, n - f1);
		int s1 = (int)ceil(f1), s2 = (int)floor(f2);
		s2 = s2 < n - 1 ? s2 : n - 1;
		s1 = s1 < s2 ? s1 : s2;
		/* entries: (s1 - 1, partial), s1..s2-1 whole, (s2, partial) */
		for (int s = s1 - 1; s <= s2; s++) {
			float a;
			if (s == s1 - 1) {
				if (!(s1 - f1 > 1e-3))
					continue;
				a = (float)((s1 - f1) / cw);
			} else if (s == s2) {
				if (!(f2 - s2 > 1e-3))
					continue;
				a = (float)(fmin(fmin(f2 - s2, 1.0), cw) / cw);
			} else {
				a = (float)(1.0 / cw);
			}
			int k = ax->c[2 * s] < 0 ? 0 : 1;
			if (ax->c[2 * s + k] >= 0)
				return -1; /* a sample in three cells: not a reduction */
			ax->c[2 * s + k] = d;
			ax->a[2 * s + k] = a;
		}
	}
	return 0;
}

void area_axis_free(struct area_axis *ax)
{
	free(ax->c);
	free(ax->a);
}


int lin_axis_init(struct lin_axis *ax, int n, int cells)
{
	ax->k = sw_try_malloc_array((size_t)n, sizeof *ax->k);
	ax->f = sw_try_malloc_array((size_t)n, sizeof *ax->f);
	if (!ax->k || !ax->f)
		return -1;
	double scale = 1.0 / ((double)n / cells);
	for (int i = 0; i < n; i++) {
		float fx = (float)((i + 0.5) * scale - 0.5);
		int s = (int)floorf(fx);
		fx -= (float)s;
		if (s < 0) {
			fx = 0;
			s = 0;
		}
		if (s >= cells - 1) {
			fx = 0;
			s = cells - 1;
		}
		ax->k[i] = s;
		ax->f[i] = fx;
	}
	return 0;
}

void lin_axis_free(struct lin_axis *ax)
{
	free(ax->k);
	free(ax->f);
}
