/* page.c: the results page of a material folder (page.h). */
#include "pipeline/page.h"

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "img/cv.h"
#include "img/img.h"
#include "maps/mapio.h"
#include "maps/material.h"
#include "math/par.h"
#include "math/resample.h"

/* Largest side of an image on the page, in pixels. */
#define PAGE_MAP_PX 480
#define PAGE_WIDE_PX 960
#define PAGE_TILE_PX 256
#define PAGE_VIEW_TEX 256   /* the viewer's textures: a power of two, so they can repeat */

static const char b64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

static void put_b64(FILE *f, const unsigned char *p, size_t n)
{
	for (size_t i = 0; i < n; i += 3) {
		uint32_t v = (uint32_t)p[i] << 16 | (i + 1 < n ? (uint32_t)p[i + 1] << 8 : 0) | (i + 2 < n ? p[i + 2] : 0);
		char q[4] = { b64[v >> 18 & 63], b64[v >> 12 & 63], i + 1 < n ? b64[v >> 6 & 63] : '=',
			      i + 2 < n ? b64[v & 63] : '=' };
		fwrite(q, 1, 4, f);
	}
}

static void put_html(FILE *f, const char *s)
{
	for (; s && *s; s++) {
		switch (*s) {
		case '<': fputs("&lt;", f); break;
		case '>': fputs("&gt;", f); break;
		case '&': fputs("&amp;", f); break;
		case '"': fputs("&quot;", f); break;
		default: fputc(*s, f);
		}
	}
}

/* The size an image of w x h is shown at: fitted in max x max, or square_px x square_px. */
static void fit_size(int w, int h, int max, int square_px, int *ow, int *oh)
{
	if (square_px > 0) {
		*ow = *oh = square_px;
		return;
	}
	*ow = w;
	*oh = h;
	if (w > max || h > max) {
		double s = (double)max / (w > h ? w : h);
		*ow = (int)lround(w * s);
		*oh = (int)lround(h * s);
		*ow = *ow < 1 ? 1 : *ow;
		*oh = *oh < 1 ? 1 : *oh;
	}
}

/* fl (F32, shown as it is) as an 8-bit PNG data: URI into f. */
static int put_float(FILE *f, const struct img *fl, struct sw_err *err)
{
	struct img u8 = { 0 };
	unsigned char *png = NULL;
	size_t len;
	int rc = -1;
	if (img_from_float(fl, IMG_U8, &u8, err) || cvw_encode(&u8, ".png", 6, &png, &len, err))
		goto out;
	fputs("data:image/png;base64,", f);
	put_b64(f, png, len);
	rc = 0;
out:
	free(png);
	img_free(&u8);
	return rc;
}

/* ---- a full-frame map from memory ---------------------------------------------------------
 * The solve holds its maps when it writes the page: reading the files back (a 24 MP map is
 * 50 to 300 MB of PNG) would cost more than the export. A map's rows become the codes its PNG
 * holds through the export's own row encoder (export_map_png, mapio_png_row: sRGB albedo,
 * (n + 1) / 2 normals, the height over its range, plain confidence and alpha; clamped,
 * rounded to export.png_bits significant bits, the low bits filled as in the file), each code
 * read as a reader that ignores sBIT reads it (code / (2^bits - 1), what `swatch check`'s page
 * gets from the files), and area-averaged as
 * cv::resize INTER_AREA averages the decoded file (math/resample.h: its weights), in one pass
 * over the map on every core, each task one row of the shown image. */
struct page_map {
	const struct img *im;  /* F32, full frame */
	struct mapio_png po;   /* how its PNG holds it */
};

struct shrink_job {
	const struct page_map *pm;
	struct area_axis ax, ay;
	int *ylo, *yhi;         /* each shown row's source rows [ylo, yhi) */
	int *run;               /* x0, x1, cell: pixels of a row in one cell, with one weight */
	float *run_a;           /* that weight */
	int nrun;
	int *single;            /* the row's other pixels (in two cells) */
	int nsingle;
	double *acc[64];        /* a worker's row of sums, then its rows of values and codes */
	struct img *out;
};

/* Row y of the map as its file's reader gets it, into d: the file's codes over full scale. */
PAR_CLONES PAR_VECTORISE
static void file_row(const struct page_map *pm, int y, uint16_t *restrict q, float *restrict d)
{
	const size_t n = (size_t)pm->im->w * (size_t)pm->im->c;
	mapio_png_row(pm->im, &pm->po, y, q);
	const float iq = pm->po.bits == 8 ? 1.0f / 255.0f : 1.0f / 65535.0f;
	for (size_t i = 0; i < n; i++)
		d[i] = (float)q[i] * iq;
}

