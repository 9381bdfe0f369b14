/* resample.h: the weights of OpenCV's cv::resize along one axis, for passes that fuse a
 * resize with other work instead of resizing an image: INTER_AREA reduction (computeResizeAreaTab)
 * and INTER_LINEAR enlargement, as OpenCV 4 computes them. */
#ifndef SW_RESAMPLE_H
#define SW_RESAMPLE_H

/* One axis of the area reduction from n source samples to `cells`, as OpenCV's
 * computeResizeAreaTab builds it (fractions under 1e-3 of a sample dropped), inverted: the
 * (at most two) cells each source sample adds to and with what weight. */
struct area_axis {
	int *c;   /* [2 * i], [2 * i + 1]: cells of source i, -1 none */
	float *a; /* their weights */
};

/* Tables for n source samples reduced to `cells` (cells <= n). Returns 0, or -1 (out of
 * memory); area_axis_free frees what was allocated either way. */
int area_axis_init(struct area_axis *ax, int n, int cells);
void area_axis_free(struct area_axis *ax);

/* One axis of the bilinear enlargement from `cells` to n: sample i reads cells k[i] and
 * k[i] + 1 (the same one at the border) with weights 1 - f[i], f[i]. */
struct lin_axis {
	int *k;
	float *f;
};

/* Tables for `cells` source samples enlarged to n (n >= cells). Returns 0, or -1 (out of
 * memory); lin_axis_free frees what was allocated either way. */
int lin_axis_init(struct lin_axis *ax, int n, int cells);
void lin_axis_free(struct lin_axis *ax);

#endif
