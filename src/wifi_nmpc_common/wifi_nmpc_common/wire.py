"""The wire contract between the nodes, the recorder, the analysis and the benches (pure).

One home for what travels between processes, so no side reads a message by
position or by a literal key:

- time: ``NS``, integer nanoseconds (ROS stamps, clocks) <-> float seconds; pose: yaw
  [rad] <-> the planar quaternion of ``geometry_msgs/Quaternion``; the graph's topics;
- ``/controller/status``: its key/value pairs (:class:`StatusKey`, :class:`ControllerStatus`);
- ``/wifi/latency``: the per-packet record of the link emulator
  (:class:`PacketRecord`, field order :data:`PACKET_RECORD_FIELDS`; :func:`link_names`);
- ``obstacles/state``: the moving discs' state (:func:`read_obstacles`);
- the topics' QoS (``*_QOS``: :class:`~wifi_nmpc_common.qos.QosSpec`, re-exported with the
  request-offer rules); ``wifi_nmpc_common.ros_types`` makes ``rclpy`` profiles of them.

Messages are read duck-typed (``sec``/``nanosec``, ``x``/``y``/``z``/``w``): no ROS import.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import Protocol

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.qos import DURABILITY_CHOICES as DURABILITY_CHOICES  # noqa: PLC0414
from wifi_nmpc_common.qos import RELIABILITY_CHOICES as RELIABILITY_CHOICES  # noqa: PLC0414
from wifi_nmpc_common.qos import QosSpec as QosSpec  # noqa: PLC0414
from wifi_nmpc_common.qos import qos_compatible as qos_compatible  # noqa: PLC0414
from wifi_nmpc_common.qos import recording_qos as recording_qos  # noqa: PLC0414

NS = 1_000_000_000  # nanoseconds per second

# -- topics --------------------------------------------------------------------------------
# Relative names: they resolve against the node's namespace (``-r __ns:=/robot1`` moves
# a robot's whole graph) and follow remaps; every check uses the resolved names.
# /clock is the one absolute name (orchestrate and the launch file remap it to
# <namespace>/clock for a namespaced robot in simulated time: its own lockstep clock).
CLOCK_TOPIC = "/clock"
ODOM_TOPIC = "odom"
GROUND_TRUTH_TOPIC = "plant/ground_truth"
CMD_TX_TOPIC = "wifi/cmd_vel_tx"  # controller -> link
CMD_VEL_TOPIC = "cmd_vel"  # link -> plant
ODOM_RX_TOPIC = "wifi/odom_rx"  # link -> controller (odometry over the second link)
LATENCY_TOPIC = "wifi/latency"
# plant -> controller: geometry_msgs/TwistStamped, each command as it reached the robot,
# stamped with that instant (as diff_drive_controller's cmd_vel_out); the monitor's feedback
CMD_RECEIVED_TOPIC = "plant/cmd_received"
STATUS_TOPIC = "controller/status"
OBSTACLES_TOPIC = "obstacles"
REFERENCE_PATH_TOPIC = "reference_path"
# the moving discs' state (plant -> controller or the perception link; layout: read_obstacles)
MOVING_OBSTACLES_TOPIC = "obstacles/state"
MOVING_OBSTACLES_RX_TOPIC = "wifi/obstacles_rx"  # link -> controller (world.perception_link)
MOVING_OBSTACLES_TYPE = "trajectory_msgs/msg/MultiDOFJointTrajectory"

_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def normalise_namespace(text: str, field: str = "namespace") -> str:
    """``text`` as an absolute ROS namespace: "" or "/" -> "/", "robot1" -> "/robot1".

    Raises:
        ConfigError: naming ``field`` when a token is not ``[A-Za-z_][A-Za-z0-9_]*``.
    """
    stripped = text.strip().strip("/")
    tokens = stripped.split("/") if stripped else []
    for token in tokens:
        if not _NAME_TOKEN.match(token):
            raise ConfigError(
                field,
                f"must be a ROS namespace such as /robot1 (tokens [A-Za-z_][A-Za-z0-9_]*), "
                f"got {text!r}",
            )
    return "/" + "/".join(tokens)


def resolve_topic(name: str, namespace: str = "/") -> str:
    """The absolute name of topic ``name`` in ``namespace`` (absolute names stay; no remaps)."""
    if name.startswith("/"):
        return name
    base = normalise_namespace(namespace).rstrip("/")
    return f"{base}/{name}"


PLAN_TX_TOPIC = "wifi/plan_tx"  # controller -> link (packetized plans)
PLAN_TOPIC = "plan"  # link -> plant

# -- commands ------------------------------------------------------------------------------
COMMAND_KINDS = ("twist", "twist_stamped", "plan")
"""What the controller sends: a Twist (the default), a TwistStamped (the stamp is the
tick: the plant discards a command older than the one in effect, as the batch loop's
plant does), or the whole plan (trajectory_msgs/MultiDOFJointTrajectory: header stamp =
the tick; one joint, :data:`PLAN_JOINT`; point j has time_from_start (m + j) h, slot j's
start after the tick (m: the slot of the plan's predicted effect time, 0 unless the
controller predicts it), and velocities = [Twist(linear.x = v_j, angular.z = omega_j)])
for the plant's plan buffer. A plan's and a TwistStamped's sequence number on the wire
is its header stamp [ns] (the tick: strictly increasing)."""
COMMAND_TYPES = {
    "twist": "geometry_msgs/msg/Twist",
    "twist_stamped": "geometry_msgs/msg/TwistStamped",
    "plan": "trajectory_msgs/msg/MultiDOFJointTrajectory",
}
PLAN_JOINT = "base"


def command_topics(kind: str) -> tuple[str, str]:
    """(controller -> link, link -> plant) topics of command kind ``kind``."""
    return (PLAN_TX_TOPIC, PLAN_TOPIC) if kind == "plan" else (CMD_TX_TOPIC, CMD_VEL_TOPIC)


CMD_LINK = 0  # link_index of the command link in the /wifi/latency records
ODOM_LINK = 1  # link_index of the odometry link (graph.link_odom)


def link_names(link_odom: bool, perception_link: bool) -> list[str]:
    """The link emulator's flows in order (a record's ``link_index`` is the position):
    ``cmd``, then ``odom`` (graph.link_odom), then ``obstacles`` (world.perception_link)."""
    return ["cmd", *(["odom"] * link_odom), *(["obstacles"] * perception_link)]


# -- time ----------------------------------------------------------------------------------
class Stamp(Protocol):
    """What a ``builtin_interfaces/Time`` offers."""

    @property
    def sec(self) -> int: ...

    @property
    def nanosec(self) -> int: ...


def seconds_to_ns(seconds: float) -> int:
    """``seconds`` [s] as integer nanoseconds (rounded to the nearest)."""
    return round(seconds * NS)


def ns_to_seconds(ns: int) -> float:
    """Integer nanoseconds as float seconds [s]."""
    return ns / NS


def stamp_to_ns(stamp: Stamp) -> int:
    """A ROS time stamp (``sec``, ``nanosec``) as integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def ns_to_sec_nanosec(ns: int) -> tuple[int, int]:
    """Integer nanoseconds as the ``(sec, nanosec)`` pair of a ROS time stamp."""
    sec, nanosec = divmod(int(ns), NS)
    return sec, nanosec


