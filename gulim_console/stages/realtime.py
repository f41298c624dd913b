"""Real-time CPU scheduling for the control-loop processes (engine, bridge).

On a machine shared with other work (the console, browsers, a recorder), a 250 Hz loop at
normal priority waits behind whatever else is runnable: its cycles slip and are missed.
Under ``SCHED_FIFO`` it runs as soon as it wakes, ahead of every normal process, as
ros2_control's control thread does. The loop sleeps most of each cycle (the engine uses
about a quarter of a core), and the kernel's real-time throttling keeps 5 % of every
second for normal processes whatever happens.

Call :func:`enter` before the Zenoh session opens: threads inherit the policy of the thread
that creates them, so Zenoh's own I/O threads, which deliver the capture frames, run at the
same priority. Threads that exist already (numpy's BLAS pool) are switched one by one.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

from gulim_console.errors import ConfigError

MAX_PRIORITY = 98
"""Highest priority accepted (99 is left to the kernel's own watchdog threads)."""


def permitted(priority: int) -> bool:
    """Whether this process may switch to ``SCHED_FIFO`` at ``priority`` (root,
    ``CAP_SYS_NICE`` or an ``rtprio`` limit of at least ``priority``)."""
    if os.geteuid() == 0:
        return True
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return soft == resource.RLIM_INFINITY or soft >= priority


def enter(priority: int) -> None:
    """Run this process, its threads and every thread it creates later under ``SCHED_FIFO``.

    Args:
        priority: 1..98; 0 leaves the scheduling as it is.

    Raises:
        ConfigError: on a priority out of range, or when the system does not allow it.
    """
    if priority == 0:
        return
    if not 1 <= priority <= MAX_PRIORITY:
        raise ConfigError(
            f"real-time priority must be 0 (off) or 1..{MAX_PRIORITY}, not {priority}"
        )
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        for task in Path("/proc/self/task").iterdir():
            os.sched_setscheduler(int(task.name), os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise ConfigError(
            f"cannot run at real-time priority {priority}: not permitted. Run as root, grant "
            "CAP_SYS_NICE (setcap cap_sys_nice+ep on the Python binary), or allow it in "
            "/etc/security/limits.conf (@gulim - rtprio 50); or pass --rt-priority 0"
        ) from None
    except OSError as exc:  # e.g. a container without real-time CPU time (EPERM/EINVAL)
        raise ConfigError(f"cannot run at real-time priority {priority}: {exc}") from None
