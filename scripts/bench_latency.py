"""Benchmark of the latency model: sampler throughput and the two sweeps.

    python scripts/bench_latency.py [--packets 1000000] [--repeats 3]

Prints packets/s of the vectorised sampler (target >= 1,000,000) on the
default link (broadcast TWT) and on a link without TWT under 2 Mb/s of
background load per station, the build time of the access tables (packet-level
BSS simulation) of each, the wall time of the Table I sweep (7 points x 2000
packets, broadcast and individual TWT) and of the full Fig. 2 sweep (5 ms
steps, 8 and 32 STAs), each including the construction of the tables, best of
``--repeats`` (the Fig. 2 sweep with its tables built in ``--workers`` processes,
and serially in the same run with its CPU time, the outputs compared bit for bit);
and the per-call time of the event-driven scheduler; the same for OFDMA
(``link.access.mode: ofdma``: sampler, and the scheduler at 8 and 64 STAs,
which steps each episode Trigger by Trigger). The
machine is shared: figures are noisy; targets are reported, never asserted.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from wifi6_link_emulator.characterise import INDIVIDUAL_OFFSETS, run_sweep, sweep_intervals_ms
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi_nmpc_common.rng import child_rng


def best_time(work: Callable[[], object], repeats: int) -> float:
    """Smallest wall time of ``repeats`` runs of ``work`` [s]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return min(times)


def table_i_sweep(base: LinkConfig, seed: int) -> None:
    """The 7 points of Table I, 2000 packets each, broadcast and individual TWT."""
    for changes in (None, {"agreement": "individual", "wake_offsets": INDIVIDUAL_OFFSETS}):
        run_sweep(base, [50, 100, 190, 200], [8], 2000, seed, changes)
        run_sweep(base, [50, 100, 190], [32], 2000, seed, changes)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--packets", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--workers", type=int, default=2, help="processes building the Fig. 2 sweep's tables"
    )
    args = parser.parse_args(argv)
    base = LinkConfig.from_dict({})

    loaded = base.updated(
        {
            "twt": {"enabled": False},
            "contention": {"other_load_mbps": 2.0, "other_frame_bytes": [1036]},
        }
    )
    for label, config in (("broadcast TWT", base), ("no TWT, 2 Mb/s/STA", loaded)):
        model = LatencyModel(config, child_rng(1, "bench", "sampler", label))
        cold = best_time(lambda m=model: m.sample(2000), 1)  # builds the tables it needs
        warm = best_time(lambda m=model: m.sample(args.packets), args.repeats)
        rate = args.packets / warm
        print(
            f"sampler ({label}): {args.packets} packets in {warm:.3f} s = {rate:,.0f} "
            f"packets/s (target >= 1,000,000: {'ok' if rate >= 1e6 else 'MISSED'}); "
            f"first 2000 incl. access-table build {cold * 1e3:.1f} ms"
        )

    t1 = best_time(lambda: table_i_sweep(base, 1), args.repeats)
    print(
        f"Table I sweep (7 points x 2000, broadcast + individual TWT): {t1:.3f} s "
        f"(target < 1 s: {'ok' if t1 < 1 else 'MISSED'})"
    )

    # the Fig. 2 sweep with its access tables built in worker processes, and serially;
    # the same tables either way: the outputs must be equal bit for bit
    intervals = sweep_intervals_ms(50, 200, 5)
    sweeps = {}
    times = {}
    for workers in dict.fromkeys((args.workers, 1)):

        def sweep(w: int = workers) -> None:
            sweeps[w] = run_sweep(base, intervals, [8, 32], 2000, 1, workers=w)

        times[workers] = best_time(sweep, args.repeats)
    cpu = time.process_time()
    sweeps[1] = run_sweep(base, intervals, [8, 32], 2000, 1)
    cpu = time.process_time() - cpu
    t2 = times[args.workers]
    same = all(
        np.array_equal(a.delays, b.delays, equal_nan=True)
        for a, b in zip(sweeps[args.workers].points, sweeps[1].points, strict=True)
    )
    print(
        f"Fig. 2 sweep ({2 * len(intervals)} points x 2000, tables in {args.workers} "
        f"processes): {t2:.3f} s (target < 5 s: {'ok' if t2 < 5 else 'MISSED'}); serial "
        f"{times[1]:.3f} s in the same run (CPU {cpu:.3f} s); outputs bit-identical: "
        f"{'yes' if same else 'NO'}"
    )

    scheduler = LinkScheduler(base.updated({"twt": {"wake_interval": 0.19}}), child_rng(1, "bench"))
    for k in range(200):  # warm the tables
        scheduler.transmit(0.1 * k)
    calls = 20000
    start = time.perf_counter()
    for k in range(200, 200 + calls):
        scheduler.transmit(0.1 * k)
    per_call = (time.perf_counter() - start) / calls
    print(f"scheduler: {per_call * 1e6:.1f} us per transmit() ({1 / per_call:,.0f} calls/s)")

    # OFDMA (link.access.mode ofdma): the same sampler and scheduler, measured in this run
    ofdma = base.updated({"access": {"mode": "ofdma"}})
    model = LatencyModel(ofdma, child_rng(1, "bench", "ofdma"))
    cold = best_time(lambda: model.sample(2000), 1)
    warm = best_time(lambda: model.sample(args.packets), args.repeats)
    rate = args.packets / warm
    print(
        f"OFDMA sampler: {args.packets} packets in {warm:.3f} s = {rate:,.0f} packets/s "
        f"(target >= 1,000,000: {'ok' if rate >= 1e6 else 'MISSED'}); "
        f"first 2000 incl. table build {cold * 1e3:.1f} ms"
    )
    for n in (8, 64):
        config = ofdma.updated({"contention": {"n_stations": n}})
        scheduler = LinkScheduler(config, child_rng(1, "bench", "ofdma", n))
        start = time.perf_counter()
        for k in range(5000):
            scheduler.transmit(0.1 * k)
        per_call = (time.perf_counter() - start) / 5000
        print(f"OFDMA scheduler, {n} STAs: {per_call * 1e6:.1f} us per transmit()")
    return 0


if __name__ == "__main__":
    sys.exit(main())