# -- pose ----------------------------------------------------------------------------------
class Quaternion(Protocol):
    """What a ``geometry_msgs/Quaternion`` offers."""

    x: float
    y: float
    z: float
    w: float


def yaw_of(q: Quaternion) -> float:
    """The heading [rad] (rotation about z) of quaternion ``q``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The planar quaternion ``(x, y, z, w)`` of heading ``yaw`` [rad]."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


# -- /controller/status --------------------------------------------------------------------
STATUS_NAME = "controller"  # DiagnosticStatus.name of the controller's status
STATUS_HARDWARE_ID = "wifi_mpc_controller"
IN_OBSTACLE = "in_obstacle"  # message prefix of a tick whose robot disc overlaps an obstacle


class StatusKey(StrEnum):
    """Keys of the controller's ``/controller/status`` key/value pairs."""

    TICK = "tick"  # [-] control step k
    TICK_TIME = "tick_time"  # [s] node clock
    SEND_TIME = "send_time"  # [s] node clock: when the command leaves
    ODOM_STAMP = "odom_stamp"  # [s] stamp of the odometry used
    SOLVE_TIME = "solve_time"  # [s] wall time of the solve
    SUCCESS = "success"  # "true" / "false"
    FALLBACK = "fallback"  # "" or the fallback kind
    COST = "cost"
    V = "v"  # [m/s]
    OMEGA = "omega"  # [rad/s]
    MARGIN_OBSTACLE = "margin_obstacle"  # [m]
    MARGIN_V = "margin_v"  # [m/s]
    MARGIN_OMEGA = "margin_omega"  # [rad/s]
    CLEARANCE = "clearance"  # [m] robot disc to the nearest obstacle disc at the odometry (< 0: in)
    OBSTACLE_STAMP = "obstacle_stamp"  # [s] stamp of the moving discs' state predicted from


