/* Markers the counting plugin recognises by address (see armcost_plugin.c).
 *
 * Each is a real, separate, never-inlined function, so the driver's call to it starts a
 * translation block at a fixed address (the driver is linked -static -no-pie). The plugin is
 * told those addresses on its command line; nothing is passed through registers, because the
 * QEMU 7.2 plugin interface cannot read guest registers.
 */
#ifndef ARMCOST_MARKERS_H
#define ARMCOST_MARKERS_H

#include <stddef.h>

void armcost_segment_begin(void);  /* a counted segment starts: detector set-up or one frame */
void armcost_segment_end(void);
void armcost_task_begin(void);     /* one workerpool task (tasks build only) */
void armcost_task_end(void);
void armcost_phase_end(void);      /* one workerpool_run finished: its tasks ran in parallel */

/* Heap accounting kept by armcost_alloc.c (linked with --wrap=malloc,...). */
extern size_t armcost_heap_now;
extern size_t armcost_heap_peak;
extern size_t armcost_heap_cap;    /* allocations beyond this fail with ENOMEM, as on the camera */

#endif
