"""The latency model against ns-3 (an independent packet-level simulator), side by side.

    make validate-ns3                       # builds build/wifi_latency, runs every case
    python scripts/validate_ns3.py [--cases A B] [--rerun] [--markdown docs/out.md]

Each case (no TWT) runs the same BSS in ns-3 3.37 (``validation/ns3/wifi_latency.cc``:
HE-MCS7, 20 MHz, 0.8 us GI, BE, one AP, the robot's 200-byte UDP packets uplink,
background Poisson/saturated UDP load per station in Mb/s) and in
:class:`~wifi6_link_emulator.model.LatencyModel` with the matching link
section, and prints P50 / P99 / loss of the robot's packets (arrival at the
MAC to the end of the data PPDU at the AP) with the ratios model / ns-3 and
the verdict: P50 within 20 % and P99 within 30 % where the medium is not
saturated, both within 2x where it is. ns-3 outputs are kept under
``build/ns3_runs/`` and reused unless ``--rerun``. The machine's load does not
change any figure (simulated time only).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.phy import airtime
from wifi6_link_emulator.statistics import latency_statistics
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng

ROOT = Path(__file__).resolve().parents[1]
BINARY = ROOT / "build" / "wifi_latency"
RUNS = ROOT / "build" / "ns3_runs"
UDP_IP_LLC = 8 + 20 + 8  # UDP + IPv4 + LLC/SNAP headers inside the MAC frame body [bytes]
ROBOT_UDP = 200
BACKGROUND_UDP = 1000
# robot packets handed to the MAC from here on count [s]: the background starts at 1 s
# and a loaded ns-3 BSS needs a few seconds to reach its stationary state (the model's
# tables are stationary)
MEASURE_FROM = 5.0
# ns-3's RrMultiUserScheduler as ``link.access`` (:mod:`wifi6_link_emulator.access`):
# the AP's TXOPs as DL MU PPDUs / Basic Triggers, the stations on EDCA (``trigger:
# txop``); at most 9 stations (its NStations), RU size by the stations served, TB
# PPDUs with 2x HE-LTF and 1.6 us GI
OFDMA_ACCESS: dict[str, Any] = {
    "mode": "ofdma",
    "trigger": "txop",
    "direction": "uplink",
    "uplink_access": "scheduled",
    "max_users": 9,
    "ru_tones": "auto",
    "he_ltf": 2,
    "guard_interval_us": 1.6,
}
# the MSDU lifetime in ns-3 (WifiMacQueue MaxDelay) where queues stay full: the model
# has none. With ns-3's 500 ms a saturated queue's head frame is always about to
# expire, a retransmission finds it expired and the EDCAF restarts at CWmin: 32
# saturated stations then contend at CWmin and collapse (398 frames/s at the AP)
NO_LIFETIME_MS = 60000.0


@dataclass(frozen=True)
class Case:
    """One validation configuration."""

    name: str
    n_sta: int
    ul_mbps: float
    dl_mbps: float = 0.0
    kind: str = "poisson"
    ofdma: bool = False
    saturated: bool = False
    """The medium is saturated (the 2x tolerance applies)."""
    sim_time: float = 22.0
    """[s] of ns-3 simulated time (measurement from ``MEASURE_FROM`` on)."""
    robot_period: float = 0.02
    """[s] between the robot's packets in ns-3 (its load stays below 0.1 Mb/s)."""
    yans: bool = False
    """ns-3's YANS PHY instead of the spectrum PHY (SU only; the same timing, faster)."""
    mac_lifetime_ms: float = 500.0
    """ns-3's MSDU lifetime [ms] (its default 500; ``NO_LIFETIME_MS`` where queues fill)."""

    def label(self) -> str:
        load = f"UL {self.ul_mbps:g}"
        if self.dl_mbps:
            load += f" + DL {self.dl_mbps:g}"
        load = "saturated" if self.kind == "saturated" else f"{load} Mb/s/STA"
        access = "OFDMA" if self.ofdma else "SU"
        return f"{self.name}: {self.n_sta} STAs, {load}, {access}"


