/* exrio.c: EXR maps through OpenEXR's C library (exrio.h). The writer hands the chunks out to
 * par_for's threads in order; each thread runs the library's encode pipeline (float -> half
 * as it packs the interleaved samples, then the compression) on a pipeline of its own, and
 * its write step waits until the chunk before it is written: the library writes scan-line
 * chunks of a compressed part only in order. */
#include "maps/exrio.h"

#include <OpenEXR/openexr.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "base/alloc.h"
#include "math/par.h"

#define MAX_WORKERS 64

/* The library's last error message for one context (its error callback's user data). */
struct exr_msg {
	char text[256];
};

static void on_error(exr_const_context_t ctxt, exr_result_t code, const char *msg)
{
	void *ud = NULL;
	if (exr_get_user_data(ctxt, &ud) == EXR_ERR_SUCCESS && ud)
		snprintf(((struct exr_msg *)ud)->text, sizeof ((struct exr_msg *)ud)->text, "%s",
			 msg ? msg : exr_get_default_error_message(code));
}

static int exr_fail(struct sw_err *err, const char *path, const char *what, exr_result_t rc,
		    const struct exr_msg *m)
{
	return sw_err_set(err, "%s: %s: %s", path, what, m->text[0] ? m->text : exr_get_default_error_message(rc));
}

void exrio_opts_default(struct exrio_opts *o)
{
	o->half = 1;
	o->comp = EXRIO_ZIP;
	o->zip_level = 1;
	o->threads = 0;
}

const char *exrio_comp_name(enum exrio_comp c)
{
	switch (c) {
	case EXRIO_NONE: return "none";
	case EXRIO_ZIP: return "zip";
	case EXRIO_PIZ: return "piz";
	}
	return "?";
}

/* ---- writing ------------------------------------------------------------------------------- */

struct exr_wjob {
	exr_context_t ctxt;
	const struct img *im;
	int lines, chunks, y0;
	exr_encode_pipeline_t pipe[MAX_WORKERS];
	int started[MAX_WORKERS];
	enum exrio_comp comp;
	pthread_mutex_t lock;
	pthread_cond_t turn;
	int next;       /* the chunk whose turn it is to be written */
	int failed;
	const char *path;
	struct exr_msg *msg;
};

/* Writes chunk idx once every chunk before it is written. */
static exr_result_t write_in_order(struct exr_wjob *j, const exr_encode_pipeline_t *p, int idx, int y)
{
	pthread_mutex_lock(&j->lock);
	while (j->next != idx && !j->failed)
		pthread_cond_wait(&j->turn, &j->lock);
	int failed = j->failed;
	pthread_mutex_unlock(&j->lock);
	if (failed)
		return EXR_ERR_INCORRECT_CHUNK;
	/* a chunk that compression does not shrink is stored as it is (what readers expect) */
	const void *data = p->packed_buffer;
	uint64_t bytes = p->packed_bytes;
	if (j->comp != EXRIO_NONE && p->compressed_buffer && p->compressed_bytes > 0 &&
	    p->compressed_bytes < p->packed_bytes) {
		data = p->compressed_buffer;
		bytes = p->compressed_bytes;
	}
	exr_result_t rc = exr_write_scanline_chunk(j->ctxt, 0, y, data, bytes);
	pthread_mutex_lock(&j->lock);
	if (rc == EXR_ERR_SUCCESS)
		j->next++;
	else
		j->failed = 1;
	pthread_cond_broadcast(&j->turn);
	pthread_mutex_unlock(&j->lock);
	return rc;
}

static void wjob_fail(struct exr_wjob *j)
{
	pthread_mutex_lock(&j->lock);
	j->failed = 1;
	pthread_cond_broadcast(&j->turn);
	pthread_mutex_unlock(&j->lock);
}

static int channel_index(const char *name, int c)
{
	if (c == 1)
		return 0;
	switch (name[0]) {
	case 'R': return 0;
	case 'G': return 1;
	case 'B': return 2;
	case 'A': return 3;
	}
	return -1;
}

