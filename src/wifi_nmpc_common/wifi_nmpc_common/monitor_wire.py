"""Wire format of the latency monitor's status (``/controller/status``, beside the controller's).

The monitor's figures travel as key/value pairs of a ``diagnostic_msgs/DiagnosticStatus``
named :data:`MONITOR_STATUS_NAME`; times [s], NaN where undefined. Its home is here, apart
from :mod:`wifi_nmpc_common.wire` (the topics and the other records), because only the
monitor, the controller node and the link's advice reader use it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from enum import StrEnum

MONITOR_STATUS_NAME = "latency_monitor"  # DiagnosticStatus.name, beside the controller's


class MonitorKey(StrEnum):
    """Keys of the latency monitor's status (times [s]; NaN where undefined)."""

    SOURCE = "source"  # feedback | oracle
    VALID = "valid"  # "true" / "false"
    SAMPLES = "samples"  # delivered commands in the window
    D_BAR = "d_bar"
    DELTA_P99 = "delta_p99"
    DELTA_P99_HIGH = "delta_p99_high"  # upper confidence bound
    P99 = "p99"
    LOSS_RATE = "loss_rate"  # [-]
    BURST_P = "burst_p"  # [-]
    TWT_INTERVAL = "twt_interval"
    TWT_WAKE_START = "twt_wake_start"  # a measured wake start, node clock
    PREDICTED_DELTA_P99 = "predicted_delta_p99"
    CHANGES = "changes"
    USED_NOMINAL_DELAY = "used_nominal_delay"  # the figures the controller uses
    USED_DELTA_P99 = "used_delta_p99"
    USED_TAU_MAX = "used_tau_max"
    USED_WAKE_INTERVAL = "used_wake_interval"  # wireless_aware: the timing it predicts with
    USED_WAKE_PHASE = "used_wake_phase"  # a wake start of that schedule, node clock
    USED_WAKE_DURATION = "used_wake_duration"
    USED_SERVICE_MEAN = "used_service_mean"  # effect time = release + this
    USED_SERVICE_SPREAD = "used_service_spread"  # the residual tube's timing error
    ADVICE_INTERVAL = "advice_interval"  # TWT advice (absent: none yet)
    ADVICE_WAKE_OFFSET = "advice_wake_offset"  # after the tick
    ADVICE_WAKE_TIME = "advice_wake_time"  # an advised wake start, node clock
    ADVICE_DURATION = "advice_duration"  # wake duration covering the sends
    ADVICE_DELTA_P99 = "advice_delta_p99"  # expected under the monitor's fit
    ADVICE_NEEDED = "advice_needed"  # "true": the commands wait for the schedule now


def monitor_values(values: Mapping[MonitorKey, float | int | bool | str]) -> dict[str, str]:
    """The monitor's key/values as the status carries them (floats exactly: ``repr``)."""
    text = {}
    for key, value in values.items():
        if isinstance(value, bool):
            text[key.value] = "true" if value else "false"
        elif isinstance(value, float):
            text[key.value] = repr(value)  # absolute times [s] need all 17 digits
        else:
            text[key.value] = str(value)
    return text


def monitor_advice(values: Mapping[str, str]) -> tuple[float, float, float] | None:
    """``(interval, wake time on the node clock, duration)`` [s] to act on, or None.

    None without advice, or while the monitor says the commands do not wait for the
    schedule (``advice_needed`` not ``true``).
    """
    if values.get(MonitorKey.ADVICE_NEEDED) != "true":
        return None
    keys = (MonitorKey.ADVICE_INTERVAL, MonitorKey.ADVICE_WAKE_TIME, MonitorKey.ADVICE_DURATION)
    try:
        advice = tuple(float(values[key]) for key in keys)
    except (KeyError, ValueError):
        return None
    interval, wake, duration = advice
    if not all(math.isfinite(v) for v in advice) or interval <= 0.0 or duration <= 0.0:
        return None
    return interval, wake, duration
