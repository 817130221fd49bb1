#!/usr/bin/env python3
"""Reads what `uvo odometry` wrote with the robotics tools' own readers and
checks it against uvo's text files (run by tests/applications/robot.rs).

- evo: `evo_ape tum GT.tum OUT/poses.tum -a` (SE(3) Umeyama alignment,
  translation part, RMSE), GT.tum written by evo's own writer from the
  KITTI ground truth and its times; the APE is printed for the Rust test to
  compare with `uvo eval --align se3`'s ATE.
- mcap + mcap-ros2-support: every message of OUT/odometry.mcap decoded
  with the schemas in the file, and compared with poses.tum, poses_cov.tum,
  poses.txt, step_cov.txt and global_cov.txt through this file's own numpy
  version of the conversions (docs/ROBOT.md).
- rosbags: every message decoded again with ROS 2's own definitions of the
  types (its Humble and Jazzy type stores, not the schemas in the file): the
  same values as mcap-ros2-support's, and serialised back by rosbags' CDR
  encoder to the same bytes.

It takes uvo odometry's defaults: frames odom, base_link, camera_optical_frame
and the extrinsic that only turns the optical axes.

Prints one JSON object as its last line. Exit 0: all agree; 1: a
disagreement (said on stderr); 3: a Python package is missing.
"""

import argparse
import importlib
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

PACKAGES = [("numpy", "numpy"), ("scipy", "scipy"), ("evo", "evo"), ("mcap", "mcap"),
            ("mcap_ros2", "mcap-ros2-support"), ("rosbags", "rosbags")]
INSTALL = "pip install evo mcap mcap-ros2-support rosbags"


def need_packages():
    missing = []
    for module, package in PACKAGES:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(package)
    if missing:
        print(f"check_outputs: missing Python package(s): {', '.join(missing)} "
              f"(install with: {INSTALL})", file=sys.stderr)
        sys.exit(3)


need_packages()

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

TOL = 1e-9
failures = []
# Per check, the largest error as a share of its allowed bound (<= 1 passes).
worst = {}


def check(what, got, want, scale=None, bound=None):
    """|got - want| <= TOL * max(1, |want|) elementwise; or <= TOL * scale; or
    <= bound (absolute, elementwise)."""
    got = np.asarray(got, dtype=float)
    want = np.asarray(want, dtype=float)
    if bound is not None:
        bound = np.maximum(np.asarray(bound, dtype=float), 1e-300)
    elif scale is None:
        bound = TOL * np.maximum(1.0, np.abs(want))
    else:
        bound = TOL * max(scale, 1e-300)
    err = np.abs(got - want)
    ratio = float(np.max(err / bound)) if err.size else 0.0
    key = re.sub(r"\[\d+\]", "", what)
    worst[key] = max(worst.get(key, 0.0), ratio)
    if not np.all(err <= bound):
        failures.append(f"{what}: got {got.tolist()}, expected {want.tolist()}")


def covariance_bound(m, s, want):
    """What `m S m^T` may differ by, entry (i, j): the error that reading S from a
    file printed with 10 significant digits carries (relative 5e-10 per entry, so
    TOL * |m| |S| |m|^T with absolute values, TOL = 1e-9 twice the rounding), plus
    TOL * sqrt(C_ii C_jj) for rounding in the arithmetic (the two sides evaluate
    the Jacobians' series differently): every entry to 1e-9 of its own scale."""
    a = np.abs(m)
    d = np.sqrt(np.abs(np.diag(want)))
    return TOL * (a @ np.abs(s) @ a.T) + TOL * np.outer(d, d) + 1e-300


def same_values(a, b, path=""):
    """Pairs of leaves of a rosbags message `a` and an mcap-ros2 one `b` that differ."""
    import dataclasses

    if dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            if not f.name.startswith("__"):
                yield from same_values(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, (list, tuple)):
        if len(a) != len(b):
            yield path, len(a), len(b)
            return
        for i, (x, y) in enumerate(zip(a, b)):
            yield from same_values(x, y, f"{path}[{i}]")
    elif not np.array_equal(np.asarray(a), np.asarray(b)):
        yield path, a, b