@dataclass(frozen=True)
class ControllerStatus:
    """One tick of the controller as ``/controller/status`` carries it.

    Attributes:
        tick: control step k [-]; tick_ns, send_ns, odom_ns: node-clock times [ns]
            (send_ns, odom_ns None: a tick skipped without odometry, no command).
        solve_time: [s]; success: solver converged; fallback: "" or its kind.
        cost: objective; v [m/s], omega [rad/s]: the command.
        margin_obstacle [m], margin_v [m/s], margin_omega [rad/s]: tube margins.
        clearance: the robot's disc to the nearest obstacle disc at the odometry used [m]
            (moving ones where they were then; < 0: inside, level ERROR, :data:`IN_OBSTACLE`).
        obstacle_ns: stamp of the moving discs' state the tick predicted from [ns] (its
            age: tick_ns - obstacle_ns); None: no moving discs.
    """

    tick: int
    tick_ns: int
    send_ns: int | None
    odom_ns: int | None
    solve_time: float
    success: bool
    fallback: str
    cost: float
    v: float
    omega: float
    margin_obstacle: float = 0.0
    margin_v: float = 0.0
    margin_omega: float = 0.0
    clearance: float = math.inf
    obstacle_ns: int | None = None

    def to_values(self) -> dict[str, str]:
        """The key/value pairs, formatted as the status message carries them."""
        values = {
            StatusKey.TICK: str(self.tick),
            StatusKey.TICK_TIME: f"{ns_to_seconds(self.tick_ns):.9f}",
            StatusKey.SEND_TIME: _seconds_text(self.send_ns),
            StatusKey.ODOM_STAMP: _seconds_text(self.odom_ns),
            StatusKey.SOLVE_TIME: f"{self.solve_time:.9f}",
            StatusKey.SUCCESS: "true" if self.success else "false",
            StatusKey.FALLBACK: str(self.fallback),
            StatusKey.COST: f"{self.cost:.9g}",
            StatusKey.V: f"{self.v:.9g}",
            StatusKey.OMEGA: f"{self.omega:.9g}",
            StatusKey.MARGIN_OBSTACLE: f"{self.margin_obstacle:.9g}",
            StatusKey.MARGIN_V: f"{self.margin_v:.9g}",
            StatusKey.MARGIN_OMEGA: f"{self.margin_omega:.9g}",
            StatusKey.CLEARANCE: f"{self.clearance:.9g}",
            StatusKey.OBSTACLE_STAMP: _seconds_text(self.obstacle_ns),
        }
        return {key.value: value for key, value in values.items()}


def _seconds_text(ns: int | None) -> str:
    return "nan" if ns is None else f"{ns_to_seconds(ns):.9f}"


def _finite_float(text: object) -> float | None:
    try:
        number = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def status_tick(values: Mapping[str, str]) -> tuple[int, int | None] | None:
    """``(tick, send time [ns] or None)`` of a status's key/values.

    None without a tick or with a malformed one (a forged status is ignored,
    never a crash); a malformed send time reads as absent.
    """
    text = values.get(StatusKey.TICK)
    if text is None:
        return None
    try:
        tick = int(text)
    except (TypeError, ValueError):
        return None
    if tick < 0:
        return None
    send = _finite_float(values.get(StatusKey.SEND_TIME))
    return tick, (seconds_to_ns(send) if send is not None else None)


def status_float(values: Mapping[str, str], key: StatusKey) -> float:
    """The float value of ``key`` in a status's key/values (NaN when absent or malformed)."""
    try:
        return float(values.get(key, "nan"))
    except (TypeError, ValueError):
        return math.nan


# -- /wifi/latency -------------------------------------------------------------------------
class DropReason(IntEnum):
    """Why a packet did not leave the link (the record's ``reason``; NONE: delivered)."""

    NONE = 0  # delivered (or still in flight)
    MODEL = 1  # lost by the 802.11ax model (retry limit, frame errors)
    QUEUE_CAP = 2  # the link's delay line was full (max_in_flight)
    INPUT_OVERFLOW = 3  # the node's input queue overflowed before the link saw it


_RECORD_LIMIT = 2**53  # [-] largest integer a float64 field carries exactly


