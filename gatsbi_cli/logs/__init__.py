"""Reading recorded logs: ROS1 bags, ROS2 bags, MCAP (ros1 and ros2 profiles).

``open_log(path) -> LogSource``; ``LogSource.iter_scans(...)`` streams :class:`Scan` objects
with points in the map frame. See :mod:`gatsbi_cli.logs.source` for stamp and pose rules.
"""

from gatsbi_cli.errors import LogError
from gatsbi_cli.logs.formats import REGISTRY, TopicInfo
from gatsbi_cli.logs.pointcloud import Cloud, PointField, decode_pointcloud2
from gatsbi_cli.logs.source import LogSource, Scan, open_log

__all__ = [
    "REGISTRY",
    "Cloud",
    "LogError",
    "LogSource",
    "PointField",
    "Scan",
    "TopicInfo",
    "decode_pointcloud2",
    "open_log",
]
