/* jobs.c: worker threads and the message queue back to the loop (eventfd). */
#include "jobs.h"

#include <errno.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <time.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/log.h"

struct msg {
	job_msg_fn fn;
	void *ctx;
	json_t *json;
	struct job *ended;    /* non-NULL: this job's thread has returned */
	struct msg *next;
};

struct job {
	struct jobs *owner;
	pthread_t th;
	job_fn run, done;
	void *arg;
};

struct jobs {
	struct loop *loop;
	int efd;
	pthread_mutex_t lock;
	struct msg *head, *tail;
	int running;
};

static void push(struct jobs *j, struct msg *m)
{
	pthread_mutex_lock(&j->lock);
	if (j->tail)
		j->tail->next = m;
	else
		j->head = m;
	j->tail = m;
	pthread_mutex_unlock(&j->lock);
	uint64_t one = 1;
	while (write(j->efd, &one, sizeof one) < 0 && errno == EINTR)
		;
}

static void drain(struct jobs *j)
{
	pthread_mutex_lock(&j->lock);
	struct msg *m = j->head;
	j->head = j->tail = NULL;
	pthread_mutex_unlock(&j->lock);
	while (m) {
		struct msg *next = m->next;
		if (m->ended) {
			pthread_join(m->ended->th, NULL);
			j->running--;
			if (m->ended->done)
				m->ended->done(m->ended->arg);
			free(m->ended);
		} else {
			m->fn(m->ctx, m->json);
		}
		free(m);
		m = next;
	}
}

static void on_event(struct loop *l, int fd, uint32_t events, void *user)
{
	(void)l;
	(void)events;
	uint64_t v;
	while (read(fd, &v, sizeof v) < 0 && errno == EINTR)
		;
	drain(user);
}

struct jobs *jobs_new(struct loop *l, struct sw_err *err)
{
	int efd = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
	if (efd < 0) {
		sw_err_errno(err, "eventfd");
		return NULL;
	}
	struct jobs *j = SW_NEW(struct jobs);
	j->loop = l;
	j->efd = efd;
	pthread_mutex_init(&j->lock, NULL);
	if (loop_add(l, efd, EPOLLIN, on_event, j, err)) {
		close(efd);
		free(j);
		return NULL;
	}
	return j;
}

void jobs_free(struct jobs *j)
{
	if (!j)
		return;
	while (j->running > 0) {
		/* Wait for the remaining threads' end messages. */
		uint64_t v;
		struct timespec ts = { 0, 10000000 };
		nanosleep(&ts, NULL);
		if (read(j->efd, &v, sizeof v) < 0 && errno != EAGAIN && errno != EINTR)
			break;
		drain(j);
	}
	drain(j);
	loop_del(j->loop, j->efd);
	close(j->efd);
	pthread_mutex_destroy(&j->lock);
	free(j);
}

static void *thread_main(void *arg)
{
	struct job *job = arg;
	job->run(job->arg);
	struct msg *m = SW_NEW(struct msg);
	m->ended = job;
	push(job->owner, m);
	return NULL;
}

int jobs_start(struct jobs *j, job_fn run, job_fn done, void *arg, struct sw_err *err)
{
	struct job *job = SW_NEW(struct job);
	job->owner = j;
	job->run = run;
	job->done = done;
	job->arg = arg;
	int rc = pthread_create(&job->th, NULL, thread_main, job);
	if (rc) {
		free(job);
		errno = rc;
		return sw_err_errno(err, "starting a worker thread");
	}
	j->running++;
	return 0;
}

void jobs_post(struct jobs *j, job_msg_fn fn, void *ctx, json_t *msg)
{
	struct msg *m = SW_NEW(struct msg);
	m->fn = fn;
	m->ctx = ctx;
	m->json = msg;
	push(j, m);
}

int jobs_running(const struct jobs *j)
{
	return j->running;
}