@dataclass(frozen=True)
class PacketRecord:
    """One packet through an emulated link, as ``/wifi/latency`` carries it.

    Times are on the link's model timeline: the node's clock minus
    ``clock_origin`` (0 with ``use_sim_time``, the node's start time in real time).

    Attributes:
        link_index: position of the link in the emulator's ``links``.
        seq: 0, 1, ... per link.
        arrival_time: when the packet entered the link [s].
        delay: model delay [s] (NaN if dropped).
        dropped: the packet was lost.
        delivery_time: when it left the link [s] (NaN if dropped).
        clock_origin: node-clock time of the model timeline's 0 [s].
        reason: why it was dropped (:class:`DropReason`; NONE when delivered).
    """

    link_index: int
    seq: int
    arrival_time: float
    delay: float
    dropped: bool
    delivery_time: float
    clock_origin: float = 0.0
    reason: DropReason = DropReason.NONE

    def __post_init__(self) -> None:
        if self.dropped and self.reason == DropReason.NONE:
            object.__setattr__(self, "reason", DropReason.MODEL)

    def to_data(self) -> list[float]:
        """The ``Float64MultiArray.data`` of the record (order: :data:`PACKET_RECORD_FIELDS`)."""
        return [
            float(self.link_index),
            float(self.seq),
            self.arrival_time,
            self.delay,
            1.0 if self.dropped else 0.0,
            self.delivery_time,
            self.clock_origin,
            float(int(self.reason)),
        ]

    @classmethod
    def from_data(cls, data: Sequence[float]) -> PacketRecord | None:
        """Decode ``Float64MultiArray.data``; None when it is not a well-formed record.

        Records written before ``clock_origin`` existed (six fields) read with
        origin 0; records without ``reason`` (seven fields) read a drop as
        :attr:`DropReason.MODEL`. A forged record (non-integral or negative index
        or sequence, non-finite arrival, unknown reason) reads as None, never a crash.
        """
        if len(data) < len(PACKET_RECORD_FIELDS) - 2:
            return None
        try:
            values = [float(v) for v in data]
        except (TypeError, ValueError):
            return None
        index, seq, arrival = values[0], values[1], values[2]
        for number in (index, seq):
            if not (math.isfinite(number) and 0 <= number < _RECORD_LIMIT and number.is_integer()):
                return None
        origin = values[6] if len(values) > 6 else 0.0
        if not (math.isfinite(arrival) and math.isfinite(origin)):
            return None
        dropped = values[4] > 0.5
        code = values[7] if len(values) > 7 else float(DropReason.MODEL if dropped else 0)
        if not code.is_integer() or int(code) not in DropReason._value2member_map_:
            return None
        return cls(
            link_index=int(index),
            seq=int(seq),
            arrival_time=arrival,
            delay=values[3],
            dropped=dropped,
            delivery_time=values[5],
            clock_origin=origin,
            reason=DropReason(int(code)) if dropped else DropReason.NONE,
        )

    @property
    def delivered(self) -> bool:
        """Delivered, with a finite delivery time."""
        return not self.dropped and math.isfinite(self.delivery_time)

    def delivery_ns(self) -> int | None:
        """The delivery instant on the node's clock [ns]; None if dropped."""
        if not self.delivered:
            return None
        return seconds_to_ns(self.clock_origin + self.delivery_time)


PACKET_RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(PacketRecord))


# -- obstacles/state -----------------------------------------------------------------------
# trajectory_msgs/MultiDOFJointTrajectory: header.stamp = the instant the state is true;
# joint_names = obstacle_names(M) (world.moving_obstacles' order); one point, time_from_start
# 0, transforms[i].translation = disc i's centre (x, y) [m] (rotation identity) and
# velocities[i].linear = its velocity (x, y) [m/s]. The radii are the world section's.
def obstacle_names(count: int) -> list[str]:
    """``joint_names`` of ``count`` moving obstacles."""
    return [f"moving_{i}" for i in range(count)]


def read_obstacles(
    names: Sequence[str], centres: Sequence[Sequence[float]], velocities: Sequence[Sequence[float]]
) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """Check a message's names and (x, y) rows; its centres [m] and velocities [m/s].

    Raises:
        ValueError: names not ``obstacle_names(M)``, or lists of different lengths.
    """
    if list(names) != obstacle_names(len(names)):
        raise ValueError(f"obstacle names must be moving_0 .. moving_M-1, got {list(names)}")
    if not len(centres) == len(velocities) == len(names):
        raise ValueError(f"{len(names)} obstacles, {len(centres)} / {len(velocities)} values")
    rows = [[(float(r[0]), float(r[1])) for r in block] for block in (centres, velocities)]
    return rows[0], rows[1]


# -- QoS (the profiles as plain values: wifi_nmpc_common.qos) -------------------------------
LATCHED_QOS = QosSpec("reliable", 1, "transient_local")  # /reference_path, /obstacles
STATUS_QOS = QosSpec("reliable", 1000)  # /controller/status (deep: a recorder may lag)
CLOCK_QOS = QosSpec("reliable", 1000)  # /clock (the lockstep's: 3 per tick of S2)
LATENCY_QOS = QosSpec("reliable", 1000)  # /wifi/latency
MOVING_OBSTACLES_QOS = QosSpec("reliable", 100)  # obstacles/state
