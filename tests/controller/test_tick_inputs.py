"""The solve path's per-tick helpers give the floats of the numpy formulas they replace,
and the comparison script finds a changed result."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from wifi_mpc_controller.backends import Plan
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.detour import detour_reference
from wifi_mpc_controller.plan_grid import PlanGrid
from wifi_mpc_controller.tick_inputs import clip_inputs, continuous_reference, near

_TWO_PI = 2.0 * math.pi
SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "compare_controller.py"


def _numpy_continuous(reference: np.ndarray, heading: float) -> np.ndarray:
    """The formula the controller used before (the specification)."""
    out = reference.copy()
    headings = out[:, 2]
    headings[1:] -= _TWO_PI * np.cumsum(np.round(np.diff(headings) / _TWO_PI))
    headings += _TWO_PI * round((heading - headings[0]) / _TWO_PI)
    return out


def _headings(rng: np.random.Generator, kind: int, rows: int) -> np.ndarray:
    if kind == 0:  # wrapped into (-pi, pi]: the reference's atan2 headings
        return np.angle(np.exp(1j * np.cumsum(rng.normal(0.0, 0.6, rows))))
    if kind == 1:  # exact half turns, signed zeros, whole turns
        values = [-0.0, 0.0, math.pi, -math.pi, 0.5 * _TWO_PI, 1.5 * _TWO_PI, -1.5 * _TWO_PI]
        return rng.choice(values, rows)
    return rng.normal(0.0, 20.0, rows)  # many turns


def test_continuous_reference_gives_the_numpy_formulas_floats_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    for trial in range(20000):
        reference = rng.normal(size=(11, 3))
        reference[:, 2] = _headings(rng, trial % 3, 11)
        heading = float(rng.choice([rng.normal(0.0, 30.0), -0.0, 0.0, math.pi, 7 * math.pi]))
        expected = _numpy_continuous(reference, heading)
        got = continuous_reference(reference, heading)
        assert np.array_equal(got, expected), (reference[:, 2], heading)
        assert np.array_equal(np.signbit(got), np.signbit(expected))
        assert got is not reference and np.array_equal(reference[:, :2], got[:, :2])


@pytest.mark.parametrize("horizon", [1, 3, 10])
def test_plan_shift_equals_vstack_and_repeat(horizon: int) -> None:
    rng = np.random.default_rng(horizon)
    grid = PlanGrid.of(ControllerConfig.from_dict({"horizon": horizon}))
    plan = Plan(
        states=rng.normal(size=(horizon + 1, 5)),
        inputs=rng.normal(size=(horizon, 4))[:, 1:3],  # a strided view, as a backend may give
        slacks=rng.normal(size=(horizon, 1)),
    )
    for k in range(horizon):
        for _ in range(2):  # built, then from the cache
            shifted = grid.shifted_plan(plan, k)
            for name in ("states", "inputs", "slacks"):
                array = getattr(plan, name)
                expected = np.vstack([array[k:], np.repeat(array[-1:], k, axis=0)])
                got = getattr(shifted, name)
                assert np.array_equal(got, expected) and got.flags.c_contiguous
                assert not np.shares_memory(got, array)


def test_near_is_false_only_where_the_detour_moves_nothing() -> None:
    rng = np.random.default_rng(3)
    clear = 0
    for _ in range(3000):
        start = rng.uniform(-1.5, 1.5, 2)
        heading = rng.uniform(-math.pi, math.pi)
        steps = np.arange(11)[:, None] * 0.06 * np.array([math.cos(heading), math.sin(heading)])
        reference = np.column_stack([start + steps, np.full(11, heading)])
        obstacles = [(float(x), float(y), float(r)) for x, y, r in rng.uniform(-1, 1, (3, 3))]
        obstacles = [(x, y, 0.1 + 0.3 * abs(r)) for x, y, r in obstacles]
        margin = 0.03
        sides = {0: 1.0, 2: -1.0}
        detoured = detour_reference(reference[0], reference, obstacles, margin, sides)
        if not near(reference, obstacles, margin):
            clear += 1
            assert detoured is reference and sides == {}
    assert 100 < clear < 2900  # both cases occur


def test_clip_inputs_is_np_clip() -> None:
    values = np.random.default_rng(5).normal(0.0, 2.0, (10, 2))
    values[0] = [-0.0, 0.0]
    lower, upper = np.array([-0.5, -1.0]), np.array([0.5, 1.0])
    got = clip_inputs(values, lower, upper)
    expected = np.clip(values, lower, upper)
    assert np.array_equal(got, expected) and np.array_equal(np.signbit(got), np.signbit(expected))


def test_the_comparison_finds_a_changed_result(load_script: Callable[[str], ModuleType]) -> None:
    compare = load_script("compare_controller")
    calls, states, counters = compare._reference_loop({}, 3)
    same = ([dict(call) for call in calls], states.copy(), dict(counters))
    for call in same[0]:
        call["solve_time"] += 1.0  # the time is not compared
    assert compare.first_difference((calls, states, counters), same) == ""
    changed = [dict(call) for call in calls]
    changed[1]["u"] = changed[1]["u"] + np.array([0.0, 1e-16 + abs(changed[1]["u"][1]) * 1e-15])
    assert "call 1: u differs" in compare.first_difference(
        (calls, states, counters), (changed, states, counters)
    )
    moved = states.copy()
    moved[-1, 0] = np.nextafter(moved[-1, 0], np.inf)
    assert compare.first_difference((calls, states, counters), (calls, moved, counters)) == (
        "plant states differ"
    )
