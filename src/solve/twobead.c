/* twobead.c: see twobead.h. */
#include "solve/twobead.h"
#include "math/mat3.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int tb_meet(const double o1[3], const double d1[3], const double o2[3], const double d2[3], struct tb_meet *m,
	    char *why, size_t whysz)
{
	memset(m, 0, sizeof *m);
	why[0] = '\0';
	/* minimise |o1 + t1 d1 - o2 - t2 d2|^2: with w = o1 - o2, b = d1.d2,
	 * t1 = (b (d2.w) - d1.w) / (1 - b^2), t2 = ((d2.w) - b (d1.w)) / (1 - b^2) */
	double w[3] = { o1[0] - o2[0], o1[1] - o2[1], o1[2] - o2[2] };
	double b = vec3_dot(d1, d2), dw1 = vec3_dot(d1, w), dw2 = vec3_dot(d2, w), den = 1.0 - b * b;
	m->angle_deg = acos(fmax(-1.0, fmin(1.0, b))) * 180.0 / M_PI;
	if (!(m->angle_deg >= TB_MIN_ANGLE_DEG)) {
		snprintf(why, whysz, "the rays are near parallel (%.2f deg apart, under %.1f)", m->angle_deg,
			 TB_MIN_ANGLE_DEG);
		return 1;
	}
	m->t1 = (b * dw2 - dw1) / den;
	m->t2 = (dw2 - b * dw1) / den;
	if (!(m->t1 > 0) || !(m->t2 > 0)) {
		snprintf(why, whysz, "the rays come closest behind a bead (%.1f and %.1f mm along them)", m->t1, m->t2);
		return 1;
	}
	double p1[3], p2[3];
	for (int i = 0; i < 3; i++) {
		p1[i] = o1[i] + m->t1 * d1[i];
		p2[i] = o2[i] + m->t2 * d2[i];
		m->point[i] = 0.5 * (p1[i] + p2[i]);
	}
	double g[3] = { p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2] };
	m->gap = sqrt(vec3_dot(g, g));
	m->sigma = m->gap / sin(m->angle_deg * M_PI / 180.0);
	return 0;
}

int tb_place(struct calib *c, const struct calib *c2, char *note, size_t notesz)
{
	note[0] = '\0';
	if (!(c->bead_radius_mm > 0) || !(c2->bead_radius_mm > 0) || c2->n != c->n) {
		snprintf(note, notesz, "the two beads' places or highlights are not known");
		return 1;
	}
	struct tb_meet m[SCAN_MAX_LIGHTS];
	for (int k = 0; k < c->n; k++) {
		const struct calib_light *A = &c->lights[k], *B = &c2->lights[k];
		char why[160];
		if (tb_meet(A->ray_origin, A->ray_dir, B->ray_origin, B->ray_dir, &m[k], why, sizeof why)) {
			snprintf(note, notesz, "light %d: %s", k, why);
			return 1;
		}
		double reach = 0.5 * (m[k].t1 + m[k].t2);
		if (m[k].gap > TB_MAX_GAP_FRAC * reach) {
			snprintf(note, notesz, "light %d: its rays from the two beads pass %.1f mm apart, %.0f mm out "
				 "(over %.0f%%): not the same lamp", k, m[k].gap, reach, 100.0 * TB_MAX_GAP_FRAC);
			return 1;
		}
	}
	for (int k = 0; k < c->n; k++) {
		struct calib_light *A = &c->lights[k];
		const struct calib_light *B = &c2->lights[k];
		memcpy(A->ray1_dir, A->ray_dir, sizeof A->ray1_dir);
		memcpy(A->highlight2, B->highlight, sizeof A->highlight2);
		memcpy(A->ray2_origin, B->ray_origin, sizeof A->ray2_origin);
		memcpy(A->ray2_dir, B->ray_dir, sizeof A->ray2_dir);
		memcpy(A->position, m[k].point, sizeof A->position);
		A->position_sigma_mm = m[k].sigma;
		A->ray_gap_mm = m[k].gap;
		A->ray_angle_deg = m[k].angle_deg;
		double v[3] = { A->position[0] - A->ray_origin[0], A->position[1] - A->ray_origin[1],
				A->position[2] - A->ray_origin[2] };
		double l = sqrt(vec3_dot(v, v));
		for (int i = 0; i < 3; i++)
			A->ray_dir[i] = v[i] / l;
	}
	c->beads = 2;
	memcpy(c->center2, c2->center, sizeof c->center2);
	c->radius2 = c2->radius;
	memcpy(c->bead2_center_mm, c2->bead_center_mm, sizeof c->bead2_center_mm);
	c->bead2_radius_mm = c2->bead_radius_mm;
	snprintf(c->bead2_from, sizeof c->bead2_from, "%s", c2->bead_from);
	return 0;
}
