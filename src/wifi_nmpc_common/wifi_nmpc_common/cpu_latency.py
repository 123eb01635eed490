"""A PM QoS request for the CPUs' wake-up latency (pure; ``/dev/cpu_dma_latency``).

While a process holds the request (the open file), the kernel keeps every CPU out of
idle states slower to leave than ``latency_us``; with 0 an idle CPU polls instead of
halting, as ``cyclictest`` and real-time control setups ask. On this project's
machine (a VM whose idle driver is ``haltpoll`` with ``guest_halt_poll_ns=0``) an idle
vCPU halts at once, and the code and data of a ~0.1 ms solve after a few ms of idle
come back cold: the compiled RTI tick alone takes 2.4x its back-to-back time after 3 ms
slept, 1.15x with the request held (docs/performance.md). The request is system-wide
and costs the idle CPUs' power; it needs write access to the device (root, or a udev
rule), and where that is missing nothing is requested (the caller says so).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager

CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
CPU_LATENCY_RANGE = (-1, 2_000_000_000)  # [us]; -1: no request (the kernel's own limit above)


def request_cpu_latency(latency_us: int, device: str = CPU_LATENCY_DEVICE) -> int | None:
    """Hold a request of ``latency_us`` [us] (>= 0); the file descriptor that holds it
    (close it to drop the request), or None where it cannot be made (no such device,
    not permitted)."""
    try:
        handle = os.open(device, os.O_WRONLY)
    except OSError:
        return None
    try:
        os.write(handle, struct.pack("i", latency_us))
    except OSError:
        os.close(handle)
        return None
    return handle


@contextmanager
def held_cpu_latency(latency_us: int, device: str = CPU_LATENCY_DEVICE) -> Iterator[bool]:
    """The request held for the ``with`` block (``latency_us`` -1: none); yields whether
    a request is in force."""
    handle = request_cpu_latency(latency_us, device) if latency_us >= 0 else None
    try:
        yield handle is not None
    finally:
        if handle is not None:
            os.close(handle)
