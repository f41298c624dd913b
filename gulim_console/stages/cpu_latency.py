"""Keep the CPUs awake between cycles (Linux PM QoS, ``/dev/cpu_dma_latency``).

A 250 Hz loop sleeps most of each 4 ms cycle, and an idle CPU drops into an idle state it
takes time to leave: a deep C-state on bare metal, or on a virtual machine (``haltpoll``)
the vCPU handed back to the hypervisor. The wake-up is late, and the work after it runs on
cold caches: on the 2-core VM this was measured on, one frame's work took 0.50-0.70 ms
after a 3 ms sleep (p50 of 1,500) against 0.44-0.45 ms with the CPUs kept awake
(``gulim bench engine --sleep-ms 3 [--cpu-latency-us 0]``).

Writing a latency bound in µs to ``/dev/cpu_dma_latency`` and keeping the file open asks
the kernel to use only idle states that wake within it (0: poll, never sleep); the request
holds for every CPU of the machine and ends when the file is closed, which the kernel does
when the process exits, however it exits. It costs power (idle CPUs spin), and on a VM
the host sees those vCPUs busy. It is what ``cyclictest`` does while it measures; a
dedicated control host gets the same from its firmware settings or the kernel command
line (``processor.max_cstate=1 intel_idle.max_cstate=0``, or ``idle=poll``).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

from gulim_console.errors import ConfigError

DEVICE = Path("/dev/cpu_dma_latency")


def current_us(device: Path = DEVICE) -> int:
    """The machine's current bound [µs] (2,000,000,000: no request holds)."""
    return int(struct.unpack("<i", device.read_bytes()[:4])[0])


class CpuLatency:
    """A held request: no CPU idles in a state slower to leave than ``max_us``.

    Args:
        max_us: the bound [µs], >= 0 (0: CPUs poll when idle).
        device: the PM QoS device (tests pass another path).

    Raises:
        ConfigError: a negative bound, or the device missing or not writable (it is root's
            unless a udev rule gives it to the stage's user).
    """

    def __init__(self, max_us: int, device: Path = DEVICE) -> None:
        if max_us < 0:
            raise ConfigError(f"--cpu-latency-us must be 0 or more, not {max_us}")
        self.max_us = max_us
        try:
            self._fd: int | None = os.open(device, os.O_WRONLY)
            os.write(self._fd, struct.pack("<i", max_us))
        except FileNotFoundError:
            raise ConfigError(
                f"--cpu-latency-us: {device} does not exist (not Linux, or a container "
                "without it); leave the option out"
            ) from None
        except PermissionError:
            raise ConfigError(
                f"--cpu-latency-us: {device} is not writable by this user. Run as root, or "
                'add a udev rule: KERNEL=="cpu_dma_latency", GROUP="gulim", MODE="0660"; '
                "or leave the option out"
            ) from None

    def release(self) -> None:
        """End the request (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CpuLatency:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
