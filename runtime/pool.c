/* pool.c: a fixed pool of worker threads for parallel loops.
 *
 * pool_for hands out loop indices from a shared counter; the caller works
 * too, so a pool of zero workers runs everything on the calling thread.
 * Chunk boundaries are decided by the caller, not by which thread runs
 * them, so results never depend on scheduling.
 */
#include "runtime.h"

#include <pthread.h>
#include <stdlib.h>

struct Pool {
    int nthreads;
    pthread_t *threads;
    pthread_mutex_t lock;
    pthread_cond_t work, done;
    uint64_t generation;
    bool quit;
    /* the current job */
    void (*fn)(void *, int64_t);
    void *ctx;
    int64_t count;
    int64_t next;    /* atomically incremented */
    int busy;        /* workers still in the job */
};

static void drain(Pool *p, void (*fn)(void *, int64_t), void *ctx, int64_t count)
{
    for (;;) {
        int64_t i = __atomic_fetch_add(&p->next, 1, __ATOMIC_RELAXED);
        if (i >= count)
            return;
        fn(ctx, i);
    }
}

/* Spins for about SPIN iterations watching *word change from seen before
 * the caller falls back to sleeping: a loop of short kernels then costs
 * no futex wake-ups. */
#define SPIN 4000

static void *worker(void *arg)
{
    Pool *p = arg;
    uint64_t seen = 0;
    pthread_mutex_lock(&p->lock);
    for (;;) {
        if (!p->quit && p->generation == seen) {
            pthread_mutex_unlock(&p->lock);
            for (int i = 0; i < SPIN && __atomic_load_n(&p->generation, __ATOMIC_ACQUIRE) == seen &&
                            !__atomic_load_n(&p->quit, __ATOMIC_ACQUIRE); i++)
                __builtin_ia32_pause();
            pthread_mutex_lock(&p->lock);
        }
        while (!p->quit && p->generation == seen)
            pthread_cond_wait(&p->work, &p->lock);
        if (p->quit)
            break;
        seen = p->generation;
        void (*fn)(void *, int64_t) = p->fn;
        void *ctx = p->ctx;
        int64_t count = p->count;
        pthread_mutex_unlock(&p->lock);
        drain(p, fn, ctx, count);
        pthread_mutex_lock(&p->lock);
        if (__atomic_sub_fetch(&p->busy, 1, __ATOMIC_RELEASE) == 0)
            pthread_cond_signal(&p->done);
    }
    pthread_mutex_unlock(&p->lock);
    return NULL;
}

Pool *pool_new(int threads)
{
    Pool *p = calloc(1, sizeof *p);
    if (!p)
        return NULL;
    pthread_mutex_init(&p->lock, NULL);
    pthread_cond_init(&p->work, NULL);
    pthread_cond_init(&p->done, NULL);
    p->threads = calloc((size_t)(threads > 0 ? threads : 1), sizeof(pthread_t));
    if (!p->threads) {
        free(p);
        return NULL;
    }
    for (int i = 0; i < threads; i++) {
        /* kernels keep per-element loops and locals on the stack */
        pthread_attr_t attr;
        pthread_attr_init(&attr);
        pthread_attr_setstacksize(&attr, 64u << 20);
        if (pthread_create(&p->threads[i], &attr, worker, p) != 0) {
            pthread_attr_destroy(&attr);
            break;
        }
        pthread_attr_destroy(&attr);
        p->nthreads++;
    }
    return p;
}

void pool_free(Pool *p)
{
    if (!p)
        return;
    pthread_mutex_lock(&p->lock);
    __atomic_store_n(&p->quit, true, __ATOMIC_RELEASE);
    pthread_cond_broadcast(&p->work);
    pthread_mutex_unlock(&p->lock);
    for (int i = 0; i < p->nthreads; i++)
        pthread_join(p->threads[i], NULL);
    pthread_mutex_destroy(&p->lock);
    pthread_cond_destroy(&p->work);
    pthread_cond_destroy(&p->done);
    free(p->threads);
    free(p);
}

int pool_size(const Pool *p) { return p->nthreads + 1; }

void pool_for(Pool *p, int64_t count, void (*fn)(void *, int64_t), void *ctx)
{
    if (count <= 0)
        return;
    if (count == 1 || p->nthreads == 0) {
        for (int64_t i = 0; i < count; i++)
            fn(ctx, i);
        return;
    }
    pthread_mutex_lock(&p->lock);
    p->fn = fn;
    p->ctx = ctx;
    p->count = count;
    __atomic_store_n(&p->next, 0, __ATOMIC_RELAXED);
    p->busy = p->nthreads;
    __atomic_store_n(&p->generation, p->generation + 1, __ATOMIC_RELEASE);
    pthread_cond_broadcast(&p->work);
    pthread_mutex_unlock(&p->lock);
    drain(p, fn, ctx, count);
    for (int i = 0; i < SPIN && __atomic_load_n(&p->busy, __ATOMIC_ACQUIRE) > 0; i++)
        __builtin_ia32_pause();
    pthread_mutex_lock(&p->lock);
    while (p->busy > 0)
        pthread_cond_wait(&p->done, &p->lock);
    pthread_mutex_unlock(&p->lock);
}