static int shrink_row(void *ctx, int cy, int worker, struct sw_err *err)
{
	struct shrink_job *J = ctx;
	const struct img *im = J->pm->im;
	const int c = im->c, ow = J->out->w;
	const size_t n = (size_t)im->w * (size_t)c, on = (size_t)ow * (size_t)c;
	if (!J->acc[worker] &&
	    !(J->acc[worker] = sw_try_malloc_array(on * sizeof(double) + (n + on) * sizeof(float) + n * sizeof(uint16_t), 1)))
		return sw_err_set(err, "out of memory for the page's images");
	double *acc = J->acc[worker];
	float *row = (float *)(acc + on), *rs = row + n;
	uint16_t *codes = (uint16_t *)(rs + on);
	memset(acc, 0, on * sizeof *acc);
	for (int y = J->ylo[cy]; y < J->yhi[cy]; y++) {
		int k = J->ay.c[2 * y] == cy ? 0 : 1;
		if (J->ay.c[2 * y + k] != cy)
			continue;
		file_row(J->pm, y, codes, row);
		/* the row's cells, then the row's weight */
		memset(rs, 0, on * sizeof *rs);
		for (int r = 0; r < J->nrun; r++) {
			/* a run of pixels in one cell with one weight: their sum, weighted once */
			const int x0 = J->run[3 * r], x1 = J->run[3 * r + 1], cx = J->run[3 * r + 2];
			float sum[4] = { 0, 0, 0, 0 };
			for (int x = x0; x < x1; x++)
				for (int ch = 0; ch < c; ch++)
					sum[ch] += row[(size_t)x * (size_t)c + (size_t)ch];
			float a = J->run_a[r], *d = rs + (size_t)cx * (size_t)c;
			for (int ch = 0; ch < c; ch++)
				d[ch] += a * sum[ch];
		}
		for (int i = 0; i < J->nsingle; i++) {
			const int x = J->single[i];
			const float *v = row + (size_t)x * (size_t)c;
			for (int q = 0; q < 2; q++) {
				int cx = J->ax.c[2 * x + q];
				if (cx < 0)
					continue;
				float a = J->ax.a[2 * x + q], *d = rs + (size_t)cx * (size_t)c;
				for (int ch = 0; ch < c; ch++)
					d[ch] += a * v[ch];
			}
		}
		double wy = J->ay.a[2 * y + k];
		for (size_t i = 0; i < on; i++)
			acc[i] += wy * rs[i];
	}
	float *d = (float *)J->out->data + (size_t)cy * on;
	for (size_t i = 0; i < on; i++)
		d[i] = (float)acc[i];
	return 0;
}

/* pm's map encoded as its file and shown at w x h (no larger than the map) into out. */
static int shrink_map(const struct page_map *pm, int w, int h, int threads, struct img *out, struct sw_err *err)
{
	const struct img *im = pm->im;
	struct shrink_job J;
	memset(&J, 0, sizeof J);
	J.pm = pm;
	int rc = -1;
	memset(out, 0, sizeof *out);
	J.ylo = sw_try_malloc_array((size_t)h, sizeof *J.ylo);
	J.yhi = sw_try_malloc_array((size_t)h, sizeof *J.yhi);
	if (!J.ylo || !J.yhi || area_axis_init(&J.ax, im->w, w) || area_axis_init(&J.ay, im->h, h)) {
		sw_err_set(err, "out of memory for the page's images");
		goto out;
	}
	J.run = sw_try_malloc_array((size_t)im->w, 3 * sizeof *J.run);
	J.run_a = sw_try_malloc_array((size_t)im->w, sizeof *J.run_a);
	J.single = sw_try_malloc_array((size_t)im->w, sizeof *J.single);
	if (!J.run || !J.run_a || !J.single) {
		sw_err_set(err, "out of memory for the page's images");
		goto out;
	}
	for (int x = 0; x < im->w;) {
		int e = x + 1;
		if (J.ax.c[2 * x + 1] >= 0) {
			J.single[J.nsingle++] = x;
			x = e;
			continue;
		}
		while (e < im->w && J.ax.c[2 * e + 1] < 0 && J.ax.c[2 * e] == J.ax.c[2 * x] && J.ax.a[2 * e] == J.ax.a[2 * x])
			e++;
		J.run[3 * J.nrun] = x;
		J.run[3 * J.nrun + 1] = e;
		J.run[3 * J.nrun + 2] = J.ax.c[2 * x];
		J.run_a[J.nrun++] = J.ax.a[2 * x];
		x = e;
	}
	for (int cy = 0; cy < h; cy++) {
		J.ylo[cy] = im->h;
		J.yhi[cy] = 0;
	}
	for (int y = 0; y < im->h; y++)
		for (int q = 0; q < 2; q++) {
			int cy = J.ay.c[2 * y + q];
			if (cy < 0)
				continue;
			J.ylo[cy] = y < J.ylo[cy] ? y : J.ylo[cy];
			J.yhi[cy] = y + 1 > J.yhi[cy] ? y + 1 : J.yhi[cy];
		}
	if (img_alloc(out, w, h, im->c, IMG_F32, err))
		goto out;
	J.out = out;
	if (par_for_err(threads, h, &J, shrink_row, err)) {
		img_free(out);
		goto out;
	}
	rc = 0;
out:
	for (int t = 0; t < 64; t++)
		free(J.acc[t]);
	free(J.ylo);
	free(J.yhi);
	free(J.run);
	free(J.run_a);
	free(J.single);
	area_axis_free(&J.ax);
	area_axis_free(&J.ay);
	return rc;
}

