"""rosbag2-compatible MCAP bags: writing, reading and recovering (pure, no rclpy).

A bag is a directory holding ``metadata.yaml`` and one ``<name>_0.mcap`` file,
the layout ``ros2 bag record -s mcap`` produces (rosbag2 metadata version 9):

- MCAP profile ``ros2``, schemas in ``ros2msg`` encoding (the concatenated
  message definitions, as rosbag2 writes them), messages in ``cdr``;
- every channel carries, as rosbag2's MCAP plugin writes them, the metadata
  entries ``offered_qos_profiles`` (a YAML list of the QoS the publishers
  offered) and ``topic_type_hash`` (the type's RIHS01 hash), and
  ``metadata.yaml`` repeats both per topic (``type_description_hash``);
- the writer closes a chunk and flushes the file every ``flush_period`` [s], so
  a recorder killed with SIGKILL loses at most the last period;
  :func:`recover_bag` rewrites such a truncated file into a complete bag.

Readers: :class:`rosbags.highlevel.AnyReader` and :mod:`mcap.reader` both read
the result; :func:`read_messages` wraps the former for the analysis.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from wifi_nmpc_bringup.bags.scan import scan_mcap
from wifi_nmpc_common.errors import BagError
from wifi_nmpc_common.wire import STATUS_TOPIC

ROSBAG2_VERSION = 9
METADATA_FILE = "metadata.yaml"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
# channel metadata keys of rosbag2_storage_mcap (Jazzy)
CHANNEL_QOS_KEY = "offered_qos_profiles"
CHANNEL_TYPE_HASH_KEY = "topic_type_hash"
DEFAULT_FLUSH_PERIOD = 0.5  # [s]
_TYPESTORE_NAME = Stores.ROS2_JAZZY


def ros2_typestore() -> Typestore:
    """The rosbags type store of ROS 2 Jazzy (every common_interfaces message)."""
    return get_typestore(_TYPESTORE_NAME)


def default_qos_profile(reliability: str = "reliable", depth: int = 10) -> dict[str, Any]:
    """A QoS profile dict in rosbag2 v9 metadata form (keep-last, volatile)."""
    zero = {"sec": 0, "nsec": 0}
    return {
        "history": "keep_last",
        "depth": int(depth),
        "reliability": reliability,
        "durability": "volatile",
        "deadline": dict(zero),
        "lifespan": dict(zero),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(zero),
        "avoid_ros_namespace_conventions": False,
    }


def _qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    if not profiles:
        return ""
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False).strip()


@dataclass
class TopicInfo:
    """One topic of a bag: name, ROS type, offered QoS and message count."""

    name: str
    msgtype: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    message_count: int = 0
    type_hash: str = ""
    channel_id: int = -1


class BagWriter:
    """Writes a rosbag2 MCAP bag directory (``metadata.yaml`` + ``<name>_0.mcap``).

    Args:
        path: the bag directory; must not exist yet.
        flush_period: close the open chunk and flush the file at least this often [s].
        compression: compress chunks with zstd (rosbag2's default for MCAP is none).
    """

    def __init__(
        self, path: Path, flush_period: float = DEFAULT_FLUSH_PERIOD, compression: bool = False
    ) -> None:
        if flush_period <= 0.0:
            raise BagError(f"flush_period must be in (0, inf) s, got {flush_period}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"bag directory {self.path} exists already, not overwriting")
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._stream = open(self.mcap_path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(
            self._stream,
            chunk_size=4 * 1024 * 1024,
            compression=CompressionType.ZSTD if compression else CompressionType.NONE,
        )
        self._writer.start(profile="ros2", library="wifi-nmpc bag writer")
        self._typestore = ros2_typestore()
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, TopicInfo] = {}
        self._flush_period = flush_period
        self._last_flush = time.monotonic()
        self._sequence = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self._closed = False

    def add_topic(
        self,
        name: str,
        msgtype: str,
        offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
    ) -> TopicInfo:
        """Register ``name`` with ROS type ``msgtype`` (``pkg/msg/Type``); idempotent."""
        if name in self.topics:
            existing = self.topics[name]
            if existing.msgtype != msgtype:
                raise BagError(
                    f"topic {name} already recorded as {existing.msgtype}, not {msgtype}"
                )
            return existing
        if msgtype not in self._schemas:
            try:
                msgdef, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            except Exception as error:  # rosbags raises its own TypesysError / KeyError
                raise BagError(f"unknown message type {msgtype!r}: {error}") from error
            self._schemas[msgtype] = self._writer.register_schema(
                name=msgtype, encoding=SCHEMA_ENCODING, data=msgdef.encode()
            )
        profiles = [dict(p) for p in offered_qos_profiles]
        type_hash = self._typestore.hash_rihs01(msgtype)
        channel_id = self._writer.register_channel(
            topic=name,
            message_encoding=MESSAGE_ENCODING,
            schema_id=self._schemas[msgtype],
            metadata={CHANNEL_QOS_KEY: _qos_yaml(profiles), CHANNEL_TYPE_HASH_KEY: type_hash},
        )
        info = TopicInfo(
            name=name,
            msgtype=msgtype,
            offered_qos_profiles=profiles,
            type_hash=type_hash,
            channel_id=channel_id,
        )
        self.topics[name] = info
        return info

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized (CDR) message of ``topic`` received at ``timestamp_ns``."""
        if self._closed:
            raise BagError(f"bag {self.path} is closed")
        info = self.topics.get(topic)
        if info is None:
            raise BagError(f"topic {topic} was not added to bag {self.path}")
        timestamp_ns = int(timestamp_ns)
        self._writer.add_message(
            channel_id=info.channel_id,
            log_time=timestamp_ns,
            data=bytes(data),
            publish_time=timestamp_ns,
            sequence=self._sequence,
        )
        self._sequence += 1
        info.message_count += 1
        self.start_ns = timestamp_ns if self.start_ns is None else min(self.start_ns, timestamp_ns)
        self.end_ns = timestamp_ns if self.end_ns is None else max(self.end_ns, timestamp_ns)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Flush when ``flush_period`` has passed since the last flush (wall time)."""
        now = time.monotonic()
        if now - self._last_flush >= self._flush_period:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and push it to the file (readable after a kill)."""
        self._writer.flush()
        self._last_flush = time.monotonic()

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(info.message_count for info in self.topics.values())

    def close(self) -> None:
        """Finish the MCAP file (summary, index) and write ``metadata.yaml``."""
        if self._closed:
            return
        self._closed = True
        metadata = self.metadata()
        self._writer.add_metadata(
            "rosbag2",
            {"serialized_metadata": yaml.safe_dump(metadata["rosbag2_bagfile_information"])},
        )
        self._writer.finish()
        self._stream.close()
        write_metadata(self.path, metadata)

    def metadata(self) -> dict[str, Any]:
        """The rosbag2 ``metadata.yaml`` content for what was written so far."""
        return build_metadata(
            self.mcap_path.name, list(self.topics.values()), self.start_ns, self.end_ns
        )

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def build_metadata(
    file_name: str, topics: Sequence[TopicInfo], start_ns: int | None, end_ns: int | None
) -> dict[str, Any]:
    """rosbag2 (version 9) ``metadata.yaml`` content of one MCAP file."""
    start = int(start_ns or 0)
    duration = max(0, int(end_ns or 0) - start) if start_ns is not None else 0
    count = sum(t.message_count for t in topics)
    return {
        "rosbag2_bagfile_information": {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [file_name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": MESSAGE_ENCODING,
                        "offered_qos_profiles": t.offered_qos_profiles,
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.message_count,
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": None,
            "ros_distro": "jazzy",
        }
    }


def write_metadata(path: Path, metadata: Mapping[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically into bag directory ``path``."""
    target = Path(path) / METADATA_FILE
    tmp = target.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(dict(metadata), default_flow_style=False, sort_keys=False))
    tmp.replace(target)


def mcap_files(path: Path) -> list[Path]:
    """The ``.mcap`` files of bag directory ``path`` (sorted)."""
    files = sorted(Path(path).glob("*.mcap"))
    if not files:
        raise BagError(f"{path} holds no .mcap file")
    return files


@dataclass(frozen=True)
class BagMessage:
    """One message read from a bag, deserialized with the rosbags type store."""

    topic: str
    msgtype: str
    timestamp_ns: int  # [ns] recording time (receive time on the recorder's clock)
    message: Any


def read_messages(path: Path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Yield the messages of bag ``path`` in time order (rosbags AnyReader).

    Args:
        path: bag directory (``metadata.yaml`` + ``.mcap``).
        topics: only these topics (all when None).
    """
    from rosbags.highlevel import AnyReader

    wanted = set(topics) if topics is not None else None
    try:
        with AnyReader([Path(path)], default_typestore=ros2_typestore()) as reader:
            connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not connections:
                return  # (rosbags reads every connection when given none)
            for connection, timestamp, raw in reader.messages(connections=connections):
                yield BagMessage(
                    topic=connection.topic,
                    msgtype=connection.msgtype,
                    timestamp_ns=int(timestamp),
                    message=reader.deserialize(raw, connection.msgtype),
                )
    except BagError:
        raise
    except Exception as error:  # rosbags' AnyReaderError and friends
        raise BagError(f"cannot read bag {path}: {error}") from error


def bag_topics(path: Path) -> dict[str, str]:
    """Topic -> ROS type of every topic in bag ``path`` (no message is read)."""
    from rosbags.highlevel import AnyReader

    try:
        with AnyReader([Path(path)], default_typestore=ros2_typestore()) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except Exception as error:  # rosbags' AnyReaderError and friends
        raise BagError(f"cannot read bag {path}: {error}") from error


def bag_namespace(topics: Iterable[str]) -> str:
    """The namespace of the robot recorded in a bag with ``topics`` ("/" without a namespace).

    Raises:
        BagError: the bag holds more than one robot's controller status.
    """
    suffix = "/" + STATUS_TOPIC
    found = sorted(t[: -len(suffix)] or "/" for t in topics if t.endswith(suffix))
    if len(found) > 1:
        raise BagError(f"the bag holds several robots ({', '.join(found)}); analyse one at a time")
    return found[0] if found else "/"


def read_raw(path: Path) -> tuple[list[TopicInfo], list[tuple[str, int, bytes]]]:
    """Topics and raw (topic, timestamp [ns], CDR bytes) messages of a complete bag."""
    from mcap.reader import make_reader

    topics: dict[int, TopicInfo] = {}
    messages: list[tuple[str, int, bytes]] = []
    for file in mcap_files(path):
        with open(file, "rb") as stream:
            try:
                reader = make_reader(stream)
                for schema, channel, message in reader.iter_messages(log_time_order=True):
                    if channel.id not in topics:
                        topics[channel.id] = _topic_from_channel(channel, schema)
                    topics[channel.id].message_count += 1
                    messages.append((channel.topic, message.log_time, message.data))
            except McapError as error:
                raise BagError(
                    f"cannot read {file}: {error} (killed recorder? run recover_bag {path})"
                ) from error
    messages.sort(key=lambda item: item[1])
    return list(topics.values()), messages


def _topic_from_channel(channel: Channel, schema: Schema | None) -> TopicInfo:
    qos_text = channel.metadata.get(CHANNEL_QOS_KEY, "")
    profiles = yaml.safe_load(qos_text) if qos_text else []
    return TopicInfo(
        name=channel.topic,
        msgtype=schema.name if schema is not None else "",
        offered_qos_profiles=list(profiles or []),
        type_hash=channel.metadata.get(CHANNEL_TYPE_HASH_KEY, ""),
        channel_id=channel.id,
    )


@dataclass(frozen=True)
class RecoveryResult:
    """What :func:`recover_bag` got back from a truncated bag."""

    path: Path
    messages: int
    topics: int
    last_time_ns: int | None  # [ns] time of the last recovered message
    truncated: bool  # the source file ended in the middle of a record / had no footer
    damaged_regions: int = 0  # damaged stretches skipped (intact chunks after them kept)
    lost_bytes: int = 0  # [B] bytes skipped: damaged stretches and an incomplete tail
    orphan_messages: int = 0  # intact messages whose channel record was in a damaged part


def recover_bag(path: Path, output: Path | None = None) -> RecoveryResult:
    """Rebuild a bag whose recorder was killed (no MCAP summary, no ``metadata.yaml``).

    Reads the MCAP stream record by record; past a damaged stretch it resumes
    at the next intact chunk (:func:`~wifi_nmpc_bringup.bags.scan.scan_mcap`).
    Writes every intact message into a new, indexed file with a fresh
    ``metadata.yaml``. With ``output`` None the bag is repaired in place (the
    damaged file is kept as ``<file>.damaged``).
    """
    path = Path(path)
    sources = mcap_files(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    truncated = False
    damaged = skipped = 0
    for source in sources:
        scanned = scan_mcap(source.read_bytes(), str(source))
        schemas.update(scanned.schemas)
        channels.update(scanned.channels)
        messages += scanned.messages
        truncated = truncated or scanned.truncated
        damaged += scanned.damaged_regions
        skipped += scanned.skipped_bytes + scanned.tail_bytes
    orphans = sum(1 for m in messages if m.channel_id not in channels)
    if not messages and not channels:
        raise BagError(f"{path}: no intact MCAP record found; the bag is left unchanged")
    in_place = output is None
    scratch = path.parent / f".{path.name}.recovering"
    if in_place and scratch.exists():
        raise BagError(f"{scratch} exists (an interrupted recovery?); remove it first")
    target = scratch / path.name if in_place else Path(output or path)
    writer = BagWriter(target, flush_period=3600.0)
    by_channel: dict[int, str] = {}
    for channel_id, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        if schema is None:
            continue
        info = _topic_from_channel(channel, schema)
        writer.add_topic(info.name, info.msgtype, info.offered_qos_profiles)
        by_channel[channel_id] = info.name
    messages.sort(key=lambda m: m.log_time)
    kept = 0
    for message in messages:
        topic = by_channel.get(message.channel_id)
        if topic is not None:
            writer.write(topic, message.log_time, message.data)
            kept += 1
    last = writer.end_ns
    writer.close()
    final = target
    if in_place:
        for source in sources:
            source.rename(source.with_name(source.name + ".damaged"))
        (target / f"{path.name}_0.mcap").rename(path / f"{path.name}_0.mcap")
        (target / METADATA_FILE).replace(path / METADATA_FILE)
        target.rmdir()
        scratch.rmdir()
        final = path
    return RecoveryResult(
        path=final,
        messages=kept,
        topics=len(writer.topics),
        last_time_ns=last,
        truncated=truncated,
        damaged_regions=damaged,
        lost_bytes=skipped,
        orphan_messages=orphans,
    )
