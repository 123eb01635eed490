"""Packet-level EDCA simulation of a BSS: per-station queues, backoff, background traffic.

Vectorised over independent rows (one row = one BSS); column 0 is the robot's
station, columns 1..n the other stations, the last column the AP when it has
downlink traffic. Every station has a FIFO queue and one EDCA function (one
access category) with its own backoff counter, contention window stage and
retry count. The medium alternates between idle periods and busy periods
(transmission events); one numpy step per transmission event of every row.

EDCA as IEEE 802.11-2020 10.23.2 (and ns-3's ChannelAccessManager):

* Immediate access: a frame that arrives at an empty queue whose backoff has
  run out (counter 0) while the medium is idle goes out without backoff at the
  next slot boundary once the medium has been idle for AIFS (the EDCAF acts at
  slot boundaries only). Arriving while the medium is busy, it invokes the
  backoff procedure (counter uniform in [0, CW]).
* Residual busy time: a frame arriving during another station's exchange waits
  for its end, AIFS, then its backoff.
* Backoff: after AIFS the counter falls by one per idle slot; a station whose
  counter reaches 0 transmits at that slot boundary. Stations that did not
  transmit decrement once more at the AIFS boundary after the busy medium (the
  EDCA rule, as ns-3). Several transmitters in one slot collide.
* After every exchange the transmitter draws a new backoff: from CW_min after
  a success or a drop (post-backoff when the queue is then empty), from the
  next stage after a failure; ``retry_limit`` attempts drop the frame.
* A successful exchange keeps the medium busy for PPDU + SIFS + ACK, a failed
  one for its PPDU + ACK timeout; in a collision each transmitter's ACK
  timeout runs from the end of its own PPDU, so one whose frame is shorter by
  more than the timeout resumes AIFS after the longest PPDU ends (in whole
  slots; the others later, EIFS for those that only heard it).

Traffic per station: "periodic" (CBR, random phase), "poisson" or "saturated"
(the queue never empties). The robot's frame is a probe: its delay runs from
its arrival at the MAC to the end of the data PPDU of its successful attempt
(the receiver's view); ``sender`` adds SIFS + ACK (the sender's view). All
times [s].

Two kinds of episode:

* steady (no TWT): every station awake; after a warm-up, probes arrive one at
  a time, each ``PROBE_GAP`` after the previous one left (so each finds the
  robot's queue empty and the BSS in its stationary state).
* window (TWT SP start): the stations of the SP bring the frames they buffered
  during the doze (periodic: floor/ceil of rate x doze, Poisson: Poisson), all
  invoke backoff at the SP start (the medium state is unknown after a doze);
  the robot's frame is among them (``since`` = 0) or arrives ``since`` after
  the start. New frames of the others arrive only inside the SP; a station
  stays awake until its queue is empty (the wake duration is a nominal
  *minimum*, IEEE 802.11ax-2021 9.4.2.199).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.bss_mu import MuAccessPoint, MuTimes, mu_times
from wifi6_link_emulator.bss_times import FrameTimes, eifs_slots, frame_times
from wifi6_link_emulator.config import LinkConfig

if TYPE_CHECKING:
    from wifi6_link_emulator.contention import EdcaParameters

QUEUE_LIMIT = 1000  # frames per station queue (ns-3's WifiMacQueue holds 500) [1]
SATURATED = 10**9  # queue length of a saturated station [1]
PROBES_PER_ROW = 16  # probes of a steady episode per row [1]
PROBE_GAP = 5e-3  # minimum gap between the end of a probe and the next probe [s]
WARM_UP = 0.05  # steady episodes: simulated time before the first probe [s]
MAX_WARM_UP = 1.0  # ... at most, near saturation (WARM_UP / (1 - load)) [s]


@dataclass(frozen=True)
class Traffic:
    """Arrival law of one station."""

    kind: str
    """"periodic", "poisson" or "saturated"."""
    rate: float
    """[frames/s]"""


@dataclass(frozen=True)
class BssRun:
    """Per probe of :func:`simulate_bss`."""

    delay: NDArray[np.float64]
    """Arrival to the end of the successful data PPDU [s] (end of the last attempt if dropped)."""
    sender: NDArray[np.float64]
    """Arrival to the end of the ACK (or of the last failed attempt) [s]."""
    dropped: NDArray[np.bool_]
    attempts: NDArray[np.int64]
    backlog: NDArray[np.int64]
    """Other stations with a frame queued when the probe arrived."""


def _gaps(traffic: Traffic, rng: np.random.Generator, size: int) -> NDArray[np.float64]:
    if traffic.kind == "saturated" or traffic.rate <= 0.0:
        return np.full(size, np.inf)
    if traffic.kind == "periodic":
        return np.full(size, 1.0 / traffic.rate)
    return rng.exponential(1.0 / traffic.rate, size)


def simulate_bss(
    windows: NDArray[np.int64],
    aifs: float,
    slot: float,
    times: FrameTimes,
    per: float,
    retry_limit: int,
    others: Traffic,
    n_others: int,
    downlink: Traffic,
    rng: np.random.Generator,
    n_samples: int,
    doze: float | None = None,
    wake_duration: float = math.inf,
    since: float = 0.0,
    exchangeable: bool = False,
    warm_up: float = WARM_UP,
    eifs_slots: int = 0,
    mu: MuTimes | None = None,
) -> BssRun:
    """Simulate ``n_samples`` robot probes (see the module doc).

    ``eifs_slots``: after a collision, the stations that did not transmit defer
    EIFS, this many slots longer than the transmitters' AIFS after their ACK
    timeout (0: no EIFS).
    ``exchangeable``: the other stations' frames are the robot's size and
    channel; at an SP start with ``since`` 0 every station's first frame then
    counts as a sample (about n times fewer rows).

    ``mu``: the AP (with downlink traffic) serves its TXOPs as OFDMA exchanges
    and may trigger the stations (:mod:`.bss_mu`); None: SU frames only.

    ``windows``: number of backoff values per stage (CW_i + 1). ``doze`` None:
    steady episodes; else a TWT SP start after ``doze`` [s] of buffering, the
    others' new arrivals only before ``wake_duration``, the robot's frame at
    ``since`` [s] (0: buffered). ``downlink``: the AP's arrival law (rate 0: no AP).
    """
    steady = doze is None
    has_ap = downlink.rate > 0.0 or downlink.kind == "saturated"
    # pool: at an SP start with the robot's frame buffered, every station's first
    # frame is a sample when their frames are the robot's size (exchangeable with
    # it until that frame is done, whatever follows in its queue)
    pool = exchangeable and not steady and since <= 0.0
    rows = math.ceil(n_samples / PROBES_PER_ROW) if steady else n_samples
    if pool:
        x = others.rate * float(doze)  # type: ignore[arg-type]
        share = {"saturated": 1.0, "periodic": min(1.0, x)}.get(others.kind, -math.expm1(-x))
        rows = math.ceil(1.1 * n_samples / (1.0 + n_others * share)) + 1
    probes = PROBES_PER_ROW if steady else 1
    laws = [Traffic("none", 0.0)] + [others] * n_others + ([downlink] if has_ap else [])
    S = len(laws)
    R = rows
    last_stage = windows.size - 1
    q = np.zeros((R, S), dtype=np.int64)
    c = np.zeros((R, S))  # backoff counters [slots] (float: compared with slot indices)
    stage = np.zeros((R, S), dtype=np.int64)
    tries = np.zeros((R, S), dtype=np.int64)
    n_sizes = times.mix.size
    size = np.zeros((R, S), dtype=np.int64)
    size[:, 1:] = 1 + rng.choice(n_sizes, size=(R, S - 1), p=times.mix)
    nxt = np.full((R, S), np.inf)
    horizon = math.inf if steady else wake_duration
    for j, law in enumerate(laws[1:], start=1):
        if law.kind == "saturated":
            q[:, j] = SATURATED
        elif law.rate > 0.0:
            if law.kind == "periodic":
                nxt[:, j] = rng.uniform(0.0, 1.0 / law.rate, R)
            else:
                nxt[:, j] = rng.exponential(1.0 / law.rate, R)
            if not steady:
                x = law.rate * float(doze)  # type: ignore[arg-type]
                if law.kind == "periodic":
                    q[:, j] = math.floor(x) + (rng.random(R) < x - math.floor(x))
                else:
                    q[:, j] = rng.poisson(x, R)
    np.minimum(q, np.where(q >= SATURATED, SATURATED, QUEUE_LIMIT), out=q)
    nxt[nxt >= horizon] = np.inf
    if steady:
        nxt[:, 0] = warm_up
    elif since <= 0.0:
        q[:, 0] = 1
    else:
        nxt[:, 0] = since
    if not steady:  # everyone with a frame invokes backoff at the SP start
        busy0 = q > 0
        c[busy0] = rng.integers(0, windows[0], size=int(busy0.sum()))
    probe_at = np.where(q[:, 0] > 0, 0.0, nxt[:, 0])
    backlog_at = (q[:, 1:] > 0).sum(axis=1)
    pending = np.zeros((R, S), dtype=bool)
    if pool:
        pending[:, : n_others + 1] = q[:, : n_others + 1] > 0
        start_backlog = (q > 0).sum(axis=1)[:, None] - pending
    pooled: list[tuple[NDArray[np.float64], ...]] = []
    tb = np.zeros(R)  # end of the last busy period (medium idle since)
    shift = np.zeros((R, S))  # EIFS deferral of each station beyond AIFS [slots]
    done = np.zeros(R, dtype=np.int64)  # probes finished per row
    row_id = np.arange(R)
    out_delay = np.full((rows, probes), np.nan)
    out_sender = np.full((rows, probes), np.nan)
    out_drop = np.zeros((rows, probes), dtype=bool)
    out_tries = np.zeros((rows, probes), dtype=np.int64)
    out_backlog = np.zeros((rows, probes), dtype=np.int64)

    # a lower bound of every arrival time ahead (nxt.min()): no arrival test below it
    next_floor = float(nxt.min())

    def arrive(
        upto: NDArray[np.float64], draw_if_ready: bool, emptied: NDArray[np.bool_] | None = None
    ) -> None:
        """Queue the arrivals up to ``upto`` (``emptied``: stations whose exchange just ended)."""
        nonlocal probe_at, backlog_at, next_floor
        if not upto.size or upto.max() < next_floor:
            return
        due = nxt <= upto[:, None]
        # others the exchange emptied (with the queues before these arrivals)
        in_service = None if emptied is None else (emptied[:, 1:] & (q[:, 1:] == 0)).sum(axis=1)
        while due.any():
            if draw_if_ready:  # the medium is busy: backoff for a frame at an idle EDCAF
                ready = due & (q == 0) & (c == 0)
                if ready.any():
                    c[ready] = rng.integers(0, windows[0], size=int(ready.sum()))
            robot = due[:, 0]
            if robot.any():
                probe_at = np.where(robot, nxt[:, 0], probe_at)
                queued = (q[:, 1:] > 0).sum(axis=1)
                if in_service is not None:  # the exchange on the air when it arrived
                    queued = queued + in_service
                backlog_at = np.where(robot, queued, backlog_at)
            np.add(q, due, out=q, where=due & (q < QUEUE_LIMIT))
            rows_due, cols_due = np.nonzero(due)
            step = np.full(rows_due.size, np.inf)  # the robot's next probe: set apart
            # the other stations share one law: one draw in the column order of one
            # call per column (the same stream and values; the AP's come after)
            other = (cols_due >= 1) & (cols_due <= n_others)
            if other.any():
                index = np.flatnonzero(other)
                index = index[np.argsort(cols_due[index], kind="stable")]
                step[index] = _gaps(others, rng, index.size)
            if has_ap:
                at_ap = cols_due == S - 1
                if at_ap.any():
                    step[at_ap] = _gaps(laws[-1], rng, int(at_ap.sum()))
            new = nxt[rows_due, cols_due] + step
            new[new >= horizon] = np.inf
            nxt[rows_due, cols_due] = new
            due = nxt <= upto[:, None]
        next_floor = float(nxt.min())

    ppdu, success, failure = times.ppdu, times.success, times.failure
    size_cdf = times.mix.cumsum()
    size_cdf /= size_cdf[-1]
    mu_ap = MuAccessPoint(mu, R, S, S - 1) if mu is not None and has_ap else None
    shifted = False  # some station defers EIFS (shift != 0)
    # frame sizes a slot or more apart: a collider of a short frame resumes earlier
    mixed = bool(times.ppdu.max() - times.ppdu.min() >= slot)
    while R:
        empty = q == 0
        # after a collision the stations that only heard it defer EIFS: their slot
        # grid starts ``shift`` slots later (0 for everyone after a success; the
        # unshifted branches below compute the same values without adding zeros)
        counter = c + shift if shifted else c
        if next_floor == math.inf:  # no arrival ahead: an empty station cannot send
            txidx = np.where(empty, math.inf, counter)
        else:
            if shifted:
                rel = nxt - (tb[:, None] + aifs + shift * slot)
            else:
                rel = nxt - (tb + aifs)[:, None]
            with np.errstate(invalid="ignore"):
                m_arr = np.where(rel <= 0.0, 0.0, np.floor(rel / slot) + 1.0)
            if shifted:
                m_arr += shift
            txidx = np.where(empty, np.maximum(counter, m_arr), counter)
        e = txidx.min(axis=1)
        if not np.isfinite(e).all():
            raise RuntimeError("bss: a row has no station left to transmit")
        start = tb + aifs + e * slot
        tx = txidx == e[:, None]
        arrive(start, draw_if_ready=False)
        n_tx = tx.sum(axis=1)
        lone = n_tx == 1
        ok = lone & (rng.random(R) >= per)
        # a lone transmitter's exchange; the longest failed one where several collide
        first_size = size[np.arange(R), tx.argmax(axis=1)]
        busy = failure[first_size]
        if not lone.all():
            both = ~lone
            busy[both] = np.where(tx[both], failure[size[both]], 0.0).max(axis=1)
        busy = np.where(ok, success[first_size], busy)
        if mu_ap is not None:  # the AP's lone TXOPs: a DL MU PPDU or a Basic Trigger
            won = ok & tx[:, -1]
            served = mu_ap.serve(won, start, q, size, per, rng)
            busy = np.where(won, served.busy, busy)
        # idle slots on each station's own grid, +1 at the AIFS boundary if it was reached
        # (the transmitters' counters are drawn anew below)
        if shifted:
            elapsed = e[:, None] - shift
            c -= np.where(elapsed >= 0.0, elapsed + 1.0, 0.0)
        else:
            c -= (e + 1.0)[:, None]
        np.maximum(c, 0.0, out=c)
        if eifs_slots or mixed:
            collided = n_tx > 1
            shifted = bool(collided.any())
            shift = np.where(collided[:, None] & ~tx, float(eifs_slots), 0.0)
            if shifted and mixed:  # colliders' ACK timeouts run from their own PPDU ends
                hit = np.flatnonzero(collided)
                txr, sizes = tx[hit], size[hit]
                longest = np.where(txr, ppdu[sizes], 0.0).max(axis=1)
                # whole slots a collider with a shorter frame resumes before the
                # longest frame's ACK timeout ends (from the end of the longest PPDU)
                resume = np.maximum(failure[sizes], longest[:, None])
                ahead = np.where(txr, np.floor((busy[hit, None] - resume) / slot + 1e-9), 0.0)
                lead = ahead.max(axis=1)
                shift[hit] += lead[:, None] - ahead
                busy[hit] -= lead * slot
        tries += tx
        robot_tries = tries[:, 0].copy()
        tries_before = tries.copy() if pool else tries
        failed = tx & ~ok[:, None]
        finished = tx & (ok[:, None] | (tries >= retry_limit))
        stage += failed
        stage[finished] = 0
        tries[finished] = 0
        q -= finished & (q < SATURATED)
        if mu_ap is not None:  # frames the MU exchange took (the AP: its DL frames)
            q[:, -1] += won & (q[:, -1] < SATURATED)
            q -= np.where(q < SATURATED, served.sent, 0)
            by_tb = served.sent > 0
            by_tb[:, -1] = False
            tries[by_tb] = 0
            finished = finished | by_tb
        refresh = finished.copy()
        refresh[:, 0] = False
        if refresh.any():
            # = rng.choice(n_sizes, p=times.mix): the same uniforms, without its checks
            size[refresh] = 1 + size_cdf.searchsorted(rng.random(int(refresh.sum())), "right")
        c[tx] = rng.integers(0, windows[np.minimum(stage[tx], last_stage)])
        tb = start + busy
        first = finished & pending
        if pool and first.any():  # first frames of the stations of the SP
            r, col = np.nonzero(first)
            ok_r = ok[r]
            pooled.append(
                (
                    start[r] + ppdu[0],
                    start[r] + np.where(ok_r, success[0], failure[0]),
                    ~ok_r,
                    np.where(ok_r, tries_before[r, col], retry_limit),
                    start_backlog[r, col],
                )
            )
            pending[r, col] = False
        robot_done = finished[:, 0] & (not pool)
        if robot_done.any():  # the robot's probe is delivered or dropped
            r = np.flatnonzero(robot_done)
            at = (row_id[r], done[r])
            ok_r = ok[r]
            end = start[r] + ppdu[0]
            sender_end = start[r] + np.where(ok_r, success[0], failure[0])
            if mu_ap is not None:  # sent in a TB PPDU of the AP's Basic Trigger
                triggered = served.robot[r]
                end = np.where(triggered, start[r] + served.robot_end[r], end)
                sender_end = np.where(triggered, start[r] + served.robot_ack[r], sender_end)
                ok_r = ok_r | triggered
                robot_tries[r] += triggered
            out_delay[at] = end - probe_at[r]
            out_sender[at] = sender_end - probe_at[r]
            out_drop[at] = ~ok_r
            out_tries[at] = robot_tries[r]
            out_backlog[at] = backlog_at[r]
            done[r] += 1
            r = r[done[r] < probes]
            if r.size:
                nxt[r, 0] = tb[r] + PROBE_GAP + rng.exponential(PROBE_GAP, r.size)
                next_floor = min(next_floor, float(nxt[r, 0].min()))
        arrive(tb, draw_if_ready=True, emptied=finished)
        live = pending.any(axis=1) if pool else done < probes
        if not live.all():
            q, stage, tries, size = q[live], stage[live], tries[live], size[live]
            c, nxt, shift = c[live], nxt[live], shift[live]
            if mu_ap is not None:
                mu_ap.keep(np.asarray(live, dtype=bool))
            tb, done, row_id = tb[live], done[live], row_id[live]
            probe_at, backlog_at, pending = probe_at[live], backlog_at[live], pending[live]
            if pool:
                start_backlog = start_backlog[live]
            R = int(live.sum())
    if pool:
        delay, sender, drop, attempts, backlog = (
            np.concatenate(a) for a in zip(*pooled, strict=True)
        )
        return BssRun(
            delay, sender, drop.astype(bool), attempts.astype(np.int64), backlog.astype(np.int64)
        )
    return BssRun(
        delay=out_delay.ravel()[:n_samples],
        sender=out_sender.ravel()[:n_samples],
        dropped=out_drop.ravel()[:n_samples],
        attempts=out_tries.ravel()[:n_samples],
        backlog=out_backlog.ravel()[:n_samples],
    )


def robot_access(
    config: LinkConfig,
    edca: EdcaParameters,
    per: float,
    rng: np.random.Generator,
    n_samples: int,
    doze: float | None,
    stations: int,
    wake_duration: float = math.inf,
    since: float = 0.0,
) -> BssRun:
    """:func:`simulate_bss` for ``config``: ``stations`` awake (the robot's included).

    Uplink of each other station and downlink from the AP (to each of them) as
    configured; the AP saturated only if the others are and it has downlink load.
    Offered load at or above the collision-free capacity (AIFS + CWmin/2 slots
    + the mean exchange per frame) makes the others saturated (the stationary
    state of an overloaded queue).
    """
    contention = config.contention
    payload = config.phy.payload_bytes
    kind = contention.other_traffic
    n_others = stations - 1
    up_rate = contention.other_frame_rate(payload)
    down_rate = contention.downlink_frame_rate(payload) * n_others
    times = frame_times(config)
    # offered load against the collision-free capacity: an overloaded queue's
    # stationary state is a saturated one; near 1 the warm-up grows
    access = edca.aifs + 0.5 * edca.cw_min * edca.slot + float(times.mix @ times.success[1:])
    load = (n_others * up_rate + down_rate) * access
    if kind != "saturated" and load >= 1.0:
        kind = "saturated"
    warm_up = min(MAX_WARM_UP, WARM_UP / max(1.0 - load, WARM_UP / MAX_WARM_UP))
    others = Traffic(kind, up_rate)
    down = Traffic("poisson" if kind == "saturated" else kind, down_rate)
    if kind == "saturated" and down_rate > 0.0:
        down = Traffic("saturated", down_rate)
    windows = edca.contention_windows(min(max(contention.retry_limit, 1), 32)) + 1
    sizes, _ = contention.other_frame_mix(payload)
    sizes_are_the_robots = all(b == payload for b in sizes)
    # ns-3 3.37's OFDMA: the AP's TXOPs as MU exchanges, the stations on EDCA
    mu = mu_times(config, (payload, *sizes)) if config.access.txop_triggers else None
    return simulate_bss(
        windows,
        edca.aifs,
        edca.slot,
        times,
        per,
        contention.retry_limit,
        others,
        n_others,
        down,
        rng,
        n_samples,
        doze=doze,
        wake_duration=wake_duration,
        since=since,
        exchangeable=sizes_are_the_robots and down_rate == 0.0,
        warm_up=warm_up,
        eifs_slots=eifs_slots(config, edca.slot),
        mu=mu,
    )