/* The in-memory map pm as put_image shows its file: an 8-bit PNG data: URI into f. */
static int put_map_mem(FILE *f, const struct page_map *pm, int max, int square_px, int threads, struct sw_err *err)
{
	const struct img *im = pm->im;
	int w, h;
	fit_size(im->w, im->h, max, square_px, &w, &h);
	struct img sm = { 0 };
	int rc;
	if (w <= im->w && h <= im->h) {
		rc = shrink_map(pm, w, h, threads, &sm, err);
	} else {
		/* shown larger than it is (a small scan's viewer texture): encoded whole, then
		 * resized as the file would be */
		struct img enc = { 0 };
		struct page_map one = *pm;
		rc = shrink_map(&one, im->w, im->h, threads, &enc, err) || cvw_resize(&enc, &sm, w, h, err) ? -1 : 0;
		img_free(&enc);
	}
	if (rc == 0)
		rc = put_float(f, &sm, err);
	img_free(&sm);
	return rc;
}

/* The image file path as an 8-bit PNG data: URI, fitted in max x max (or exactly w x h when
 * square_px > 0), written to f. Returns 0, 1 when the file does not exist, -1 with err. */
static int put_image(FILE *f, const char *path, int max, int square_px, int *ow, int *oh, struct sw_err *err)
{
	if (!sw_exists(path))
		return 1;
	struct img im = { 0 }, fl = { 0 }, sm = { 0 };
	int rc = -1;
	if (img_load(path, &im, NULL, err) || img_to_float(&im, &fl, err))
		goto out;
	int w, h;
	fit_size(fl.w, fl.h, max, square_px, &w, &h);
	const struct img *src = &fl;
	if (w != fl.w || h != fl.h) {
		if (cvw_resize(&fl, &sm, w, h, err))
			goto out;
		src = &sm;
	}
	if (put_float(f, src, err))
		goto out;
	if (ow)
		*ow = w;
	if (oh)
		*oh = h;
	rc = 0;
out:
	if (rc)
		sw_err_set(err, "%s: %s", path, err->msg);
	img_free(&im);
	img_free(&fl);
	img_free(&sm);
	return rc;
}

static double num(const json_t *o, const char *path)
{
	/* "a.b.c" */
	char key[64];
	const json_t *v = o;
	while (v && *path) {
		size_t n = strcspn(path, ".");
		snprintf(key, sizeof key, "%.*s", (int)n, path);
		v = json_object_get(v, key);
		path += n + (path[n] == '.');
	}
	return json_is_number(v) ? json_number_value(v) : NAN;
}

