/* render.h: the preview renderer and the flat relighting of `swatch check`.
 * The renderer is a multi-threaded CPU rasteriser: a material tile, mip-mapped and repeated at
 * its physical size (each sample filtered over its footprint on the tile: anisotropic probes
 * along the footprint's long axis, a mip level for its short one), over a procedural drape,
 * sphere or plane, shaded with Lambert,
 * Blinn-Phong or Lambert + anisotropic Ward, with normal mapping, alpha cut-out over a
 * backdrop and 1 or 4 samples per pixel. Plain C and pthreads; OpenCV only to load maps. */
#ifndef SW_RENDER_H
#define SW_RENDER_H

#include <stdint.h>

#include "base/err.h"
#include "img/img.h"

/* ---- textures (texture.c) ---- */

#define RTEX_MAX_LEVELS 16
/* Largest map side kept at load; bigger maps are shrunk (area averaging) first. */
#define RTEX_MAX_SIDE 2048

/* One texel: linear albedo RGB, alpha, normal (n + 1) / 2 XYZ, unused; each / 65535. */
#define RTEX_CH 8

struct rtex_level {
	int w, h;
	uint16_t *texels;  /* w * h * RTEX_CH; owned */
};

/* A mip pyramid of the packed maps. Texture coordinates (u, v) are in repeats of the tile:
 * u along the maps' columns, v up (row 0 of the maps is at v = 1), both wrapping. */
struct rtex {
	int nlevels;
	int has_alpha;
	struct rtex_level lv[RTEX_MAX_LEVELS];
};

/* Builds the pyramid from F32 maps of one size: albedo (1 or 3 channels, linear), normal
 * (3 channels, unit vectors, +Y up), alpha (1 channel, or NULL: opaque). Each level halves
 * (rounding down) with a box filter that wraps, so non-power-of-two tiles stay seamless.
 * Returns 0, or -1 with err. rtex_free releases it. */
int rtex_build(struct rtex *t, const struct img *albedo, const struct img *normal,
	       const struct img *alpha, struct sw_err *err);
void rtex_free(struct rtex *t);
/* The level of detail (log2 of the footprint in level-0 texels) of screen-space derivatives
 * of (u, v). */
float rtex_lod(const struct rtex *t, float dudx, float dvdx, float dudy, float dvdy);
/* Trilinear sample at (u, v) and lod into out (RTEX_CH floats in [0, 1]). */
void rtex_sample(const struct rtex *t, float u, float v, float lod, float out[RTEX_CH]);
/* Only the alpha channel (1 when opaque). */
float rtex_sample_alpha(const struct rtex *t, float u, float v, float lod);

/* Most probes of an anisotropic lookup. */
#define RTEX_MAX_ANISO 8

/* A pixel's footprint on the texture: n trilinear probes at lod, spaced (du, dv) apart (in
 * repeats) along the footprint's long axis and centred on the pixel; n is the ratio of the
 * long axis to the short one (1..RTEX_MAX_ANISO), and lod the log2 of the long axis over n,
 * never below the short one. At a grazing view the texture is filtered along the long axis
 * by more probes, not blurred across it by a coarser level. */
struct rtex_fp {
	float lod;
	int n;
	float du, dv;
};

/* The footprint of screen-space derivatives of (u, v). */
void rtex_footprint(const struct rtex *t, float dudx, float dvdx, float dudy, float dvdy,
		    struct rtex_fp *fp);
/* The mean of the footprint's probes around (u, v) into out (RTEX_CH floats in [0, 1]). */
void rtex_sample_fp(const struct rtex *t, float u, float v, const struct rtex_fp *fp,
		    float out[RTEX_CH]);
/* Only the alpha channel over the footprint (1 when opaque). */
float rtex_sample_alpha_fp(const struct rtex *t, float u, float v, const struct rtex_fp *fp);

/* ---- meshes (mesh.c) ---- */

enum render_shape { RENDER_DRAPE, RENDER_SPHERE, RENDER_PLANE };

