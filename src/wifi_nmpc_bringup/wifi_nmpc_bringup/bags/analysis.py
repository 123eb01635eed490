"""``analyse``: the batch experiments' metrics and figures from recorded bags (pure).

::

    analyse results/graph/S2_sim_.../bag results/graph/S3_sim_.../bag --figures results/graph/figs

For each bag: the true robot state (``/plant/ground_truth``, else ``/odom``)
at the control instants ``t_k = t0 + k*dt`` (t0: the header stamp of
``/reference_path``; linear interpolation between samples in real-time runs),
the time-indexed reference, the obstacles and the solve times of
``/controller/status`` go through :func:`wifi_nmpc_bringup.experiments.metrics.rollout_metrics`
(the batch loop's function, over samples ``t_1 .. t_steps``); the delays of
``/wifi/latency`` go through :func:`wifi6_link_emulator.statistics.latency_statistics`.
The continuous-time safety (``safety``: minimum clearance along the exact arcs,
penetration, time in violation, collisions; moving discs included) is the batch
loop's :func:`~wifi_nmpc_common.world.clearance.continuous_safety` along the ground
truth's path (:mod:`wifi_nmpc_bringup.bags.truth`), from t0 to the last sample.

The recorded delays are also checked against the model: a fresh
:class:`~wifi6_link_emulator.schedule.ScheduledLink` (the rollout's link: its TWT
phase and changes) with the run's random stream, fed the recorded arrival times,
must give the same delays (``model_max_abs_diff``), and the statistics are set
beside the model's own
calibration statistics on the control timeline.

A bag of a namespaced robot (``orchestrate --namespace /robot1``) holds its
topics under the namespace (``/robot1/controller/status``); the analysis finds
the namespace from where the controller's status topic lies
(:func:`bag_namespace`).

Counters: the command link's records reconcile with the controller's ticks
(one command each): ``commands_sent = link_in + not_counted``, where ``link_in``
(the link's record numbering) = taken in + ``input_overflow`` (records of reason
``INPUT_OVERFLOW``: lost in the link's DDS input, never seen by its model; they
are left out of the delay statistics and the model check) and ``not_counted``
the commands the link did not number (before its first arrival or after it
stopped). ``in_obstacle_ticks``: statuses whose odometry put the robot in an
obstacle (``clearance`` < 0, level ERROR).

The scenario comes from ``<bag>/../scenario.yaml`` (written by ``orchestrate``)
or ``--scenario``. Figures are those of the batch experiments
(:mod:`wifi_nmpc_bringup.experiments.figures`): trajectories, error CDF, violation rate,
solver time.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.schedule import ScheduledLink
from wifi6_link_emulator.statistics import LatencyStatistics, latency_statistics
from wifi6_link_emulator.streams import contention_tables
from wifi_nmpc_bringup.bags.bagfile import bag_namespace, bag_topics, read_messages
from wifi_nmpc_bringup.bags.report import draw_figures, metrics_table, safety_table
from wifi_nmpc_bringup.bags.truth import sample_states, truth_safety
from wifi_nmpc_bringup.batch.loop import lap_checkpoints
from wifi_nmpc_bringup.config.calibration import calibrate
from wifi_nmpc_bringup.config.scenario import Scenario, load_scenario
from wifi_nmpc_bringup.experiments.metrics import RolloutMetrics, rollout_metrics
from wifi_nmpc_common import cli
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, BagError, WifiNmpcError
from wifi_nmpc_common.wire import (
    CMD_LINK,
    GROUND_TRUTH_TOPIC,
    LATENCY_TOPIC,
    ODOM_TOPIC,
    REFERENCE_PATH_TOPIC,
    STATUS_TOPIC,
    DropReason,
    PacketRecord,
    StatusKey,
    normalise_namespace,
    resolve_topic,
    seconds_to_ns,
    stamp_to_ns,
    status_float,
    status_tick,
    yaw_of,
)
from wifi_nmpc_common.world.clearance import ContinuousSafety
from wifi_nmpc_common.world.world import World

FloatArray = NDArray[np.float64]


@dataclass
class BagData:
    """What the analysis reads from one bag (plain arrays)."""

    topic_counts: dict[str, int] = field(default_factory=dict)
    topic_types: dict[str, str] = field(default_factory=dict)
    bag_times: dict[str, list[int]] = field(default_factory=dict)  # [ns] recording times
    t0_ns: int | None = None
    truth_times: list[int] = field(default_factory=list)  # [ns] header stamps
    truth_states: list[tuple[float, float, float]] = field(default_factory=list)
    truth_inputs: list[tuple[float, float]] = field(default_factory=list)  # [m/s, rad/s]
    odom_times: list[int] = field(default_factory=list)
    odom_states: list[tuple[float, float, float]] = field(default_factory=list)
    status: list[dict[str, str]] = field(default_factory=list)
    records: list[PacketRecord] = field(default_factory=list)
    namespace: str = "/"  # the robot's namespace: its topics are resolved in it


def read_bag_data(path: Path, namespace: str | None = None) -> BagData:
    """Read the topics the analysis needs from bag directory ``path``.

    Args:
        namespace: the robot's namespace (None: :func:`bag_namespace` of the bag).
    """
    if namespace is None:
        namespace = bag_namespace(bag_topics(path))
    reference_topic, status_topic, latency_topic, odom_topic, truth_topic = (
        resolve_topic(name, namespace)
        for name in (
            REFERENCE_PATH_TOPIC,
            STATUS_TOPIC,
            LATENCY_TOPIC,
            ODOM_TOPIC,
            GROUND_TRUTH_TOPIC,
        )
    )
    data = BagData(namespace=normalise_namespace(namespace))
    for item in read_messages(path):
        data.topic_counts[item.topic] = data.topic_counts.get(item.topic, 0) + 1
        data.topic_types[item.topic] = item.msgtype
        data.bag_times.setdefault(item.topic, []).append(item.timestamp_ns)
        message = item.message
        if item.topic == reference_topic:
            data.t0_ns = stamp_to_ns(message.header.stamp)
        elif item.topic in (truth_topic, odom_topic):
            pose = message.pose.pose
            state = (float(pose.position.x), float(pose.position.y), yaw_of(pose.orientation))
            if item.topic == odom_topic:
                data.odom_times.append(stamp_to_ns(message.header.stamp))
                data.odom_states.append(state)
            else:
                data.truth_times.append(stamp_to_ns(message.header.stamp))
                data.truth_states.append(state)
                twist = message.twist.twist
                data.truth_inputs.append((float(twist.linear.x), float(twist.angular.z)))
        elif item.topic == status_topic:
            for status in message.status:
                values = {kv.key: kv.value for kv in status.values}
                values["level"] = str(int(status.level))
                values["message"] = status.message
                data.status.append(values)
        elif item.topic == latency_topic:
            record = PacketRecord.from_data(list(message.data))
            if record is not None:
                data.records.append(record)
    return data


@dataclass(frozen=True)
class ModelCheck:
    """Recorded delays against the latency model fed the recorded arrival times."""

    packets: int
    max_abs_diff: float  # [s] largest |recorded - model| delay (NaN-aware)
    drop_mismatches: int  # packets dropped in one and delivered in the other
    model_statistics: LatencyStatistics  # the model's calibration on the control timeline
    phase: float  # [s] the run's send instant within the control period (circular mean)
    model_statistics_at_phase: LatencyStatistics  # the calibration sent at that phase

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        return {
            "packets": self.packets,
            "max_abs_diff": self.max_abs_diff,
            "drop_mismatches": self.drop_mismatches,
            "model_statistics": self.model_statistics.to_dict(),
            "phase": self.phase,
            "model_statistics_at_phase": self.model_statistics_at_phase.to_dict(),
        }


def send_phase(arrivals: FloatArray, period: float) -> float:
    """Circular mean of ``arrivals`` modulo ``period`` [s] (where in h the commands leave)."""
    if arrivals.size == 0:
        return 0.0
    angles = 2.0 * math.pi * np.mod(arrivals, period) / period
    mean = math.atan2(float(np.mean(np.sin(angles))), float(np.mean(np.cos(angles))))
    return float(np.mod(mean / (2.0 * math.pi) * period, period))


@dataclass
class BagAnalysis:
    """The metrics of one recorded run (the batch experiments' figures)."""

    path: Path
    scenario: str
    seed: int
    time_mode: str
    metrics: RolloutMetrics
    latency: LatencyStatistics
    model_check: ModelCheck | None
    ticks: int
    fallbacks: int
    topic_counts: dict[str, int]
    topic_types: dict[str, str]
    duration: float  # [s] span of the recorded control instants
    times: FloatArray  # (n,) t_k - t0 [s] of the evaluated samples
    states: FloatArray  # (n, 3) at t_k
    reference: FloatArray  # (n, 3) at t_k
    solve_times: FloatArray
    delays: FloatArray
    dropped: NDArray[np.bool_]
    arrival_times: FloatArray
    missing_records: int = 0  # /wifi/latency records of the command link absent from the bag
    input_overflow: int = 0  # commands lost in the link's DDS input (records INPUT_OVERFLOW)
    link_in: int = 0  # commands the link numbered (taken in + input overflow)
    in_obstacle_ticks: int = 0  # ticks whose odometry put the robot's disc in an obstacle
    safety: ContinuousSafety | None = None  # along the ground truth's exact path (None: none)

    def one_line(self) -> str:
        """The run in one line (orchestrate prints it)."""
        m = self.metrics
        return (
            f"{self.scenario} [{self.time_mode}] seed {self.seed}: {m.samples} steps, "
            f"RMSE {m.rmse:.4f} m, violation {100 * m.violation_rate:.1f} %, "
            f"collision {100 * m.collision_rate:.1f} %, "
            f"solver median {1e3 * m.solver_median:.2f} ms / P99 {1e3 * m.solver_p99:.2f} ms, "
            f"delay mean {1e3 * self.latency.mean:.2f} ms / P99 {1e3 * self.latency.p99:.2f} ms, "
            f"loss {100 * self.latency.loss_rate:.1f} %, lap {'yes' if m.lap_completed else 'no'}"
            + (
                f", continuous: min clearance {1e3 * c.min_clearance:.1f} mm, in violation "
                f"{c.time_in_violation:.2f} s, {c.collisions} collisions"
                if (c := self.safety) is not None
                else ""
            )
            + (f", {self.missing_records} link records MISSING" if self.missing_records else "")
            + (f", {self.input_overflow} INPUT OVERFLOW" if self.input_overflow else "")
            + (f", {self.in_obstacle_ticks} ticks IN OBSTACLE" if self.in_obstacle_ticks else "")
            + (
                f", {self.ticks} commands sent, {self.link_in} counted by the link"
                if self.not_counted
                else ""
            )
        )

    @property
    def not_counted(self) -> int:
        """Commands sent (one per tick) that the link did not number: ticks - link_in."""
        return self.ticks - self.link_in if self.link_in else 0

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready) of the figures, without the arrays."""
        return {
            "path": str(self.path),
            "scenario": self.scenario,
            "seed": self.seed,
            "time_mode": self.time_mode,
            "metrics": self.metrics.to_dict(),
            "latency": self.latency.to_dict(),
            "model_check": None if self.model_check is None else self.model_check.to_dict(),
            "ticks": self.ticks,
            "fallbacks": self.fallbacks,
            "topic_counts": dict(self.topic_counts),
            "duration": self.duration,
            "missing_records": self.missing_records,
            "commands_sent": self.ticks,
            "link_in": self.link_in,
            "input_overflow": self.input_overflow,
            "not_counted": self.not_counted,
            "in_obstacle_ticks": self.in_obstacle_ticks,
            "safety": None if self.safety is None else self.safety.to_dict(),
        }


def scenario_for_bag(path: Path, scenario: Scenario | str | Path | None = None) -> Scenario:
    """The scenario of a bag: given, or ``<bag>/../scenario.yaml`` written by orchestrate."""
    beside = Path(path).parent / "scenario.yaml"
    given = (
        scenario if isinstance(scenario, Scenario) or scenario is None else load_scenario(scenario)
    )
    if given is not None and beside.is_file():
        recorded = load_scenario(beside)
        if (recorded.name, recorded.seed) != (given.name, given.seed):
            raise BagError(
                f"{path} was recorded with scenario {recorded.name} seed {recorded.seed} "
                f"({beside}), not {given.name} seed {given.seed}"
            )
    if given is not None:
        return given
    if not beside.is_file():
        raise BagError(f"no scenario for {path}: pass --scenario (no {beside})")
    return load_scenario(beside)


def model_check(
    scenario: Scenario,
    arrivals: FloatArray,
    delays: FloatArray,
    dropped: NDArray[np.bool_],
    rollout: int = 0,
) -> ModelCheck:
    """Feed the recorded arrival times [s] to a fresh scheduler on the run's stream.

    Also: the model's calibration statistics on the control timeline, and the
    same calibration sent at the run's own phase within the control period (in
    real time the TWT schedule starts with the link node, so the phase is the
    run's, not the batch loop's ``compute_time``).
    """
    model = calibrate(scenario).statistics
    phase = send_phase(arrivals, scenario.dt)
    at_phase = calibrate(
        scenario.replace(batch=dataclasses.replace(scenario.batch, compute_time=phase))
    ).statistics
    if not scenario.link.enabled:
        diff = float(np.nanmax(np.abs(delays))) if delays.size and np.any(~dropped) else 0.0
        return ModelCheck(arrivals.size, diff, int(np.sum(dropped)), model, phase, at_phase)
    # the batch loop's link of this rollout: its TWT phase (drawn from the seed unless
    # pinned) and its changes
    scheduler = ScheduledLink(
        scenario.rollout_link_schedule(rollout),
        scenario.seed,
        rollout,
        contention_tables(scenario.link, scenario.seed),
    )
    expected = np.full(arrivals.size, math.nan)
    expected_dropped = np.zeros(arrivals.size, dtype=bool)
    for index, arrival in enumerate(arrivals):
        outcome = scheduler.transmit(float(arrival))
        expected_dropped[index] = not outcome.delivered
        expected[index] = outcome.delay if outcome.delivered else math.nan
    both = ~dropped & ~expected_dropped
    diff = float(np.max(np.abs(delays[both] - expected[both]))) if np.any(both) else 0.0
    return ModelCheck(
        packets=int(arrivals.size),
        max_abs_diff=diff,
        drop_mismatches=int(np.sum(dropped != expected_dropped)),
        model_statistics=model,
        phase=phase,
        model_statistics_at_phase=at_phase,
    )


def analyse_bag(
    path: Path, scenario: Scenario | str | Path | None = None, rollout: int = 0
) -> BagAnalysis:
    """Metrics of one recorded run (see the module docstring).

    Raises:
        BagError: the bag is unreadable or lacks the state or the reference origin.
    """
    path = Path(path)
    resolved = scenario_for_bag(path, scenario)
    data = read_bag_data(path)
    world = World(resolved.world)
    times_ns, states = (
        (data.truth_times, data.truth_states)
        if data.truth_times
        else (data.odom_times, data.odom_states)
    )
    if not times_ns:
        raise BagError(f"{path} holds no /plant/ground_truth or /odom messages")
    t0 = data.t0_ns if data.t0_ns is not None else min(times_ns)
    dt_ns = seconds_to_ns(resolved.dt)
    last_k = min(resolved.steps, (max(times_ns) - t0 + dt_ns // 100) // dt_ns)
    if last_k < 1:
        raise BagError(f"{path} covers less than one control period")
    ks = np.arange(1, last_k + 1)
    sample_ns = t0 + ks * dt_ns
    sampled = sample_states(times_ns, states, sample_ns.astype(float))
    keep = np.all(np.isfinite(sampled), axis=1)
    ks, sampled = ks[keep], sampled[keep]
    times: FloatArray = ks.astype(float) * resolved.dt
    reference = world.reference.states(times)
    ticks = [(status_tick(s), s) for s in data.status]  # a forged status has no tick
    status = [
        s
        for tick, s in sorted(
            ((t, s) for t, s in ticks if t is not None), key=lambda item: item[0][0]
        )
    ]
    solve_times = np.array([status_float(s, StatusKey.SOLVE_TIME) for s in status])
    fallbacks = sum(1 for s in status if s.get(StatusKey.FALLBACK))
    metrics = rollout_metrics(
        sampled,
        reference,
        np.array(world.obstacle_tuples()).reshape(-1, 3),
        world.robot_radius,
        solve_times,
        checkpoints=lap_checkpoints(world),
        lap_tolerance=resolved.batch.lap_tolerance,
        times=times,
        moving=world.moving_obstacles,
    )
    end = float(last_k) * resolved.dt  # the batch loop's path: from t0 to the last sample
    truth = (data.truth_times, data.truth_states, data.truth_inputs)
    safety = truth_safety(*truth, world, t0, end) if data.truth_times else None
    cmd = sorted(
        {r.seq: r for r in data.records if r.link_index == CMD_LINK}.values(), key=lambda r: r.seq
    )
    # records the bag lacks (a sequence gap: lost before the recorder listened)
    missing = (cmd[-1].seq + 1 - len(cmd)) if cmd else 0
    link_in = cmd[-1].seq + 1 if cmd else 0
    overflow = sum(1 for r in cmd if r.reason == DropReason.INPUT_OVERFLOW)
    cmd = [r for r in cmd if r.reason != DropReason.INPUT_OVERFLOW]  # the model never saw them
    arrivals = np.array([r.arrival_time for r in cmd])
    delays = np.array([r.delay for r in cmd])
    dropped = np.array([r.dropped for r in cmd], dtype=bool)
    latency = latency_statistics(delays, dropped)
    check = model_check(resolved, arrivals, delays, dropped, rollout) if cmd else None
    mode = resolved.graph.time_mode if resolved.graph is not None else "unknown"
    return BagAnalysis(
        path=path,
        scenario=resolved.name,
        seed=resolved.seed,
        time_mode=str(mode),
        metrics=metrics,
        latency=latency,
        model_check=check,
        ticks=len(status),
        fallbacks=fallbacks,
        topic_counts=dict(data.topic_counts),
        topic_types=dict(data.topic_types),
        duration=float(times[-1]) if times.size else 0.0,
        times=times,
        states=sampled,
        reference=reference,
        solve_times=solve_times,
        delays=delays,
        dropped=dropped,
        arrival_times=arrivals,
        missing_records=missing,
        input_overflow=overflow,
        link_in=link_in,
        in_obstacle_ticks=sum(1 for s in status if status_float(s, StatusKey.CLEARANCE) < 0.0),
        safety=safety,
    )


def analyse(
    bags: Sequence[Path],
    scenario: str | Path | None = None,
    figures_dir: Path | None = None,
    json_path: Path | None = None,
) -> tuple[list[BagAnalysis], list[Path]]:
    """Analyse ``bags``; draw figures into ``figures_dir`` and write JSON when asked."""
    analyses = [analyse_bag(Path(bag), scenario) for bag in bags]
    drawn: list[Path] = []
    if figures_dir is not None and analyses:
        drawn = draw_figures(analyses, figures_dir, scenario_for_bag(Path(bags[0]), scenario))
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps([a.to_dict() for a in analyses], indent=2))
    return analyses, drawn


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, analyse the bags, print the metrics table."""
    parser = cli.ArgumentParser(prog="analyse", description=__doc__.splitlines()[0])
    parser.add_argument("bags", nargs="+", type=Path, help="bag directories")
    parser.add_argument("--scenario", default=None, help="scenario (default: beside each bag)")
    parser.add_argument("--figures", type=Path, default=None, help="directory for the PNGs")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args(argv)
    try:
        if args.figures is not None:
            cli.check_output_directory("--figures", args.figures)
        if args.json is not None:
            cli.check_output_file("--json", args.json)
        analyses, drawn = analyse(args.bags, args.scenario, args.figures, args.json)
    except WifiNmpcError as error:
        print(f"analyse: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(metrics_table(analyses))
    if any(a.safety is not None for a in analyses):
        print(f"\ncontinuous time (the ground truth's exact path):\n{safety_table(analyses)}")
    for a in analyses:
        if a.model_check is not None:
            c = a.model_check
            here = c.model_statistics_at_phase
            print(
                f"{a.scenario}: {c.packets} packets; recorded vs model (same arrival times, same "
                f"stream): max |diff| {c.max_abs_diff:.3g} s, {c.drop_mismatches} drop "
                f"mismatches; recorded mean / P99 {1e3 * a.latency.mean:.2f} / "
                f"{1e3 * a.latency.p99:.2f} ms; model at the run's send phase "
                f"{1e3 * c.phase:.1f} ms: {1e3 * here.mean:.2f} / {1e3 * here.p99:.2f} ms; "
                f"model at the batch phase: {1e3 * c.model_statistics.mean:.2f} / "
                f"{1e3 * c.model_statistics.p99:.2f} ms"
            )
    for path in drawn:
        print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
