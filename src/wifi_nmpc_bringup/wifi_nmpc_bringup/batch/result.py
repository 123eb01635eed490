"""What a batch rollout produced (:class:`RolloutResult`) and its figures computed after the run.

The loop (:func:`~wifi_nmpc_bringup.batch.loop.run_rollout`) keeps one plain tuple per
tick (:class:`StepRecords`); the arrays, the metrics (tracking, sampled violations,
solve times), the status level of every tick and the continuous-time safety along
the plant's exact segments are computed here, vectorized, once the run is over
(:func:`finish_rollout`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.control_loop import NO_ODOMETRY, tick_level
from wifi_nmpc_bringup.experiments.metrics import RolloutMetrics, rollout_metrics
from wifi_nmpc_common.world.clearance import continuous_safety, disc_clearance
from wifi_nmpc_common.world.world import World

FloatArray = NDArray[np.float64]
_NAN3 = (math.nan, math.nan, math.nan)


@dataclass
class RolloutResult:
    """Everything one rollout produced, as arrays over the run.

    Attributes:
        scenario: scenario name; rollout: index; seed: the scenario seed.
        times: (steps+1,) sample times ``t_k`` [s].
        states: (steps+1, 3) true plant state at ``t_k`` [m, m, rad].
        reference: (steps+1, 3) reference state at ``t_k``.
        measurements: (steps, 3) what the controller read at ``t_k``.
        commands: (steps, 2) command computed at ``t_k`` [m/s, rad/s].
        applied: (steps+1, 2) input in effect at ``t_k`` [m/s, rad/s].
        applied_seq: (steps+1,) seq of the command in effect at ``t_k`` (-1: none).
        solve_times: (steps,) wall time of each solve [s].
        send_times: (steps,) when each command was sent [s].
        delays: (steps,) link delay of each command [s] (NaN: lost).
        delivered: (steps,) the command reached the plant.
        success, fallback: per-step solver flags.
        margins: tightening the controller used.
        loop_wall_time: wall time of the whole rollout loop [s].
        solver_call_time: wall time of the controller calls, timed around each
            call in the loop (the solves and the controller's own handling of
            their inputs and results) [s].
        metrics: the rollout's metrics (samples ``t_1 .. t_steps``).
    """

    scenario: str
    rollout: int
    seed: int
    times: FloatArray
    states: FloatArray
    reference: FloatArray
    measurements: FloatArray
    commands: FloatArray
    applied: FloatArray
    applied_seq: NDArray[np.int64]
    solve_times: FloatArray
    send_times: FloatArray
    delays: FloatArray
    delivered: NDArray[np.bool_]
    success: NDArray[np.bool_]
    fallback: list[str]
    margins: dict[str, float]
    loop_wall_time: float
    solver_call_time: float
    discarded: int
    timeouts: int
    metrics: RolloutMetrics
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def solver_time_total(self) -> float:
        """Sum of the solve times [s]."""
        return float(np.nansum(self.solve_times))


def lap_checkpoints(world: World) -> FloatArray:
    """The lobe tips of the lemniscate, ``(+-a, 0)``: a lap passes both [m]."""
    a = world.reference.a
    return np.array([[a, 0.0], [-a, 0.0]])


class StepRecords:
    """The per-tick records of one rollout, appended as plain values (no array per tick).

    ``plant``: the state at each ``t_k`` (``UnicyclePlant.snapshot``); ``ticks``: the
    controller's answer of each tick that solved; ``idle``: the ticks without odometry.
    """

    def __init__(self) -> None:
        self.plant: list[tuple[float, float, float, float, float, int]] = []
        self.measured: list[Any] = []  # (3,) measurement or _NAN3
        self.measured_times: list[float] = []
        self.commands: list[Any] = []  # (2,) command or (nan, nan)
        self.solve_times: list[float] = []
        self.send_times: list[float] = []
        self.success: list[bool] = []
        self.fallback: list[str] = []
        self.delays: list[float] = []
        self.delivered: list[bool] = []
        self.add_plant: Callable[[tuple[float, float, float, float, float, int]], None] = (
            self.plant.append
        )

    def idle(self) -> None:
        """A tick without odometry: nothing measured, solved or sent."""
        self.measured.append(_NAN3)
        self.measured_times.append(math.nan)
        self.commands.append((math.nan, math.nan))
        self.solve_times.append(math.nan)
        self.send_times.append(math.nan)
        self.success.append(False)
        self.fallback.append(NO_ODOMETRY)
        self.delays.append(math.nan)
        self.delivered.append(False)


def finish_rollout(
    world: World,
    records: StepRecords,
    reference_states: FloatArray,
    segments: list[tuple[float, float, float, float, float, float, float]],
    lap_tolerance: float,
    dt: float,
) -> dict[str, Any]:
    """The arrays and figures of a finished run (the fields of :class:`RolloutResult`
    that come from the records, and ``extra``'s safety, levels and ticks in obstacle).

    Args:
        world: the scenario's world; records: the run's, with ``steps + 1`` plant rows.
        reference_states: (steps + 1, 3) reference at ``t_k``.
        segments: the plant's integrated pieces (``UnicyclePlant.segments``).
        lap_tolerance: ``batch.lap_tolerance`` [m]; dt: tick period [s].
    """
    steps = len(records.solve_times)
    times = np.arange(steps + 1, dtype=float) * dt
    plant = np.array(records.plant, dtype=float).reshape(-1, 6)
    states = np.ascontiguousarray(plant[:, :3])
    solve_times = np.array(records.solve_times, dtype=float)
    measurements = np.array(records.measured, dtype=float).reshape(-1, 3)
    measured_times = np.array(records.measured_times, dtype=float)
    obstacles = np.array(world.obstacle_tuples()).reshape(-1, 3)
    metrics = rollout_metrics(
        states[1:],
        reference_states[1:],
        obstacles,
        world.robot_radius,
        solve_times,
        checkpoints=lap_checkpoints(world),
        lap_tolerance=lap_tolerance,
        times=times[1:],
        moving=world.moving_obstacles,
    )
    ticked = np.isfinite(measured_times)
    gaps = np.full(steps, math.inf)
    gaps[ticked] = disc_clearance(
        measurements[ticked], measured_times[ticked], obstacles, world.moving_obstacles,
        world.robot_radius,
    )  # fmt: skip
    levels = np.array(
        [
            int(tick_level(name, "", gap)[0]) if ok else -1
            for name, gap, ok in zip(records.fallback, gaps.tolist(), ticked.tolist(), strict=True)
        ],
        dtype=np.int64,
    )
    safety = continuous_safety(
        np.array(segments), obstacles, world.moving_obstacles, world.robot_radius
    )
    return {
        "times": times,
        "states": states,
        "measurements": measurements,
        "commands": np.array(records.commands, dtype=float).reshape(-1, 2),
        "applied": np.ascontiguousarray(plant[:, 3:5]),
        "applied_seq": np.array([row[5] for row in records.plant], dtype=np.int64),
        "solve_times": solve_times,
        "send_times": np.array(records.send_times, dtype=float),
        "delays": np.array(records.delays, dtype=float),
        "delivered": np.array(records.delivered, dtype=bool),
        "success": np.array(records.success, dtype=bool),
        "fallback": records.fallback,
        "metrics": metrics,
        "reference": reference_states,
        "safety": safety.to_dict(),
        "levels": levels,
        "in_obstacle_ticks": int(np.sum(gaps < 0.0)),
    }
