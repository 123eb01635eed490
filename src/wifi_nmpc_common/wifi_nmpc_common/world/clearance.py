"""Safety in continuous time: the robot's exact path between samples against the discs.

The plant holds each input over an interval, so its path is a chain of exact
unicycle arcs (:mod:`wifi_nmpc_common.world.dynamics`), one per *segment*
``(t0, px, py, theta, v, omega, duration)`` (times [s], lengths [m], angles
[rad], speeds [m/s], [rad/s]); process noise, when on, jumps the state
between segments. Sampling the state at the control ticks misses what
happens between them: a graze inside one period, a pass through a moving disc.

:func:`continuous_safety` evaluates the gap ``|p(t) - c_i(t)| - r_i - r_robot``
on a grid of at most ``resolution`` [s] inside every segment (both ends
included), refines the smallest gap by golden-section search on the exact
arc, and integrates the penetration ``max(0, -gap)`` and the time with
``gap < 0`` (linear between grid points). A static disc and a straight or
circular segment have closed forms (tested against them).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_common.world.moving import MovingObstacle, speed_of, true_centres

FloatArray = NDArray[np.float64]
SEGMENT_FIELDS = ("t0", "px", "py", "theta", "v", "omega", "duration")
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_REFINE_ITERATIONS = 60
_SMALL_TURN = 1e-6  # [rad] below this half turn the chord uses the series of sin(a)/a


@dataclass(frozen=True)
class ContinuousSafety:
    """Safety figures of one run in continuous time.

    Attributes:
        min_clearance: smallest gap between robot disc and any disc [m] (< 0: overlap).
        max_penetration: largest overlap depth ``max(0, -gap)`` [m].
        penetration_integral: time integral of the overlap depth [m s].
        time_in_violation: time with the discs overlapping [s].
        violation_episodes: separate overlap episodes [-].
        collision_time: time with the robot's centre inside a disc [s].
        collisions: separate such episodes [-].
        duration: time covered by the segments [s].
    """

    min_clearance: float
    max_penetration: float
    penetration_integral: float
    time_in_violation: float
    violation_episodes: int
    collision_time: float
    collisions: int
    duration: float

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        return asdict(self)


def row_min(values: FloatArray) -> FloatArray:
    """``np.min(values, axis=1)`` of an (n, m) array, column after column (m >= 1).

    The same values (a minimum is exact): numpy's reduction along a short row is
    slow (about 30x on (3000, 5)), an element-wise minimum over the columns is not.
    """
    columns = values.shape[1]
    if columns == 0:
        empty: FloatArray = np.min(values, axis=1)  # numpy's own error for an empty row
        return empty
    smallest: FloatArray = np.array(values[:, 0], dtype=float)
    for column in range(1, columns):
        np.minimum(smallest, values[:, column], out=smallest)
    return smallest


def arc_points(segments: FloatArray, index: NDArray[np.int64], tau: FloatArray) -> FloatArray:
    """Positions (n, 2) [m] at ``tau`` [s] into segments ``index`` (exact arcs)."""
    seg = segments[index]
    half = 0.5 * seg[:, 5] * tau
    small = np.abs(half) < _SMALL_TURN
    safe = np.where(small, 1.0, half)
    sinc = np.where(small, 1.0 - half * half / 6.0, np.sin(safe) / safe)
    chord = seg[:, 4] * tau * sinc
    direction = seg[:, 3] + half
    return np.column_stack(
        [seg[:, 1] + chord * np.cos(direction), seg[:, 2] + chord * np.sin(direction)]
    )


def _gaps(
    points: FloatArray,
    times: FloatArray,
    static: FloatArray,
    moving: Sequence[MovingObstacle],
    robot_radius: float,
) -> FloatArray:
    """(n, m) gaps of the robot disc at ``points`` to every disc at ``times``."""
    columns = []
    x, y = points[:, 0, None], points[:, 1, None]
    if static.shape[0]:
        columns.append(np.hypot(x - static[:, 0], y - static[:, 1]) - static[None, :, 2])
    if moving:
        centres = true_centres(moving, times)
        radii = np.array([o.radius for o in moving])
        columns.append(np.hypot(x - centres[..., 0], y - centres[..., 1]) - radii[None, :])
    if not columns:
        return np.full((points.shape[0], 0), np.inf)
    return np.concatenate(columns, axis=1) - robot_radius


def disc_clearance(
    points: FloatArray,
    times: FloatArray,
    static: FloatArray,
    moving: Sequence[MovingObstacle],
    robot_radius: float,
) -> FloatArray:
    """(n,) smallest gap [m] of the robot disc at ``points`` (n, >=2) to any obstacle disc.

    ``static``: (m, 3) rows (x, y, radius) [m]; ``moving``: discs where they are at
    ``times`` (n,) [s]. Negative: the discs overlap (a violation); inf without obstacles.
    """
    at = np.asarray(points, dtype=float).reshape(-1, np.shape(points)[-1])[:, :2]
    gaps = _gaps(at, np.asarray(times, dtype=float).reshape(-1), static, moving, robot_radius)
    if gaps.shape[1] == 0:
        return np.full(at.shape[0], math.inf)
    return row_min(gaps)


def _episodes_and_time(
    gap: FloatArray, tau: FloatArray, same: NDArray[np.bool_], joined: NDArray[np.bool_]
) -> tuple[float, int]:
    """Time with ``gap < 0`` (linear inside a segment) and the number of episodes.

    ``same``: consecutive grid points in one segment; ``joined``: in one segment
    or in adjacent ones (an episode may run on over a segment boundary).
    """
    negative = gap < 0.0
    g0, g1 = gap[:-1], gap[1:]
    width = np.where(same, tau[1:] - tau[:-1], 0.0)
    both = negative[:-1] & negative[1:]
    change = negative[:-1] != negative[1:]
    crossing = np.clip(g0 / np.where(change, g0 - g1, 1.0), 0.0, 1.0)
    inside = np.where(g0 < 0.0, crossing, 1.0 - crossing)
    share = np.where(both, 1.0, np.where(change, inside, 0.0))
    starts = int(negative[0]) + int(np.sum(negative[1:] & ~(negative[:-1] & joined)))
    return float(np.sum(width * share)), starts


def _candidates(
    seg: FloatArray,
    static: FloatArray,
    moving: Sequence[MovingObstacle],
    robot_radius: float,
) -> NDArray[np.bool_]:
    """Segments where the gap may fall below 0 or below the smallest end-point gap.

    On a segment of duration T the gap to a disc changes at most at the rate
    ``|v| + disc speed`` (Lipschitz), so it stays above
    ``(g_start + g_end) / 2 - rate * T / 2``; segments whose bound clears both 0
    and the smallest end-point gap need no grid.
    """
    count = seg.shape[0]
    both = np.concatenate([np.arange(count), np.arange(count)])
    tau = np.concatenate([np.zeros(count), seg[:, 6]])
    points = arc_points(seg, both, tau)
    ends = _gaps(points, seg[both, 0] + tau, static, moving, robot_radius)
    speeds = np.concatenate([np.zeros(static.shape[0]), [speed_of(o) for o in moving]])
    rate = np.abs(seg[:, 4])[:, None] + speeds[None, :]
    bound = 0.5 * (ends[:count] + ends[count:]) - 0.5 * rate * seg[:, 6:7]
    lowest = row_min(bound)
    threshold = max(0.0, float(np.min(ends)))
    result: NDArray[np.bool_] = lowest < threshold + 1e-12
    return result


def continuous_safety(
    segments: FloatArray | Sequence[Sequence[float]],
    static_obstacles: FloatArray | Sequence[Sequence[float]],
    moving_obstacles: Sequence[MovingObstacle],
    robot_radius: float,
    resolution: float = 1e-3,
) -> ContinuousSafety:
    """Continuous-time safety of the path ``segments`` (rows of :data:`SEGMENT_FIELDS`).

    Args:
        segments: (n, 7) plant segments in time order.
        static_obstacles: (m, 3) rows ``(x, y, radius)`` [m].
        moving_obstacles: discs moving on their schedules.
        robot_radius: [m].
        resolution: largest grid step inside a segment [s] (only segments that
            may come near a disc are gridded, see :func:`_candidates`).
    """
    seg = np.asarray(segments, dtype=float).reshape(-1, len(SEGMENT_FIELDS))
    static = np.asarray(static_obstacles, dtype=float).reshape(-1, 3)
    duration = float(np.sum(seg[:, 6])) if seg.size else 0.0
    if seg.shape[0] == 0 or (static.shape[0] == 0 and not moving_obstacles):
        return ContinuousSafety(math.inf, 0.0, 0.0, 0.0, 0, 0.0, 0, duration)
    chosen = np.flatnonzero(_candidates(seg, static, moving_obstacles, robot_radius))
    counts = np.maximum(2, np.ceil(seg[chosen, 6] / resolution).astype(np.int64) + 1)
    index = np.repeat(chosen, counts)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    position = np.arange(index.size) - np.repeat(first, counts)
    tau = seg[index, 6] * position / np.repeat(counts - 1, counts)
    times = seg[index, 0] + tau
    points = arc_points(seg, index, tau)
    per_disc = _gaps(points, times, static, moving_obstacles, robot_radius)
    gap = row_min(per_disc)
    centre_gap = row_min(per_disc + robot_radius)
    same = index[1:] == index[:-1]
    joined = index[1:] - index[:-1] <= 1
    violation_time, episodes = _episodes_and_time(gap, tau, same, joined)
    collision_time, collisions = _episodes_and_time(centre_gap, tau, same, joined)
    depth = np.maximum(-gap, 0.0)
    widths = np.where(same, tau[1:] - tau[:-1], 0.0)
    integral = float(np.sum(0.5 * (depth[1:] + depth[:-1]) * widths))
    best = int(np.argmin(gap))
    minimum = _refine(seg, index, tau, best, static, moving_obstacles, robot_radius)
    minimum = min(minimum, float(gap[best]))
    return ContinuousSafety(
        min_clearance=minimum,
        max_penetration=max(0.0, -minimum),
        penetration_integral=integral,
        time_in_violation=violation_time,
        violation_episodes=episodes,
        collision_time=collision_time,
        collisions=collisions,
        duration=duration,
    )


class _PathGap:
    """The gap :func:`_gaps` gives at one instant ``tau`` [s] into one segment, as a function.

    The golden-section search calls it one instant at a time, so it does the arithmetic
    of :func:`arc_points` and :func:`_gaps` on Python floats (the same operations in the
    same order, with numpy's own ``sin``, ``cos`` and ``hypot`` on each number): the
    same floats, without the small arrays' overhead.
    """

    def __init__(
        self,
        row: FloatArray,
        static: FloatArray,
        moving: Sequence[MovingObstacle],
        robot_radius: float,
    ) -> None:
        self._t0, self._px, self._py, self._theta, self._v, self._omega = row[:6].tolist()
        self._static: list[tuple[float, float, float]] = [
            (float(cx), float(cy), float(radius)) for cx, cy, radius in static.tolist()
        ]
        self._centre_at = [obstacle.centre_at for obstacle in moving]
        self._radii = [float(o.radius) for o in moving]
        self._robot_radius = robot_radius

    def __call__(self, tau: float) -> float:
        half = 0.5 * self._omega * tau
        sin, cos = np.sin, np.cos
        sinc = 1.0 - half * half / 6.0 if abs(half) < _SMALL_TURN else float(sin(half)) / half
        chord = self._v * tau * sinc
        direction = self._theta + half
        x = self._px + chord * float(cos(direction))
        y = self._py + chord * float(sin(direction))
        hypot, robot = np.hypot, self._robot_radius
        smallest = math.inf
        for cx, cy, radius in self._static:
            smallest = min(smallest, float(hypot(x - cx, y - cy)) - radius - robot)
        if self._centre_at:
            time = self._t0 + tau
            for centre_at, radius in zip(self._centre_at, self._radii, strict=True):
                cx, cy = centre_at(time)
                smallest = min(smallest, float(hypot(x - cx, y - cy)) - radius - robot)
        return smallest


def _refine(
    seg: FloatArray,
    index: NDArray[np.int64],
    tau: FloatArray,
    best: int,
    static: FloatArray,
    moving: Sequence[MovingObstacle],
    robot_radius: float,
) -> float:
    """Golden-section search for the smallest gap around grid point ``best`` (same segment)."""
    segment = int(index[best])
    low_i = best - 1 if best > 0 and index[best - 1] == segment else best
    high_i = best + 1 if best + 1 < index.size and index[best + 1] == segment else best
    low, high = float(tau[low_i]), float(tau[high_i])
    gap_at = _PathGap(seg[segment], static, moving, robot_radius)

    a, b = low, high
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = gap_at(c), gap_at(d)
    for _ in range(_REFINE_ITERATIONS):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = gap_at(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = gap_at(d)
    return min(fc, fd, gap_at(low), gap_at(high))
