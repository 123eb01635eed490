"""The batch experiment's jobs, their answers and their order (pure, picklable).

Jobs cross the pipes to the worker processes (:mod:`wifi_nmpc_bringup.batch.workers`):

- :class:`PrepareJob` -> :class:`Prepared`: the calibrated scenario and, with a
  fixed compute time, every rollout's link outcomes
  (:func:`~wifi_nmpc_bringup.batch.loop.rollout_link_outcomes`), so no delay
  table crosses a pipe and the rollout loops do not run the link again; with a
  measured compute time, the link's contention tables, built once;
- :class:`AttachJob` -> no answer: keep tables built elsewhere;
- :class:`RolloutJob` -> :class:`RolloutDone`.

:class:`Schedule` is the experiment's order of work: the preparations first,
the rollouts of scenarios that need none at once, a scenario's rollouts as soon
as its preparation is back; it collects the answers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from wifi6_link_emulator.contention import ContentionModel
from wifi_nmpc_bringup.batch.loop import LinkOutcomes, RolloutResult
from wifi_nmpc_bringup.config.calibration import Calibration
from wifi_nmpc_bringup.config.scenario import Scenario, scenario_from_dict
from wifi_nmpc_common.errors import WifiNmpcError


@dataclass(frozen=True)
class PrepareJob:
    """Calibrate a scenario (as a mapping) and run or build what its rollouts need."""

    scenario: dict[str, Any]


@dataclass(frozen=True)
class RolloutJob:
    """Run rollout ``rollout`` of a prepared scenario (as a mapping).

    Attributes:
        tables_key: key of the contention tables the worker must hold (None: none).
        link: the rollout's link outcomes, run during the preparation (None: the
            rollout runs its link itself).
    """

    scenario: dict[str, Any]
    rollout: int
    tables_key: str | None = None
    link: LinkOutcomes | None = None


@dataclass(frozen=True)
class AttachJob:
    """Keep contention ``tables`` under ``key`` (built by another worker's preparation)."""

    key: str
    tables: ContentionModel


Job = PrepareJob | RolloutJob | AttachJob


@dataclass(frozen=True)
class Prepared:
    """A scenario ready to run: its calibrated form, the calibration used, the link's tables.

    Attributes:
        scenario: the scenario as a mapping, controller calibrated if asked.
        calibration: the calibration applied (None: not asked for).
        time: wall time of the preparation [s].
        tables_key: key of the link's contention tables (None: not shipped).
        tables: the tables, built once and shipped to every worker (only with
            a measured compute time: otherwise ``link`` holds what the rollouts need).
        link: per rollout (index = rollout), its link outcomes run here (empty:
            ideal link or measured compute time).
    """

    scenario: dict[str, Any]
    calibration: Calibration | None
    time: float
    tables_key: str | None = None
    tables: ContentionModel | None = None
    link: tuple[LinkOutcomes, ...] = ()

    def rollout_jobs(self, rollouts: int) -> list[RolloutJob]:
        """The ``rollouts`` rollout jobs of the prepared scenario."""
        return [
            RolloutJob(self.scenario, r, self.tables_key, self.link[r] if self.link else None)
            for r in range(rollouts)
        ]


@dataclass(frozen=True)
class RolloutDone:
    """A rollout's result and the controller build it needed [s] (0: reused)."""

    result: RolloutResult
    build_time: float


class JobKind(StrEnum):
    """What a :class:`Tag` names."""

    PREPARE = "prepare"
    ROLLOUT = "rollout"


@dataclass(frozen=True)
class Tag:
    """Which job an answer belongs to: its kind and the scenario's index."""

    kind: JobKind
    index: int


class Schedule:
    """The jobs of an experiment over ``scenarios`` and the answers collected."""

    def __init__(self, scenarios: Sequence[Scenario]) -> None:
        self.scenarios = list(scenarios)
        self.prepared: list[Prepared | None] = [None] * len(self.scenarios)
        self.results: list[list[RolloutResult]] = [[] for _ in self.scenarios]
        self.build_time = 0.0
        self.prepare_time = 0.0

    @staticmethod
    def needs_preparation(scenario: Scenario) -> bool:
        """A calibration to run or a link to prepare."""
        return bool(scenario.calibrate or scenario.link.enabled)

    def first_jobs(self) -> list[tuple[Tag, Job]]:
        """Every preparation, then the rollouts of the scenarios that need none."""
        jobs: list[tuple[Tag, Job]] = [
            (Tag(JobKind.PREPARE, index), PrepareJob(scenario.to_dict()))
            for index, scenario in enumerate(self.scenarios)
            if self.needs_preparation(scenario)
        ]
        for index, scenario in enumerate(self.scenarios):
            if not self.needs_preparation(scenario):
                jobs += self._prepared(index, Prepared(scenario.to_dict(), None, 0.0))
        return jobs

    def _prepared(self, index: int, ready: Prepared) -> list[tuple[Tag, Job]]:
        self.prepared[index] = ready
        rollouts = ready.rollout_jobs(self.scenarios[index].rollouts)
        return [(Tag(JobKind.ROLLOUT, index), job) for job in rollouts]

    def take(self, tag: Tag, answer: Any) -> list[tuple[Tag, Job]]:
        """Record one answer; the jobs it makes possible (a preparation's rollouts)."""
        if tag.kind is JobKind.PREPARE:
            self.prepare_time += answer.time
            return self._prepared(tag.index, answer)
        self.results[tag.index].append(answer.result)
        self.build_time += answer.build_time
        return []

    def conditions(self) -> list[tuple[Scenario, Calibration | None, list[RolloutResult]]]:
        """Per scenario: the calibrated scenario, its calibration, its rollouts in order."""
        out = []
        for prepared, results in zip(self.prepared, self.results, strict=True):
            if prepared is None:  # pragma: no cover - every scenario is prepared
                raise WifiNmpcError("a scenario was not prepared")
            ordered = sorted(results, key=lambda r: r.rollout)
            out.append((scenario_from_dict(prepared.scenario), prepared.calibration, ordered))
        return out
