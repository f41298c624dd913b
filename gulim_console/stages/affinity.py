"""CPU affinity for a stage process: keep the engine on a core of its own.

A 250 Hz loop that shares its cores with other busy processes is moved between them and
finds its caches cold after every 4 ms sleep; on a core of its own it does the same work
in less CPU time and with a shorter tail (``gulim bench latency --isolate-engine``, README,
End-to-end latency). In the ward the engine host gives it one: ``gulim engine --cpus 3``,
or ``CPUAffinity=3`` in its systemd unit, with the other processes kept off that core
(``isolcpus`` or their own ``CPUAffinity``).

Call :func:`pin` before the Zenoh session opens: threads inherit the affinity of the thread
that creates them. Threads that exist already (numpy's BLAS pool) are moved one by one.
"""

from __future__ import annotations

import os
from pathlib import Path

from gulim_console.errors import ConfigError


def parse_cpus(text: str) -> frozenset[int]:
    """CPUs from ``"3"``, ``"2,3"`` or ``"0-1,3"`` (the ``taskset -c`` list form).

    Raises:
        ConfigError: on an empty list, a malformed item or a CPU this machine does not have.
    """
    cpus: set[int] = set()
    n = os.cpu_count() or 1
    for item in text.split(","):
        item = item.strip()
        lo, sep, hi = item.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ConfigError(f"CPU list {text!r}: {item!r} is not a CPU or a range") from None
        if a < 0 or b < a:
            raise ConfigError(f"CPU list {text!r}: {item!r} is not a CPU or a range")
        cpus.update(range(a, b + 1))
    if not cpus:
        raise ConfigError(f"CPU list {text!r} names no CPU")
    missing = sorted(c for c in cpus if c >= n)
    if missing:
        raise ConfigError(f"CPU list {text!r}: this machine has CPUs 0-{n - 1}, not {missing}")
    return frozenset(cpus)


def pin(cpus: frozenset[int]) -> None:
    """Run this process, its threads and every thread it creates later on ``cpus`` only.

    Raises:
        ConfigError: when the system refuses (a container's cpuset without those CPUs).
    """
    try:
        os.sched_setaffinity(0, cpus)
        for task in Path("/proc/self/task").iterdir():
            os.sched_setaffinity(int(task.name), cpus)
    except OSError as exc:
        raise ConfigError(f"cannot run on CPUs {sorted(cpus)}: {exc.strerror}") from None
