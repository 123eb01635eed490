"""The robot's service times in ns-3 and in the model: are successive ones coupled?

    python scripts/ns3_service.py [--cases D G] [--seed 1] [--shuffles 50]

Reads the ns-3 outputs that ``validate_ns3.py`` keeps (``build/ns3_runs/<case>_seed<s>.txt``
and, for the saturated cases, every station's attempt trace ``..._service.txt``) and
splits each delivered robot frame's delay into the wait behind its own previous frame
and its service (from the head of its queue to the end of its data PPDU; a queued
frame's service starts at the end of the previous frame's ACK). It prints the lag 1-3
autocorrelation of successive services (+- 2/sqrt(n)), the delay P50/P90/P99 as
measured and from the same FIFO fed with the same services in random order (what an
i.i.d. service law, the model's Lindley queue, gives: mean and 5-95 % over
``--shuffles``), the attempts per frame and the collision probability per attempt of
the robot and of the other stations; then the same for the model's event-driven path
(``LinkScheduler`` on ns-3's arrival times). Frames ns-3 lost are left out (their
drop instant is not in the trace).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from validate_ns3 import CASES, MEASURE_FROM, RUNS, Case, link_section

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.model import queue_delays
from wifi6_link_emulator.phy import airtime
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi_nmpc_common.rng import child_rng

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Services:
    """The robot's delivered frames in order: arrival [s], wait and service [s], attempts."""

    arrival: Array
    wait: Array
    service: Array
    attempts: NDArray[np.int64]


def read_trace(path: Path) -> tuple[Array, Array]:
    """(hand-over times [s], delays [s], NaN where lost) of ns-3's robot packets."""
    rows = [line.split()[1:] for line in path.read_text().splitlines() if line[:1].isdigit()]
    values = np.array(rows, dtype=np.float64).reshape(-1, 2)
    return values[:, 0], values[:, 1]


def split_queue(arrival: Array, delay: Array, ack: float) -> tuple[Array, Array]:
    """(wait behind the previous frame, service) of a FIFO's frames [s].

    A frame's service starts at its arrival or at the end of the previous frame's
    ACK (``ack`` [s] after its data PPDU), whichever is later.
    """
    delivered = arrival + delay
    free = np.concatenate(([-np.inf], delivered[:-1] + ack))
    start = np.maximum(arrival, free)
    return start - arrival, delivered - start


def fifo_delays(arrival: Array, service: Array, ack: float) -> Array:
    """Delays of a FIFO fed with ``service`` at ``arrival`` (the model's Lindley queue) [s]."""
    return queue_delays(arrival, service + ack) + service


def autocorrelation(x: Array, lags: Sequence[int]) -> list[float]:
    """Sample autocorrelation of ``x`` at ``lags``."""
    centred = x - x.mean()
    power = float(centred @ centred)
    return [float(centred[:-lag] @ centred[lag:]) / power for lag in lags]


def attempts_per_frame(path: Path) -> dict[int, Array]:
    """Per station, (end time [s], attempts) of every finished data frame (``--serviceOut``)."""
    frames: dict[int, list[tuple[float, int]]] = {}
    running: dict[int, int] = {}
    for line in path.read_text().splitlines():
        time, station, event = line.split()
        sta = int(station)
        if event == "T":
            running[sta] = running.get(sta, 0) + 1
        elif running.get(sta, 0):  # ns-3 reports a drop twice: count the frame once
            frames.setdefault(sta, []).append((float(time), running[sta]))
            running[sta] = 0
    return {sta: np.array(f, dtype=np.float64).reshape(-1, 2) for sta, f in frames.items()}


def ns3_services(case: Case, seed: int, ack: float) -> tuple[Services, Array, dict[int, Array]]:
    """The robot's services in ns-3 (from ``MEASURE_FROM``), all its hand-over times, attempts."""
    every, delay = read_trace(RUNS / f"{case.name}_seed{seed}.txt")
    delivered = np.isfinite(delay)
    arrival, delay = every[delivered], delay[delivered]
    wait, service = split_queue(arrival, delay, ack)
    trace = RUNS / f"{case.name}_seed{seed}_service.txt"
    frames = attempts_per_frame(trace) if trace.exists() else {}
    tries = np.zeros(arrival.size, dtype=np.int64)
    robot = frames.get(0)
    if robot is not None:  # a delivered frame's ACK ends ``ack`` after its data PPDU
        index = np.minimum(np.searchsorted(robot[:, 0], arrival + delay), robot.shape[0] - 1)
        matched = np.abs(robot[index, 0] - (arrival + delay + ack)) < 5e-6
        tries = np.where(matched, robot[index, 1], 0).astype(np.int64)
    keep = (arrival >= MEASURE_FROM) & ((tries > 0) | (robot is None))
    services = Services(
        arrival[keep], wait[keep], service[keep], tries[keep] if robot is not None else tries[:0]
    )
    return services, every, frames


