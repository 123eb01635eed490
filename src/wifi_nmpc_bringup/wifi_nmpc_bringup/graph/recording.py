"""What the recorder node records: its settings and topic choice, without ROS (pure)."""

from __future__ import annotations

from dataclasses import dataclass

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, setting

HIDDEN_PREFIXES = ("/_",)  # ROS-internal topics, never recorded


@dataclass(frozen=True)
class RecorderConfig(Section):
    """Parameters of the ``recorder`` node."""

    FIELD = "recorder"

    output: str = setting("", "bag directory to create (must not exist)")
    topics: tuple[str, ...] = setting((), "topics to record; empty: every topic of the graph")
    exclude: tuple[str, ...] = setting((), "topics never recorded")
    expected_topics: tuple[str, ...] = setting(
        (), "'topic=pkg/msg/Type' entries subscribed at start, before discovery"
    )
    discovery_period: float = setting(0.5, "graph discovery period", "s", low=0.05, high=10.0)
    flush_period: float = setting(0.5, "bag flush period", "s", low=0.01, high=60.0)
    depth: int = setting(
        10_000,
        "history depth of each recording subscription: what the recorder buffers per topic "
        "while it is behind (simulated time outruns it; it catches up, and drains at the end)",
        low=1,
        high=1_000_000,
    )

    def check(self, field: str) -> None:
        """An output directory; well-formed expected topics."""
        if not self.output:
            raise ConfigError(f"{field}.output", "must name the bag directory to create")
        self.expected_pairs(field)

    def expected_pairs(self, field: str = "recorder") -> list[tuple[str, str]]:
        """``expected_topics`` as ``(topic, type name)`` pairs."""
        pairs = []
        for entry in self.expected_topics:
            topic, sep, type_name = entry.partition("=")
            if not sep:
                raise ConfigError(
                    f"{field}.expected_topics", f"entries are 'topic=pkg/msg/Type', got {entry!r}"
                )
            pairs.append((topic.strip(), type_name.strip()))
        return pairs

    def wanted(self, topic: str) -> bool:
        """Record ``topic``: listed (or no list), not excluded, not hidden."""
        if topic in self.exclude or topic.startswith(HIDDEN_PREFIXES):
            return False
        return not self.topics or topic in self.topics
