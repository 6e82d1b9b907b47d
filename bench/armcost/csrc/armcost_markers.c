/* Marker bodies. Each writes a different value to a volatile, and noipa keeps GCC from
 * folding identical functions into one address or dropping the calls. */
#include "armcost_markers.h"

volatile int armcost_last_marker;

__attribute__((noipa)) void armcost_segment_begin(void) { armcost_last_marker = 1; }
__attribute__((noipa)) void armcost_segment_end(void) { armcost_last_marker = 2; }
__attribute__((noipa)) void armcost_task_begin(void) { armcost_last_marker = 3; }
__attribute__((noipa)) void armcost_task_end(void) { armcost_last_marker = 4; }
__attribute__((noipa)) void armcost_phase_end(void) { armcost_last_marker = 5; }
