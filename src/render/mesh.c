/* mesh.c: the procedural shapes the preview drapes a material over (plane, sphere, a cloth
 * over a table edge with folds), with per-vertex normals, tangent frames and uv in mm. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "render/render.h"

#define PI 3.14159265358979323846

static int mesh_alloc(struct mesh *m, int nv, int nt, struct sw_err *err)
{
	memset(m, 0, sizeof *m);
	m->pos = sw_try_malloc_array((size_t)nv * 3, sizeof(float));
	m->nrm = sw_try_malloc_array((size_t)nv * 3, sizeof(float));
	m->tan = sw_try_malloc_array((size_t)nv * 4, sizeof(float));
	m->uv = sw_try_malloc_array((size_t)nv * 2, sizeof(float));
	m->tri = sw_try_malloc_array((size_t)nt * 3, sizeof(int));
	if (!m->pos || !m->nrm || !m->tan || !m->uv || !m->tri) {
		mesh_free(m);
		return sw_err_set(err, "out of memory for a mesh of %d vertices", nv);
	}
	m->nv = nv;
	m->nt = nt;
	return 0;
}

void mesh_free(struct mesh *m)
{
	SW_FREE(m->pos);
	SW_FREE(m->nrm);
	SW_FREE(m->tan);
	SW_FREE(m->uv);
	SW_FREE(m->tri);
	m->nv = m->nt = 0;
}

/* Triangles of a (nu + 1) x (nv + 1) vertex grid, vertex (i, j) at j * (nu + 1) + i, with
 * +i along +u and +j along -v (rows go down the cloth): counter-clockwise from the front. */
static void grid_triangles(struct mesh *m, int nu, int nv)
{
	int k = 0;
	for (int j = 0; j < nv; j++)
		for (int i = 0; i < nu; i++) {
			int a = j * (nu + 1) + i, b = a + 1, c = a + nu + 1, d = c + 1;
			m->tri[k++] = a;
			m->tri[k++] = c;
			m->tri[k++] = b;
			m->tri[k++] = b;
			m->tri[k++] = c;
			m->tri[k++] = d;
		}
}

static void set3(float *d, double x, double y, double z)
{
	d[0] = (float)x;
	d[1] = (float)y;
	d[2] = (float)z;
}

static void normalize3(double v[3])
{
	double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
	if (l > 0) {
		v[0] /= l;
		v[1] /= l;
		v[2] /= l;
	}
}

static void cross3(const double a[3], const double b[3], double o[3])
{
	o[0] = a[1] * b[2] - a[2] * b[1];
	o[1] = a[2] * b[0] - a[0] * b[2];
	o[2] = a[0] * b[1] - a[1] * b[0];
}

/* Normals and tangents of a grid from its positions (central differences): T along +i,
 * B along -j (up the cloth), N = T x B. */
static void grid_frames(struct mesh *m, int nu, int nv)
{
	int W = nu + 1;
	for (int j = 0; j <= nv; j++)
		for (int i = 0; i <= nu; i++) {
			int i0 = i > 0 ? i - 1 : i, i1 = i < nu ? i + 1 : i;
			int j0 = j > 0 ? j - 1 : j, j1 = j < nv ? j + 1 : j;
			const float *a = m->pos + 3 * (j * W + i0), *b = m->pos + 3 * (j * W + i1);
			const float *c = m->pos + 3 * (j0 * W + i), *d = m->pos + 3 * (j1 * W + i);
			double T[3] = { b[0] - a[0], b[1] - a[1], b[2] - a[2] };
			double B[3] = { c[0] - d[0], c[1] - d[1], c[2] - d[2] };
			double N[3];
			cross3(T, B, N);
			normalize3(N);
			double tn = T[0] * N[0] + T[1] * N[1] + T[2] * N[2];
			for (int k = 0; k < 3; k++)
				T[k] -= tn * N[k];
			normalize3(T);
			int v = j * W + i;
			set3(m->nrm + 3 * v, N[0], N[1], N[2]);
			set3(m->tan + 4 * v, T[0], T[1], T[2]);
			m->tan[4 * v + 3] = 1.0f;
		}
}

static int make_plane(struct mesh *m, struct sw_err *err)
{
	const int n = 8;
	const double S = 300.0;
	if (mesh_alloc(m, (n + 1) * (n + 1), 2 * n * n, err))
		return -1;
	for (int j = 0; j <= n; j++)
		for (int i = 0; i <= n; i++) {
			int v = j * (n + 1) + i;
			double x = -S / 2 + S * i / n, z = -S / 2 + S * j / n;
			set3(m->pos + 3 * v, x, 0.0, z);
			set3(m->nrm + 3 * v, 0, 1, 0);
			set3(m->tan + 4 * v, 1, 0, 0);
			m->tan[4 * v + 3] = 1.0f;
			m->uv[2 * v] = (float)(x + S / 2);
			m->uv[2 * v + 1] = (float)(S / 2 - z);
		}
	grid_triangles(m, n, n);
	return 0;
}

