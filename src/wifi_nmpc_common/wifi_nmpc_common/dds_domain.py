"""Who is on a DDS domain of this host, without joining it (Linux ``/proc``, no rclpy).

A Fast DDS participant of domain ``d`` binds UDP ports in
``[7400 + 250 d, 7400 + 250 (d + 1))`` (the RTPS well-known port mapping: port
base 7400, domain gain 250; multicast and unicast metatraffic and user
traffic of every participant id). A run owns its domain: the orchestrator picks
a domain nobody uses, holds a lock file on it (two orchestrators started at
the same moment pick different domains), and watches for sockets on the
domain's ports that belong to no process of the run (a foreign node joined).

Sockets that send bind ephemeral ports (``ip_local_port_range``, usually from
32768), which overlap the ports of domains above ~100: there a socket on a
domain port may be anyone's sender, so only domains below the ephemeral range
are watched (:func:`watchable`), and a free domain is picked among them.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from wifi_nmpc_common.errors import WifiNmpcError

PORT_BASE, DOMAIN_GAIN = 7400, 250  # RTPS port mapping (DDSI-RTPS 2.x, section 9.6.1.1)
DOMAIN_MAX = 232  # the largest domain id whose ports fit below 65535 on Linux
_PROC_UDP = (Path("/proc/net/udp"), Path("/proc/net/udp6"))


class DomainError(WifiNmpcError):
    """A ROS domain is in use by others, or no free one was found."""


def domain_ports(domain: int) -> range:
    """The UDP ports the participants of ``domain`` bind."""
    low = PORT_BASE + DOMAIN_GAIN * domain
    return range(low, low + DOMAIN_GAIN)


def ephemeral_floor() -> int:
    """The lowest ephemeral port of this host (senders bind ports from here on)."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def watchable(domain: int) -> bool:
    """Whether the ports of ``domain`` lie below the ephemeral range (see the module)."""
    return domain_ports(domain).stop <= ephemeral_floor()


def udp_sockets() -> dict[int, int]:
    """Every UDP socket of this host (network namespace): inode -> local port."""
    sockets: dict[int, int] = {}
    for table in _PROC_UDP:
        with contextlib.suppress(OSError):
            for line in table.read_text().splitlines()[1:]:
                fields = line.split()
                if len(fields) > 9:
                    port = int(fields[1].rsplit(":", 1)[1], 16)
                    sockets[int(fields[9])] = port
    return sockets


def _children(pid: int) -> list[int]:
    found: list[int] = []
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{pid}/task").iterdir():
            with contextlib.suppress(OSError):
                found += [int(c) for c in (task / "children").read_text().split()]
    return found


def process_tree(pids: Iterable[int]) -> set[int]:
    """``pids`` and all their descendants."""
    seen: set[int] = set()
    todo = list(pids)
    while todo:
        pid = todo.pop()
        if pid not in seen:
            seen.add(pid)
            todo += _children(pid)
    return seen


def socket_inodes(pids: Iterable[int]) -> set[int]:
    """The inodes of the sockets the processes ``pids`` hold open."""
    inodes: set[int] = set()
    for pid in pids:
        with contextlib.suppress(OSError):
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                with contextlib.suppress(OSError):
                    target = os.readlink(fd)
                    if target.startswith("socket:["):
                        inodes.add(int(target[8:-1]))
    return inodes


def domain_sockets(domain: int, exclude_pids: Iterable[int] = ()) -> list[int]:
    """Ports of ``domain`` bound by sockets of processes other than ``exclude_pids`` (and kin).

    Always empty for a domain that is not :func:`watchable`.
    """
    if not watchable(domain):
        return []
    ports = domain_ports(domain)
    own = socket_inodes(process_tree(exclude_pids))
    return sorted(
        port for inode, port in udp_sockets().items() if port in ports and inode not in own
    )


def _lock_path(domain: int) -> Path:
    return Path(tempfile.gettempdir()) / f"wifi_nmpc_ros_domain_{domain}.lock"


def _try_lock(domain: int) -> IO[str] | None:
    handle = open(_lock_path(domain), "a")  # noqa: SIM115 - held for the run
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


@contextlib.contextmanager
def owned_domain(domain: int | None, low: int = 1, high: int = DOMAIN_MAX) -> Iterator[int]:
    """Hold a ROS domain for one run: ``domain``, or the first free one in [low, high].

    Raises:
        DomainError: ``domain`` has participants of others (or another run holds
            it), or every domain of the range is in use.
    """
    handle: IO[str] | None = None
    if domain is not None:
        handle = _try_lock(domain)
        busy = domain_sockets(domain)
        if handle is None or busy:
            if handle is not None:
                handle.close()
            who = f"UDP ports {busy[:3]} in use" if busy else "another run holds it"
            raise DomainError(f"ROS domain {domain} has foreign participants ({who})")
        chosen = domain
    else:
        high = min(high, (ephemeral_floor() - PORT_BASE) // DOMAIN_GAIN - 1)
        span = high - low + 1
        start = os.getpid() % span
        for offset in range(span):
            candidate = low + (start + offset) % span
            handle = _try_lock(candidate)
            if handle is None:
                continue
            if not domain_sockets(candidate):
                chosen = candidate
                break
            handle.close()
            handle = None
        else:
            raise DomainError(f"no free ROS domain in [{low}, {high}]")
    try:
        yield chosen
    finally:
        handle.close()
