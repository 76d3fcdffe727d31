/* stack.c: the library's own stack for its recursive passes.
 *
 * The parser, checker, lowering, emitter and interpreter recurse as deep
 * as the program nests (bounded by the parser's nesting limit, but deeper
 * than a caller's thread may allow: a 2 MB thread, or a 1,000-term sum).
 * dpp_compile and the interpreter's runs therefore work on a thread the
 * library starts with RUNTIME_STACK_BYTES of stack (address space; only
 * what is touched is memory) and joins at once, so the caller's stack is
 * never what runs out.
 */
#include "runtime.h"

#include <errno.h>
#include <pthread.h>
#include <time.h>

typedef struct {
    void (*fn)(void *);
    void *arg;
} StackJob;

static void *stack_job(void *p)
{
    StackJob *job = p;
    job->fn(job->arg);
    return NULL;
}

bool runtime_on_stack(void (*fn)(void *), void *arg)
{
    StackJob job = {fn, arg};
    pthread_attr_t attr;
    if (pthread_attr_init(&attr) != 0)
        return false;
    bool started = false;
    if (pthread_attr_setstacksize(&attr, RUNTIME_STACK_BYTES) == 0) {
        pthread_t thread;
        /* a loaded machine may refuse a thread for a moment: try again a
         * few times, 1, 2, 4 ... ms apart */
        for (int attempt = 0; attempt < 6 && !started; attempt++) {
            int r = pthread_create(&thread, &attr, stack_job, &job);
            started = r == 0;
            if (r != EAGAIN)
                break;
            nanosleep(&(struct timespec){0, 1000000L << attempt}, NULL);
        }
        if (started)
            pthread_join(thread, NULL);
    }
    pthread_attr_destroy(&attr);
    return started;
}
