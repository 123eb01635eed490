"""Who is on a DDS domain of this host, without joining it (Linux ``/proc``, no rclpy).

A Fast DDS participant of domain ``d`` binds UDP ports in
``[7400 + 250 d, 7400 + 250 (d + 1))`` (the RTPS well-known port mapping: port
base 7400, domain gain 250; multicast and unicast metatraffic and user
traffic of every participant id). A run owns its domain: the orchestrator picks
a domain nobody uses, holds a lock file on it (two orchestrators started at
the same moment pick different domains), and watches for sockets on the
domain's ports that belong to no process of the run (a foreign node joined).

Every valid domain is watched: 0 ..232 (:data:`DOMAIN_MAX`, the largest whose
ports fit below 65536: a participant p of domain d binds the metatraffic and user
unicast ports ``7400 + 250 d + 10 + 2p`` and ``+ 11 + 2p``, and the discovery
multicast port ``7400 + 250 d``). Sockets that send bind ephemeral ports
(``ip_local_port_range``, 32768-60999 on Linux by default), which overlap the
ports of domains 101..214: there a socket on a domain port may be anyone's
sender, so on those domains (not :func:`watchable`) only the participant's
signature counts: one process (:func:`participant_ports`) holding both ports of
a unicast pair. Below and above the ephemeral range (0..100 and 215..232 by
default) any socket on the domain's ports counts. A free domain is picked among
the watchable ones first.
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
    """The UDP ports the participants of ``domain`` bind (below 65536)."""
    low = PORT_BASE + DOMAIN_GAIN * domain
    return range(low, min(low + DOMAIN_GAIN, 65536))


def ephemeral_range() -> tuple[int, int]:
    """The ephemeral ports ``(lowest, highest)`` of this host (senders bind these)."""
    try:
        low, high = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[:2]
        return int(low), int(high)
    except (OSError, ValueError):
        return 32768, 60999


def watchable(domain: int) -> bool:
    """Whether no port of ``domain`` is an ephemeral port (see the module)."""
    low, high = ephemeral_range()
    ports = domain_ports(domain)
    return ports.stop <= low or ports.start > high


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


def _socket_owners(inodes: set[int]) -> dict[int, set[int]]:
    """inode -> the pids (of those this user may inspect) holding that socket."""
    owners: dict[int, set[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and inodes:
            for inode in socket_inodes([int(entry.name)]) & inodes:
                owners.setdefault(inode, set()).add(int(entry.name))
    return owners


def participant_ports(domain: int, sockets: dict[int, int]) -> list[int]:
    """The unicast pairs of ``domain`` among ``sockets`` (inode -> port) held by one process.

    A pair whose owners cannot be seen (another user's processes) counts.
    """
    base, stop = domain_ports(domain).start, domain_ports(domain).stop
    by_port: dict[int, set[int]] = {}
    for inode, port in sockets.items():
        by_port.setdefault(port, set()).add(inode)
    pairs = [m for m in range(base + 10, stop - 1, 2) if m in by_port and m + 1 in by_port]
    owners = _socket_owners({i for m in pairs for i in by_port[m] | by_port[m + 1]})
    found: list[int] = []
    for meta in pairs:
        pids = [set().union(*(owners.get(i, set()) for i in by_port[p])) for p in (meta, meta + 1)]
        if not pids[0] or not pids[1] or pids[0] & pids[1]:
            found += [meta, meta + 1]
    return found


def domain_sockets(domain: int, exclude_pids: Iterable[int] = ()) -> list[int]:
    """Ports of ``domain`` bound by sockets of processes other than ``exclude_pids`` (and kin).

    On a domain that is not :func:`watchable`, only participants' unicast pairs.
    """
    ports = domain_ports(domain)
    own = socket_inodes(process_tree(exclude_pids))
    foreign = {i: port for i, port in udp_sockets().items() if port in ports and i not in own}
    if watchable(domain):
        return sorted(foreign.values())
    return participant_ports(domain, foreign)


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
        span = high - low + 1
        start = os.getpid() % span
        rotated = [low + (start + offset) % span for offset in range(span)]
        # the fully watched domains first (any foreign socket seen), then the others
        for candidate in sorted(rotated, key=lambda d: not watchable(d)):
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
