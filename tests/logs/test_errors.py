"""Every refusal: one clear ``error:`` line, exit status 1, no traceback, the bad value shown."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from gatsbi_cli.errors import LogError
from gatsbi_cli.logs import open_log
from tests.conftest import run_cli, run_gatsbi
from tests.logs.logbuilder import write_log
from tests.logs.test_formats import flight_spec


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(flight_spec(), "ros1", tmp_path_factory.mktemp("good"))


@pytest.fixture(scope="module")
def good_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(flight_spec(), "mcap-ros1", tmp_path_factory.mktemp("goodmcap"))


def make_bad(kind: str, tmp: Path, good_bag: Path, good_mcap: Path) -> Path:
    if kind == "empty.bag":
        (tmp / kind).write_bytes(b"")
    elif kind == "text.bag":
        (tmp / kind).write_text("this is not a bag\n")
    elif kind == "truncated.bag":
        data = good_bag.read_bytes()
        (tmp / kind).write_bytes(data[: len(data) // 2])
    elif kind == "empty.mcap":
        (tmp / kind).write_bytes(b"")
    elif kind == "text.db3":
        (tmp / kind).write_text("nope")
    elif kind == "flight.bag.active":
        (tmp / kind).write_bytes(good_bag.read_bytes()[:2000])
    elif kind == "notes.txt":
        (tmp / kind).write_text("hello")
    elif kind == "emptydir":
        (tmp / kind).mkdir()
    elif kind in ("badmeta", "nodb"):
        bag = write_log(flight_spec(), "ros2-sqlite3", tmp / "w")
        shutil.move(bag, tmp / kind)
        if kind == "badmeta":
            (tmp / kind / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
        else:
            for db in (tmp / kind).glob("*.db3"):
                db.unlink()
    elif kind == "json.mcap":
        from mcap.writer import Writer

        with open(tmp / kind, "wb") as f:
            w = Writer(f)
            w.start(profile="", library="test")
            sid = w.register_schema("Point", "jsonschema", b"{}")
            cid = w.register_channel("/points", "json", sid)
            w.add_message(cid, log_time=1, publish_time=1, data=b"{}")
            w.finish()
    return tmp / kind


CASES = {
    "empty.bag": r"^error: log '.*empty\.bag' is empty \(0 bytes\); expected a ROS1 bag$",
    "text.bag": r"^error: log '.*text\.bag' is not a ROS1 bag: it starts with b'this is not a', expected b'#ROSBAG V2\.0\\n'$",
    "truncated.bag": r"^error: cannot open ros1 bag '.*truncated\.bag': .*\(the file is truncated or corrupt; "
    r"`rosbag reindex` repairs",
    "empty.mcap": r"^error: log '.*empty\.mcap' is empty \(0 bytes\); expected a MCAP file$",
    "text.db3": r"^error: log '.*text\.db3' is not a ROS2 sqlite3 bag \(\.db3\): it starts with b'nope'",
    "notes.txt": r"^error: log '.*notes\.txt' has unknown suffix '\.txt'; gatsbi reads ROS1 \.bag, ROS2 bag "
    r"directories, \.db3 and \.mcap files$",
    "flight.bag.active": r"^error: log '.*flight\.bag\.active' is an unfinished ROS1 recording \(\.bag\.active, "
    r"no index\); run `rosbag reindex` on it and rename it to \.bag$",
    "emptydir": r"^error: directory '.*emptydir' is neither a ROS2 bag \(no metadata\.yaml\) nor a folder of "
    r"ROS1 \.bag files$",
    "missing.bag": r"^error: log '.*missing\.bag' does not exist$",
    "badmeta": r"^error: cannot open ros2 bag directory \(db3\) '.*badmeta': Could not load YAML .*"
    r"\(metadata\.yaml is damaged; `ros2 bag reindex` rebuilds it\)$",
    "nodb": r"^error: cannot open ros2 bag directory '.*nodb': Some database files are missing",
    "json.mcap": r"^error: mcap '.*json\.mcap' has profile '' with message encodings \['json'\]; gatsbi "
    r"reads the 'ros1' and 'ros2' profiles$",
}


@pytest.mark.parametrize("kind", list(CASES))
def test_bad_files(kind: str, tmp_path: Path, good_bag: Path, good_mcap: Path) -> None:
    path = make_bad(kind, tmp_path, good_bag, good_mcap)
    code, out, err = run_cli(["info", str(path)])
    assert code == 1 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert re.search(CASES[kind], err.strip()), err


def test_bad_file_subprocess_has_no_traceback(
    tmp_path: Path, good_bag: Path, good_mcap: Path
) -> None:
    path = make_bad("truncated.bag", tmp_path, good_bag, good_mcap)
    proc = run_gatsbi(["info", str(path)])
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.startswith("error: cannot open ros1 bag") and "Traceback" not in proc.stderr


def test_topic_choice_errors(good_bag: Path) -> None:
    with open_log(good_bag) as src:
        with pytest.raises(LogError) as exc:
            next(src.iter_scans(cloud_topic="/velodyne_points"))
        assert str(exc.value) == (
            "cloud topic '/velodyne_points' not found; PointCloud2 topics in this log: "
            "--cloud-topic /lidar/points (sensor_msgs/msg/PointCloud2, 6 msgs)"
        )
        with pytest.raises(
            LogError,
            match=r"^cloud topic '/pose' is geometry_msgs/msg/PoseStamped, not PointCloud2",
        ):
            next(src.iter_scans(cloud_topic="/pose"))
        with pytest.raises(LogError) as exc:
            next(src.iter_scans(pose_topic="/odom"))
        assert str(exc.value) == (
            "pose topic '/odom' not found; pose sources in this log: --pose-topic /pose "
            "(geometry_msgs/msg/PoseStamped, 6 msgs); --pose-topic /tf (TF tree)"
        ).replace("6 msgs", "11 msgs")
        with pytest.raises(LogError, match=r"time window start 2\.0 s \.\. end 1\.0 s is empty"):
            next(src.iter_scans(start=2.0, end=1.0))
        with pytest.raises(
            LogError, match=r"no message on '/lidar/points' in the requested time window"
        ):
            next(src.iter_scans(start=50.0))
        with pytest.raises(
            LogError,
            match=r"extrinsic \(1\.0, 2\.0\) must be 6 finite numbers x,y,z,roll,pitch,yaw",
        ):
            next(src.iter_scans(extrinsic=(1.0, 2.0)))


def test_split_bags_directory_and_list(tmp_path: Path) -> None:
    from tests.logs.logbuilder import LogSpec

    spec = flight_spec()
    # split by log time as `rosbag record --split` would: TF/static/first half, then the rest
    cut = sorted(e.log_ns for e in spec.entries)[len(spec.entries) // 2]
    a, b = (
        LogSpec([e for e in spec.entries if e.log_ns < cut]),
        LogSpec([e for e in spec.entries if e.log_ns >= cut]),
    )
    pa = write_log(a, "ros1", tmp_path / "a")
    pb = write_log(b, "ros1", tmp_path / "b")
    folder = tmp_path / "split"
    folder.mkdir()
    shutil.copy(pa, folder / "flight_0.bag")
    shutil.copy(pb, folder / "flight_1.bag")
    for target in (folder, [folder / "flight_0.bag", folder / "flight_1.bag"]):
        with open_log(target) as src:
            assert src.format == "ros1 bag (2 split files)"
            scans = list(src.iter_scans())
            assert src.last_stats["placed"] == 5 == len(scans)
            assert src.topics["/tf"].count == 11
    code, out, err = run_cli(["info", str(folder / "flight_0.bag"), str(folder / "flight_1.bag")])
    assert code == 0 and "ros1 bag (2 split files)" in out
    code, out, err = run_cli(["info", str(folder / "flight_0.bag"), str(tmp_path / "x.mcap")])
    assert code == 1 and "does not exist" in err
    (tmp_path / "x.mcap").write_bytes(b"")
    code, out, err = run_cli(["info", str(folder / "flight_0.bag"), str(tmp_path / "x.mcap")])
    assert code == 1 and "only split ROS1 bags can be read together" in err


def test_truncated_mcap_described_but_not_read(tmp_path: Path) -> None:
    # a recording cut off mid-way: no summary, the last chunk incomplete
    full = write_log(flight_spec(), "mcap-ros1", tmp_path / "full", chunk_size=400)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 3])
    code, out, err = run_cli(["info", str(cut)])
    assert code == 0, err
    assert "format:   mcap (ros1 profile, no summary)" in out
    (warning,) = [x for x in out.splitlines() if x.startswith("warning:")]
    assert re.search(r"cut\.mcap' is truncated \(.* at byte \d+\) after \d+ complete messages; commands that "
                     r"read it all will refuse it \(`mcap recover` salvages the rest\)$", warning)  # fmt: skip
    with (
        open_log(cut) as src,
        pytest.raises(LogError, match=r"cut\.mcap' is truncated .*`mcap recover`"),
    ):
        list(src.iter_scans())
    # cut inside the summary only: the data section is whole, so everything reads
    cut2 = tmp_path / "summary_cut.mcap"
    cut2.write_bytes(data[: len(data) - 40])
    with open_log(cut2) as src:
        assert len(list(src.iter_scans())) == 5
        assert any(
            "data section is complete but the summary after it is damaged" in w
            for w in src.last_stats["warnings"]
        )
