"""The wireless-aware controller retuned from the monitor: schedule, service figures, lead."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from wifi_mpc_controller.adaptation import ControllerRetuner, DelayFigures
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.monitor import LatencyEstimate
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_mpc_controller.online import OnlineMonitor
from wifi_mpc_controller.timing import LinkTiming
from wifi_mpc_controller.timing_adaptation import (
    TimingAdapter,
    WirelessRetuner,
    release_times,
    retuner_for,
)
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.monitor_wire import MonitorKey
from wifi_nmpc_common.world.reference import Lemniscate

H = 0.1
SEND = 0.002
SERVICE = 0.0003
ALIGNED = LinkTiming(
    wake_interval=0.1, wake_duration=0.005, send_offset=SEND, service_mean=SERVICE,
    service_spread=0.001,
)  # fmt: skip
CONFIG = MonitorConfig(enabled=True, hysteresis=0.1, hysteresis_abs=0.001)


def wireless(lead_min: int = 2, timing: LinkTiming = ALIGNED) -> ControllerConfig:
    return ControllerConfig.from_dict(
        {
            "variant": "wireless_aware",
            "packetized": True,
            "tube": True,
            "tightening": "residual",
            "slew_limit": [0.15, 0.75],
            "reference_lead_min": lead_min,
            "timing": timing.to_dict(),
        }
    )


def estimate(**values: object) -> LatencyEstimate:
    data: dict[str, object] = {f.name: math.nan for f in dataclasses.fields(LatencyEstimate)}
    data.update(time=0.0, source="feedback", valid=True, samples=40, lost=0)
    data.update(twt_aliased=False, changes=0, change_pending=False)
    data.update(values)
    return LatencyEstimate(**data)  # type: ignore[arg-type]


SENDS = 20.0 + SEND + H * np.arange(1, 41)


def test_a_schedule_that_releases_the_sends_alike_changes_nothing() -> None:
    adapter = TimingAdapter(CONFIG, ALIGNED)
    same = estimate(
        twt_interval=0.1, twt_wake_start=20.002, twt_duration=0.0, residual_mean=SERVICE,
        residual_delta_p99=0.001,
    )  # fmt: skip
    assert adapter.step(20.0, same, SENDS) is None


def test_a_new_schedule_is_adopted_at_once_and_the_spread_at_the_bounded_rate() -> None:
    adapter = TimingAdapter(CONFIG, ALIGNED)
    adapter.step(20.0, estimate(), SENDS)
    switched = estimate(
        twt_interval=0.19, twt_wake_start=19.95, twt_duration=0.0, residual_mean=0.0016,
        residual_delta_p99=0.05,
    )  # fmt: skip
    timing = adapter.step(20.1, switched, SENDS)
    assert timing is not None
    assert timing.wake_interval == 0.19 and timing.phase == 19.95
    assert timing.service_spread == pytest.approx(0.001 + CONFIG.rate_up * 0.1)
    truth = dataclasses.replace(ALIGNED, wake_interval=0.19, phase=19.95, wake_duration=1e-6)
    assert np.array_equal(release_times(timing, SENDS), release_times(truth, SENDS))
    adapter.adopted(timing)
    assert adapter.timing == timing
    # settling or invalid estimates move nothing
    assert adapter.step(20.2, dataclasses.replace(switched, change_pending=True), SENDS) is None
    assert adapter.step(20.3, dataclasses.replace(switched, valid=False), SENDS) is None
    assert adapter.step(20.4, estimate(), SENDS) is None  # no fitted schedule


def test_the_retuner_keeps_the_plans_in_flight_and_refuses_a_longer_lead() -> None:
    controller = make_controller(wireless(), [(0.0, 0.0, 0.15)], 0.1)
    reference = Lemniscate()
    rows = controller.config.reference_rows
    times = np.arange(rows) * H
    controller.solve(
        reference.state(0.0), reference.states(times), reference.inputs(times[:-1]), [0, 0], now=0.0
    )
    retuner = retuner_for(controller)
    assert isinstance(retuner, WirelessRetuner)
    before = controller.predict_state(reference.state(0.0), 0.0, 0.3)
    slow = dataclasses.replace(ALIGNED, wake_interval=0.19, service_spread=0.004)
    assert retuner.retune_timing(slow) and controller.config.timing == slow
    # the plan sent before the retune still plays (the buffer's prediction is unchanged)
    assert np.allclose(controller.predict_state(reference.state(0.0), 0.0, 0.3), before)
    assert controller.margins.obstacle > 0.0
    assert retuner.retune_timing(dataclasses.replace(slow, wake_interval=0.45)) is False
    assert retuner.refused == 1 and controller.config.timing == slow
    retuner.retune_latency(DelayFigures(0.09, 0.09, 0.18))  # kept, not part of the OCP
    assert retuner.current() == DelayFigures(0.09, 0.09, 0.18)
    tube = make_controller(ControllerConfig.from_dict({"variant": "tube"}))
    assert isinstance(retuner_for(tube), ControllerRetuner)
    with pytest.raises(ConfigError, match=r"monitor\.adapt"):
        WirelessRetuner(tube)


def test_the_monitor_retunes_the_effect_time_prediction_after_a_switch() -> None:
    """A TWT link switching from 100 to 190 ms: after it the controller's timing predicts
    the releases of the next sends as the link makes them."""
    controller = make_controller(wireless(), [(0.0, 0.0, 0.15)], 0.1)
    online = OnlineMonitor(CONFIG, H, DelayFigures(SERVICE, 0.001, 0.001), retuner_for(controller))
    rng = np.random.default_rng(4)
    link = ALIGNED
    for k in range(140):
        now = k * H
        if k == 60:
            link = dataclasses.replace(ALIGNED, wake_interval=0.19, phase=6.0)
        online.tick(now)
        send = now + SEND
        online.sent(k, send)
        online.received(k, link.release_time(send) + SERVICE + rng.exponential(0.0002))
    used = controller.config.timing
    future = 14.0 + SEND + H * np.arange(40)
    assert used.wake_interval == pytest.approx(0.19, abs=0.001)
    assert np.max(np.abs(release_times(used, future) - release_times(link, future))) < 0.002
    assert online.timing_adapter is not None and online.timing_adapter.timing == used
    status = online.status_values()
    assert status[MonitorKey.USED_WAKE_INTERVAL] == used.wake_interval
    assert status[MonitorKey.USED_SERVICE_SPREAD] == used.service_spread


def test_a_renegotiated_schedule_is_predicted_at_once() -> None:
    controller = make_controller(wireless(), [(0.0, 0.0, 0.15)], 0.1)
    config = dataclasses.replace(CONFIG, advice_after=1.0)
    online = OnlineMonitor(config, H, DelayFigures(SERVICE, 0.001, 0.001), retuner_for(controller))
    link = dataclasses.replace(ALIGNED, phase=0.04)  # misaligned: every command waits
    for k in range(40):
        now = k * H
        online.tick(now)
        online.sent(k, now + SEND)
        online.received(k, link.release_time(now + SEND) + SERVICE)
    advice = online.advice
    assert advice is not None and not advice.aligned_now
    online.renegotiated(4.0)
    used = controller.config.timing
    assert used.wake_interval == advice.interval and used.phase == advice.wake_time
    assert used.release_time(4.1 + SEND) == pytest.approx(4.1 + SEND)  # goes at once
