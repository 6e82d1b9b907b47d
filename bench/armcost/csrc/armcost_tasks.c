/* A workerpool with AprilTag's interface (common/workerpool.h) that runs each task in the
 * calling thread, in the order added, between task markers.
 *
 * The detector splits its work into tasks according to td->nthreads (about ten tasks per
 * thread); this pool reports that nthreads, so the split is the library's own, but runs the
 * tasks one after another. Every task's instruction count is then exact and repeatable, and
 * the cost model (armcost.py) places the measured tasks on nthreads cores the way the real
 * pool's workers take them: in order, each free worker taking the next task. A real threaded
 * run gives counts that change with the host's scheduling (mutex retries, which worker gets
 * which task), so it serves as a cross-check only.
 */
#include <stdlib.h>
#include <unistd.h>

#include "common/workerpool.h"
#include "common/zarray.h"
#include "armcost_markers.h"

struct workerpool {
    int nthreads;
    zarray_t *tasks;
};

struct task {
    void (*f)(void *p);
    void *p;
};

workerpool_t *workerpool_create(int nthreads)
{
    workerpool_t *wp = calloc(1, sizeof(workerpool_t));
    if (wp == NULL)
        return NULL;
    wp->nthreads = nthreads;
    wp->tasks = zarray_create(sizeof(struct task));
    return wp;
}

void workerpool_destroy(workerpool_t *wp)
{
    if (wp == NULL)
        return;
    zarray_destroy(wp->tasks);
    free(wp);
}

int workerpool_get_nthreads(workerpool_t *wp)
{
    return wp->nthreads;
}

int workerpool_get_nprocs(void)
{
    return sysconf(_SC_NPROCESSORS_ONLN);
}

void workerpool_add_task(workerpool_t *wp, void (*f)(void *p), void *p)
{
    struct task t = { f, p };
    zarray_add(wp->tasks, &t);
}

void workerpool_run_single(workerpool_t *wp)
{
    for (int i = 0; i < zarray_size(wp->tasks); i++) {
        struct task *task;
        zarray_get_volatile(wp->tasks, i, &task);
        armcost_task_begin();
        task->f(task->p);
        armcost_task_end();
    }
    zarray_clear(wp->tasks);
    armcost_phase_end();
}

void workerpool_run(workerpool_t *wp)
{
    workerpool_run_single(wp);
}
