"""``gatsbi info``: text and JSON forms, and a start-up that imports no heavy library."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli
from tests.logs.logbuilder import FORMATS, write_log
from tests.logs.test_formats import flight_spec


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("info")
    return {f: write_log(flight_spec(), f, base / f) for f in FORMATS}


@pytest.mark.parametrize(
    ("fmt", "label"),
    [
        ("ros1", "ros1 bag"),
        ("ros2-sqlite3", "ros2 bag directory (db3)"),
        ("ros2-mcap", "ros2 bag directory (mcap)"),
        ("mcap-ros1", "mcap (ros1 profile)"),
    ],
)
def test_text_output(logs: dict[str, Path], fmt: str, label: str) -> None:
    code, out, err = run_cli(["info", str(logs[fmt])])
    assert code == 0, err
    lines = out.splitlines()
    assert lines[1] == f"format:   {label}"
    assert lines[2].startswith(
        "span:     1970-01-01T00:01:40.010Z .. 1970-01-01T00:01:43.020Z (3.010 s, 31 messages)"
    )
    row = next(x for x in lines if x.split()[:1] == ["/lidar/points"])
    assert row.split()[1:3] == ["sensor_msgs/msg/PointCloud2", "6"] and row.split()[-1] == "lidar"
    assert "  cloud /lidar/points" in lines and "  pose  /pose" in lines and "  geo   /fix" in lines
    i = lines.index("tf tree (3 frames):")
    assert lines[i + 1 : i + 4] == [
        "  map",
        "    base_link  (11 transforms)",
        "      lidar  (static)",
    ]
    assert (
        "  x:FLOAT32@0, y:FLOAT32@4, z:FLOAT32@8, intensity:FLOAT32@16, ring:UINT16@20, label:UINT8@22"
        in lines
    )


def test_bare_storage_files(logs: dict[str, Path]) -> None:
    # the .db3 / .mcap inside a ROS2 bag directory open on their own too
    for fmt, suffix, label in (("ros2-sqlite3", ".db3", "ros2 bag (sqlite3 file)"), ("ros2-mcap", ".mcap", "mcap (ros2 profile)")):  # fmt: skip
        (f,) = [p for p in logs[fmt].iterdir() if p.suffix == suffix]
        code, out, err = run_cli(["info", "--json", str(f)])
        assert code == 0, err
        doc = json.loads(out)
        assert doc["format"] == label and doc["messages"] == 31


def test_info_imports_no_heavy_library(logs: dict[str, Path]) -> None:
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "gatsbi_cli", "info", str(logs["ros1"])],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    imported = {
        line.split("|")[-1].strip().split(".")[0]
        for line in proc.stderr.splitlines()
        if "|" in line
    }
    assert "rosbags" in imported  # the measurement works
    assert not imported & {"open3d", "ompl", "numba", "matplotlib"}
