"""Tube margins: vanish at delta_P99 = 0, grow with it, clip when the input set would empty."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.margins import state_rule_margins, tube_margins


@pytest.mark.parametrize("rule", ["state", "paper"])
def test_margins_grow_with_delta_and_vanish_at_zero(rule: str) -> None:
    deltas = [0.0, 0.001, 0.002, 0.005, 0.01, 0.02]
    margins = [
        tube_margins(
            ControllerConfig.from_dict({"variant": "tube", "tightening": rule, "delta_p99": d})
        )
        for d in deltas
    ]
    assert margins[0].obstacle == margins[0].v == margins[0].omega == 0.0
    v = [m.v for m in margins]
    omega = [m.omega for m in margins]
    assert all(b > a for a, b in itertools.pairwise(v))
    assert all(b > a for a, b in itertools.pairwise(omega))
    obstacle = [m.obstacle for m in margins]
    if rule == "state":
        assert all(b > a for a, b in itertools.pairwise(obstacle))
    else:
        assert obstacle == [0.0] * len(deltas)  # the paper tightens inputs only


def test_state_rule_closed_form() -> None:
    obstacle, v, omega = state_rule_margins(0.002, 0.1, 0.8, 2.0, horizon=10)
    assert obstacle == pytest.approx(2 * 0.8 * 0.002 * (1 + 2.0 * 0.1))
    # the deviation is to be recovered over the horizon, N h = 1 s
    assert v == pytest.approx(obstacle / 1.0)
    assert omega == pytest.approx(2 * 2.0 * 0.002 / 1.0)


def test_state_rule_at_the_dense_link_keeps_most_of_the_input_set() -> None:
    # delta_P99 ~ 92 ms (32 STAs, SP = 190 ms): the tube keeps ~80 % of the limits
    margins = tube_margins(ControllerConfig.from_dict({"variant": "tube", "delta_p99": 0.092}))
    assert not margins.clipped
    assert margins.v == pytest.approx(2 * 0.8 * 0.092 * 1.2 / 1.0)
    assert margins.omega == pytest.approx(2 * 2.0 * 0.092 / 1.0)
    assert margins.obstacle == pytest.approx(2 * 0.8 * 0.092 * 1.2)


def test_paper_rule_is_l_u_times_delta() -> None:
    margins = tube_margins(
        ControllerConfig.from_dict({"variant": "tube", "tightening": "paper", "delta_p99": 0.00192})
    )
    assert margins.v == pytest.approx(0.00192)
    assert margins.omega == pytest.approx(0.00192)


def test_large_delta_clips_and_flags() -> None:
    margins = tube_margins(ControllerConfig.from_dict({"variant": "tube", "delta_p99": 0.5}))
    assert margins.clipped
    assert margins.v == pytest.approx(0.9 * 0.8)
    assert margins.omega == pytest.approx(0.9 * 2.0)


@pytest.mark.parametrize("variant", ["nmpc", "delay_compensated"])
def test_non_tube_variants_use_no_margin(variant: str) -> None:
    margins = tube_margins(ControllerConfig.from_dict({"variant": variant, "delta_p99": 0.01}))
    assert (margins.obstacle, margins.v, margins.omega) == (0.0, 0.0, 0.0)
    assert np.isfinite(margins.obstacle)
