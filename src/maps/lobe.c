/* lobe.c: the reflectance lobe's evaluation (lobe.h). */
#include "maps/lobe.h"

#include <math.h>

#define PI 3.14159265358979323846

static double dot(const double a[3], const double b[3])
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

double lobe_ward(const double n[3], const double l[3], const double v[3], double dc, double ds,
		 double ax, double ay)
{
	double nl = dot(n, l);
	if (!(nl > 0))
		return 0;
	double nv = fmax(dot(n, v), 0.05);
	double h[3] = { l[0] + v[0], l[1] + v[1], l[2] + v[2] };
	double hl = sqrt(dot(h, h));
	if (!(hl > 0))
		return 0;
	for (int i = 0; i < 3; i++)
		h[i] /= hl;
	double hn = dot(h, n);
	if (!(hn > 0))
		return 0;
	/* the direction (dc, ds, 0) in n's tangent plane, and the bitangent n x t */
	double d[3] = { dc, ds, 0 }, dn = dot(d, n), t[3];
	for (int i = 0; i < 3; i++)
		t[i] = d[i] - dn * n[i];
	double tl = sqrt(dot(t, t));
	if (!(tl > 1e-9)) {
		t[0] = 1 - n[0] * n[0];
		t[1] = -n[0] * n[1];
		t[2] = -n[0] * n[2];
		tl = sqrt(dot(t, t));
	}
	for (int i = 0; i < 3; i++)
		t[i] /= tl;
	double b[3] = { n[1] * t[2] - n[2] * t[1], n[2] * t[0] - n[0] * t[2], n[0] * t[1] - n[1] * t[0] };
	double ht = dot(h, t), hb = dot(h, b);
	double ex = (ht * ht / (ax * ax) + hb * hb / (ay * ay)) / (hn * hn);
	return 1.0 / (4.0 * ax * ay) * sqrt(nl / nv) * exp(-ex);
}

double lobe_sheen(const double n[3], const double l[3], const double v[3], double r)
{
	double nl = dot(n, l);
	if (!(nl > 0))
		return 0;
	double nv = fmax(dot(n, v), 0.0);
	double h[3] = { l[0] + v[0], l[1] + v[1], l[2] + v[2] };
	double hl = sqrt(dot(h, h));
	if (!(hl > 0))
		return 0;
	double hn = dot(h, n) / hl;
	double s2 = 1 - hn * hn;
	double sn = s2 > 0 ? sqrt(s2) : 0;
	double D = (2 + 1 / r) * pow(sn, 1 / r) / (2 * PI);
	return D * nl / (4 * (nl + nv - nl * nv));
}

double lobe_eval(const struct lobe *L, const double n[3], const double l[3], const double v[3])
{
	if (!L || !L->found)
		return 0;
	double s = 0;
	if (L->specular > 0) {
		double a = L->dir_deg * PI / 180;
		s += L->specular * lobe_ward(n, l, v, cos(a), sin(a), fmax(L->along, 1e-3), fmax(L->across, 1e-3));
	}
	if (L->sheen > 0)
		s += L->sheen * lobe_sheen(n, l, v, fmax(L->sheen_roughness, 0.05));
	return s;
}
