/* stream.c: the frame stack filled on a thread of its own as frames arrive. */
#include "pipeline/stream.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "base/alloc.h"
#include "solve/photometric.h"

/* An item's k that is no frame: allocate the outputs (a frame decoded on another thread gave
 * their size). */
#define ITEM_OUTPUTS (-1000)

struct item {
	struct item *next;
	int k;
	char path[PATH_MAX];
	char name[64];
	struct img im;       /* decoded by the caller, or empty */
	struct img_meta meta;/* what its decode told (raw) */
};

struct ps_stream {
	struct ps_frames f;
	struct img out[3];   /* normal, albedo, confidence, faulted in */
	pthread_t thread;
	pthread_mutex_t lock;
	pthread_cond_t cond;
	struct item *head, *tail;
	int busy;            /* the thread is working on an item */
	int stop;
	int failed;
	struct sw_err err;   /* the first failure */
	int outputs_asked;   /* ps_stream_decode queued the outputs' allocation */
	int raw_half;        /* RAW files read from their path are developed at half size */
};

static void fail(struct ps_stream *s, const struct sw_err *e)
{
	pthread_mutex_lock(&s->lock);
	if (!s->failed)
		s->err = *e;
	s->failed = 1;
	pthread_mutex_unlock(&s->lock);
}

static void *run(void *arg)
{
	struct ps_stream *s = arg;
	struct img_reader r = { 0 };
	r.raw_half = s->raw_half;
	for (;;) {
		pthread_mutex_lock(&s->lock);
		while (!s->head && !s->stop)
			pthread_cond_wait(&s->cond, &s->lock);
		if (s->stop) {
			pthread_mutex_unlock(&s->lock);
			break;
		}
		struct item *it = s->head;
		s->head = it->next;
		if (!s->head)
			s->tail = NULL;
		s->busy = 1;
		int skip = s->failed;
		pthread_mutex_unlock(&s->lock);

		struct sw_err e = { { 0 }, 0 };
		int rc = 0;
		if (skip || it->k == ITEM_OUTPUTS)
			;
		else if (it->im.data)
			rc = frames_add_image(&s->f, it->k, &it->im, 0, &it->meta, it->name, &e);
		else
			rc = frames_add(&s->f, &r, it->k, it->path, it->name, &e);
		img_free(&it->im);
		free(it);
		/* the outputs, once the first frame gave the size: their page faults happen
		 * here, during the capture, not in the solve */
		if (rc == 0 && !skip && !s->out[0].data && s->f.w > 0) {
			/* (the first file's bytes go first: the stack, the outputs and one file's
			 * bytes would be the peak) */
			img_reader_free(&r);
			r.raw_half = s->raw_half;
			if (ps_outputs_alloc(s->f.w, s->f.h, &s->out[0], &s->out[1], &s->out[2], 1, &e))
				rc = -1;
		}
		/* from then on, a file's bytes go into the albedo map, which nothing writes
		 * before the solve: the peak is the stack and the outputs */
		if (s->out[1].data && !r.file) {
			r.file = s->out[1].data;
			r.cap = img_bytes(&s->out[1]);
			r.lent = 1;
		}
		if (rc)
			fail(s, &e);
		/* the last frame in: the decoding buffers go before the solve needs the memory */
		if (frames_complete(&s->f, s->f.dark_slot >= 0)) {
			img_reader_free(&r);
			r.raw_half = s->raw_half;
		}
		pthread_mutex_lock(&s->lock);
		s->busy = 0;
		pthread_cond_broadcast(&s->cond);
		pthread_mutex_unlock(&s->lock);
	}
	img_reader_free(&r);
	return NULL;
}

struct ps_stream *ps_stream_new(int n, int with_dark, int srgb, double saturation, int raw_half, struct sw_err *err)
{
	struct ps_stream *s = SW_NEW(struct ps_stream);
	if (frames_begin(&s->f, n, with_dark, srgb, saturation, err)) {
		free(s);
		return NULL;
	}
	s->raw_half = raw_half;
	pthread_mutex_init(&s->lock, NULL);
	pthread_cond_init(&s->cond, NULL);
	if (pthread_create(&s->thread, NULL, run, s)) {
		sw_err_set(err, "cannot start the frame decoding thread");
		pthread_mutex_destroy(&s->lock);
		pthread_cond_destroy(&s->cond);
		frames_free(&s->f);
		free(s);
		return NULL;
	}
	return s;
}