static void row(FILE *f, const char *name, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void row(FILE *f, const char *name, const char *fmt, ...)
{
	char buf[512];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(buf, sizeof buf, fmt, ap);
	va_end(ap);
	fputs("<tr><th>", f);
	put_html(f, name);
	fputs("</th><td>", f);
	put_html(f, buf);
	fputs("</td></tr>\n", f);
}

static const char style[] =
	"body{font:14px/1.4 system-ui,sans-serif;margin:24px;color:#222;background:#fafafa}"
	"h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ddd}"
	".sub{color:#666;margin:0}table{border-collapse:collapse}th,td{padding:2px 10px;text-align:left;"
	"vertical-align:top}th{font-weight:600;color:#444}tr:nth-child(even){background:#f0f0f0}"
	".maps{display:flex;flex-wrap:wrap;gap:12px}figure{margin:0}figcaption{color:#555;text-align:center}"
	"figure img{max-width:" "480" "px;display:block;border:1px solid #ccc;background:#888}"
	".wide{max-width:100%;border:1px solid #ccc}.tile3{border:1px solid #ccc;background-repeat:repeat}"
	".flag{color:#b00;font-weight:600}.warn{color:#a60}"
	"#view{border:1px solid #ccc;cursor:crosshair;touch-action:none;background:#000}"
	"#selftest{display:none}";

/* The viewer: a quad over the canvas, the tile repeated 3 x 3, Lambert albedo plus a GGX
 * lobe of material.json's roughness, the light where the pointer drags it. Writes its own
 * check (WebGL present, image not blank, image changed when the light moved, errors seen)
 * into #selftest for a headless browser to read. */
static const char script[] =
	"(function(){\n"
	"var errors=[];\n"
	"window.addEventListener('error',function(e){errors.push(String(e.message));});\n"
	"var ce=console.error,cw=console.warn;\n"
	"console.error=function(){errors.push(Array.prototype.join.call(arguments,' '));ce.apply(console,arguments);};\n"
	"console.warn=function(){errors.push(Array.prototype.join.call(arguments,' '));cw.apply(console,arguments);};\n"
	"var cv=document.getElementById('view'),info=document.getElementById('light');\n"
	"var gl=cv.getContext('webgl',{preserveDrawingBuffer:true,premultipliedAlpha:false});\n"
	"var L=[0.45,0.45,0.77];\n"
	"function sh(t,s){var o=gl.createShader(t);gl.shaderSource(o,s);gl.compileShader(o);\n"
	" if(!gl.getShaderParameter(o,gl.COMPILE_STATUS))throw new Error('shader: '+gl.getShaderInfoLog(o));return o;}\n"
	"var prog,uL;\n"
	"function tex(img,unit){var t=gl.createTexture();gl.activeTexture(gl.TEXTURE0+unit);gl.bindTexture(gl.TEXTURE_2D,t);\n"
	" gl.texImage2D(gl.TEXTURE_2D,0,gl.RGBA,gl.RGBA,gl.UNSIGNED_BYTE,img);\n"
	" gl.texParameteri(gl.TEXTURE_2D,gl.TEXTURE_MIN_FILTER,gl.LINEAR);gl.texParameteri(gl.TEXTURE_2D,gl.TEXTURE_MAG_FILTER,gl.LINEAR);\n"
	" gl.texParameteri(gl.TEXTURE_2D,gl.TEXTURE_WRAP_S,gl.REPEAT);gl.texParameteri(gl.TEXTURE_2D,gl.TEXTURE_WRAP_T,gl.REPEAT);return t;}\n"
	"function setup(){\n"
	" var vs='attribute vec2 p;varying vec2 uv;void main(){uv=vec2(p.x*0.5+0.5,0.5-p.y*0.5)*3.0;gl_Position=vec4(p,0.0,1.0);}';\n"
	" var fs='precision mediump float;varying vec2 uv;uniform sampler2D alb,nrm;uniform vec3 L;uniform float rough;'+\n"
	"  'void main(){vec4 a=texture2D(alb,uv);vec3 n=normalize(texture2D(nrm,uv).rgb*2.0-1.0);'+\n"
	"  'vec3 c=pow(a.rgb,vec3(2.2));vec3 l=normalize(L);vec3 v=vec3(0.0,0.0,1.0);vec3 h=normalize(l+v);'+\n"
	"  'float nl=max(dot(n,l),0.0),nv=max(dot(n,v),1e-3),nh=max(dot(n,h),0.0),vh=max(dot(v,h),0.0);'+\n"
	"  'float al=rough*rough,a2=al*al,d=nh*nh*(a2-1.0)+1.0,D=a2/(3.14159*d*d);float k=al*0.5;'+\n"
	"  'float G=(nl/(nl*(1.0-k)+k))*(nv/(nv*(1.0-k)+k));float F=0.04+0.96*pow(1.0-vh,5.0);'+\n"
	"  'vec3 col=c*nl+vec3(D*F*G/(4.0*nv+1e-4))+0.03*c;'+\n"
	"  'vec2 q=floor(gl_FragCoord.xy/8.0);float chk=mod(q.x+q.y,2.0)*0.15+0.2;'+\n"
	"  'col=mix(vec3(chk),col,a.a);gl_FragColor=vec4(pow(clamp(col,0.0,1.0),vec3(1.0/2.2)),1.0);}';\n"
	" prog=gl.createProgram();gl.attachShader(prog,sh(gl.VERTEX_SHADER,vs));gl.attachShader(prog,sh(gl.FRAGMENT_SHADER,fs));\n"
	" gl.linkProgram(prog);if(!gl.getProgramParameter(prog,gl.LINK_STATUS))throw new Error('link: '+gl.getProgramInfoLog(prog));\n"
	" gl.useProgram(prog);var b=gl.createBuffer();gl.bindBuffer(gl.ARRAY_BUFFER,b);\n"
	" gl.bufferData(gl.ARRAY_BUFFER,new Float32Array([-1,-1,1,-1,-1,1,1,1]),gl.STATIC_DRAW);\n"
	" var ap=gl.getAttribLocation(prog,'p');gl.enableVertexAttribArray(ap);gl.vertexAttribPointer(ap,2,gl.FLOAT,false,0,0);\n"
	" tex(document.getElementById('tex-albedo'),0);tex(document.getElementById('tex-normal'),1);\n"
	" gl.uniform1i(gl.getUniformLocation(prog,'alb'),0);gl.uniform1i(gl.getUniformLocation(prog,'nrm'),1);\n"
	" gl.uniform1f(gl.getUniformLocation(prog,'rough'),parseFloat(cv.getAttribute('data-roughness')));\n"
	" uL=gl.getUniformLocation(prog,'L');}\n"
	"function draw(){gl.viewport(0,0,cv.width,cv.height);gl.uniform3fv(uL,L);gl.drawArrays(gl.TRIANGLE_STRIP,0,4);\n"
	" info.textContent='light ['+L.map(function(x){return x.toFixed(2);}).join(', ')+'] (drag on the image to move it)';}\n"
	"function aim(e){var r=cv.getBoundingClientRect();var x=((e.clientX-r.left)/r.width)*2-1,y=1-((e.clientY-r.top)/r.height)*2;\n"
	" var z2=1-x*x-y*y,z=Math.max(0.15,Math.sqrt(Math.max(0,z2)));var n=Math.hypot(x,y,z);L=[x/n,y/n,z/n];draw();}\n"
	"var dragging=false;\n"
	"cv.addEventListener('pointerdown',function(e){dragging=true;aim(e);});\n"
	"cv.addEventListener('pointermove',function(e){if(dragging)aim(e);});\n"
	"window.addEventListener('pointerup',function(){dragging=false;});\n"
	"function pixels(){var p=new Uint8Array(cv.width*cv.height*4);gl.readPixels(0,0,cv.width,cv.height,gl.RGBA,gl.UNSIGNED_BYTE,p);return p;}\n"
	"function stats(p){var s=0,s2=0,n=p.length/4;for(var i=0;i<p.length;i+=4){var g=(p[i]+p[i+1]+p[i+2])/3;s+=g;s2+=g*g;}\n"
	" var m=s/n;return {mean:m,std:Math.sqrt(Math.max(0,s2/n-m*m))};}\n"
	"window.addEventListener('load',function(){\n"
	" var out={webgl:!!gl};\n"
	" try{ if(gl){setup();draw();var a=pixels();out.before=stats(a);\n"
	"  var r=cv.getBoundingClientRect();\n"
	"  cv.dispatchEvent(new PointerEvent('pointerdown',{clientX:r.left+r.width*0.1,clientY:r.top+r.height*0.85,bubbles:true}));\n"
	"  cv.dispatchEvent(new PointerEvent('pointermove',{clientX:r.left+r.width*0.05,clientY:r.top+r.height*0.9,bubbles:true}));\n"
	"  window.dispatchEvent(new PointerEvent('pointerup',{}));\n"
	"  var b=pixels();out.after=stats(b);var d=0;for(var i=0;i<a.length;i+=4)d+=Math.abs(a[i]-b[i])+Math.abs(a[i+1]-b[i+1])+Math.abs(a[i+2]-b[i+2]);\n"
	"  out.changed=d/(a.length/4*3);out.light=L;L=[0.45,0.45,0.77];draw();}\n"
	" }catch(e){errors.push(String(e&&e.message||e));}\n"
	" out.errors=errors;document.getElementById('selftest').textContent=JSON.stringify(out);});\n"
	"})();\n";

/* What the page shows from memory: the solve's full-frame maps (NULL: every image from its
 * file) and the threads to shrink them with. */
struct page_mem {
	const struct material *m;
	int threads;
	struct export_opts eo; /* how the maps were written (export.png_bits from material.json) */
};

/* The map in memory that the full-frame file rel (albedo.png, ...) holds, as that file
 * encodes it; 0 when there is none (a tile's file, the preview, no material). */
static int mem_map(const struct page_mem *pg, const char *rel, struct page_map *pm)
{
	if (!pg || !pg->m)
		return 0;
	return export_map_png(pg->m, rel, &pg->eo, pg->threads, &pm->im, &pm->po);
}

/* dir/rel shown as put_image shows it, from memory when the solve holds that map. Returns 0,
 * 1 when the file does not exist, -1 with err. */
static int put_shown(FILE *f, const char *dir, const char *rel, const struct page_mem *pg, int max, int square_px,
		     int *ow, int *oh, struct sw_err *err)
{
	char path[PATH_MAX];
	if (sw_path_join(path, sizeof path, dir, rel))
		return sw_err_set(err, "%s: path too long", dir);
	if (!sw_exists(path))
		return 1;
	struct page_map pm;
	if (!mem_map(pg, rel, &pm))
		return put_image(f, path, max, square_px, ow, oh, err);
	if (put_map_mem(f, &pm, max, square_px, pg->threads, err))
		return sw_err_set(err, "%s: %s", path, err->msg);
	int w, h;
	fit_size(pm.im->w, pm.im->h, max, square_px, &w, &h);
	if (ow)
		*ow = w;
	if (oh)
		*oh = h;
	return 0;
}

static void put_maps(FILE *f, const char *dir, const struct page_mem *pg, struct sw_err *err, int *nmaps)
{
	static const char *const maps[][2] = {
		{ "albedo.png", "albedo" }, { "normal.png", "normal" }, { "height.png", "height" },
		{ "confidence.png", "confidence" }, { "alpha.png", "alpha" },
	};
	char p[PATH_MAX];
	fputs("<section id=\"maps\"><h2>Maps</h2><div class=\"maps\">\n", f);
	for (size_t i = 0; i < sizeof maps / sizeof *maps; i++) {
		if (sw_path_join(p, sizeof p, dir, maps[i][0]) || !sw_exists(p))
			continue;
		fprintf(f, "<figure><img id=\"map-%s\" alt=\"%s\" src=\"", maps[i][1], maps[i][1]);
		if (put_shown(f, dir, maps[i][0], pg, PAGE_MAP_PX, 0, NULL, NULL, err) < 0)
			return;
		fprintf(f, "\"><figcaption>%s</figcaption></figure>\n", maps[i][1]);
		(*nmaps)++;
	}
	fputs("</div></section>\n", f);
}

static void put_figures(FILE *f, const json_t *mj)
{
	fputs("<section id=\"figures\"><h2>Key figures</h2><table>\n", f);
	const char *s;
	if ((s = json_string_value(json_object_get(mj, "lights_from"))))
		row(f, "lights from", "%s (%zu lights)", s, json_array_size(json_object_get(mj, "lights")));
	if ((s = json_string_value(json_object_get(mj, "projection"))))
		row(f, "projection", "%s", s);
	double v = num(mj, "residual.relative_rms_median");
	if (!isnan(v))
		row(f, "relative residual", "median %.4f, 90th percentile %.4f", v, num(mj, "residual.relative_rms_p90"));
	v = num(mj, "residual.pixels");
	if (!isnan(v))
		row(f, "pixels solved", "%.0f (%.0f unsolved), %.2f lights used on average", v,
		    num(mj, "residual.unsolved"), num(mj, "residual.mean_lights_used"));
	const json_t *t = json_object_get(mj, "tile");
	const json_t *smm = json_object_get(t, "size_mm");
	if (json_array_size(smm) == 2)
		row(f, "tile", "%.2f x %.2f mm", json_number_value(json_array_get(smm, 0)),
		    json_number_value(json_array_get(smm, 1)));
	else if (json_is_string(json_object_get(t, "error")))
		row(f, "tile", "none: %s", json_string_value(json_object_get(t, "error")));
	else if (t && !json_is_true(json_object_get(t, "enabled")))
		row(f, "tile", "off (solve.tile)");
	v = num(mj, "height.range_mm");
	if (!isnan(v))
		row(f, "height range", "%.3f mm", v);
	v = num(mj, "timings.total");
	if (!isnan(v))
		row(f, "solve time", "%.2f s", v);
	size_t i;
	const json_t *w;
	json_array_foreach(json_object_get(mj, "warnings"), i, w)
		row(f, "warning", "%s", json_string_value(w));
	fputs("</table></section>\n", f);
}

/* The relighting check of scandir/check, or a line saying how to make one. */
static int put_check(FILE *f, const char *scandir, struct sw_err *err)
{
	char cj[PATH_MAX], cp[PATH_MAX];
	json_t *c = NULL;
	fputs("<section id=\"check\"><h2>Relighting check</h2>\n", f);
	if (sw_path_join(cj, sizeof cj, scandir, "check/check.json") || !sw_exists(cj) ||
	    sw_json_load(cj, &c, err)) {
		fputs("<p id=\"check-none\">No leave-one-light-out check yet: <code>swatch check SCAN</code> "
		      "makes one and writes this page again (swatchd makes one after each scan's solve with "
		      "<code>scan.check_relight = true</code>).</p></section>\n", f);
		return 0;
	}
	fprintf(f, "<p>Each light left out in turn, predicted from the others (%s): median %.2f dB, "
		   "lowest %.2f dB; lights more than %.0f dB under the median are flagged.</p>\n",
		json_string_value(json_object_get(c, "model")) ? json_string_value(json_object_get(c, "model")) : "Lambert",
		num(c, "median_psnr"), num(c, "min_psnr"), num(c, "flag_db"));
	fputs("<table id=\"check-lights\"><tr><th>light</th><th>PSNR</th><th>RMSE</th><th></th></tr>\n", f);
	size_t i;
	const json_t *l;
	json_array_foreach(json_object_get(c, "lights"), i, l) {
		int fl = json_is_true(json_object_get(l, "flagged"));
		fprintf(f, "<tr%s><td>%lld</td><td>%.2f dB</td><td>%.4f</td><td>%s</td></tr>\n", fl ? " class=\"flag\"" : "",
			(long long)json_integer_value(json_object_get(l, "index")), num(l, "psnr"), num(l, "rmse"),
			fl ? "flagged" : "");
	}
	fputs("</table>\n", f);
	json_decref(c);
	if (sw_path_join(cp, sizeof cp, scandir, "check/check.png") == 0 && sw_exists(cp)) {
		fputs("<img class=\"wide\" id=\"check-sheet\" alt=\"check contact sheet\" src=\"", f);
		if (put_image(f, cp, PAGE_WIDE_PX, 0, NULL, NULL, err) < 0)
			return -1;
		fputs("\">\n", f);
	}
	fputs("</section>\n", f);
	return 0;
}

/* export.png_bits as material.json records it: the significant bits of the first 16-bit PNG
 * among the full-frame maps' files; EXPORT_PNG_BITS when it records none. */
static int png_bits_of(const json_t *mj)
{
	static const char *const names[] = { "normal", "albedo", "height", "alpha" };
	const json_t *maps = json_object_get(mj, "maps");
	for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
		const json_t *files = json_object_get(json_object_get(maps, names[i]), "files"), *f;
		size_t k;
		json_array_foreach(files, k, f) {
			const char *fmt = json_string_value(json_object_get(f, "format"));
			json_int_t sig = json_integer_value(json_object_get(f, "significant_bits"));
			if (fmt && !strcmp(fmt, "png") && json_integer_value(json_object_get(f, "bits")) == 16 && sig >= 8 &&
			    sig <= 16)
				return (int)sig;
		}
	}
	return EXPORT_PNG_BITS;
}