def model_services(case: Case, seed: int, arrival: Array) -> Services:
    """The model's event-driven path on ``arrival`` [s] (delivered frames from ``MEASURE_FROM``)."""
    config = LinkConfig.from_dict(link_section(case))
    link = LinkScheduler(config, child_rng(seed, "ns3_service", case.name))
    rows = []
    for t in arrival:
        out = link.transmit(float(t))
        if out.delivered and t >= MEASURE_FROM:
            parts = out.components
            rows.append((t, parts["queue"], out.delay - parts["queue"], out.attempts))
    table = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return Services(table[:, 0], table[:, 1], table[:, 2], table[:, 3].astype(np.int64))


def describe(label: str, s: Services, ack: float, shuffles: int, rng: np.random.Generator) -> None:
    """Print the queue split, the autocorrelation and the shuffle test of ``s``."""
    n = s.service.size
    quantiles = (50, 90, 99)
    measured = np.percentile(fifo_delays(s.arrival, s.service, ack), quantiles) * 1e3
    shuffled = np.array(
        [
            np.percentile(fifo_delays(s.arrival, rng.permutation(s.service), ack), quantiles)
            for _ in range(shuffles)
        ]
    )
    mean = shuffled.mean(axis=0) * 1e3
    low, high = np.percentile(shuffled[:, 2], [5, 95]) * 1e3
    rho = ", ".join(f"{r:+.3f}" for r in autocorrelation(s.service, (1, 2, 3)))
    service = np.percentile(s.service, quantiles) * 1e3
    print(f"  {label}: {n} frames, {np.mean(s.wait > 1e-9):.1%} queued behind the previous one")
    print(f"    service P50/P90/P99 {service[0]:.2f} / {service[1]:.2f} / {service[2]:.2f} ms")
    print(f"    service autocorrelation lag 1-3: {rho} (+- {2 / np.sqrt(n):.3f})")
    print(
        f"    delay P50/P90/P99 in order {measured[0]:.2f} / {measured[1]:.2f} / "
        f"{measured[2]:.2f} ms; services shuffled {mean[0]:.2f} / {mean[1]:.2f} / "
        f"{mean[2]:.2f} ms (P99 5-95 %: {low:.2f}-{high:.2f})"
    )
    if s.attempts.size:
        tail = ", ".join(f">={k}: {np.mean(s.attempts >= k):.4f}" for k in range(2, 8))
        p = 1.0 - s.attempts.size / s.attempts.sum()
        print(f"    attempts per frame {s.attempts.mean():.3f} ({tail}); per attempt p {p:.4f}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    saturated = [c.name for c in CASES if c.saturated]
    parser.add_argument("--cases", nargs="+", default=saturated)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--shuffles", type=int, default=50)
    args = parser.parse_args(argv)
    known = {c.name: c for c in CASES}
    unknown = [name for name in args.cases if name not in known]
    if unknown:
        print(f"ns3_service: error: --cases: unknown {unknown}, allowed {list(known)}")
        return 2
    for name in args.cases:
        case = known[name]
        if not (RUNS / f"{name}_seed{args.seed}.txt").exists():
            print(f"ns3_service: error: no ns-3 output for {name}; run validate_ns3.py first")
            return 2
        config = LinkConfig.from_dict(link_section(case))
        ack = airtime(config.phy).exchange - airtime(config.phy).ppdu
        rng = np.random.default_rng(args.seed)
        print(case.label())
        ns3, every, frames = ns3_services(case, args.seed, ack)
        describe("ns-3", ns3, ack, args.shuffles, rng)
        others = [f[:, 1] for sta, f in frames.items() if sta != 0]
        if others:
            tries = np.concatenate(others)
            p = 1.0 - tries.size / tries.sum()
            print(f"    other stations: {tries.size} frames, per attempt p {p:.4f}")
        describe("model", model_services(case, args.seed, every), ack, args.shuffles, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