def hat(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def so3_left_jacobian_inv(phi):
    t = np.linalg.norm(phi)
    k = hat(phi)
    if t < 1e-5:
        b = 1.0 / 12.0 + t * t / 720.0
    else:
        b = 1.0 / (t * t) - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
    return np.eye(3) - 0.5 * k + b * (k @ k)


def se3_log(T):
    phi = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    rho = so3_left_jacobian_inv(phi) @ T[:3, 3]
    return np.concatenate([rho, phi])


def se3_left_jacobian_inv(xi):
    """[[J^-1, -J^-1 Q J^-1], [0, J^-1]] (Barfoot, State Estimation for Robotics, 7.86)."""
    rho, phi = xi[:3], xi[3:]
    t = np.linalg.norm(phi)
    px, rx = hat(phi), hat(rho)
    if t < 1e-3:
        t2 = t * t
        c1, c2, c3 = 1 / 6 - t2 / 120, 1 / 24 - t2 / 720, 1 / 120 - t2 / 2520
    else:
        s, c = math.sin(t), math.cos(t)
        c1 = (t - s) / t**3
        c2 = (t * t + 2 * c - 2) / (2 * t**4)
        c3 = (2 * t - 3 * s + t * c) / (2 * t**5)
    q = (0.5 * rx + c1 * (px @ rx + rx @ px + px @ rx @ px)
         + c2 * (px @ px @ rx + rx @ px @ px - 3 * px @ rx @ px)
         + c3 * (px @ rx @ px @ px + px @ px @ rx @ px))
    ji = so3_left_jacobian_inv(phi)
    m = np.zeros((6, 6))
    m[:3, :3] = ji
    m[:3, 3:] = -ji @ q @ ji
    m[3:, 3:] = ji
    return m


def adjoint(T):
    r, t = T[:3, :3], T[:3, 3]
    a = np.zeros((6, 6))
    a[:3, :3] = r
    a[:3, 3:] = hat(t) @ r
    a[3:, 3:] = r
    return a


def matrix(position, quat_xyzw):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat_xyzw).as_matrix()
    T[:3, 3] = position
    return T


def numbers(path, comment="#"):
    rows = []
    for line in Path(path).read_text().splitlines():
        if not line.strip() or line.startswith(comment):
            continue
        rows.append(line.split(" "))
    return rows


def upper_to_full(v):
    m = np.zeros((6, 6))
    k = 0
    for i in range(6):
        for j in range(i, 6):
            m[i, j] = m[j, i] = v[k]
            k += 1
    return m


def kitti(path):
    out = []
    for row in numbers(path):
        T = np.eye(4)
        T[:3, :] = np.array([float(x) for x in row]).reshape(3, 4)
        out.append(T)
    return out


# The default extrinsic: the camera's optical axes turned to REP-103.
R_C = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
E = np.eye(4)
E[:3, :3] = R_C


