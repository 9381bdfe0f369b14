/* jpegdec.c: JPEG through libjpeg-turbo's jpeglib.h (jpegdec.h): a source manager over bytes in
 * memory or still arriving (a flow: it waits for them), errors and warnings turned into one
 * error naming the file, rows straight into the caller's image or a band at a time. */
#include "img/jpegdec.h"

#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jpeglib.h>

#include "base/alloc.h"
#include "base/flow.h"

/* A band: about this many bytes of rows (at least one iMCU row's worth). */
#define BAND_BYTES (1u << 20)

struct jdec {
	struct jpeg_decompress_struct cinfo; /* first: the callbacks get back to jdec from it */
	struct jpeg_error_mgr jerr;
	struct jpeg_source_mgr src;
	jmp_buf jmp;
	const char *name;
	struct sw_err *err;
	int created;
	const unsigned char *data;
	size_t len;                /* in memory: the bytes; arriving: the announced size */
	size_t given;              /* bytes [0, given) have been handed to libjpeg */
	struct sw_flow *flow;      /* NULL: in memory */
	int slot;                  /* the flow's reader slot once the image has begun, else -1 */
	unsigned char *band;       /* jpegdec_decode_rows' rows */
	JSAMPROW *rows;
	struct img fresh;          /* jpegdec_decode_into's image when out cannot hold it */
};

static struct jdec *jdec_of(j_common_ptr c)
{
	return (struct jdec *)(void *)c; /* cinfo is jdec's first member */
}

static void fail_jmp(struct jdec *d)
{
	longjmp(d->jmp, 1);
}

static void on_error(j_common_ptr c)
{
	struct jdec *d = jdec_of(c);
	char msg[JMSG_LENGTH_MAX];
	(*c->err->format_message)(c, msg);
	sw_err_set(d->err, "%s: corrupt JPEG: %s", d->name, msg);
	fail_jmp(d);
}

/* libjpeg warns about corrupt entropy-coded data and decodes on with made-up samples: for a
 * frame that is an error. Trace messages (level > 0) are ignored. */
static void on_message(j_common_ptr c, int level)
{
	if (level >= 0)
		return;
	struct jdec *d = jdec_of(c);
	char msg[JMSG_LENGTH_MAX];
	(*c->err->format_message)(c, msg);
	sw_err_set(d->err, "%s: corrupt JPEG: %s", d->name, msg);
	fail_jmp(d);
}

static void src_init(j_decompress_ptr c)
{
	(void)c;
}

/* Hands libjpeg every byte there is past what it has had, waiting for the flow's next ones;
 * a file that ends first is truncated (libjpeg would pad it with an EOI and warn). */
static boolean src_fill(j_decompress_ptr c)
{
	struct jdec *d = jdec_of((j_common_ptr)c);
	size_t n = d->len;
	if (d->flow) {
		if (d->slot >= 0) /* libjpeg is done with everything it was given */
			sw_flow_done(d->flow, d->slot, d->given);
		enum sw_flow_state st = SW_FLOW_COMPLETE;
		n = d->given < d->len ? sw_flow_wait(d->flow, d->given + 1, &st) : d->len;
		if (n <= d->given && st == SW_FLOW_FAILED) {
			sw_err_set(d->err, "%s: the download failed (JPEG cut at byte %zu)", d->name, n);
			fail_jmp(d);
		}
	}
	if (n <= d->given) {
		sw_err_set(d->err, "%s: truncated JPEG (it ends at byte %zu, before the image's end)", d->name,
			   n < d->given ? n : d->given);
		fail_jmp(d);
	}
	d->src.next_input_byte = d->data + d->given;
	d->src.bytes_in_buffer = n - d->given;
	d->given = n;
	return TRUE;
}

