"""Scenario files: every parameter of one experimental condition in one YAML file.

A scenario names the link, controller, plant and world configurations (each
validated by its own package's ``from_dict``), the horizon of the run, the seed
and the number of rollouts. The same files drive the batch experiments
(:mod:`wifi_nmpc_bringup.batch.loop`) and the ROS graph (section ``graph``, whose
keys the graph code defines; see :func:`load_scenario`).

Top-level keys (``docs/experiments.md`` lists every nested key)::

    name: S2                # [-] short name, used in file names and tables
    description: "..."      # free text
    seed: 2                 # [-] integer >= 0; every random draw flows from it
    steps: 200              # [-] control steps of one rollout, >= 1
    dt: 0.1                 # [s] control period h (controller.dt must agree)
    rollouts: 8             # [-] rollouts of the batch experiment, >= 1
    link: {...}             # wifi6_link_emulator LinkConfig (enabled: false = ideal)
    controller: {...}       # wifi_mpc_controller ControllerConfig, plus
                            #   calibrate: true -> nominal_delay, tau_max, delta_p99
                            #   computed from the link model before the run
    plant: {...}            # unicycle_sim PlantConfig
    world: {...}            # unicycle_sim WorldConfig
    batch: {...}            # batch-loop settings (BatchConfig below), optional
    graph: {...}            # ROS graph settings, optional (config.graph.GraphConfig)
    link_changes: [...]     # link changes mid-run, optional (wifi6_link_emulator.schedule)
    monitor: {...}          # online latency monitor, optional (wifi_mpc_controller MonitorConfig)

``seed`` and ``dt`` are validated by :class:`wifi_nmpc_common.run.RunConfig`, the
class the nodes read their section ``run`` with. ``controller.calibrate`` is a
scenario key, not a controller one: :func:`scenario_from_dict` takes it out of
the controller section and :meth:`Scenario.to_dict` writes it back (only when
true), here and nowhere else; a resolved scenario (calibration applied,
:mod:`wifi_nmpc_bringup.config.calibration`) carries none.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from unicycle_sim.plant import PlantConfig
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.schedule import LinkChange, LinkSchedule
from wifi6_link_emulator.streams import TWT_PHASE_RANDOM, rollout_link_config, split_twt_phase
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.config.graph import GraphConfig
from wifi_nmpc_common.ament import share_directory
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.schema import Section, setting
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_bool,
    require_int,
    require_mapping,
    require_non_negative,
)
from wifi_nmpc_common.world.reference import Lemniscate
from wifi_nmpc_common.world.world import WorldConfig
from wifi_nmpc_common.yaml_files import load_yaml_file

PACKAGE = "wifi_nmpc_bringup"
SCENARIO_SUBDIRECTORY = "scenarios"  # of share/wifi_nmpc_bringup/, where setup.py installs them

PAPER_CONDITIONS = ("S1", "S2", "S3", "S4", "S4d")

TOP_LEVEL_KEYS = (
    "name",
    "description",
    "seed",
    "steps",
    "dt",
    "rollouts",
    "link",
    "controller",
    "plant",
    "world",
    "batch",
    "graph",
    "link_changes",
    "monitor",
)

_DT_TOLERANCE = 1e-12
CALIBRATE_KEY = "calibrate"  # in section controller: calibrate it from the link first


def _compute_time(field: str, value: object) -> float | str:
    """A number of seconds in [0, inf), or ``measured``."""
    if isinstance(value, str):
        if value != "measured":
            raise ConfigError(
                field, f"must be 'measured' or a number of seconds in [0, inf), got {value!r}"
            )
        return value
    return require_non_negative(field, value)


@dataclass(frozen=True)
class BatchConfig(Section):
    """Section ``batch``: how the one-process closed loop times its commands."""

    FIELD = "batch"

    compute_time: float | str = setting(
        0.005,
        "time from the measurement at t_k to sending the command: fixed (deterministic bit "
        "for bit) or 'measured' (each solve's wall time; realistic, not bit-for-bit "
        "reproducible)",
        "s",
        parse=_compute_time,
    )
    calibration_packets: int = setting(
        2000,
        "packets sent through the link model (on the control timeline) to calibrate the tube "
        "when controller.calibrate is true",
        low=10,
        high=10_000_000,
    )
    lap_tolerance: float = setting(
        0.5,
        "a rollout completes the lap when its final position error and its closest approach "
        "to each lobe tip are below this",
        "m",
        low=0.0,
        low_open=True,
    )
    residual_rollouts: int = setting(
        2,
        "calibration rollouts of the wireless-aware controller's quantile tube (their "
        "one-step prediction errors size it)",
        low=1,
        high=1000,
    )


@dataclass(frozen=True)
class Scenario:
    """One experimental condition, validated (see the module docstring for the keys)."""

    name: str
    description: str
    seed: int
    steps: int
    dt: float
    rollouts: int
    link: LinkConfig
    controller: ControllerConfig
    plant: PlantConfig
    world: WorldConfig
    calibrate: bool = False
    batch: BatchConfig = field(default_factory=BatchConfig)
    graph: GraphConfig | None = None
    source: str = ""
    twt_phase_pinned: bool = True
    """``link.twt.phase`` is a number; else (``random`` or missing) drawn per rollout."""
    link_changes: tuple[LinkChange, ...] = ()
    monitor: MonitorConfig = field(default_factory=MonitorConfig)

    @property
    def link_schedule(self) -> LinkSchedule:
        """The link and its changes mid-run (``link_changes``), TWT phase as parsed."""
        return LinkSchedule(self.link, self.link_changes)

    def rollout_link_schedule(self, rollout: int | str) -> LinkSchedule:
        """Rollout ``rollout``'s link (:meth:`rollout_link`) and the changes applied to it."""
        base = self.rollout_link(rollout)
        if base == self.link:
            return self.link_schedule
        return LinkSchedule.from_list(base, self.link_schedule.to_list(), "link_changes")

    @property
    def duration(self) -> float:
        """Length of one rollout, ``steps * dt`` [s]."""
        return self.steps * self.dt

    @property
    def run(self) -> RunConfig:
        """Section ``run`` of the nodes: the seed and the control period."""
        return RunConfig(seed=self.seed, dt=self.dt)

    @property
    def graph_config(self) -> GraphConfig:
        """Section ``graph``, its defaults when the scenario has none."""
        return self.graph if self.graph is not None else GraphConfig()

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (YAML/JSON-ready) that :func:`scenario_from_dict` reads back."""
        controller = dict(self.controller.to_dict())
        if self.calibrate:
            controller[CALIBRATE_KEY] = True
        data: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "steps": self.steps,
            "dt": self.dt,
            "rollouts": self.rollouts,
            "link": self._link_dict(),
            "controller": controller,
            "plant": self.plant.to_dict(),
            "world": self.world.to_dict(),
            "batch": self.batch.to_dict(),
        }
        if self.graph is not None:
            data["graph"] = self.graph.to_dict()
        if self.link_changes:
            data["link_changes"] = self.link_schedule.to_list()
        if self.monitor != MonitorConfig():
            data["monitor"] = self.monitor.to_dict()
        return data

    def _link_dict(self) -> dict[str, Any]:
        link = self.link.to_dict()
        if not self.twt_phase_pinned:
            link["twt"] = {**link["twt"], "phase": TWT_PHASE_RANDOM}
        return link

    def rollout_link(self, rollout: int | str) -> LinkConfig:
        """The link of rollout ``rollout``: its TWT phase drawn from the seed unless pinned."""
        return rollout_link_config(self.link, self.twt_phase_pinned, self.seed, rollout)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level fields changed (``rollouts``, ``steps``, ``controller``...)."""
        return dataclasses.replace(self, **changes)

    def with_controller(self, **changes: Any) -> Scenario:
        """A copy whose controller config has ``changes`` applied (re-validated)."""
        data = {**self.controller.to_dict(), **changes}
        return dataclasses.replace(self, controller=ControllerConfig.from_dict(data))


