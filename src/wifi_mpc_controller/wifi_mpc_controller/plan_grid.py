"""Where the wireless-aware OCP's stages fall on the plan's slots (``plan_step``).

The plan the actuator's buffer plays has slots of the control period h. With
``plan_step`` m the OCP keeps N stages but stage 0 (the hold stage: from the
predicted effect time to the end of its slot) spans one slot and every later
stage m slots, so the plan sent is 1 + (N - 1) m slots long (each stage's input
repeated over its slots) for the cost of an N-stage OCP: a 2 s plan at N = 10,
m = 2, where N = 20 stages of h cost about four times as much per tick
(docs/controller.md).

Stage k starts at slot ``starts[k]`` (0, 1, 1 + m, 1 + 2m, ...; ``starts[N]`` is
the plan's end): its reference row is that slot's, the moving discs' centres of
its constraint those at its end. With m = 1 every map here is the identity and
:class:`~wifi_mpc_controller.controller.Controller` keeps its one-slot path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.backends import Plan
from wifi_mpc_controller.config import ControllerConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class PlanGrid:
    """The stages' slots: ``starts`` (N + 1,) [slots] and ``counts`` (N,) slots per stage."""

    starts: IntArray
    counts: IntArray

    @classmethod
    def of(cls, config: ControllerConfig) -> PlanGrid:
        """The grid of ``config`` (its ``horizon`` and ``plan_step``)."""
        n, step = config.horizon, config.plan_step
        starts = np.array([0] + [1 + (k - 1) * step for k in range(1, n + 1)], dtype=np.int64)
        return cls(starts=starts, counts=np.diff(starts))

    @property
    def coarse(self) -> bool:
        """Whether any stage spans more than one slot (plan_step > 1)."""
        return bool(np.any(self.counts > 1))

    @property
    def slots(self) -> int:
        """Length of the plan sent [slots]."""
        return int(self.starts[-1])

    def stage_reference(
        self, states: FloatArray, inputs: FloatArray, lead: int
    ) -> tuple[FloatArray, FloatArray]:
        """The reference rows of the stages (N + 1 states, N inputs) from rows that start
        ``lead`` slots before the plan's slot 0 (one row per slot)."""
        return states[lead + self.starts], inputs[lead + self.starts[:-1]]

    def centre_rows(self, lead: int) -> IntArray:
        """Rows of the moving discs' centres (row j: slot j + 1's start) at each stage's end."""
        return lead + self.starts[1:] - 1

    def expand(self, values: FloatArray) -> FloatArray:
        """Per-stage rows (N, ...) repeated over each stage's slots (plan slots, ...)."""
        if not self.coarse:
            return values
        return np.repeat(values, self.counts, axis=0)

    def shifted(self, values: FloatArray, slots: int) -> FloatArray:
        """Per-stage rows of a plan moved ``slots`` later on the slot grid: the slot each
        stage now starts at, read from the old plan (its last row past the end)."""
        fine = self.expand(values)
        index = np.minimum(self.starts[:-1] + slots, fine.shape[0] - 1)
        return np.asarray(fine[index])

    def shifted_nodes(self, states: FloatArray, slots: int) -> FloatArray:
        """Node states (N + 1, ...) moved ``slots`` later: each new node takes the old node
        at or before its slot (a warm start's linearisation point, not a prediction)."""
        targets = self.starts + slots
        index = np.searchsorted(self.starts, targets, side="right") - 1
        return np.asarray(states[np.clip(index, 0, states.shape[0] - 1)])

    def shifted_plan(self, plan: Plan, slots: int) -> Plan:
        """A warm start: ``plan`` moved ``slots`` later (with m = 1 the plan shifted by
        ``slots`` stages, its last stage repeated)."""
        return Plan(
            states=self.shifted_nodes(plan.states, slots),
            inputs=self.shifted(plan.inputs, slots),
            slacks=self.shifted(plan.slacks, slots),
        )