/* A triangle mesh in millimetres, world frame y up, the default viewer toward +z.
 * uv is in millimetres on the cloth (divide by the tile size for repeats); tan is the unit
 * tangent along +u with its handedness in w: bitangent = w * cross(n, tan) points along +v. */
struct mesh {
	int nv, nt;
	float *pos, *nrm, *tan, *uv;  /* nv * 3, 3, 4, 2 */
	int *tri;                     /* nt * 3, counter-clockwise seen from the front */
};

/* Builds a shape: plane (300 mm square on the ground, y = 0, normal +y), sphere (radius
 * 100 mm at the origin) or drape (420 mm wide cloth over a table edge at y = 0, z = 0,
 * hanging in folds toward -y). Returns 0, or -1 with err. */
int mesh_make(struct mesh *m, enum render_shape shape, struct sw_err *err);
void mesh_free(struct mesh *m);
/* "drape", "sphere", "plane" -> shape. Returns 0, or -1 when unknown. */
int render_shape_parse(const char *name, enum render_shape *out);
const char *render_shape_name(enum render_shape s);

/* ---- the material and its shading (material.c) ---- */

enum render_model { RENDER_LAMBERT, RENDER_BLINN, RENDER_WARD };

/* Shading parameters. Radiance = albedo * max(0, n.l) * E per light (the paper's
 * b = E rho N.L, no 1/pi), plus the specular lobe and the sheen lobe (maps/lobe.h's
 * lobe_sheen, whatever the model) scaled the same way. */
struct render_shading {
	enum render_model model;
	double specular;    /* ks: Blinn-Phong and Ward lobe weight */
	double shininess;   /* Blinn-Phong exponent (normalised lobe, (e + 8) / 8) */
	double ward_along;  /* Ward roughness along the anisotropy direction */
	double ward_across; /* ... and across it; along > across stretches the highlight along */
	double aniso_deg;   /* anisotropy direction in the tile plane, degrees ccw from +u;
	                     * 90 = along +v, the warp on the rig (threads up the frame) */
	double ambient;     /* ambient irradiance, times albedo */
	double sheen;       /* sheen weight (grey; 0: none), as the lobe fit measures it */
	double sheen_roughness; /* its Charlie roughness, (0, 1] */
};

/* A material folder ready to render. */
struct render_material {
	struct rtex tex;
	double size_mm[2];          /* one repeat of the maps, in mm (u, v) */
	int from_tile;              /* 1: the tile/ maps, 0: the full-frame maps */
	int scale_known;            /* 0: size_mm is the default guess */
	struct render_shading shading;  /* from material.json, else defaults */
};

/* Defaults: Blinn-Phong, ks 0.04, shininess from roughness 0.8, Ward 0.35 / 0.1 along the
 * warp (90 degrees), ambient 0.06, no sheen (roughness 0.5). */
void render_shading_default(struct render_shading *sh);
/* "lambert", "blinn" (or "phong"), "ward" -> model. Returns 0, or -1 when unknown. */
int render_model_parse(const char *name, enum render_model *out);
const char *render_model_name(enum render_model m);

/* The default repeat size when the material knows no scale: its maps span this many mm. */
#define RENDER_DEFAULT_TILE_MM 50.0

/* Loads a material folder: tile/ maps when tile/albedo.* exists, else the full-frame maps;
 * EXR before PNG (albedo.png is sRGB-encoded, normal.png (n + 1) / 2, alpha.png optional).
 * Full-frame maps are cropped to the solved pixels (confidence > 0.05) when a confidence map
 * is there, so the surroundings of the swatch do not repeat.
 * The repeat size comes from material.json "tile" {"size_mm": S | [W, H]}, else from
 * "mm_per_px" ("inputs" "mm_per_px", or "tile" "mm_per_px") times the map size, else RENDER_DEFAULT_TILE_MM across.
 * Shading from material.json "shading" {"model", "specular", "shininess", "ward_along",
 * "ward_across", "aniso_deg", "ambient", "sheen", "sheen_roughness"} and "roughness"
 * (glTF-style, to a shininess).
 * Returns 0, or -1 with err naming the file. */