CASES = (
    Case("A", 8, 0.0),
    Case("B", 8, 2.0),
    Case("C", 8, 1.0, 1.0),
    # D and G: the robot's tail comes from rare long services (6-7 attempts, about
    # 0.3 per second of its traffic): 55 s measured, not 2.5-17 s (G's P99 was the
    # 3rd largest of 250 delays: 33 ms, against 63 ms over 55 s)
    Case(
        "D",
        8,
        4.0,
        saturated=True,
        sim_time=60.0,
        yans=True,
        mac_lifetime_ms=NO_LIFETIME_MS,
    ),
    Case("E", 32, 0.25, sim_time=12.0, robot_period=0.01),
    # F's median sits on the edge of the immediate-access atom (~55 % of the
    # frames): 36.5 s measured (3650 packets) to resolve it
    Case("F", 32, 0.5, sim_time=42.0, robot_period=0.01),
    Case(
        "G",
        8,
        0.0,
        kind="saturated",
        saturated=True,
        sim_time=60.0,
        robot_period=0.01,
        yans=True,
        mac_lifetime_ms=NO_LIFETIME_MS,
    ),
    # the robot's share of a saturated 32-station medium is ~90 frames/s: it sends 20/s
    Case(
        "H",
        32,
        0.0,
        kind="saturated",
        saturated=True,
        sim_time=20.0,
        robot_period=0.05,
        yans=True,
        mac_lifetime_ms=NO_LIFETIME_MS,
    ),
    # 32 stations just above the capacity (31 Mb/s offered): saturated queues by load
    Case(
        "L",
        32,
        1.0,
        saturated=True,
        sim_time=20.0,
        robot_period=0.05,
        yans=True,
        mac_lifetime_ms=NO_LIFETIME_MS,
    ),
    Case("I", 8, 1.0, 1.0, ofdma=True),
    Case("J", 32, 0.25, 0.25, ofdma=True, sim_time=12.0, robot_period=0.01),
    Case("K", 32, 0.25, 0.25, sim_time=12.0, robot_period=0.01),
)
# the OFDMA vs SU density figure: (SU case, OFDMA case) at the same load
DENSITY_PAIRS = (("C", "I"), ("K", "J"))


def link_section(case: Case) -> dict[str, Any]:
    """The model's link section of ``case`` (ns-3's frames: UDP/IP/LLC inside the body)."""
    contention: dict[str, Any] = {
        "n_stations": case.n_sta,
        "access_category": "BE",
        "other_traffic": case.kind,
        "other_frame_bytes": [BACKGROUND_UDP + UDP_IP_LLC],
        "downlink_load_mbps": case.dl_mbps,
    }
    if case.kind != "saturated":
        contention["other_load_mbps"] = case.ul_mbps
    section: dict[str, Any] = {
        "phy": {"payload_bytes": ROBOT_UDP + UDP_IP_LLC},
        "contention": contention,
        "channel": {"per_model": "none", "agc_settling_us": 0.0},
        "twt": {"enabled": False},
        "traffic": {"control_period": case.robot_period},
    }
    if case.ofdma:  # BlockAck agreements in ns-3's OFDMA runs: SU frames get a BlockAck too
        section["access"] = OFDMA_ACCESS
        section["phy"]["ack"] = "block_ack"
    return section


def run_ns3(case: Case, seed: int, rerun: bool) -> Path:
    """The ns-3 output of ``case`` (runs the program unless a kept output exists)."""
    RUNS.mkdir(parents=True, exist_ok=True)
    out = RUNS / f"{case.name}_seed{seed}.txt"
    if out.exists() and not rerun:
        return out
    args = [
        str(BINARY),
        f"--nSta={case.n_sta}",
        f"--bgUlMbps={case.ul_mbps}",
        f"--bgDlMbps={case.dl_mbps}",
        f"--bgBytes={BACKGROUND_UDP}",
        f"--bgKind={case.kind}",
        f"--ofdma={int(case.ofdma)}",
        f"--simTime={case.sim_time}",
        f"--robotPeriod={case.robot_period}",
        f"--robotBytes={ROBOT_UDP}",
        f"--seed={seed}",
        f"--yans={int(case.yans)}",
        f"--macLifetimeMs={case.mac_lifetime_ms:g}",
        f"--out={out}.part",
    ]
    if case.saturated:  # every station's attempts, for the service-time analysis
        args.append(f"--serviceOut={service_trace(case, seed)}")
    subprocess.run(args, check=True, capture_output=True, text=True)
    Path(f"{out}.part").rename(out)
    return out


def service_trace(case: Case, seed: int) -> Path:
    """ns-3's per-station attempt trace of ``case`` (``--serviceOut``; saturated cases)."""
    return RUNS / f"{case.name}_seed{seed}_service.txt"


def read_ns3(path: Path) -> tuple[np.ndarray[Any, Any], float]:
    """(per-packet delays [s] with NaN for lost packets, the robot's PPDU [s])."""
    delays: list[float] = []
    ppdu = math.nan
    for line in path.read_text().splitlines():
        if line.startswith("# robot_ppdu_us"):
            ppdu = float(line.split()[-1]) * 1e-6
        elif line and not line.startswith("#"):
            _, enqueue, delay = line.split()
            if float(enqueue) >= MEASURE_FROM:
                delays.append(float(delay))
    return np.array(delays), ppdu


def model_statistics(case: Case, seed: int, packets: int) -> tuple[Any, float] | None:
    """(statistics, data PPDU [s]) of the model on ``case``; None if it cannot express it."""
    try:
        config = LinkConfig.from_dict(link_section(case))
    except ConfigError:
        return None
    samples = LatencyModel(config, child_rng(seed, "validate_ns3", case.name)).sample(packets)
    return latency_statistics(samples.delay, samples.dropped), airtime(config.phy).ppdu