static int make_sphere(struct mesh *m, struct sw_err *err)
{
	const int nu = 160, nv = 80;
	const double R = 100.0;
	if (mesh_alloc(m, (nu + 1) * (nv + 1), 2 * nu * nv, err))
		return -1;
	for (int j = 0; j <= nv; j++) {
		double th = PI * j / nv;  /* 0 at the top (+y) */
		for (int i = 0; i <= nu; i++) {
			/* phi = 0 faces the viewer (+z); u grows toward +x there. */
			double ph = -PI + 2 * PI * i / nu;
			int v = j * (nu + 1) + i;
			double N[3] = { sin(th) * sin(ph), cos(th), sin(th) * cos(ph) };
			set3(m->pos + 3 * v, R * N[0], R * N[1], R * N[2]);
			set3(m->nrm + 3 * v, N[0], N[1], N[2]);
			set3(m->tan + 4 * v, cos(ph), 0.0, -sin(ph));
			m->tan[4 * v + 3] = 1.0f;
			m->uv[2 * v] = (float)(R * (ph + PI));
			m->uv[2 * v + 1] = (float)(R * (PI - th));
		}
	}
	grid_triangles(m, nu, nv);
	return 0;
}

/* The drape: a cloth of width DW lying on a table (depth DT, top at y = 0, front edge at
 * z = 0), rolling over the rounded edge (radius DR) and hanging DH down, with folds that
 * grow below the edge. Each row across the cloth is integrated by arc length, so u is true
 * mm across; along the cloth it is the arc length of the base curve. */
#define DW 420.0
#define DT 140.0
#define DR 22.0
#define DH 400.0

static void drape_base(double t, double p[2], double n[2])
{
	const double arc = PI * DR / 2;
	if (t <= DT) {
		p[0] = 0.0;
		p[1] = -DT + t;
		n[0] = 1.0;
		n[1] = 0.0;
	} else if (t <= DT + arc) {
		double a = (t - DT) / DR;
		p[0] = -DR + DR * cos(a);
		p[1] = DR * sin(a);
		n[0] = cos(a);
		n[1] = sin(a);
	} else {
		p[0] = -DR - (t - DT - arc);
		p[1] = DR;
		n[0] = 0.0;
		n[1] = 1.0;
	}
}

static double drape_fold(double s, double t)
{
	const double t1 = DT + PI * DR / 2;
	double a = (t - t1) / 260.0;
	a = a < 0 ? 0 : a > 1 ? 1 : a;
	a = a * a * (3 - 2 * a);
	double ph = 0.004 * (t - t1);
	return 0.85 * a * (sin(2 * PI * s / 118.0 + 0.7 + ph) + 0.45 * sin(2 * PI * s / 51.0 + 2.1 - 1.7 * ph));
}

static int make_drape(struct mesh *m, struct sw_err *err)
{
	const int nu = 280, nv = 300;
	const double L = DT + PI * DR / 2 + DH;
	if (mesh_alloc(m, (nu + 1) * (nv + 1), 2 * nu * nv, err))
		return -1;
	double *x = sw_xmalloc((size_t)(nu + 1) * sizeof *x);
	double *d = sw_xmalloc((size_t)(nu + 1) * sizeof *d);
	const int sub = 4;  /* integration steps per vertex interval */
	for (int j = 0; j <= nv; j++) {
		double t = L * j / nv;
		double bp[2], bn[2];
		drape_base(t, bp, bn);
		double ds = DW / nu / sub, cx = 0, cd = 0, mean = 0;
		x[0] = 0;
		d[0] = 0;
		for (int i = 1; i <= nu; i++) {
			for (int k = 0; k < sub; k++) {
				double s = ((i - 1) * sub + k + 0.5) * ds;
				double th = drape_fold(s, t);
				cx += cos(th) * ds;
				cd += sin(th) * ds;
			}
			x[i] = cx;
			d[i] = cd;
		}
		for (int i = 0; i <= nu; i++)
			mean += d[i] / (nu + 1);
		for (int i = 0; i <= nu; i++) {
			int v = j * (nu + 1) + i;
			double dd = d[i] - mean;
			set3(m->pos + 3 * v, x[i] - x[nu] / 2, bp[0] + dd * bn[0], bp[1] + dd * bn[1]);
			m->uv[2 * v] = (float)(DW * i / nu);
			m->uv[2 * v + 1] = (float)(L - t);
		}
	}
	free(x);
	free(d);
	grid_frames(m, nu, nv);
	grid_triangles(m, nu, nv);
	return 0;
}

int mesh_make(struct mesh *m, enum render_shape shape, struct sw_err *err)
{
	switch (shape) {
	case RENDER_PLANE:
		return make_plane(m, err);
	case RENDER_SPHERE:
		return make_sphere(m, err);
	case RENDER_DRAPE:
		return make_drape(m, err);
	}
	return sw_err_set(err, "unknown shape %d", (int)shape);
}

int render_shape_parse(const char *name, enum render_shape *out)
{
	static const char *names[] = { "drape", "sphere", "plane" };
	for (int i = 0; i < 3; i++)
		if (strcmp(name, names[i]) == 0) {
			*out = (enum render_shape)i;
			return 0;
		}
	return -1;
}

const char *render_shape_name(enum render_shape s)
{
	return s == RENDER_DRAPE ? "drape" : s == RENDER_SPHERE ? "sphere" : "plane";
}