int page_write(const char *dir, const json_t *mj, const char *scandir, struct sw_err *err)
{
	return page_write_maps(dir, mj, scandir, NULL, 0, err);
}

int page_write_maps(const char *dir, const json_t *mj_in, const char *scandir_in, const struct material *m,
		    int threads, struct sw_err *err)
{
	char path[PATH_MAX], scandir[PATH_MAX], p[PATH_MAX], tile_alb[PATH_MAX], tile_nrm[PATH_MAX];
	const char *alb_rel, *nrm_rel;
	json_t *own = NULL;
	const json_t *mj = mj_in;
	if (!mj) {
		if (sw_path_join(path, sizeof path, dir, "material.json") || sw_json_load(path, &own, err))
			return -1;
		mj = own;
	}
	struct page_mem pg = { m, threads, { 0 } };
	export_opts_default(&pg.eo);
	pg.eo.png_bits = png_bits_of(mj);
	snprintf(scandir, sizeof scandir, "%s%s", scandir_in ? scandir_in : dir, scandir_in ? "" : "/..");
	char *buf = NULL;
	size_t len = 0;
	FILE *f = open_memstream(&buf, &len);
	if (!f) {
		json_decref(own);
		return sw_err_errno(err, "open_memstream"), -1;
	}
	struct sw_err e = { 0 };
	const char *scan = json_string_value(json_object_get(mj, "scan"));
	fputs("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
	      "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; "
	      "style-src 'unsafe-inline'; script-src 'unsafe-inline'\">\n<title>swatch: ", f);
	put_html(f, scan ? scan : "material");
	fprintf(f, "</title>\n<style>%s</style></head><body>\n<h1>", style);
	put_html(f, scan ? scan : "material");
	char when[32];
	time_t now = time(NULL);
	struct tm tm;
	gmtime_r(&now, &tm);
	strftime(when, sizeof when, "%Y-%m-%d %H:%M UTC", &tm);
	fprintf(f, "</h1>\n<p class=\"sub\">swatch results page, written %s</p>\n", when);
	put_figures(f, mj);
	int nmaps = 0;
	put_maps(f, dir, &pg, &e, &nmaps);
	if (e.msg[0])
		goto fail;
	if (sw_path_join(p, sizeof p, dir, "preview.png") == 0 && sw_exists(p)) {
		fputs("<section id=\"preview\"><h2>Preview</h2><img class=\"wide\" alt=\"preview\" src=\"", f);
		if (put_image(f, p, PAGE_WIDE_PX, 0, NULL, NULL, &e) < 0)
			goto fail;
		fputs("\"></section>\n", f);
	}
	/* the tile (or, without one, the full-frame maps) */
	int tiled = 0;
	alb_rel = "tile/basecolor.png";
	snprintf(tile_alb, sizeof tile_alb, "%s/%s", dir, alb_rel);
	if (!sw_exists(tile_alb)) {
		alb_rel = "tile/albedo.png";
		snprintf(tile_alb, sizeof tile_alb, "%s/%s", dir, alb_rel);
	}
	nrm_rel = "tile/normal.png";
	snprintf(tile_nrm, sizeof tile_nrm, "%s/%s", dir, nrm_rel);
	tiled = sw_exists(tile_alb) && sw_exists(tile_nrm);
	if (!tiled) {
		alb_rel = "basecolor.png";
		snprintf(tile_alb, sizeof tile_alb, "%s/%s", dir, alb_rel);
		if (!sw_exists(tile_alb)) {
			alb_rel = "albedo.png";
			snprintf(tile_alb, sizeof tile_alb, "%s/%s", dir, alb_rel);
		}
		nrm_rel = "normal.png";
		snprintf(tile_nrm, sizeof tile_nrm, "%s/%s", dir, nrm_rel);
	}
	int tw = 0, th = 0;
	if (tiled) {
		fputs("<section id=\"tile\"><h2>Tile, 3 x 3</h2><p>The tile repeated: a seam would show as a line "
		      "every third of the way.</p>\n<div class=\"tile3\" id=\"tile3\" style=\"background-image:url(", f);
		if (put_image(f, tile_alb, PAGE_TILE_PX, 0, &tw, &th, &e) < 0)
			goto fail;
		/* a small tile shown larger, so a seam is not too small to see */
		int big = tw > th ? tw : th, dw = tw, dh = th;
		if (big > 0 && big < 160) {
			dw = (int)lround(tw * 160.0 / big);
			dh = (int)lround(th * 160.0 / big);
		}
		fprintf(f, ");background-size:%dpx %dpx;width:%dpx;height:%dpx\"></div></section>\n", dw, dh, 3 * dw, 3 * dh);
	}
	if (!sw_exists(tile_alb) || !sw_exists(tile_nrm)) {
		sw_err_set(&e, "%s: no albedo and normal maps to show", dir);
		goto fail;
	}
	/* the viewer's textures, hidden, square powers of two */
	int vw = 512, vh = 512;
	if (tiled && tw > 0 && th > 0) {
		if (tw >= th)
			vh = (int)lround(512.0 * th / tw);
		else
			vw = (int)lround(512.0 * tw / th);
	}
	double rough = num(mj, "gltf.roughness");
	if (isnan(rough))
		rough = 0.8;
	fprintf(f, "<section id=\"viewer\"><h2>Viewer</h2><p>The %s %s, Lambert albedo with a specular lobe of "
		   "roughness %.2f; drag on it to move the light.</p>\n<canvas id=\"view\" width=\"%d\" height=\"%d\" "
		   "data-roughness=\"%.3f\"></canvas><p id=\"light\"></p>\n<div hidden><img id=\"tex-albedo\" alt=\"\" src=\"",
		tiled ? "tile" : "full frame", tiled ? "repeated 3 x 3" : "(no tile)", rough, vw, vh, rough);
	if (put_shown(f, dir, alb_rel, &pg, 0, PAGE_VIEW_TEX, NULL, NULL, &e) < 0)
		goto fail;
	fputs("\"><img id=\"tex-normal\" alt=\"\" src=\"", f);
	if (put_shown(f, dir, nrm_rel, &pg, 0, PAGE_VIEW_TEX, NULL, NULL, &e) < 0)
		goto fail;
	fputs("\"></div></section>\n", f);
	if (put_check(f, scandir, &e))
		goto fail;
	fputs("<pre id=\"selftest\"></pre>\n<script>\n", f);
	fputs(script, f);
	fputs("</script>\n</body></html>\n", f);
	if (fclose(f)) {
		f = NULL;
		sw_err_set(&e, "writing the page in memory");
		goto fail;
	}
	f = NULL;
	if (sw_path_join(path, sizeof path, dir, "index.html")) {
		sw_err_set(&e, "%s: path too long", dir);
		goto fail;
	}
	int rc = sw_write_file_atomic(path, buf, len, err);
	free(buf);
	json_decref(own);
	return rc;
fail:
	if (f)
		fclose(f);
	free(buf);
	json_decref(own);
	*err = e;
	return -1;
}