static void src_skip(j_decompress_ptr c, long num)
{
	struct jdec *d = jdec_of((j_common_ptr)c);
	if (num <= 0)
		return;
	if ((size_t)num <= d->src.bytes_in_buffer) {
		d->src.next_input_byte += num;
		d->src.bytes_in_buffer -= (size_t)num;
		return;
	}
	/* past what it has: the next fill starts there (and finds out whether it exists) */
	size_t past = (size_t)num - d->src.bytes_in_buffer;
	d->given = past > SIZE_MAX - d->given ? SIZE_MAX : d->given + past;
	d->src.next_input_byte = d->data;
	d->src.bytes_in_buffer = 0;
}

static void src_term(j_decompress_ptr c)
{
	(void)c;
}

static void jdec_init(struct jdec *d, const void *buf, size_t len, struct sw_flow *flow, const char *name,
		      struct sw_err *err)
{
	memset(d, 0, sizeof *d);
	d->name = name;
	d->err = err;
	d->data = buf;
	d->len = len;
	d->flow = flow;
	d->slot = -1;
}

static void jdec_end(struct jdec *d)
{
	if (d->created)
		jpeg_destroy_decompress(&d->cinfo);
	d->created = 0;
	free(d->band);
	free(d->rows);
	d->band = NULL;
	d->rows = NULL;
	if (d->flow && d->slot >= 0)
		sw_flow_done(d->flow, d->slot, SIZE_MAX);
}

/* The SOI marker, then the header: 0, or JPEGDEC_DECLINED. Called under jdec's setjmp. */
static int jdec_begin(struct jdec *d, int bgr)
{
	size_t have = d->len;
	if (d->flow)
		have = sw_flow_wait(d->flow, 3, NULL);
	if (have < 3 || d->data[0] != 0xff || d->data[1] != 0xd8 || d->data[2] != 0xff)
		return sw_err_set(d->err, "%s: not a JPEG", d->name), JPEGDEC_DECLINED;
	d->cinfo.err = jpeg_std_error(&d->jerr);
	d->jerr.error_exit = on_error;
	d->jerr.emit_message = on_message;
	jpeg_create_decompress(&d->cinfo);
	d->created = 1;
	d->src.init_source = src_init;
	d->src.fill_input_buffer = src_fill;
	d->src.skip_input_data = src_skip;
	d->src.resync_to_restart = jpeg_resync_to_restart;
	d->src.term_source = src_term;
	d->cinfo.src = &d->src;
	jpeg_read_header(&d->cinfo, TRUE);
	J_COLOR_SPACE cs = d->cinfo.jpeg_color_space;
	if (cs == JCS_CMYK || cs == JCS_YCCK)
		return sw_err_set(d->err, "%s: a CMYK JPEG, left to OpenCV", d->name), JPEGDEC_DECLINED;
	if ((size_t)d->cinfo.image_width * d->cinfo.image_height > IMG_MAX_PIXELS)
		return sw_err_set(d->err, "%s: JPEG of %ux%u is too large", d->name, d->cinfo.image_width,
				  d->cinfo.image_height);
	d->cinfo.out_color_space = d->cinfo.num_components == 1 ? JCS_GRAYSCALE : bgr ? JCS_EXT_BGR : JCS_RGB;
	jpeg_start_decompress(&d->cinfo);
	if (d->cinfo.output_components != 1 && d->cinfo.output_components != 3)
		return sw_err_set(d->err, "%s: JPEG decodes to %d channels", d->name, d->cinfo.output_components);
	if (d->flow) /* from here on it does not decline: the bytes read can go */
		d->slot = sw_flow_claim(d->flow);
	return 0;
}

