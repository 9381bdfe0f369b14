/* gltf.h: the material as glTF 2.0 (one square mesh of the tile's physical size, its UVs, a
 * pbrMetallicRoughness material with textures by relative URI), and the RGBA base colour
 * texture glTF needs when the fabric has holes (docs/MAPS.md "glTF"). */
#ifndef SW_GLTF_H
#define SW_GLTF_H

#include "base/err.h"
#include "maps/lobe.h"
#include "maps/material.h"

struct gltf_material {
	const char *name;        /* material and mesh name */
	const char *basecolor;   /* URI of the sRGB base colour (RGBA with alpha), relative to the file */
	const char *normal;      /* URI of the normal map (RGB = (n + 1) / 2, +Y up) */
	const char *alpha_mode;  /* "OPAQUE", "MASK" or "BLEND" */
	double alpha_cutoff;     /* MASK only */
	double roughness;        /* [0, 1] */
	double width_m, height_m;  /* the quad's size in metres (the tile's physical size) */
	const struct lobe *lobe;   /* the measured lobe (NULL or not found: roughness only, no
				    * extensions): KHR_materials_specular, _sheen, _anisotropy as
				    * gltf_lobe_params gives them, roughnessFactor from it */
	const char *specular;      /* URI of the specular weight map (material.h's specular: its
				    * alpha the weight) or NULL: with the lobe's map_scale, the
				    * specularTexture, specularColorFactor times map_scale */
};

/* The lobe as glTF's parameters (docs/MAPS.md "glTF"): F0 = specular (Ward's rho_s), as
 * specularFactor 1 and specularColorFactor F0 / 0.04 (the dielectric F0 of IOR 1.5);
 * roughnessFactor sqrt(across) and anisotropyStrength sqrt((along - across) / (1 - across))
 * (glTF's alpha_b = roughness^2, alpha_t = mix(alpha_b, 1, strength^2)), anisotropyRotation
 * the direction in radians from the tangent (+u); sheenColorFactor sheen / pi (grey, at most
 * 1), sheenRoughnessFactor sqrt(sheen_roughness). */
struct gltf_lobe {
	double roughness, specular_color, aniso_strength, aniso_rotation, sheen_color, sheen_roughness;
	int specular, aniso, sheen;  /* which extensions apply */
};
void gltf_lobe_params(const struct lobe *l, struct gltf_lobe *out);

/* Writes path (a .gltf JSON file with its one small buffer embedded as a data URI).
 * Returns 0, or -1 with err. */
int gltf_write(const char *path, const struct gltf_material *g, struct sw_err *err);

/* Writes dir/basecolor.png: 16-bit RGBA, sRGB-encoded albedo and linear alpha (glTF reads
 * opacity from the base colour's alpha). Returns 0, or -1 with err. */
int gltf_write_basecolor(const char *dir, const struct img *albedo, const struct img *alpha, struct sw_err *err);

/* "MASK" for holes (a cutoff at 0.5 changes alpha by at most 0.08 on average: soft edges and
 * slightly translucent yarn around open holes; no sorting needed), "BLEND" for a sheer fabric
 * (mostly in between), "OPAQUE" when the alpha is all but everywhere near 1. */
const char *gltf_alpha_mode(const struct img *alpha);

#endif
