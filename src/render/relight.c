/* relight.c: the flat relighting that `swatch check` compares with captured frames (maps
 * seen head-on at their own pixel grid under one distant light), and RMSE / PSNR. */
#include <math.h>
#include <string.h>

#include "maps/lobe.h"
#include "render/render.h"

int render_relight(const struct img *albedo, const struct img *normal, const double l[3],
		   double intensity, struct img *out, struct sw_err *err)
{
	return render_relight_lobe(albedo, normal, NULL, l, intensity, NULL, out, err);
}

int render_relight_lobe(const struct img *albedo, const struct img *normal, const struct img *lobe_normal,
			const double l[3], double intensity, const struct lobe *lobe, struct img *out,
			struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	if (!lobe_normal)
		lobe_normal = normal;
	if (albedo->type != IMG_F32 || normal->type != IMG_F32 || normal->c < 3)
		return sw_err_set(err, "relight: needs float albedo and 3-channel float normal maps");
	if (albedo->w != normal->w || albedo->h != normal->h)
		return sw_err_set(err, "relight: albedo is %dx%d but normal is %dx%d", albedo->w,
				  albedo->h, normal->w, normal->h);
	if (lobe_normal->type != IMG_F32 || lobe_normal->c < 3 || lobe_normal->w != normal->w ||
	    lobe_normal->h != normal->h)
		return sw_err_set(err, "relight: the lobe's normal map is not a %dx%d 3-channel float map",
				  normal->w, normal->h);
	if (img_alloc(out, albedo->w, albedo->h, albedo->c, IMG_F32, err))
		return -1;
	double len = sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]);
	if (!(len > 0))
		len = 1;
	float L[3] = { (float)(l[0] / len), (float)(l[1] / len), (float)(l[2] / len) };
	float E = (float)intensity;
	const int shiny = lobe && lobe->found;
	const double Ld[3] = { L[0], L[1], L[2] }, V[3] = { 0, 0, 1 };
	for (int y = 0; y < albedo->h; y++)
		for (int x = 0; x < albedo->w; x++) {
			const float *n = img_f32(normal, x, y), *a = img_f32(albedo, x, y);
			float d = n[0] * L[0] + n[1] * L[1] + n[2] * L[2];
			d = d > 0 ? d * E : 0;
			float sp = 0;
			if (shiny) {
				const float *m = img_f32(lobe_normal, x, y);
				const double nd[3] = { m[0], m[1], m[2] };
				sp = (float)(intensity * lobe_eval(lobe, nd, Ld, V));
			}
			float *o = img_f32(out, x, y);
			for (int c = 0; c < albedo->c; c++)
				o[c] = a[c] * d + sp;
		}
	return 0;
}

long render_compare(const struct img *a, const struct img *b, const struct img *mask,
		    double *rmse, double *psnr)
{
	*rmse = 0;
	*psnr = 0;
	if (a->type != IMG_F32 || b->type != IMG_F32 || a->w != b->w || a->h != b->h ||
	    a->c != b->c)
		return 0;
	if (mask && mask->data && (mask->w != a->w || mask->h != a->h || mask->type != IMG_F32))
		return 0;
	double se = 0;
	long n = 0;
	for (int y = 0; y < a->h; y++)
		for (int x = 0; x < a->w; x++) {
			if (mask && mask->data && !(img_f32(mask, x, y)[0] > 0.5f))
				continue;
			const float *p = img_f32(a, x, y), *q = img_f32(b, x, y);
			for (int c = 0; c < a->c; c++) {
				double d = (double)p[c] - q[c];
				se += d * d;
			}
			n++;
		}
	if (!n)
		return 0;
	double mse = se / ((double)n * a->c);
	*rmse = sqrt(mse);
	*psnr = mse > 1.2589254e-10 ? -10.0 * log10(mse) : 99.0;
	return n;
}
