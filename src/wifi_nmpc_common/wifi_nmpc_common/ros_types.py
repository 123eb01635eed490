"""Message types by name, QoS profiles and stamps from plain values (ROS layer, imports rclpy).

Shared by the link emulator (carries any type as serialized bytes), the
recorder and the replay: a type given as ``geometry_msgs/msg/Twist`` is
imported with importlib; QoS profiles convert to and from the dict form of
rosbag2 (version 9) metadata; :func:`qos_profile` builds the profiles of
:mod:`wifi_nmpc_common.wire` and :func:`time_msg` its stamps.
"""

from __future__ import annotations

import importlib
import struct
from collections.abc import Mapping, Sequence
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from wifi_nmpc_common.errors import ConfigError, WifiNmpcError
from wifi_nmpc_common.wire import (
    DURABILITY_CHOICES,
    PACKET_RECORD_FIELDS,
    RELIABILITY_CHOICES,
    QosSpec,
    ns_to_sec_nanosec,
    recording_qos,
)


def message_class(type_name: str, field: str = "message_type") -> Any:
    """Import the message class named ``pkg/msg/Type`` (or ``pkg/Type``).

    Raises:
        ConfigError: naming ``field`` when the name is malformed or not importable.
    """
    parts = type_name.strip().split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ConfigError(field, f"must name a message type as pkg/msg/Type, got {type_name!r}")
    package, _, name = parts
    try:
        module = importlib.import_module(f"{package}.msg")
        cls = getattr(module, name)
    except (ImportError, AttributeError) as error:
        raise ConfigError(field, f"no message type {type_name!r} is installed") from error
    return cls


def type_name_of(msg_class: Any) -> str:
    """``pkg/msg/Type`` of a message class."""
    package = msg_class.__module__.split(".")[0]
    return f"{package}/msg/{msg_class.__name__}"


def make_qos(
    reliability: str = "reliable", depth: int = 10, durability: str = "volatile"
) -> QoSProfile:
    """A keep-last QoS profile from plain values (``best_effort``/``reliable``)."""
    if reliability not in RELIABILITY_CHOICES:
        raise ConfigError("qos.reliability", f"must be one of {list(RELIABILITY_CHOICES)}")
    if durability not in DURABILITY_CHOICES:
        raise ConfigError("qos.durability", f"must be one of {list(DURABILITY_CHOICES)}")
    if depth < 1:
        raise ConfigError("qos.depth", f"must be an integer in [1, inf), got {depth}")
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=int(depth),
        reliability=(
            ReliabilityPolicy.RELIABLE
            if reliability == "reliable"
            else ReliabilityPolicy.BEST_EFFORT
        ),
        durability=(
            DurabilityPolicy.VOLATILE
            if durability == "volatile"
            else DurabilityPolicy.TRANSIENT_LOCAL
        ),
    )


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The ``rclpy`` profile of a :class:`~wifi_nmpc_common.wire.QosSpec`."""
    return make_qos(spec.reliability, spec.depth, spec.durability)


def time_msg(ns: int) -> TimeMsg:
    """A ``builtin_interfaces/Time`` stamp of ``ns`` [ns]."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return TimeMsg(sec=sec, nanosec=nanosec)


def _duration_dict(duration: Duration) -> dict[str, int]:
    # rmw reports "infinite" as a huge value; rosbag2 writes it as sec/nsec too.
    sec, nsec = ns_to_sec_nanosec(int(duration.nanoseconds))
    return {"sec": sec, "nsec": nsec}


def _policy_name(policy: Any) -> str:
    return str(policy.name).lower()


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """A QoS profile as rosbag2 v9 metadata writes it (``offered_qos_profiles``)."""
    return {
        "history": _policy_name(qos.history),
        "depth": int(qos.depth),
        "reliability": _policy_name(qos.reliability),
        "durability": _policy_name(qos.durability),
        "deadline": _duration_dict(qos.deadline),
        "lifespan": _duration_dict(qos.lifespan),
        "liveliness": _policy_name(qos.liveliness),
        "liveliness_lease_duration": _duration_dict(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_from_dict(data: Mapping[str, Any]) -> QoSProfile:
    """Inverse of :func:`qos_to_dict` (history, depth, reliability, durability, liveliness)."""

    def policy(enum: Any, key: str, default: str) -> Any:
        # rmw reports what it cannot say as "unknown" (e.g. the history of a remote
        # publisher); a profile to create an entity with needs a definite value
        value = str(data.get(key, default)).upper()
        if value in ("UNKNOWN", "SYSTEM_DEFAULT", "BEST_AVAILABLE"):
            value = default.upper()
        return getattr(enum, value, getattr(enum, default.upper()))

    return QoSProfile(
        history=policy(HistoryPolicy, "history", "keep_last"),
        depth=max(1, int(data.get("depth", 10) or 10)),
        reliability=policy(ReliabilityPolicy, "reliability", "reliable"),
        durability=policy(DurabilityPolicy, "durability", "volatile"),
        liveliness=policy(LivelinessPolicy, "liveliness", "automatic"),
    )


def qos_spec_of(qos: QoSProfile) -> QosSpec:
    """The plain values of an ``rclpy`` profile (anything not reliable is best effort)."""
    return QosSpec(
        "reliable" if qos.reliability == ReliabilityPolicy.RELIABLE else "best_effort",
        max(1, int(qos.depth)),
        "transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile",
    )


def subscription_qos_for(offered: list[QoSProfile], depth: int = 100) -> QoSProfile:
    """The QoS ``ros2 bag record`` requests for publishers ``offered`` (:func:`recording_qos`)."""
    return qos_profile(recording_qos([qos_spec_of(q) for q in offered], depth))


def record_layout() -> MultiArrayLayout:
    """The layout of a ``wifi/latency`` record (std_msgs/Float64MultiArray): one dimension
    labelled with :data:`~wifi_nmpc_common.wire.PACKET_RECORD_FIELDS`."""
    fields = PACKET_RECORD_FIELDS
    dim = MultiArrayDimension(label=",".join(fields), size=len(fields), stride=1)
    return MultiArrayLayout(dim=[dim])


class RecordBytes:
    """``wifi/latency`` records as serialized ``Float64MultiArray`` bytes, without rclpy's
    message conversion (a record's layout and length are fixed: the CDR bytes are a
    constant prefix and the values as little-endian doubles). The prefix is taken from
    rclpy's own serialization and checked once, here, by reading a probe back with rclpy
    (not byte for byte: the CDR alignment padding after the layout's label is not
    initialised by the serializer, so two serializations of one message may differ in
    those bytes, which every reader skips)."""

    def __init__(self) -> None:
        count = len(PACKET_RECORD_FIELDS)
        zeros = Float64MultiArray(layout=record_layout(), data=[0.0] * count)
        template: bytes = serialize_message(zeros)
        self._prefix, self._format = template[: -8 * count], f"<{count}d"
        probe = [float(i) + 0.5 for i in range(count)]
        expected = len(serialize_message(Float64MultiArray(layout=record_layout(), data=probe)))
        encoded = self.encode(probe)
        read = deserialize_message(encoded, Float64MultiArray)
        if (
            template[-8 * count :] != bytes(8 * count)
            or len(encoded) != expected
            or list(read.data) != probe
            or read.layout != record_layout()
        ):
            raise WifiNmpcError("Float64MultiArray's CDR is not prefix + little-endian doubles")

    def encode(self, data: Sequence[float]) -> bytes:
        """The serialized message of a record's ``to_data()``."""
        return self._prefix + struct.pack(self._format, *data)
