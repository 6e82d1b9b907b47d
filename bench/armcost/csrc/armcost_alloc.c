/* Heap high-water mark of the driver, and a hard cap standing in for the camera's RAM.
 *
 * Linked with -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free, so every
 * allocation the detector makes (the decode table included) passes through here. Sizes are
 * what the allocator really reserves (malloc_usable_size). The cap matters because qemu-user
 * ignores a guest's RLIMIT_AS: without it a table of several hundred megabytes would be
 * allocated on the host instead of failing as it does on a 256 MB camera.
 */
#include <errno.h>
#include <malloc.h>
#include <stdint.h>
#include <stdlib.h>

#include "armcost_markers.h"

size_t armcost_heap_now;
size_t armcost_heap_peak;
size_t armcost_heap_cap = SIZE_MAX;

void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t size);
void *__real_realloc(void *p, size_t n);
void __real_free(void *p);

static int over_cap(size_t n)
{
    return n > armcost_heap_cap || armcost_heap_now > armcost_heap_cap - n;
}

static void account_add(void *p)
{
    if (p == NULL)
        return;
    armcost_heap_now += malloc_usable_size(p);
    if (armcost_heap_now > armcost_heap_peak)
        armcost_heap_peak = armcost_heap_now;
}

static void account_remove(void *p)
{
    if (p == NULL)
        return;
    size_t n = malloc_usable_size(p);
    /* blocks allocated inside libc (not wrapped) may be freed by the detector */
    armcost_heap_now = n > armcost_heap_now ? 0 : armcost_heap_now - n;
}

void *__wrap_malloc(size_t n)
{
    if (over_cap(n)) {
        errno = ENOMEM;
        return NULL;
    }
    void *p = __real_malloc(n);
    account_add(p);
    return p;
}

void *__wrap_calloc(size_t n, size_t size)
{
    if (size != 0 && n > SIZE_MAX / size) {
        errno = ENOMEM;
        return NULL;
    }
    if (over_cap(n * size)) {
        errno = ENOMEM;
        return NULL;
    }
    void *p = __real_calloc(n, size);
    account_add(p);
    return p;
}

void *__wrap_realloc(void *old, size_t n)
{
    size_t old_n = old ? malloc_usable_size(old) : 0;
    if (n > old_n && over_cap(n - old_n)) {
        errno = ENOMEM;
        return NULL;
    }
    account_remove(old);
    void *p = __real_realloc(old, n);
    if (p == NULL && old != NULL && n != 0) {
        account_add(old);   /* realloc failed: the old block is still ours */
        return NULL;
    }
    account_add(p);
    return p;
}

void __wrap_free(void *p)
{
    account_remove(p);
    __real_free(p);
}
