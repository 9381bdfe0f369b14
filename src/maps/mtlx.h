/* mtlx.h: the material as MaterialX (1.38): a standard_surface fed by image nodes that read
 * the same textures as the glTF (docs/MAPS.md "MaterialX"). */
#ifndef SW_MTLX_H
#define SW_MTLX_H

#include "base/err.h"
#include "maps/lobe.h"

struct mtlx_material {
	const char *name;      /* a MaterialX identifier: letters, digits, '_' */
	const char *albedo;    /* sRGB colour texture, relative to the .mtlx file */
	const char *normal;    /* tangent-space normal map, +Y up */
	const char *alpha;     /* opacity texture, NULL when opaque */
	double roughness;
	const char *specular;  /* the specular weight map (material.h's), NULL: none; with the
				* lobe's map_scale, standard_surface's specular from it */
	const struct lobe *lobe; /* the measured lobe (NULL or not found: roughness only): the
				  * standard_surface's specular, specular_IOR, specular_roughness,
				  * specular_anisotropy, specular_rotation and sheen from it
				  * (docs/MAPS.md "MaterialX") */
};

/* Writes path. Returns 0, or -1 with err. */
int mtlx_write(const char *path, const struct mtlx_material *m, struct sw_err *err);

#endif