def scenario_from_dict(data: Mapping[str, Any], source: str = "") -> Scenario:
    """Validate a scenario mapping (as read from YAML) and build the :class:`Scenario`.

    Raises:
        ConfigError: naming the dotted field and the allowed values.
    """
    require_mapping("", data)
    reject_unknown_keys("", data, TOP_LEVEL_KEYS)
    for key in ("name", "seed", "steps", "dt", "link", "controller"):
        if key not in data:
            raise ConfigError(key, "is required")
    name = data["name"]
    if not isinstance(name, str) or not name or any(c in name for c in "/\\ \t\n"):
        raise ConfigError(
            "name", f"must be a non-empty string without spaces or slashes, got {name!r}"
        )
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError("description", f"must be a string, got {description!r}")
    run = RunConfig.from_dict({"seed": data["seed"], "dt": data["dt"]}, "")
    seed, dt = run.seed, run.dt
    steps = require_int("steps", data["steps"], low=1, high=1_000_000)
    rollouts = require_int("rollouts", data.get("rollouts", 8), low=1, high=100_000)

    link_data, twt_phase_pinned = split_twt_phase(require_mapping("link", data["link"]))
    link = LinkConfig.from_dict(link_data, "link")
    schedule = LinkSchedule.from_list(link, data.get("link_changes"), "link_changes")
    monitor_data = require_mapping("monitor", data.get("monitor", {}))
    monitor = MonitorConfig.from_dict(monitor_data, "monitor")

    controller_data = dict(require_mapping("controller", data["controller"]))
    calibrate = require_bool(
        f"controller.{CALIBRATE_KEY}", controller_data.pop(CALIBRATE_KEY, False)
    )
    controller_data.setdefault("dt", dt)
    controller = ControllerConfig.from_dict(controller_data, "controller")
    if abs(controller.dt - dt) > _DT_TOLERANCE:
        raise ConfigError(
            "controller.dt", f"must equal the scenario's dt = {dt:g} s, got {controller.dt:g}"
        )
    plant = PlantConfig.from_dict(require_mapping("plant", data.get("plant", {})), "plant")
    world = WorldConfig.from_dict(require_mapping("world", data.get("world", {})), "world")
    batch = BatchConfig.from_dict(require_mapping("batch", data.get("batch", {})), "batch")
    graph = (
        GraphConfig.from_dict(require_mapping("graph", data["graph"]), "graph")
        if data.get("graph") is not None
        else None
    )

    reference = Lemniscate(world.reference)
    peak_speed = reference.peak_speed()
    if peak_speed > controller.v_max:
        raise ConfigError(
            "world.reference.period",
            f"the reference's peak speed {peak_speed:.3f} m/s exceeds controller.v_max = "
            f"{controller.v_max:g} m/s; lengthen the period or shrink a",
        )
    peak_turn = reference.peak_turn_rate()
    if peak_turn > controller.omega_max:
        raise ConfigError(
            "world.reference.period",
            f"the reference's peak turn rate {peak_turn:.3f} rad/s exceeds "
            f"controller.omega_max = {controller.omega_max:g} rad/s",
        )
    start = plant.start_state(reference.state(0.0))
    for index, obstacle in enumerate(world.obstacles):
        clearance = obstacle.distance(float(start[0]), float(start[1])) - obstacle.radius
        if clearance < world.robot_radius:
            raise ConfigError(
                "plant.initial_state",
                f"the robot starts at ({start[0]:.3f}, {start[1]:.3f}) m, inside "
                f"world.obstacles[{index}] (clearance {clearance:.3f} m < robot_radius "
                f"{world.robot_radius:g} m); move the start or the obstacle",
            )
    return Scenario(
        name=name,
        description=description,
        seed=seed,
        steps=steps,
        dt=dt,
        rollouts=rollouts,
        link=link,
        controller=controller,
        plant=plant,
        world=world,
        calibrate=calibrate,
        batch=batch,
        graph=graph,
        source=source,
        twt_phase_pinned=twt_phase_pinned,
        link_changes=schedule.changes,
        monitor=monitor,
    )


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve a scenario file: an existing path, or a shipped name like ``S2``."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    try:
        directory = scenario_directory()
    except WifiNmpcError as error:
        raise ConfigError(
            "scenario", f"no file {str(name_or_path)!r}, and no shipped scenarios: {error}"
        ) from error
    shipped = directory / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    available = ", ".join(shipped_scenarios())
    raise ConfigError(
        "scenario",
        f"no file {str(name_or_path)!r} and no shipped scenario of that name in "
        f"{directory} ({available})",
    )


def scenario_directory() -> Path:
    """``share/wifi_nmpc_bringup/scenarios`` of the installed package (ament index).

    Raises:
        WifiNmpcError: the package is not in the ament index (AMENT_PREFIX_PATH).
    """
    return share_directory(PACKAGE) / SCENARIO_SUBDIRECTORY


def shipped_scenarios() -> list[str]:
    """Names of the scenario files installed in :func:`scenario_directory`."""
    return sorted(path.stem for path in scenario_directory().glob("*.yaml"))


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (a path, or a shipped name such as ``S4``).

    Raises:
        ConfigError: the file is missing, not YAML, or a value is invalid; the
            message names the file and the dotted field.
    """
    resolved = scenario_path(path)
    data = load_yaml_file(resolved)
    if not isinstance(data, Mapping):
        raise ConfigError(str(resolved), "must hold a mapping of scenario keys at top level")
    try:
        return scenario_from_dict(data, source=str(resolved))
    except ConfigError as error:
        raise ConfigError(
            f"{resolved.name}: {error.field}", str(error).split(": ", 1)[-1]
        ) from error
