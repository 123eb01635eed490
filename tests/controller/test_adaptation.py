"""Retuning from the monitor: hysteresis, bounded rate, and the controller's interface."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from wifi_mpc_controller.adaptation import ControllerRetuner, DelayFigures, LatencyAdapter
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.monitor import LatencyEstimate
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.reference import Lemniscate


def estimate(d_bar: float, delta: float, p99: float, **changes: object) -> LatencyEstimate:
    """An estimate whose predicted figures are the given ones [s]."""
    values: dict[str, object] = {f.name: math.nan for f in dataclasses.fields(LatencyEstimate)}
    values.update(time=0.0, source="feedback", valid=True, samples=40, lost=0)
    values.update(twt_aliased=False, changes=0, change_pending=False)
    values.update(predicted_d_bar=d_bar, predicted_delta_p99=delta, predicted_p99=p99)
    values.update(changes)
    return LatencyEstimate(**values)  # type: ignore[arg-type]


CONFIG = MonitorConfig(enabled=True, rate_up=0.2, rate_down=0.05, hysteresis=0.1)
START = DelayFigures(0.001, 0.001, 0.002)


def test_small_changes_stay_inside_the_hysteresis_band() -> None:
    adapter = LatencyAdapter(CONFIG, START)
    assert adapter.step(0.0, estimate(0.001, 0.001, 0.002)) is None
    assert adapter.step(0.1, estimate(0.0012, 0.0015, 0.0025)) is None  # < 10 % + 1 ms
    assert adapter.figures == START


def test_rises_fast_and_falls_slowly_at_the_bounded_rates() -> None:
    adapter = LatencyAdapter(CONFIG, START)
    adapter.step(0.0, estimate(0.001, 0.001, 0.002))
    figures = adapter.step(0.1, estimate(0.09, 0.09, 0.18))
    assert figures is not None
    assert figures.delta_p99 == pytest.approx(0.001 + 0.2 * 0.1)
    for k in range(2, 12):
        adapter.step(0.1 * k, estimate(0.09, 0.09, 0.18))
    assert adapter.figures.delta_p99 == pytest.approx(0.09)
    falling = adapter.step(1.2, estimate(0.001, 0.001, 0.002))
    assert falling is not None
    assert falling.delta_p99 == pytest.approx(0.09 - 0.05 * 0.1)
    assert falling.tau_max >= falling.nominal_delay


def test_invalid_or_settling_estimates_move_nothing() -> None:
    adapter = LatencyAdapter(CONFIG, START)
    adapter.step(0.0, estimate(0.001, 0.001, 0.002))
    assert adapter.step(0.1, estimate(0.09, 0.09, 0.18, valid=False)) is None
    assert adapter.step(0.2, estimate(0.09, 0.09, 0.18, change_pending=True)) is None
    assert adapter.step(0.3, estimate(math.nan, 0.09, 0.18)) is None
    off = LatencyAdapter(dataclasses.replace(CONFIG, adapt=False), START)
    assert off.step(0.4, estimate(0.09, 0.09, 0.18)) is None


def test_the_retuner_moves_the_tube_margins_and_keeps_the_warm_start() -> None:
    config = ControllerConfig.from_dict({"variant": "tube", "delta_p99": 0.001})
    controller = make_controller(config, [(0.0, 0.0, 0.15)], 0.1)
    reference = Lemniscate()
    times = np.arange(11) * 0.1
    controller.solve(
        reference.state(0.0), reference.states(times), reference.inputs(times[:-1]), [0, 0]
    )
    retuner = ControllerRetuner(controller)
    before = controller.margins
    retuner.retune_latency(DelayFigures(0.09, 0.09, 0.18))
    assert retuner.current() == DelayFigures(0.09, 0.09, 0.18)
    assert controller.margins.obstacle > before.obstacle and controller._plan is not None
    with pytest.raises(ConfigError, match=r"monitor\.adapt"):
        ControllerRetuner(
            make_controller(ControllerConfig.from_dict({"variant": "delay_compensated"}))
        )
