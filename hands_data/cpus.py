"""How many threads a step may start: the CPUs this process may use that the machine's
1-minute load average leaves idle.

Threads pay only where a CPU would otherwise wait. On a busy machine (``convert`` with a
worker per core, or other work) a step split over threads costs more CPU (the hand-offs, the
joins) and gains no time, so the readers (the BVH bulk parse, the FBX inflate pool) and the
take assembly (its actors read and their FK) ask here first and run in one thread when
nothing is idle. The choice changes how a result is computed, never what it is.
"""

from __future__ import annotations

import os


def idle_cpus(limit: int | None = None) -> int:
    """CPUs usable by this process that the load average leaves idle: at least 1, at most
    ``limit`` (when given) and the CPUs the process may run on."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    try:
        idle = n - os.getloadavg()[0]
    except (AttributeError, OSError):  # no load average (Windows)
        idle = float(n)
    return max(1, min(n, limit if limit is not None else n, round(idle)))
