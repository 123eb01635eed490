"""The recorded ground truth of a run: sampled at the ticks, and as the plant's path (pure).

``plant/ground_truth`` holds the true state and the input in effect (the Odometry's
pose and twist) at each odometry instant and at the start of every piece of the
plant's path in between (:meth:`unicycle_sim.plant.UnicyclePlant.take_truth`: a
command's arrival, a plan's slot, a timeout). :func:`sample_states` interpolates
it at the control instants (the metrics' samples). :func:`truth_segments` turns it
back into the plant's segments (:data:`~wifi_nmpc_common.world.clearance.SEGMENT_FIELDS`):
each entry holds its input up to the next one, where the process noise jumps the
state, so the segments are the batch loop's own (``plant.segments``) up to the
graph's integer-ns clock. :func:`truth_safety` evaluates them with
:func:`~wifi_nmpc_common.world.clearance.continuous_safety` against the static and
the moving discs, as the batch loop does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_common.wire import ns_to_seconds
from wifi_nmpc_common.world.clearance import SEGMENT_FIELDS, ContinuousSafety, continuous_safety
from wifi_nmpc_common.world.world import World

FloatArray = NDArray[np.float64]


def sample_states(
    times_ns: Sequence[int], states: Sequence[tuple[float, float, float]], at_ns: FloatArray
) -> FloatArray:
    """States at ``at_ns`` by linear interpolation (heading unwrapped) [m, m, rad].

    Samples outside the recorded span take NaN.
    """
    if not times_ns:
        return np.full((len(at_ns), 3), math.nan)
    order = np.argsort(np.asarray(times_ns, dtype=np.int64), kind="stable")
    t = np.asarray(times_ns, dtype=float)[order]
    s = np.asarray(states, dtype=float)[order]
    t, unique = np.unique(t, return_index=True)
    s = s[unique]
    heading = np.unwrap(s[:, 2])
    out = np.column_stack(
        [np.interp(at_ns, t, s[:, 0]), np.interp(at_ns, t, s[:, 1]), np.interp(at_ns, t, heading)]
    )
    outside = (at_ns < t[0] - 1.0) | (at_ns > t[-1] + 1.0)
    out[outside] = math.nan
    return out


def truth_segments(
    times_ns: Sequence[int],
    states: Sequence[Sequence[float]],
    inputs: Sequence[Sequence[float]],
    t0_ns: int,
    end: float | None = None,
) -> FloatArray:
    """The ground truth as segments (rows of ``SEGMENT_FIELDS``; times from ``t0_ns`` [s]).

    Each entry (stamp [ns], state [m, m, rad], input in effect [m/s, rad/s]) starts a
    segment that holds its input up to the next entry. Of several entries with one
    stamp the last recorded counts (the input set at that instant: the handshake's
    repeats of t0, an odometry published before a command arriving at its instant).
    Entries before t0 are left out; ``end`` [s] (from t0) cuts the path there.
    """
    last: dict[int, tuple[Sequence[float], Sequence[float]]] = {}
    for stamp, state, applied in zip(times_ns, states, inputs, strict=True):
        if stamp >= t0_ns:
            last[int(stamp)] = (state, applied)  # in recorded order: the last one wins
    rows = [
        [ns_to_seconds(stamp - t0_ns), *map(float, state[:3]), *map(float, applied[:2])]
        for stamp, (state, applied) in sorted(last.items())
    ]
    if end is not None:
        covered = bool(rows) and rows[-1][0] >= end
        rows = [row for row in rows if row[0] < end] + ([[end]] if covered else [])
    segments = [[*row, after[0] - row[0]] for row, after in itertools.pairwise(rows)]
    return np.array(segments, dtype=float).reshape(-1, len(SEGMENT_FIELDS))


def truth_safety(
    times_ns: Sequence[int],
    states: Sequence[Sequence[float]],
    inputs: Sequence[Sequence[float]],
    world: World,
    t0_ns: int,
    end: float | None = None,
) -> ContinuousSafety:
    """Continuous-time safety along :func:`truth_segments` (static and moving discs)."""
    return continuous_safety(
        truth_segments(times_ns, states, inputs, t0_ns, end),
        np.array(world.obstacle_tuples()).reshape(-1, 3),
        world.moving_obstacles,
        world.robot_radius,
    )