def validate(cases: Sequence[Case], seed: int, packets: int, rerun: bool) -> tuple[list[str], bool]:
    """Run every case; the markdown table's lines and whether every verdict passed."""
    lines = [
        f"Seed {seed} (ns-3 run number and the model's stream), {packets} model packets "
        "per case; delays from the robot's MAC hand-over to the end of the data PPDU.",
        "",
        "| case | model P50 (us) | ns-3 P50 (us) | ratio | model P99 (us) | ns-3 P99 (us) | "
        "ratio | model loss | ns-3 loss | ns-3 packets | verdict |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    all_ok = True
    for case in cases:
        delays, ns3_ppdu = read_ns3(run_ns3(case, seed, rerun))
        ns3 = latency_statistics(delays)
        result = model_statistics(case, seed, packets)
        if result is None:
            lines.append(
                f"| {case.label()} | n/a | {ns3.p50 * 1e6:.1f} | | n/a | {ns3.p99 * 1e6:.1f} | "
                f"| n/a | {ns3.loss_rate:.2%} | {delays.size} | no model on this branch |"
            )
            continue
        model, ppdu = result
        tolerance = (2.0, 2.0) if case.saturated else (1.2, 1.3)
        checks = []
        for m, n, tol in ((model.p50, ns3.p50, tolerance[0]), (model.p99, ns3.p99, tolerance[1])):
            ratio = m / n
            checks.append((ratio, 1 / tol <= ratio <= tol))
        ok = all(c[1] for c in checks)
        all_ok &= ok
        rule = "2x (saturated)" if case.saturated else "20 % / 30 %"
        lines.append(
            f"| {case.label()} | {model.p50 * 1e6:.1f} | {ns3.p50 * 1e6:.1f} | "
            f"{checks[0][0]:.2f} | {model.p99 * 1e6:.1f} | {ns3.p99 * 1e6:.1f} | "
            f"{checks[1][0]:.2f} | {model.loss_rate:.2%} | {ns3.loss_rate:.2%} | "
            f"{delays.size} | {'ok' if ok else 'OUT'} ({rule}) |"
        )
        if case.name == cases[0].name:
            lines.insert(
                0,
                f"Robot data PPDU: model {ppdu * 1e6:.1f} us, ns-3 {ns3_ppdu * 1e6:.1f} us "
                "(ns-3 3.37 takes 8 us per HE-LTF symbol whatever the GI; the standard's "
                "2x HE-LTF + 0.8 us GI is 7.2 us).\n",
            )
    return lines, all_ok


def density_figure(path: Path, seed: int, packets: int) -> None:
    """Delay densities of the robot's packets, SU vs OFDMA, ns-3 and the model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    known = {c.name: c for c in CASES}
    fig, axes = plt.subplots(1, len(DENSITY_PAIRS), figsize=(6 * len(DENSITY_PAIRS), 4))
    bins = np.logspace(np.log10(50e-6), np.log10(0.1), 60)
    for ax, (su, mu) in zip(np.atleast_1d(axes), DENSITY_PAIRS, strict=True):
        for name, style in ((su, "-"), (mu, "--")):
            case = known[name]
            delays, _ = read_ns3(run_ns3(case, seed, rerun=False))
            access = "OFDMA" if case.ofdma else "SU"
            d = delays[~np.isnan(delays)]
            ax.hist(d, bins=bins, density=True, histtype="step", ls=style, label=f"ns-3 {access}")
        for name, style in ((su, "-"), (mu, "--")):
            config = LinkConfig.from_dict(link_section(known[name]))
            model = LatencyModel(config, child_rng(seed, "validate_ns3", name)).sample(packets)
            access = "OFDMA" if known[name].ofdma else "SU"
            d = model.delay[~model.dropped]
            ax.hist(d, bins=bins, density=True, histtype="step", ls=style, label=f"model {access}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("robot uplink delay, arrival to end of PPDU (s)")
        ax.set_ylabel("density (1/s)")
        ax.set_title(known[su].label().rsplit(", ", 1)[0].split(": ", 1)[1])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("OFDMA vs SU: the robot's 200-byte uplink frames (ns-3 3.37, HE-MCS7, 20 MHz)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=[c.name for c in CASES])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--packets", type=int, default=20000, help="model packets per case")
    parser.add_argument("--rerun", action="store_true", help="run ns-3 again")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    parser.add_argument("--figure", type=Path, default=None, help="OFDMA vs SU density PNG")
    args = parser.parse_args(argv)
    known = {c.name: c for c in CASES}
    unknown = [name for name in args.cases if name not in known]
    if unknown:
        print(f"validate_ns3: error: --cases: unknown {unknown}, allowed {list(known)}")
        return 2
    if not BINARY.exists():
        print(f"validate_ns3: error: {BINARY} missing; build it with `make validate-ns3`")
        return 2
    lines, ok = validate([known[n] for n in args.cases], args.seed, args.packets, args.rerun)
    table = "\n".join(lines) + "\n"
    print(table)
    if args.markdown is not None:
        args.markdown.write_text(table)
    if args.figure is not None:
        density_figure(args.figure, args.seed, args.packets)
        print(f"wrote {args.figure}")
    print("all cases within tolerance" if ok else "some cases OUT of tolerance")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
