"""Threads: the measured tasks of each workerpool phase placed on N cores, as the pool does.

The pool's workers take the tasks in order, each free worker the next one; a frame's critical
path is its serial part plus each phase's longest worker.
"""

from __future__ import annotations

import heapq
from typing import Sequence

from .driver import Segment

def schedule_phase(tasks: Sequence[int], workers: int) -> list[int]:
    """Per-worker instructions when ``workers`` take ``tasks`` in order, each free one taking the next.

    This is how libapriltag's workerpool hands out tasks: a shared queue, read in order by
    whichever worker is idle. Ties go to the lowest-numbered worker.
    """
    loads = [0] * workers
    free = [(0, w) for w in range(workers)]
    for n in tasks:
        t, w = heapq.heappop(free)
        loads[w] += n
        heapq.heappush(free, (t + n, w))
    return loads


def split_threads(segment: Segment, nthreads: int, cores: int) -> tuple[list[int], int]:
    """Instructions per thread and on the critical path of one frame.

    Returns ``(per_thread, critical)``: ``per_thread[0]`` is the calling thread (the work
    outside the workerpool); with ``nthreads > 1``, ``per_thread[1:]`` are the pool's
    ``nthreads`` workers. ``critical`` is the serial part plus each phase's longest worker,
    with at most ``cores`` workers running at once.
    """
    total = segment.total
    if nthreads <= 1:
        return [total], total
    in_tasks = sum(sum(p) for p in segment.phases)
    serial = total - in_tasks
    loads = [0] * nthreads
    critical = serial
    for phase in segment.phases:
        for w, n in enumerate(schedule_phase(phase, nthreads)):
            loads[w] += n
        critical += max(schedule_phase(phase, min(nthreads, cores)), default=0)
    return [serial, *loads], critical