int render_material_load(const char *dir, struct render_material *m, struct sw_err *err);
/* The same from maps in memory (copied); size_mm <= 0 uses the default scale. */
int render_material_from_maps(struct render_material *m, const struct img *albedo,
			      const struct img *normal, const struct img *alpha, double size_mm_u,
			      double size_mm_v, struct sw_err *err);
void render_material_free(struct render_material *m);

/* ---- rendering (raster.c) ---- */

#define RENDER_MAX_LIGHTS 8

/* A directional light: unit direction from the surface to the light, world frame. */
struct render_light {
	double dir[3];
	double intensity;
};

/* Light direction from azimuth (degrees around the vertical, 0 = from +x, 90 = from the
 * viewer's side +z) and elevation (degrees above the horizon). */
void render_light_azel(struct render_light *l, double az_deg, double el_deg, double intensity);

struct render_camera {
	double eye[3], target[3], up[3];
	double fov_deg;       /* vertical field of view (perspective) */
	int ortho;            /* 1: orthographic, view height ortho_height mm */
	double ortho_height;
};

struct render_opts {
	enum render_shape shape;
	int width, height;
	int spp;              /* 1 or 4 (rotated grid) */
	int threads;          /* 0: all online cores */
	int has_camera;       /* 0: the shape's default view */
	struct render_camera camera;
	int nlights;          /* 0: the default key and fill */
	struct render_light lights[RENDER_MAX_LIGHTS];
	float backdrop_top[3], backdrop_bottom[3];  /* linear, a vertical gradient */
	double exposure;
};

/* 1280x720, 4 spp, drape, default view and lights, grey gradient backdrop, exposure 1. */
void render_opts_default(struct render_opts *o);
/* The shape's default camera. */
void render_default_camera(enum render_shape shape, int width, int height, struct render_camera *c);

struct render_stats {
	double seconds;       /* wall time of render_image (mesh, raster and shade) */
	int triangles;
	int threads;
};

/* Renders m with shading sh (NULL: m->shading) into out (allocated: F32 RGB, linear,
 * width x height). st may be NULL. Returns 0, or -1 with err. */
int render_image(const struct render_material *m, const struct render_shading *sh,
		 const struct render_opts *o, struct img *out, struct render_stats *st,
		 struct sw_err *err);
/* Writes a linear F32 RGB image as an 8-bit sRGB PNG (atomic). */
int render_write_png(const char *path, const struct img *linear, struct sw_err *err);

/* Renders the default preview of the material folder material_dir into out (preview.png,
 * preview.c). Returns 0, or -1 with err. */
int render_preview(const char *material_dir, const char *out, struct sw_err *err);

/* ---- relighting and comparison (relight.c) ---- */

/* The flat-on orthographic view of maps at their own pixel grid under one distant light:
 * out = intensity * albedo * max(0, n.l), l the unit direction to the light in the camera
 * frame (DESIGN "Axes and encodings"). albedo has 1 or 3 channels; out has albedo's.
 * Returns 0, or -1 with err (sizes differ). */
int render_relight(const struct img *albedo, const struct img *normal, const double l[3],
		   double intensity, struct img *out, struct sw_err *err);
/* The same plus the lobe (maps/lobe.h; NULL or not found: none) in every channel:
 * intensity * (albedo * max(0, n.l) + lobe_eval(m, l, v)), the camera straight overhead
 * (v = +z), as the lobe was fitted; m the normal of lobe_normal (the normals the lobe was
 * fitted at: solve/lobe_fit.h's lobe_resolve), or n's when it is NULL. */
struct lobe;
int render_relight_lobe(const struct img *albedo, const struct img *normal, const struct img *lobe_normal,
			const double l[3], double intensity, const struct lobe *lobe, struct img *out,
			struct sw_err *err);

/* RMSE over every channel of the pixels where mask (1 channel, may be NULL) is > 0.5, and
 * PSNR for a peak of 1 (capped at 99 dB). Images of one size and channel count.
 * Returns the number of pixels compared (0: rmse 0, psnr 0). */
long render_compare(const struct img *a, const struct img *b, const struct img *mask,
		    double *rmse, double *psnr);

#endif
