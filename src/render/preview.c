/* preview.c: the default preview of a material folder (drape, 1280x720, 4 spp), as
 * `swatch solve` writes it into preview.png. */
#include "base/log.h"
#include "maps/material.h"
#include "render/render.h"

int render_preview(const char *material_dir, const char *out, struct sw_err *err)
{
	struct render_material m;
	if (render_material_load(material_dir, &m, err))
		return -1;
	struct render_opts o;
	render_opts_default(&o);
	struct img im;
	struct render_stats st;
	int rc = render_image(&m, NULL, &o, &im, &st, err);
	render_material_free(&m);
	if (rc)
		return -1;
	rc = render_write_png(out, &im, err);
	img_free(&im);
	if (rc == 0)
		LOG_D("preview %s: %dx%d, %d spp, %.3f s", out, o.width, o.height, o.spp, st.seconds);
	return rc;
}
