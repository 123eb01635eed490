"""What the controller knows of the link's timing, and when a packet takes effect.

The wireless-aware controller (``variant: wireless_aware``) predicts, for each
plan it sends, the instant the plan reaches the actuator. Under individual TWT
(802.11ax 26.8) the station may transmit only inside its service periods
(wake windows of ``wake_duration`` every ``wake_interval``, the first at
``phase``). A packet handed to the MAC at ``s`` inside a window goes at once;
one handed over in the doze part waits for the next window start. After the
release the frame queues behind the station's previous frame (if that has not
left yet) and then takes its service time (contention, PHY, retries). So, with
``W(s)`` the release instant and ``b`` the instant the previous frame leaves,

    effect(s) = max(W(s), b) + service,

``W(s) = s`` if ``(s - phase) mod interval < wake_duration`` else the next window
start ``phase + ceil((s - phase) / interval) * interval``. This is the closed
form the tests check. ``service`` is the link's mean service time; its spread
(P99 of ``|service - mean|``) is the residual timing error the tube is sized
from. The figures come from the link's configuration and calibration (the
``calibrate`` step of the batch loop and the graph's resolved scenario write
them into ``controller.timing``); the controller never imports the link package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, setting

_WINDOW_TOLERANCE = 1e-9
"""A send time within this of a window start counts as at the start [s] (float rounding)."""


@dataclass(frozen=True)
class LinkTiming(Section):
    """Section ``controller.timing``: the link's schedule and service-time figures.

    Cross-field rule: ``wake_duration < wake_interval`` when TWT is on.
    """

    FIELD = "controller.timing"

    wake_interval: float = setting(0.0, "TWT wake interval; 0: no TWT (always awake)", "s", low=0.0)
    wake_duration: float = setting(0.0, "TWT wake (service period) duration", "s", low=0.0)
    phase: float = setting(0.0, "start of the first wake window on the control clock", "s", low=0.0)
    send_offset: float = setting(
        0.0, "time from the tick to handing the packet to the MAC (compute time)", "s", low=0.0
    )
    service_mean: float = setting(
        0.0, "mean time from release to delivery (contention + PHY)", "s", low=0.0
    )
    service_spread: float = setting(
        0.0,
        "quantile (coverage) of |service - service_mean|: the residual timing error",
        "s",
        low=0.0,
    )
    loss_rate: float = setting(0.0, "share of packets lost (records)", low=0.0, high=1.0)
    actuator_timeout: float = setting(
        0.0,
        "the actuator's plan-buffer timeout (plant.command_timeout unless plant.plan_timeout "
        "is run_out): it brakes when no plan "
        "was accepted for this long; 0: none",
        "s",
        low=0.0,
    )

    def check(self, field: str) -> None:
        """``wake_duration < wake_interval`` when TWT is on."""
        if self.wake_interval > 0.0 and not self.wake_duration < self.wake_interval:
            name = f"{field}.wake_duration" if field else "wake_duration"
            raise ConfigError(
                name,
                f"must be in [0, wake_interval) = [0, {self.wake_interval:g}) [s], "
                f"got {self.wake_duration:g}",
            )

    @property
    def twt(self) -> bool:
        """Whether a TWT schedule gates the transmissions."""
        return self.wake_interval > 0.0

    def release_time(self, send_time: float) -> float:
        """W(s): when a packet handed to the MAC at ``send_time`` may go [s]."""
        if not self.twt:
            return send_time
        relative = send_time - self.phase
        index = math.floor(relative / self.wake_interval)
        offset = relative - index * self.wake_interval
        if offset > self.wake_interval - _WINDOW_TOLERANCE:  # a hair before the next start
            return self.phase + (index + 1) * self.wake_interval
        if offset < self.wake_duration:
            return send_time
        return self.phase + (index + 1) * self.wake_interval

    def effect_time(self, send_time: float, busy_until: float = -math.inf) -> float:
        """Predicted delivery of a packet sent at ``send_time`` behind a frame leaving at
        ``busy_until`` [s]: ``max(W(s), busy_until) + service_mean``."""
        return max(self.release_time(send_time), busy_until) + self.service_mean

    def worst_delay(self) -> float:
        """Largest predicted tick-to-effect time [s]: a send just after a window closes,
        queued behind one frame, plus the service spread."""
        wait = self.wake_interval - self.wake_duration if self.twt else 0.0
        return self.send_offset + wait + 2.0 * self.service_mean + self.service_spread
