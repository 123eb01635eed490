"""The wireless-aware controller's model of the link and of the actuator's plan buffer.

Per tick ``t_k`` (:meth:`Playback.prepare`):

1. the plan about to be computed is sent at ``s = t_k + send_offset`` and is
   predicted to take effect at ``t_e`` (:meth:`LinkTiming.effect_time`: the next
   TWT service period after ``s``, behind the previous frame, plus the mean
   service time; ``delay_prediction: constant``: ``t_k + nominal_delay``);
2. until ``t_e`` the buffer plays the plans already sent, each from its own
   predicted effect time, by their stamps (the newest in effect wins; a plan that
   ran out brakes): the state at ``t_e`` is predicted from the measured state by
   the exact arcs of that input signal, from the measurement's stamp on (odometry
   that came over the link is older than the tick: the plans in effect since its
   stamp are played from there);
3. the OCP starts there (``z_init = [x(t_e), u_in]``, ``u_in`` the input in effect
   just before ``t_e``) and its plan starts at the slot m of ``t_e``: stamp
   ``t_k + m h``, stage 0 acts from ``t_e`` to the end of that slot (``a_0``, the
   hold parameter of :mod:`wifi_mpc_controller.ocp`), later stages for h, against
   the reference from ``t_k + m h`` on (``reference_rows`` = N + 1 + the largest m).

After the solve :meth:`Playback.record` keeps the plan as sent, so the next
tick knows what plays.

What the robot reports (``playback: acknowledged``, :meth:`Playback.acknowledge`):
the receptions of plans (seq, arrival) known up to an instant ``known_until`` (the
robot's reports travel with its odometry, so the batch loop gives those up to the
odometry's stamp). A plan reported received plays from its arrival; a plan not
reported though its predicted effect lies more than ``service_spread`` before
``known_until`` was lost and never plays; the rest (in flight) play from their
predicted effect. With ``playback: predicted`` (or no report yet) every plan is
assumed to arrive at its predicted effect. Either way the buffer's timeout
(``timing.actuator_timeout``) is modelled: the buffer brakes when the plan in
effect was accepted that long ago, so after a lost burst the prediction stops the
robot where the robot stopped.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.config import ControllerConfig
from wifi_nmpc_common.world.dynamics import arc_step

FloatArray = NDArray[np.float64]

KEPT_PLANS = 16
"""Plans remembered: more than can be in flight at once (the worst delay is < 3 h), and
those in effect since a measurement up to 1.2 s old (odometry over the link)."""

_BOUNDARY = 1e-9  # [s] a time this close to a slot boundary belongs to the later slot


@dataclass(frozen=True)
class SentPlan:
    """A plan as sent: seq, stamp [s], inputs (N, 2), predicted effect time [s]."""

    seq: int
    stamp: float
    inputs: FloatArray
    effect: float


@dataclass(frozen=True)
class TickPrediction:
    """What :meth:`Playback.prepare` predicts for one tick.

    Attributes:
        now: the tick t_k [s]; send: the send time [s]; effect: predicted t_e [s].
        state: predicted state at t_e [m, m, rad]; u_in: input in effect before t_e.
        slot: index m of the slot (after the tick) containing t_e; stamp: its start,
            t_k + m h [s], the plan's slot 0; clipped: t_e was beyond the
            ``reference_lead`` and was moved to its end.
        hold: the OCP's hold parameters [a_0 s, c_0 = 1]: stage 0 acts from t_e to
            the end of its slot.
    """

    now: float
    send: float
    effect: float
    state: FloatArray
    u_in: FloatArray
    slot: int
    stamp: float
    clipped: bool
    hold: FloatArray


class Playback:
    """The actuator's plan buffer as the controller predicts it (see the module docstring)."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self._plans: deque[SentPlan] = deque(maxlen=KEPT_PLANS)
        self._busy_until = -math.inf
        self._arrivals: dict[int, float] = {}
        self._known_until = -math.inf
        self._playing: list[SentPlan] = []  # the plans as they play (see _update)
        # seq -> (the plan sent, its reported arrival, the plan retimed to it): _update
        # retimes a plan once per report, not once per tick
        self._retimed: dict[int, tuple[SentPlan, float, SentPlan]] = {}

    def reset(self) -> None:
        """Forget the plans sent and the robot's reports (a new run)."""
        self._plans.clear()
        self._busy_until = -math.inf
        self._arrivals.clear()
        self._known_until = -math.inf
        self._playing = []
        self._retimed.clear()

    def acknowledge(self, receptions: Iterable[tuple[int, float]], known_until: float) -> None:
        """The robot's report: plans ``(seq, arrival [s])`` it received, complete up to
        ``known_until`` [s] (every plan that arrived by then is in ``receptions``)."""
        for seq, arrival in receptions:
            self._arrivals[int(seq)] = float(arrival)
        self._known_until = max(self._known_until, float(known_until))
        if len(self._arrivals) > 4 * KEPT_PLANS and self._plans:
            oldest = self._plans[0].seq
            self._arrivals = {k: v for k, v in self._arrivals.items() if k >= oldest}
        self._update()

    def _update(self) -> None:
        """The plans as the buffer plays them: reported arrivals, lost plans dropped."""
        playing = []
        grace = self.config.timing.service_spread
        retimed: dict[int, tuple[SentPlan, float, SentPlan]] = {}
        for plan in self._plans:
            arrival = self._arrivals.get(plan.seq)
            if arrival is not None:
                kept = self._retimed.get(plan.seq)
                if kept is None or kept[0] is not plan or kept[1] != arrival:
                    kept = (plan, arrival, dataclasses.replace(plan, effect=arrival))
                retimed[plan.seq] = kept
                playing.append(kept[2])
            elif plan.effect + grace >= self._known_until:
                playing.append(plan)
        self._playing = playing
        self._retimed = retimed

    def retimed(self, config: ControllerConfig) -> Playback:
        """This buffer under ``config`` (new timing figures), the plans sent kept."""
        self.config = config
        return self

    def effect_time(self, now: float) -> float:
        """Predicted effect time [s] of a plan computed at tick ``now`` [s]."""
        config = self.config
        if config.delay_prediction == "constant":
            return now + config.nominal_delay
        send = now + config.timing.send_offset
        return config.timing.effect_time(send, self._busy_until)

    def _in_effect(self, time: float) -> SentPlan | None:
        """The plan the buffer plays at ``time`` (newest seq whose effect is <= time)."""
        for plan in reversed(self._playing):  # in seq order: newest first
            if plan.effect <= time:
                return plan
        return None

    def _timeout(self, plan: SentPlan) -> float:
        """When the buffer brakes if nothing newer than ``plan`` arrives [s] (inf: never)."""
        timeout = self.config.timing.actuator_timeout
        return plan.effect + timeout if timeout > 0.0 else math.inf

    def input_at(self, time: float) -> FloatArray:
        """The input the buffer is predicted to play at ``time`` [m/s, rad/s]."""
        plan = self._in_effect(time)
        if plan is None or time >= self._timeout(plan):
            return np.zeros(2)
        slot = self._slot(plan, time)
        if slot >= plan.inputs.shape[0]:
            return np.zeros(2)
        return np.asarray(plan.inputs[slot], dtype=float)

    def _slot(self, plan: SentPlan, time: float) -> int:
        if time < plan.stamp:
            return 0
        return math.floor((time - plan.stamp) / self.config.dt + _BOUNDARY)

    def integrate(self, state: FloatArray, start: float, end: float) -> FloatArray:
        """The state at ``end`` from ``state`` at ``start`` under the predicted playback.

        Walks the segments of constant input: the plan in effect plays its slot until
        the slot ends or a newer plan takes effect, whichever is first.
        """
        px, py, theta = (float(value) for value in state)
        dt = self.config.dt
        time = start
        plans = self._playing
        while time < end:
            plan = self._in_effect(time)
            newest = -1 if plan is None else plan.seq
            switch = math.inf
            for other in plans:
                if other.seq > newest and time < other.effect < switch:
                    switch = other.effect
            timeout = math.inf if plan is None else self._timeout(plan)
            if plan is None or time >= timeout:
                v = omega = 0.0
                boundary = math.inf
            else:
                slot = self._slot(plan, time)
                if slot >= plan.inputs.shape[0]:
                    v = omega = 0.0
                    boundary = math.inf
                else:
                    v, omega = float(plan.inputs[slot, 0]), float(plan.inputs[slot, 1])
                    boundary = min(plan.stamp + (slot + 1) * dt, timeout)
            segment_end = min(switch, boundary, end)
            if segment_end <= time:  # rounding at a boundary: step past it
                segment_end = min(time + _BOUNDARY, end)
            px, py, theta = arc_step(px, py, theta, v, omega, segment_end - time)
            time = segment_end
        return np.array((px, py, theta))

    def prepare(
        self, state: FloatArray, now: float, measured_at: float | None = None
    ) -> TickPrediction:
        """The tick's prediction and the OCP's hold parameters (module docstring);
        ``state`` was measured at ``measured_at`` [s] (default ``now``): the prediction
        runs from there through the plans in effect since."""
        config = self.config
        dt, lead = config.dt, config.reference_lead
        effect = max(self.effect_time(now), now)
        clipped = False
        latest = now + (lead + 1) * dt - 1e-6
        if effect > latest:
            effect, clipped = latest, True
        slot = min(math.floor((effect - now) / dt + _BOUNDARY), lead)
        stamp = now + slot * dt
        hold = np.array([stamp + dt - effect, 1.0])
        start = now if measured_at is None else min(measured_at, now)
        predicted = self.integrate(state, start, effect)
        u_in = self.input_at(effect - 1e-9) if effect > now else self.input_at(now)
        send = now + config.timing.send_offset
        return TickPrediction(now, send, effect, predicted, u_in, slot, stamp, clipped, hold)

    def record(self, seq: int, prediction: TickPrediction, inputs: FloatArray) -> None:
        """Keep the plan sent at this tick (it plays from ``prediction.effect``)."""
        self._plans.append(
            SentPlan(seq, prediction.stamp, np.array(inputs, dtype=float), prediction.effect)
        )
        self._busy_until = max(self._busy_until, prediction.effect)
        self._update()
