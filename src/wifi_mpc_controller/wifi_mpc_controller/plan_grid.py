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

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.backends import Plan
from wifi_mpc_controller.config import ControllerConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class PlanGrid:
    """The stages' slots: ``starts`` (N + 1,) [slots], ``counts`` (N,) slots per stage;
    ``coarse``: a stage spans more than one slot (plan_step > 1). ``stage_shift[k]`` and
    ``node_shift[k]``: for a plan moved k slots later, the old stage (node) each new
    stage (node) reads (the one holding its start slot; the last past the end)."""

    starts: IntArray
    counts: IntArray
    coarse: bool
    stage_shift: tuple[IntArray, ...]
    node_shift: tuple[IntArray, ...]
    _flat: dict[tuple[int, int, int], NDArray[np.intp]] = field(
        default_factory=dict, compare=False, repr=False
    )  # flat gather indices per (slots, array, width), built on first use

    @classmethod
    def of(cls, config: ControllerConfig) -> PlanGrid:
        """The grid of ``config`` (its ``horizon`` and ``plan_step``)."""
        n, step = config.horizon, config.plan_step
        starts = np.array([0] + [1 + (k - 1) * step for k in range(1, n + 1)], dtype=np.int64)
        slots = int(starts[-1])

        def holder(targets: IntArray, last: int) -> IntArray:
            index = np.searchsorted(starts, targets, side="right") - 1
            return np.asarray(np.clip(index, 0, last), dtype=np.int64)

        return cls(
            starts=starts,
            counts=np.diff(starts),
            coarse=step > 1 and n > 1,
            stage_shift=tuple(holder(starts[:-1] + k, n - 1) for k in range(slots)),
            node_shift=tuple(holder(starts + k, n) for k in range(slots)),
        )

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

    def shifted_plan(self, plan: Plan, slots: int) -> Plan:
        """A warm start: ``plan`` moved ``slots`` (0 .. plan slots - 1) later; each new
        stage and node takes the old one holding its start slot (with m = 1: the plan
        shifted by ``slots`` stages, its last stage repeated). The nodes are a warm
        start's linearisation point, not a prediction. New C-contiguous arrays, each
        by one gather through flat indices built once per shift (the tick's hot path)."""
        stages = self.stage_shift[slots]
        return Plan(
            states=self._gather(plan.states, self.node_shift[slots], slots, 0),
            inputs=self._gather(plan.inputs, stages, slots, 1),
            slacks=self._gather(plan.slacks, stages, slots, 2),
        )

    def _gather(self, array: FloatArray, rows: IntArray, slots: int, which: int) -> FloatArray:
        """``array[rows]`` as a new contiguous array (the same values, one flat gather)."""
        width = array.shape[1]
        key = (slots, which, width)
        index = self._flat.get(key)
        if index is None:
            index = (rows[:, None] * width + np.arange(width)).astype(np.intp)
            self._flat[key] = index
        gathered: FloatArray = np.ascontiguousarray(array).ravel()[index]
        return gathered
