"""Measurements quoted in the README (not a test; run by hand).

``python -m tests.logs.measure big DIR``   write a 1000-scan x 20k-point ROS1 bag (~320 MB) into
                                            DIR, time ``gatsbi info`` and ``iter_scans`` over the
                                            first 100 and all 1000 scans (peak RSS of each run).
``python -m tests.logs.measure truth``     distance of placed points to the truth mesh of each
                                            ``sample_data`` flight, per-point time on and off.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def write_big(path: Path, scans: int = 1000, points: int = 20000) -> None:
    from rosbags.rosbag1 import Writer

    from tests.logs.logbuilder import TS1, cloud_msg, quat_yaw, tf_msg, transform_msg

    rng = np.random.default_rng(0)
    arr = np.zeros(points, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
    arr["x"], arr["y"], arr["z"] = (
        rng.uniform(1, 50, points),
        rng.uniform(-20, 20, points),
        rng.uniform(-5, 5, points),
    )
    tfm = "tf2_msgs/msg/TFMessage"
    with Writer(path) as w:
        ct = w.add_connection("/tf", tfm, typestore=TS1)
        cs = w.add_connection("/tf_static", tfm, typestore=TS1)
        cc = w.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=TS1)
        static = tf_msg(
            TS1, [transform_msg(TS1, 1.0, "base_link", "lidar", (0, 0, 0), (0, 0, 0, 1))]
        )
        w.write(cs, 10**9, TS1.serialize_ros1(static, tfm))
        for i in range(scans * 10 + 10):
            t = 1.0 + i * 0.01
            tf = tf_msg(
                TS1, [transform_msg(TS1, t, "map", "base_link", (t, 0, 10), quat_yaw(0.1 * t))]
            )
            w.write(ct, int(t * 1e9), TS1.serialize_ros1(tf, tfm))
            if i % 10 == 5 and i // 10 < scans:
                msg = cloud_msg(TS1, t, "lidar", arr)
                w.write(cc, int(t * 1e9), TS1.serialize_ros1(msg, "sensor_msgs/msg/PointCloud2"))


STREAM = """
import resource, sys, time
from gatsbi_cli.logs import open_log
t = time.perf_counter()
with open_log(sys.argv[1]) as src:
    for s in src.iter_scans(end=float(sys.argv[2])):
        pass
    st = src.last_stats
dt = time.perf_counter() - t
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"iter_scans: {st['placed']} scans, {st['points']} points in {dt:.2f} s "
      f"({st['points'] / dt / 1e6:.2f} M points/s), peak RSS {rss:.0f} MB")
"""


def big(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "big.bag"
    if not path.exists():
        write_big(path)
    print(f"{path}: {path.stat().st_size / 1e6:.0f} MB")
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "gatsbi_cli", "info", str(path)], check=True, capture_output=True
    )
    print(f"gatsbi info: {time.perf_counter() - t:.2f} s")
    for end in (10.0, 1000.0):
        subprocess.run([sys.executable, "-c", STREAM, str(path), str(end)], check=True, cwd=ROOT)


def truth() -> None:
    import open3d as o3d

    from gatsbi_cli.logs import open_log

    for log, mesh in (("arch.bag", "arch_truth.npz"), ("box_girder.mcap", "box_girder_truth.npz")):
        z = np.load(ROOT / "sample_data" / mesh, allow_pickle=True)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(z["vertices"].astype(np.float32)),
            o3d.core.Tensor(z["triangles"].astype(np.uint32)),
        )
        for ppt in (True, False):
            d = []
            with open_log(ROOT / "sample_data" / log) as src:
                for s in src.iter_scans(cloud_topic="/lidar/points", per_point_time=ppt):
                    d.append(
                        scene.compute_distance(o3d.core.Tensor(s.points.astype(np.float32))).numpy()
                    )
            dist = np.concatenate(d)
            print(
                f"{log} per_point_time={ppt}: {dist.size} points, distance to the truth mesh median "
                f"{np.median(dist) * 100:.2f} cm, p95 {np.percentile(dist, 95) * 100:.2f} cm, max {dist.max():.2f} m"
            )


if __name__ == "__main__":
    if sys.argv[1:2] == ["big"]:
        big(Path(sys.argv[2]))
    elif sys.argv[1:2] == ["truth"]:
        truth()
    else:
        print(__doc__)