def evo_ape(gt_kitti, times_path, est_tum, work):
    from evo.core.trajectory import PoseTrajectory3D
    from evo.tools import file_interface

    gt_path = file_interface.read_kitti_poses_file(str(gt_kitti))
    stamps = np.array([float(r[0]) for r in numbers(times_path)])
    gt = PoseTrajectory3D(poses_se3=gt_path.poses_se3, timestamps=stamps)
    gt_tum = work / "gt.tum"
    file_interface.write_tum_trajectory_file(str(gt_tum), gt)
    result = work / "ape.zip"
    args = ["tum", str(gt_tum), str(est_tum), "--align", "--no_warnings",
            "--save_results", str(result)]
    exe = shutil.which("evo_ape")
    # The console script evo installs; its entry point where it is not on PATH.
    cmd = [exe] + args if exe else [sys.executable, "-c",
                                    "import sys; from evo.cli.entry_points import ape; "
                                    "sys.argv[0] = 'evo_ape'; ape()"] + args
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        failures.append(f"evo_ape failed ({run.returncode}): {run.stdout}{run.stderr}")
        return None
    with zipfile.ZipFile(result) as z:
        stats = json.loads(z.read("stats.json"))
    return stats["rmse"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--gt", required=True, type=Path)
    ap.add_argument("--times", required=True, type=Path)
    a = ap.parse_args()

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.typesys import Stores, get_typestore

    typestores = {name: get_typestore(store) for name, store in
                  [("humble", Stores.ROS2_HUMBLE), ("jazzy", Stores.ROS2_JAZZY)]}

    # uvo's text files.
    tum_rows = numbers(a.out / "poses.tum")
    for i, r in enumerate(tum_rows):
        if len(r) != 8:
            failures.append(f"poses.tum line {i + 1}: {len(r)} columns, not 8")
    tum = np.array([[float(x) for x in r] for r in tum_rows])
    cov_text = (a.out / "poses_cov.tum").read_text().splitlines()
    cov_rows = numbers(a.out / "poses_cov.tum")
    for i, r in enumerate(cov_rows):
        if len(r) != 20:
            failures.append(f"poses_cov.tum line {i + 1}: {len(r)} columns, not 20")
    tum_cov = np.array([[float(x) for x in r] for r in cov_rows])
    cameras = kitti(a.out / "poses.txt")
    step_cov = [upper_to_full([float(x) for x in r]) for r in numbers(a.out / "step_cov.txt")]
    global_cov = [upper_to_full([float(x) for x in r])
                  for r in numbers(a.out / "global_cov.txt")]
    n = len(tum)
    if not (len(tum_cov) == len(cameras) == len(global_cov) == n and len(step_cov) == n - 1):
        failures.append(f"line counts: poses.tum {n}, poses_cov.tum {len(tum_cov)}, poses.txt "
                        f"{len(cameras)}, global_cov.txt {len(global_cov)}, step_cov.txt "
                        f"{len(step_cov)}")
    check("poses_cov.tum pose columns", tum_cov[:, :8], tum)
    bases = [matrix(r[1:4], r[4:8]) for r in tum]

    # The bag, read by the ROS 2 readers.
    counts = {}
    with open(a.out / "odometry.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            failures.append(f"MCAP profile {header.profile!r}, not 'ros2'")
        summary = reader.get_summary()
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            if ch.message_encoding != "cdr" or schema.encoding != "ros2msg":
                failures.append(f"{ch.topic}: encodings {ch.message_encoding}/{schema.encoding}")
            if "offered_qos_profiles" not in ch.metadata:
                failures.append(f"{ch.topic}: no offered_qos_profiles")
        index = {"/uvo/odometry": 0, "/uvo/pose": 0, "/tf": 0}
        for schema, channel, message, ros in reader.iter_decoded_messages():
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            for store, ts in typestores.items():
                theirs = ts.deserialize_cdr(message.data, schema.name)
                for path, x, y in same_values(theirs, ros):
                    failures.append(f"{topic} #{counts[topic]}: rosbags ({store}) reads "
                                    f"{path} = {x}, mcap-ros2-support {y}")
                if bytes(ts.serialize_cdr(theirs, schema.name)) != message.data:
                    failures.append(f"{topic} #{counts[topic]}: rosbags ({store}) writes "
                                    "other bytes for the same message")
            if topic == "/tf_static":
                (t,) = ros.transforms
                if (t.header.frame_id, t.child_frame_id) != ("base_link", "camera_optical_frame"):
                    failures.append(f"/tf_static frames {t.header.frame_id} -> {t.child_frame_id}")
                tr, q = t.transform.translation, t.transform.rotation
                check("/tf_static", [tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w],
                      [0, 0, 0, -0.5, 0.5, -0.5, 0.5])
                continue
            i = index[topic]
            index[topic] += 1
            if i >= n:
                failures.append(f"{topic}: more messages than frames")
                continue
            stamp = ros.transforms[0].header.stamp if topic == "/tf" else ros.header.stamp
            check(f"{topic}[{i}] stamp", stamp.sec + stamp.nanosec * 1e-9, tum[i, 0])
            if message.log_time != stamp.sec * 10**9 + stamp.nanosec:
                failures.append(f"{topic}[{i}]: log time {message.log_time} is not the stamp")
            if topic == "/tf":
                (t,) = ros.transforms
                if (t.header.frame_id, t.child_frame_id) != ("odom", "base_link"):
                    failures.append(f"/tf[{i}] frames {t.header.frame_id} -> {t.child_frame_id}")
                tr, q = t.transform.translation, t.transform.rotation
                check(f"/tf[{i}]", [tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w], tum[i, 1:8])
                continue
            if ros.header.frame_id != "odom":
                failures.append(f"{topic}[{i}] frame {ros.header.frame_id}")
            p = ros.pose.pose
            pose = [p.position.x, p.position.y, p.position.z,
                    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
            check(f"{topic}[{i}] pose vs poses.tum", pose, tum[i, 1:8])
            # base_link = E P E^-1 of the KITTI pose (printed with 10 digits).
            want = E @ cameras[i] @ np.linalg.inv(E)
            got = bases[i]
            scale = max(1.0, np.abs(cameras[i][:3, 3]).max())
            if np.abs(got[:3, 3] - want[:3, 3]).max() > 1e-8 * scale or \
                    np.abs(got[:3, :3] - want[:3, :3]).max() > 1e-8:
                failures.append(f"{topic}[{i}]: pose is not E P E^-1 of poses.txt line {i + 1}")
            cov = np.array(ros.pose.covariance).reshape(6, 6)
            # S_ros = A(p) Ad(E) S Ad(E)^T A(p)^T from global_cov.txt.
            a_p = np.eye(6)
            a_p[:3, 3:] = -hat(got[:3, 3])
            m = a_p @ adjoint(E)
            want_cov = m @ global_cov[i] @ m.T
            check(f"{topic}[{i}] pose covariance vs global_cov.txt", cov, want_cov,
                  bound=covariance_bound(m, global_cov[i], want_cov))
            # ov_eval's blocks: orientation (in base_link's axes) first, then position.
            r = got[:3, :3]
            ori = r.T @ cov[3:, 3:] @ r
            pos = cov[:3, :3]
            up = lambda b: [b[0, 0], b[0, 1], b[0, 2], b[1, 1], b[1, 2], b[2, 2]]  # noqa: E731
            check(f"{topic}[{i}] poses_cov.tum blocks", tum_cov[i, 8:],
                  up(ori) + up(pos), scale=max(np.abs(cov).max(), 1e-300))
            if topic != "/uvo/odometry":
                continue
            if ros.child_frame_id != "base_link":
                failures.append(f"/uvo/odometry[{i}] child frame {ros.child_frame_id}")
            tw = ros.twist.twist
            twist = np.array([tw.linear.x, tw.linear.y, tw.linear.z,
                              tw.angular.x, tw.angular.y, tw.angular.z])
            tcov = np.array(ros.twist.covariance).reshape(6, 6)
            if i == 0:
                unknown = np.zeros(36)
                unknown[0] = -1.0
                check("/uvo/odometry[0] twist", twist, np.zeros(6))
                check("/uvo/odometry[0] twist covariance", tcov.ravel(), unknown)
                continue
            dt = tum[i, 0] - tum[i - 1, 0]
            xi = se3_log(np.linalg.inv(bases[i - 1]) @ bases[i])
            check(f"/uvo/odometry[{i}] twist", twist, xi / dt)
            m = se3_left_jacobian_inv(xi) @ adjoint(E) / dt
            want_tcov = m @ step_cov[i - 1] @ m.T
            check(f"/uvo/odometry[{i}] twist covariance vs step_cov.txt", tcov, want_tcov,
                  bound=covariance_bound(m, step_cov[i - 1], want_tcov))
    want_counts = {"/uvo/odometry": n, "/uvo/pose": n, "/tf": n, "/tf_static": 1}
    if counts != want_counts:
        failures.append(f"message counts {counts}, expected {want_counts}")
    if not cov_text or not cov_text[0].startswith("# timestamp(s) tx ty tz qx qy qz qw Pr11"):
        failures.append("poses_cov.tum: no ov_eval header line")

    with tempfile.TemporaryDirectory() as work:
        ape = evo_ape(a.gt, a.times, a.out / "poses.tum", Path(work))

    print(json.dumps({"evo_ape_rmse": ape, "messages": counts,
                      "rosbags_stores": list(typestores), "worst_error": worst,
                      "failures": len(failures)}))
    if failures:
        for f in failures[:20]:
            print(f"check_outputs: {f}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
