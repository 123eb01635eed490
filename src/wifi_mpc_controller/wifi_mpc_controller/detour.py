"""Obstacles and the controller's reference shaping: validation, the detour round on-path
obstacles and the pure-pursuit seed (used by wifi_mpc_controller.controller).

Obstacles on the reference (the deadlock remedy). The scenarios' obstacles sit
on the time-indexed path, so with (near-)hard obstacle constraints the tracking
OCP has a local minimum in front of each one: the robot parks on the constraint
boundary facing the disc while the reference runs on through it. There the plan
stands still (v = 0 along the horizon), and the unicycle linearised at rest is
not controllable (d position / d omega = 0), so neither an RTI step nor IPOPT
from that warm start sees any gain in turning. Re-seeding alone (below) does not
remove it: with the reference behind the obstacle, waiting is a true local
minimum of the 1 s horizon problem (IPOPT re-seeded from moving guesses still
waits ~8 steps per obstacle). Two remedies, each a config option:

* ``reference_detour`` (default on): the reference points of the horizon that lie
  inside an obstacle's clearance disc inflated by ``detour_margin`` are pushed
  sideways, along the reference's normal, to that disc's boundary; their
  headings become the pushed path's direction. The side is chosen once per
  obstacle pass, as the side of the reference line (through the point nearest
  the obstacle) the robot is on, and kept while the horizon's reference is in
  the disc, so the plan cannot flip sides. The OCP's constraints are unchanged
  (still hard); only its target is the nearest collision-free path, so the cost
  no longer pulls the robot into the disc. The margin makes the detour start
  before the robot meets the constraint (at margin 0 it still meets it head on
  and parks). RMSE is still measured against the original reference.
* ``stall_speed`` (> 0 on): if the warm start is stalled (every planned speed
  below it while the reference moves faster), the controller also solves from a
  moving seed (pure pursuit of the, possibly detoured, reference, rolled out
  through the model: v > 0, controllable) and keeps the lower-cost answer; a
  warm-start answer kept on a stalled tick is solved with the seed's iterations
  (``controller.RESEED_ITERATIONS``: one RTI step from a plan at rest does not
  converge). Both run on every backend.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_common.errors import ConfigError

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi


def detour_reference(
    x: FloatArray,
    x_ref: FloatArray,
    obstacle_rows: Sequence[tuple[float, float, float]],
    margin: float,
    sides: dict[int, float],
) -> FloatArray:
    """``x_ref`` with rows 1..N pushed round the obstacles (module docstring).

    ``obstacle_rows``: (x, y, clearance radius incl. margins) [m]; ``margin``: the detour
    margin [m]; ``sides``: per obstacle index the side chosen (kept between calls).

    Plain Python on N x M scalars: for N = 10 rows and a few obstacles this is several
    times faster than the same arithmetic on small numpy arrays.
    """
    rows = x_ref[1:].tolist()
    moved = [False] * len(rows)
    for index, (cx, cy, clearance) in enumerate(obstacle_rows):
        radius = clearance + margin
        radius_squared = radius * radius
        inside = [
            k
            for k, (px, py, _heading) in enumerate(rows)
            if (px - cx) * (px - cx) + (py - cy) * (py - cy) < radius_squared
        ]
        if not inside:
            sides.pop(index, None)
            continue
        side = sides.get(index)
        if side is None:
            nearest = min(inside, key=lambda k: (rows[k][0] - cx) ** 2 + (rows[k][1] - cy) ** 2)
            heading = rows[nearest][2]
            lateral = -math.sin(heading) * (x[0] - cx) + math.cos(heading) * (x[1] - cy)
            side = -1.0 if lateral < 0.0 else 1.0
            sides[index] = side
        for k in inside:
            px, py, heading = rows[k]
            nx, ny = -side * math.sin(heading), side * math.cos(heading)
            ox, oy = px - cx, py - cy
            along = ox * nx + oy * ny
            # smallest t >= 0 with |offset + t n| = radius
            shift = -along + math.sqrt(max(along * along - ox * ox - oy * oy + radius_squared, 0.0))
            rows[k][0] = px + shift * nx
            rows[k][1] = py + shift * ny
            moved[k] = True
    if not any(moved):
        return x_ref
    previous_x, previous_y = float(x_ref[0, 0]), float(x_ref[0, 1])
    detoured = x_ref.copy()
    count = len(rows)
    for k, (px, py, reference_heading) in enumerate(rows):
        heading = reference_heading
        # rows whose point moved, and the row leading into a moved point
        if moved[k] or (k + 1 < count and moved[k + 1]):
            direction = math.atan2(py - previous_y, px - previous_x)
            heading += (direction - heading + math.pi) % _TWO_PI - math.pi
        detoured[k + 1] = (px, py, heading)
        previous_x, previous_y = px, py
    return detoured


def pursuit_inputs(
    state: FloatArray,
    held: FloatArray,
    targets: FloatArray,
    acting: Sequence[float],
    dt: float,
    lower: FloatArray,
    upper: FloatArray,
) -> FloatArray:
    """Pure-pursuit inputs (N, 2) from ``state`` [m, m, rad] through ``targets`` (N, 2) [m].

    Stage k acts for ``acting[k]`` [s] (0: never played, it keeps ``held``, the input
    in effect); each turns towards its target (rate within [lower, upper]) at the speed
    that reaches it in one step h = ``dt``, scaled by the cosine of the heading error,
    on the exact unicycle arc.
    """
    n = len(acting)
    inputs = np.zeros((n, 2))
    px, py, theta = (float(value) for value in state)
    for k in range(n):
        duration = acting[k]
        if duration <= 0.0:  # never played: keep the input in effect
            inputs[k] = held
            continue
        dx, dy = float(targets[k, 0]) - px, float(targets[k, 1]) - py
        error = (math.atan2(dy, dx) - theta + math.pi) % _TWO_PI - math.pi
        omega = min(max(error / dt, float(lower[1])), float(upper[1]))
        speed = math.hypot(dx, dy) / dt * max(math.cos(error), 0.0)
        v = min(speed, float(upper[0]))
        inputs[k] = (v, omega)
        if abs(omega) < 1e-9:
            px += v * duration * math.cos(theta)
            py += v * duration * math.sin(theta)
        else:
            turned = theta + omega * duration
            px += v / omega * (math.sin(turned) - math.sin(theta))
            py -= v / omega * (math.cos(turned) - math.cos(theta))
            theta = turned
    return inputs


def stalled(inputs: FloatArray, u_ref: FloatArray, speed: float) -> bool:
    """Every planned speed of ``inputs`` (N, 2) is below ``speed`` [m/s] while the
    reference ``u_ref`` (N, 2) moves faster (``speed`` <= 0: never)."""
    if speed <= 0.0:
        return False
    return float(np.max(np.abs(inputs[:, 0]))) < speed < float(np.max(np.abs(u_ref[:, 0])))


def validate_obstacles(
    obstacles: Sequence[tuple[float, float, float]], robot_radius: float
) -> list[tuple[float, float, float]]:
    """The obstacles [(x, y, r)] [m] as floats; ConfigError naming a bad one or the radius."""
    checked = []
    for i, obstacle in enumerate(obstacles):
        if len(obstacle) != 3:
            raise ConfigError(f"obstacles[{i}]", "must be (x [m], y [m], radius [m])")
        x, y, radius = (float(value) for value in obstacle)
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError(f"obstacles[{i}]", "centre must be finite")
        if not math.isfinite(radius) or radius < 0.0:
            raise ConfigError(f"obstacles[{i}].radius", f"must be in [0, inf), got {radius:g}")
        checked.append((x, y, radius))
    if not math.isfinite(robot_radius) or robot_radius < 0.0:
        raise ConfigError("robot_radius", f"must be in [0, inf), got {robot_radius:g}")
    return checked