/* Into out (in place when it holds the image, else a fresh one that replaces it on success). */
static int decode_into(struct jdec *d, struct img *out, int bgr)
{
	if (setjmp(d->jmp)) {
		jdec_end(d);
		img_free(&d->fresh);
		return -1;
	}
	int rc = jdec_begin(d, bgr);
	if (rc) {
		jdec_end(d);
		return rc;
	}
	const int w = (int)d->cinfo.output_width, h = (int)d->cinfo.output_height, c = d->cinfo.output_components;
	struct img *dst = out;
	if (!(out->data && out->w == w && out->h == h && out->c == c && out->type == IMG_U8)) {
		if (img_alloc(&d->fresh, w, h, c, IMG_U8, d->err)) {
			sw_err_prefix(d->err, "%s", d->name);
			jdec_end(d);
			return -1;
		}
		dst = &d->fresh;
	}
	const size_t stride = (size_t)w * (size_t)c;
	while (d->cinfo.output_scanline < d->cinfo.output_height) {
		JSAMPROW rows[16];
		JDIMENSION y = d->cinfo.output_scanline, n = d->cinfo.output_height - y;
		n = n < 16 ? n : 16;
		for (JDIMENSION r = 0; r < n; r++)
			rows[r] = (JSAMPROW)dst->data + (size_t)(y + r) * stride;
		jpeg_read_scanlines(&d->cinfo, rows, n);
	}
	jpeg_finish_decompress(&d->cinfo);
	jdec_end(d);
	if (dst == &d->fresh) {
		img_free(out);
		*out = d->fresh;
	}
	return 0;
}

int jpegdec_decode_into(const void *buf, size_t len, const char *name, struct img *out, int bgr,
			struct sw_err *err)
{
	struct jdec d;
	jdec_init(&d, buf, len, NULL, name, err);
	return decode_into(&d, out, bgr);
}

static int decode_rows(struct jdec *d, int bgr, jpegdec_sink sink, void *ctx)
{
	if (setjmp(d->jmp)) {
		jdec_end(d);
		return -1;
	}
	int rc = jdec_begin(d, bgr);
	if (rc) {
		jdec_end(d);
		return rc;
	}
	const int w = (int)d->cinfo.output_width, h = (int)d->cinfo.output_height, c = d->cinfo.output_components;
	const size_t stride = (size_t)w * (size_t)c;
	size_t band_rows = BAND_BYTES / stride;
	size_t step = (size_t)d->cinfo.rec_outbuf_height;
	band_rows = band_rows < step ? step : band_rows / step * step;
	band_rows = band_rows > (size_t)h ? (size_t)h : band_rows;
	d->band = sw_try_malloc_array(band_rows, stride);
	d->rows = sw_try_malloc_array(band_rows, sizeof *d->rows);
	if (!d->band || !d->rows) {
		sw_err_set(d->err, "%s: out of memory for a JPEG band", d->name);
		jdec_end(d);
		return -1;
	}
	for (size_t r = 0; r < band_rows; r++)
		d->rows[r] = d->band + r * stride;
	while (d->cinfo.output_scanline < d->cinfo.output_height) {
		const int y0 = (int)d->cinfo.output_scanline;
		size_t got = 0, want = (size_t)(h - y0) < band_rows ? (size_t)(h - y0) : band_rows;
		while (got < want)
			got += jpeg_read_scanlines(&d->cinfo, d->rows + got, (JDIMENSION)(want - got));
		struct img band = { w, (int)got, c, IMG_U8, d->band };
		if (sink(ctx, &band, y0, h, d->err)) {
			jdec_end(d);
			return -1;
		}
	}
	jpeg_finish_decompress(&d->cinfo);
	jdec_end(d);
	return 0;
}

int jpegdec_decode_rows(const void *buf, size_t len, const char *name, int bgr, jpegdec_sink sink, void *ctx,
			struct sw_err *err)
{
	struct jdec d;
	jdec_init(&d, buf, len, NULL, name, err);
	return decode_rows(&d, bgr, sink, ctx);
}

int jpegdec_decode_arriving(struct sw_flow *flow, const char *name, int bgr, jpegdec_sink sink, void *ctx,
			    struct sw_err *err)
{
	struct jdec d;
	jdec_init(&d, flow->data, flow->cap, flow, name, err);
	return decode_rows(&d, bgr, sink, ctx);
}