static int exr_chunk(void *ctx, int b, int worker, struct sw_err *err)
{
	struct exr_wjob *j = ctx;
	const struct img *im = j->im;
	exr_chunk_info_t ci;
	exr_result_t rc = exr_write_scanline_chunk_info(j->ctxt, 0, j->y0 + b * j->lines, &ci);
	if (rc != EXR_ERR_SUCCESS) {
		wjob_fail(j);
		return exr_fail(err, j->path, "chunk", rc, j->msg);
	}
	exr_encode_pipeline_t *p = &j->pipe[worker];
	if (!j->started[worker]) {
		rc = exr_encoding_initialize(j->ctxt, 0, &ci, p);
		j->started[worker] = rc == EXR_ERR_SUCCESS;
	} else {
		rc = exr_encoding_update(j->ctxt, 0, &ci, p);
	}
	if (rc != EXR_ERR_SUCCESS) {
		wjob_fail(j);
		return exr_fail(err, j->path, "encoding", rc, j->msg);
	}
	const size_t c = (size_t)im->c, row = (size_t)im->w * c;
	const float *base = (const float *)im->data + (size_t)(ci.start_y - j->y0) * row;
	for (int k = 0; k < p->channel_count; k++) {
		exr_coding_channel_info_t *ch = &p->channels[k];
		int at = channel_index(ch->channel_name, im->c);
		ch->user_bytes_per_element = 4;
		ch->user_data_type = EXR_PIXEL_FLOAT;
		ch->user_pixel_stride = (int32_t)(c * 4);
		ch->user_line_stride = (int32_t)(row * 4);
		ch->encode_from_ptr = (const uint8_t *)(base + at);
	}
	if (p->convert_and_pack_fn == NULL) {
		rc = exr_encoding_choose_default_routines(j->ctxt, 0, p);
		if (rc != EXR_ERR_SUCCESS) {
			wjob_fail(j);
			return exr_fail(err, j->path, "encoding", rc, j->msg);
		}
	}
	/* the pipeline's steps by hand: exr_encoding_run refuses a chunk out of order */
	if (p->packed_alloc_size < ci.unpacked_size) {
		free(p->packed_buffer);
		p->packed_buffer = sw_try_malloc_array(ci.unpacked_size, 1);
		p->packed_alloc_size = p->packed_buffer ? ci.unpacked_size : 0;
		if (!p->packed_buffer) {
			wjob_fail(j);
			return sw_err_set(err, "%s: out of memory", j->path);
		}
	}
	p->packed_bytes = ci.unpacked_size;
	rc = p->convert_and_pack_fn(p);
	if (rc == EXR_ERR_SUCCESS && p->compress_fn)
		rc = p->compress_fn(p);
	if (rc == EXR_ERR_SUCCESS)
		rc = write_in_order(j, p, b, ci.start_y);
	if (rc != EXR_ERR_SUCCESS) {
		wjob_fail(j);
		return exr_fail(err, j->path, "writing", rc, j->msg);
	}
	return 0;
}

int exrio_write(const char *path, const struct img *im, const struct exrio_opts *o,
		struct sw_err *err)
{
	if (im->type != IMG_F32 || (im->c != 1 && im->c != 3 && im->c != 4) || im->w <= 0 || im->h <= 0)
		return sw_err_set(err, "%s: an EXR map needs a float image of 1, 3 or 4 channels", path);
	struct exr_msg msg = { { 0 } };
	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	init.error_handler_fn = on_error;
	init.user_data = &msg;
	struct exr_wjob *j = sw_xcalloc(1, sizeof *j);
	j->im = im;
	j->path = path;
	j->msg = &msg;
	j->comp = o->comp;
	exr_result_t rc = exr_start_write(&j->ctxt, path, EXR_INTERMEDIATE_TEMP_FILE, &init);
	if (rc != EXR_ERR_SUCCESS) {
		free(j);
		return exr_fail(err, path, "creating", rc, &msg);
	}
	static const exr_compression_t comps[] = { EXR_COMPRESSION_NONE, EXR_COMPRESSION_ZIP, EXR_COMPRESSION_PIZ };
	static const char *names1[] = { "Y" }, *names3[] = { "R", "G", "B" }, *names4[] = { "R", "G", "B", "A" };
	const char **names = im->c == 1 ? names1 : im->c == 3 ? names3 : names4;
	int part = 0;
	const char *what = "header";
	rc = exr_add_part(j->ctxt, "swatch", EXR_STORAGE_SCANLINE, &part);
	if (rc == EXR_ERR_SUCCESS)
		rc = exr_initialize_required_attr_simple(j->ctxt, part, im->w, im->h, comps[o->comp]);
	for (int k = 0; k < im->c && rc == EXR_ERR_SUCCESS; k++)
		rc = exr_add_channel(j->ctxt, part, names[k], o->half ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT,
				     EXR_PERCEPTUALLY_LINEAR, 1, 1);
	if (rc == EXR_ERR_SUCCESS && o->comp == EXRIO_ZIP && o->zip_level >= 0)
		rc = exr_set_zip_compression_level(j->ctxt, part, o->zip_level);
	if (rc == EXR_ERR_SUCCESS)
		rc = exr_write_header(j->ctxt);
	int32_t lines = 1;
	if (rc == EXR_ERR_SUCCESS)
		rc = exr_get_scanlines_per_chunk(j->ctxt, part, &lines);
	int ok = rc == EXR_ERR_SUCCESS;
	if (!ok)
		exr_fail(err, path, what, rc, &msg);
	if (ok) {
		j->lines = lines;
		j->chunks = (im->h + lines - 1) / lines;
		pthread_mutex_init(&j->lock, NULL);
		pthread_cond_init(&j->turn, NULL);
		int threads = par_threads(o->threads);
		threads = threads > MAX_WORKERS ? MAX_WORKERS : threads;
		ok = par_for_err(threads, j->chunks, j, exr_chunk, err) == 0;
		for (int w = 0; w < MAX_WORKERS; w++)
			if (j->started[w])
				exr_encoding_destroy(j->ctxt, &j->pipe[w]);
		pthread_cond_destroy(&j->turn);
		pthread_mutex_destroy(&j->lock);
	}
	/* exr_finish writes the chunk table and renames the temporary file: only when every
	 * chunk was written; otherwise the temporary file is removed and path left as it was */
	if (!ok) {
		exr_finish(&j->ctxt);
		free(j);
		return -1;
	}
	/* the old file goes before the new one is renamed over it (as mapio's: ext4 would
	 * otherwise write the new one out at the next journal commit, material.json's fsync);
	 * where it cannot go, exr_finish's rename replaces it or fails and says why */
	(void)unlink(path);
	rc = exr_finish(&j->ctxt);
	free(j);
	if (rc != EXR_ERR_SUCCESS)
		return exr_fail(err, path, "finishing", rc, &msg);
	return 0;
}

