"""What every log format's reader provides (:class:`Backend`), and the pieces they share."""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path

#: The first 8 bytes of an MCAP file (and its last 8).
MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class TopicInfo:
    """One topic: ROS2-style type name (``sensor_msgs/msg/PointCloud2``), count, decodable?"""

    name: str
    msgtype: str
    count: int
    known: bool = True


def normalize_type(name: str) -> str:
    """``sensor_msgs/PointCloud2`` -> ``sensor_msgs/msg/PointCloud2`` (ROS2 spelling)."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


class Backend:
    """What :class:`~gatsbi_cli.logs.source.LogSource` needs from a format."""

    format: str = ""
    paths: list[Path]
    topics: dict[str, TopicInfo]
    start_ns: int = 0
    end_ns: int = 0
    warnings: list[str] = []  # noqa: RUF012 - replaced per instance by backends that warn

    def messages(
        self, topics: Collection[str], start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[tuple[str, int, object]]:
        """Decoded messages of ``topics`` in log-time order: ``(topic, log_time_ns, msg)``.

        ``msg`` is whatever the format's decoder makes (a rosbags dataclass, a genpy object, a
        ``mcap_ros2`` dynamic object); its type is the topic's, so a caller that knows the topic
        type names it with a protocol of :mod:`gatsbi_cli.logs.messages`.
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release files."""


def tidy(msg: str) -> str:
    """``msg`` on one line, runs of whitespace made single spaces."""
    return " ".join(str(msg).split())
