/* mat3.h: 3-vectors and the 3x3 inverse of photometric stereo's normal equations (A^T A over
 * a subset of the lights), shared by the solve's subsets (solve/photometric.c), the highlight
 * test's refits (solve/highlight.c) and the light geometry (solve/calib.c, nearlight.c,
 * semical.c, twobead.c). */
#ifndef SW_MAT3_H
#define SW_MAT3_H

static inline double vec3_dot(const double a[3], const double b[3])
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* inv = M^-1 for M a sum of outer products of light directions. Returns 0, inv untouched,
 * when the lights do not determine a normal: det / (trace/3)^3 is 1 for an isotropic set and
 * goes to 0 as the lights flatten into a plane; under 1e-5 counts as singular. */
static inline int mat3_inverse(const double M[3][3], double inv[3][3])
{
	double c00 = M[1][1] * M[2][2] - M[1][2] * M[2][1];
	double c01 = M[1][2] * M[2][0] - M[1][0] * M[2][2];
	double c02 = M[1][0] * M[2][1] - M[1][1] * M[2][0];
	double det = M[0][0] * c00 + M[0][1] * c01 + M[0][2] * c02;
	double tr = (M[0][0] + M[1][1] + M[2][2]) / 3.0;
	if (!(tr > 0) || !(det / (tr * tr * tr) > 1e-5))
		return 0;
	inv[0][0] = c00 / det;
	inv[0][1] = (M[0][2] * M[2][1] - M[0][1] * M[2][2]) / det;
	inv[0][2] = (M[0][1] * M[1][2] - M[0][2] * M[1][1]) / det;
	inv[1][0] = c01 / det;
	inv[1][1] = (M[0][0] * M[2][2] - M[0][2] * M[2][0]) / det;
	inv[1][2] = (M[0][2] * M[1][0] - M[0][0] * M[1][2]) / det;
	inv[2][0] = c02 / det;
	inv[2][1] = (M[0][1] * M[2][0] - M[0][0] * M[2][1]) / det;
	inv[2][2] = (M[0][0] * M[1][1] - M[0][1] * M[1][0]) / det;
	return 1;
}

#endif
