/* mtlx.c: MaterialX export (mtlx.h): one node graph of image nodes (periodic addressing: the
 * tile repeats), a normalmap node, a standard_surface and its surfacematerial. */
#include "maps/mtlx.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/fs.h"

/* XML attribute text: escapes the five special characters. */
static void xml_attr(FILE *f, const char *s)
{
	for (; *s; s++) {
		switch (*s) {
		case '&': fputs("&amp;", f); break;
		case '<': fputs("&lt;", f); break;
		case '>': fputs("&gt;", f); break;
		case '"': fputs("&quot;", f); break;
		case '\'': fputs("&apos;", f); break;
		default: fputc(*s, f);
		}
	}
}

static void image_node(FILE *f, const char *name, const char *type, const char *file, const char *cs)
{
	fprintf(f, "    <image name=\"%s\" type=\"%s\">\n", name, type);
	fputs("      <input name=\"file\" type=\"filename\" value=\"", f);
	xml_attr(f, file);
	fputc('"', f);
	if (cs)
		fprintf(f, " colorspace=\"%s\"", cs);
	fputs(" />\n", f);
	fputs("      <input name=\"texcoord\" type=\"vector2\" nodename=\"uv\" />\n", f);
	fputs("      <input name=\"uaddressmode\" type=\"string\" value=\"periodic\" />\n", f);
	fputs("      <input name=\"vaddressmode\" type=\"string\" value=\"periodic\" />\n", f);
	fputs("    </image>\n", f);
}

/* The lobe as standard_surface inputs: F0 = specular as specular 1 with specular_IOR
 * (1 + sqrt F0) / (1 - sqrt F0); specular_roughness (along across)^(1/4) and
 * specular_anisotropy 1 - across / along (MaterialX's alpha_x = r^2 / sqrt(1 - a), alpha_y =
 * r^2 sqrt(1 - a)), specular_rotation the direction in turns; sheen 1, sheen_color sheen / pi,
 * sheen_roughness sqrt(sheen_roughness). No lobe measured: specular 0. With a weight map
 * (map, from node graph graph's output specular_out), specular is the map and F0 the
 * peak's, specular times map_scale. */
static void lobe_inputs(FILE *f, const struct lobe *l, double roughness, int map, const char *graph)
{
	if (l->specular > 0) {
		double f0 = l->specular * (map ? l->map_scale : 1);
		f0 = f0 > 0.9 ? 0.9 : f0;
		double s0 = sqrt(f0);
		double a = l->across > 1e-4 ? l->across : 1e-4, t = l->along > a ? l->along : a;
		if (map)
			fprintf(f, "    <input name=\"specular\" type=\"float\" nodegraph=\"NG_%s\" output=\"specular_out\" />\n",
				graph);
		else
			fputs("    <input name=\"specular\" type=\"float\" value=\"1\" />\n", f);
		fprintf(f, "    <input name=\"specular_IOR\" type=\"float\" value=\"%.4g\" />\n", (1 + s0) / (1 - s0));
		fprintf(f, "    <input name=\"specular_roughness\" type=\"float\" value=\"%.4g\" />\n",
			fmin(1, pow(a * t, 0.25)));
		if (t > a * 1.0001) {
			fprintf(f, "    <input name=\"specular_anisotropy\" type=\"float\" value=\"%.4g\" />\n", 1 - a / t);
			fprintf(f, "    <input name=\"specular_rotation\" type=\"float\" value=\"%.4g\" />\n", l->dir_deg / 360.0);
		}
	} else {
		fputs("    <input name=\"specular\" type=\"float\" value=\"0\" />\n", f);
		fprintf(f, "    <input name=\"specular_roughness\" type=\"float\" value=\"%.4g\" />\n", roughness);
	}
	if (l->sheen > 0) {
		double c = fmin(1, l->sheen / M_PI);
		fputs("    <input name=\"sheen\" type=\"float\" value=\"1\" />\n", f);
		fprintf(f, "    <input name=\"sheen_color\" type=\"color3\" value=\"%.4g, %.4g, %.4g\" />\n", c, c, c);
		fprintf(f, "    <input name=\"sheen_roughness\" type=\"float\" value=\"%.4g\" />\n",
			sqrt(fmin(1, l->sheen_roughness > 0 ? l->sheen_roughness : 0.5)));
	}
}