static void enqueue(struct ps_stream *s, struct item *it)
{
	pthread_mutex_lock(&s->lock);
	if (s->tail)
		s->tail->next = it;
	else
		s->head = it;
	s->tail = it;
	pthread_cond_broadcast(&s->cond);
	pthread_mutex_unlock(&s->lock);
}

void ps_stream_add_image(struct ps_stream *s, int k, const char *path, const char *name, struct img *decoded,
			 const struct img_meta *meta)
{
	struct item *it = SW_NEW(struct item);
	it->k = k;
	snprintf(it->path, sizeof it->path, "%s", path);
	snprintf(it->name, sizeof it->name, "%s", name);
	if (decoded) {
		it->im = *decoded;
		memset(decoded, 0, sizeof *decoded);
		if (meta)
			it->meta = *meta;
	}
	enqueue(s, it);
}

void ps_stream_add(struct ps_stream *s, int k, const char *path, const char *name, struct img *decoded)
{
	ps_stream_add_image(s, k, path, name, decoded, NULL);
}

int ps_stream_decode(struct ps_stream *s, int k, struct sw_flow *bytes, const char *name, frames_observer obs,
		     void *ctx, struct sw_err *err)
{
	int rc = frames_add_arriving(&s->f, k, bytes, name, obs, ctx, err);
	if (rc) {
		fail(s, err);
		return rc;
	}
	pthread_mutex_lock(&s->lock);
	int first = !s->outputs_asked;
	s->outputs_asked = 1;
	pthread_mutex_unlock(&s->lock);
	if (first) { /* the outputs, on the stream's thread */
		struct item *it = SW_NEW(struct item);
		it->k = ITEM_OUTPUTS;
		enqueue(s, it);
	}
	return 0;
}

void ps_stream_wait(struct ps_stream *s)
{
	pthread_mutex_lock(&s->lock);
	while ((s->head || s->busy) && !s->failed)
		pthread_cond_wait(&s->cond, &s->lock);
	pthread_mutex_unlock(&s->lock);
}

int ps_stream_finish(struct ps_stream *s, struct solve_prepared *out, struct sw_err *err)
{
	memset(out, 0, sizeof *out);
	ps_stream_wait(s);
	pthread_mutex_lock(&s->lock);
	int failed = s->failed;
	if (failed)
		*err = s->err;
	pthread_mutex_unlock(&s->lock);
	if (failed)
		return -1;
	if (!frames_complete(&s->f, s->f.dark_slot >= 0))
		return sw_err_set(err, "not every frame of the %d lights%s was handed to the stream", s->f.n,
				  s->f.dark_slot >= 0 ? " and the dark frame" : "");
	if (frames_end(&s->f, NULL, err))
		return -1;
	out->f = s->f;
	out->normal = s->out[0];
	out->albedo = s->out[1];
	out->conf = s->out[2];
	/* the stack (its unlocked mutex too) is the caller's now */
	memset(&s->f, 0, sizeof s->f);
	memset(s->out, 0, sizeof s->out);
	return 0;
}

void ps_stream_free(struct ps_stream *s)
{
	if (!s)
		return;
	pthread_mutex_lock(&s->lock);
	s->stop = 1;
	pthread_cond_broadcast(&s->cond);
	pthread_mutex_unlock(&s->lock);
	pthread_join(s->thread, NULL);
	for (struct item *it = s->head, *nx; it; it = nx) {
		nx = it->next;
		img_free(&it->im);
		free(it);
	}
	pthread_mutex_destroy(&s->lock);
	pthread_cond_destroy(&s->cond);
	frames_free(&s->f);
	for (int i = 0; i < 3; i++)
		img_free(&s->out[i]);
	free(s);
}

void solve_prepared_free(struct solve_prepared *p)
{
	if (!p)
		return;
	frames_free(&p->f);
	img_free(&p->normal);
	img_free(&p->albedo);
	img_free(&p->conf);
}