/* ---- reading ------------------------------------------------------------------------------- */

int exrio_read(const char *path, struct img *out, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	struct exr_msg msg = { { 0 } };
	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	init.error_handler_fn = on_error;
	init.user_data = &msg;
	exr_context_t ctxt = NULL;
	exr_result_t rc = exr_start_read(&ctxt, path, &init);
	if (rc != EXR_ERR_SUCCESS)
		return exr_fail(err, path, "reading", rc, &msg);
	int ret = -1;
	exr_storage_t st;
	const exr_attr_chlist_t *cl = NULL;
	exr_attr_box2i_t dw;
	int32_t lines = 1;
	if (exr_get_storage(ctxt, 0, &st) != EXR_ERR_SUCCESS || st != EXR_STORAGE_SCANLINE ||
	    exr_get_channels(ctxt, 0, &cl) != EXR_ERR_SUCCESS || exr_get_data_window(ctxt, 0, &dw) != EXR_ERR_SUCCESS ||
	    exr_get_scanlines_per_chunk(ctxt, 0, &lines) != EXR_ERR_SUCCESS) {
		sw_err_set(err, "%s: not a scan-line EXR", path);
		goto done;
	}
	int n = cl->num_channels;
	int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
	if ((n != 1 && n != 3 && n != 4) || w <= 0 || h <= 0) {
		sw_err_set(err, "%s: %d channels of %dx%d: a map has 1, 3 or 4", path, n, w, h);
		goto done;
	}
	for (int k = 0; k < n; k++)
		if (channel_index(cl->entries[k].name.str, n) < 0 || cl->entries[k].x_sampling != 1 ||
		    cl->entries[k].y_sampling != 1) {
			sw_err_set(err, "%s: channel %s is not one of a map's (Y, or R G B A unsampled)", path,
				   cl->entries[k].name.str);
			goto done;
		}
	if (img_alloc(out, w, h, n, IMG_F32, err))
		goto done;
	exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
	int started = 0;
	for (int y = dw.min.y; y <= dw.max.y; y += lines) {
		exr_chunk_info_t ci;
		rc = exr_read_scanline_chunk_info(ctxt, 0, y, &ci);
		if (rc == EXR_ERR_SUCCESS)
			rc = started ? exr_decoding_update(ctxt, 0, &ci, &dec) : exr_decoding_initialize(ctxt, 0, &ci, &dec);
		if (rc != EXR_ERR_SUCCESS) {
			exr_fail(err, path, "reading", rc, &msg);
			break;
		}
		started = 1;
		float *base = (float *)out->data + (size_t)(ci.start_y - dw.min.y) * (size_t)w * (size_t)n;
		for (int k = 0; k < dec.channel_count; k++) {
			exr_coding_channel_info_t *ch = &dec.channels[k];
			ch->user_bytes_per_element = 4;
			ch->user_data_type = EXR_PIXEL_FLOAT;
			ch->user_pixel_stride = 4 * n;
			ch->user_line_stride = 4 * n * w;
			ch->decode_to_ptr = (uint8_t *)(base + channel_index(ch->channel_name, n));
		}
		if (!dec.read_fn)
			rc = exr_decoding_choose_default_routines(ctxt, 0, &dec);
		if (rc == EXR_ERR_SUCCESS)
			rc = exr_decoding_run(ctxt, 0, &dec);
		if (rc != EXR_ERR_SUCCESS) {
			exr_fail(err, path, "decoding", rc, &msg);
			break;
		}
	}
	if (started)
		exr_decoding_destroy(ctxt, &dec);
	if (rc == EXR_ERR_SUCCESS)
		ret = 0;
	else
		img_free(out);
done:
	exr_finish(&ctxt);
	return ret;
}