int mtlx_write(const char *path, const struct mtlx_material *m, struct sw_err *err)
{
	char *text = NULL;
	size_t len = 0;
	FILE *f = open_memstream(&text, &len);
	if (!f)
		return sw_err_errno(err, "%s", path);
	const char *n = m->name;
	fputs("<?xml version=\"1.0\"?>\n", f);
	fputs("<materialx version=\"1.38\" colorspace=\"lin_rec709\">\n", f);
	fprintf(f, "  <nodegraph name=\"NG_%s\">\n", n);
	fputs("    <texcoord name=\"uv\" type=\"vector2\" />\n", f);
	image_node(f, "albedo_image", "color3", m->albedo, "srgb_texture");
	image_node(f, "normal_image", "vector3", m->normal, NULL);
	fputs("    <normalmap name=\"normal_map\" type=\"vector3\">\n", f);
	fputs("      <input name=\"in\" type=\"vector3\" nodename=\"normal_image\" />\n", f);
	fputs("    </normalmap>\n", f);
	const int map = m->specular && m->lobe && m->lobe->found && m->lobe->specular > 0 && m->lobe->map_scale > 0;
	if (map)
		image_node(f, "specular_image", "float", m->specular, NULL);
	if (m->alpha) {
		image_node(f, "alpha_image", "float", m->alpha, NULL);
		fputs("    <convert name=\"opacity_color\" type=\"color3\">\n", f);
		fputs("      <input name=\"in\" type=\"float\" nodename=\"alpha_image\" />\n", f);
		fputs("    </convert>\n", f);
	}
	fputs("    <output name=\"base_color_out\" type=\"color3\" nodename=\"albedo_image\" />\n", f);
	fputs("    <output name=\"normal_out\" type=\"vector3\" nodename=\"normal_map\" />\n", f);
	if (m->alpha)
		fputs("    <output name=\"opacity_out\" type=\"color3\" nodename=\"opacity_color\" />\n", f);
	if (map)
		fputs("    <output name=\"specular_out\" type=\"float\" nodename=\"specular_image\" />\n", f);
	fputs("  </nodegraph>\n", f);
	fprintf(f, "  <standard_surface name=\"SR_%s\" type=\"surfaceshader\">\n", n);
	fputs("    <input name=\"base\" type=\"float\" value=\"1\" />\n", f);
	fprintf(f, "    <input name=\"base_color\" type=\"color3\" nodegraph=\"NG_%s\" output=\"base_color_out\" />\n", n);
	fputs("    <input name=\"metalness\" type=\"float\" value=\"0\" />\n", f);
	if (m->lobe && m->lobe->found)
		lobe_inputs(f, m->lobe, m->roughness, map, n);
	else
		fprintf(f, "    <input name=\"specular_roughness\" type=\"float\" value=\"%.4g\" />\n", m->roughness);
	fprintf(f, "    <input name=\"normal\" type=\"vector3\" nodegraph=\"NG_%s\" output=\"normal_out\" />\n", n);
	if (m->alpha) {
		fprintf(f, "    <input name=\"opacity\" type=\"color3\" nodegraph=\"NG_%s\" output=\"opacity_out\" />\n", n);
		fputs("    <input name=\"thin_walled\" type=\"boolean\" value=\"true\" />\n", f);
	}
	fputs("  </standard_surface>\n", f);
	fprintf(f, "  <surfacematerial name=\"M_%s\" type=\"material\">\n", n);
	fprintf(f, "    <input name=\"surfaceshader\" type=\"surfaceshader\" nodename=\"SR_%s\" />\n", n);
	fputs("  </surfacematerial>\n", f);
	fputs("</materialx>\n", f);
	if (fclose(f) != 0) {
		free(text);
		return sw_err_set(err, "%s: cannot format the document", path);
	}
	int rc = sw_write_file_atomic(path, text, len, err);
	free(text);
	return rc;
}
