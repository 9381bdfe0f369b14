/* lobe.h: a fabric's reflectance lobe beyond Lambert, as measured (solve/lobe_fit.h) and as
 * rendered (render/, the preview and `swatch check`): an anisotropic Ward specular lobe and a
 * sheen lobe (the Charlie distribution of glTF's KHR_materials_sheen with the Ashikhmin
 * visibility). Both in the solver's units: a light of irradiance E adds
 * E * (rho n.l + lobe_eval(...)) to a pixel of albedo rho, no 1/pi (as render.h's shading),
 * the same in every channel (a dielectric's highlight is white). */
#ifndef SW_LOBE_H
#define SW_LOBE_H

struct lobe {
	int found;              /* 0: no lobe measured (specular and sheen 0) */
	double specular;        /* Ward weight ks (render_shading.specular) */
	double along, across;   /* Ward roughness along the anisotropy direction and across it
				 * (along >= across; equal: isotropic) */
	double dir_deg;         /* the anisotropy direction: degrees counter-clockwise from the
				 * map's +x (right) toward +y (up), in [0, 180) */
	double sheen;           /* sheen weight (grey) */
	double sheen_roughness; /* Charlie roughness, (0, 1] */
	double map_scale;       /* with a specular map (material.h's specular): a pixel's Ward
				 * weight is specular * map_scale * its map value, in [0, 1]; 0: no
				 * map, the one weight everywhere */
};

/* The Ward lobe of unit weight at normal n (unit) for light l and view v (unit), its
 * anisotropy direction (cos, sin) in the map plane projected into n's tangent plane:
 * 1/(4 ax ay) sqrt(n.l / n.v) exp(-(h.t^2/ax^2 + h.b^2/ay^2) / (h.n)^2), 0 where n.l <= 0;
 * n.v is taken at least 0.05 (as the renderer does). */
double lobe_ward(const double n[3], const double l[3], const double v[3], double dc, double ds,
		 double ax, double ay);
/* The sheen lobe of unit weight: (2 + 1/r) sin(theta_h)^(1/r) / (2 pi) * n.l / (4 (n.l + n.v
 * - n.l n.v)), 0 where n.l <= 0. */
double lobe_sheen(const double n[3], const double l[3], const double v[3], double r);
/* Both, weighted (0 when !L->found). */
double lobe_eval(const struct lobe *L, const double n[3], const double l[3], const double v[3]);

#endif
