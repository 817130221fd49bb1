"""uvo.Odometry streams a small synthetic sequence frame by frame and gives
what `uvo infer` gives on the same frames (whole sequence, batch inference)."""

import sys
import threading
import time

import numpy as np
import pytest

import uvo
from png_file import write_rgb
from support import read_covariances


def synthetic_frames(n, h, w, seed=4):
    """A textured plane sliding right and down: every frame differs from the
    one before it the way a camera's would."""
    rng = np.random.default_rng(seed)
    texture = rng.integers(0, 256, (h + 3 * n, w + 3 * n, 3), dtype=np.uint8)
    return [np.ascontiguousarray(texture[2 * i : 2 * i + h, 3 * i : 3 * i + w]) for i in range(n)]


@pytest.fixture(scope="module")
def odometry(micro_checkpoint):
    return uvo.Odometry(micro_checkpoint)


def test_config_names_the_frame_size(odometry):
    cfg = odometry.config
    assert (cfg["image_height"], cfg["image_width"]) == (24, 40)
    assert cfg["lstm_layers"] >= 1


def test_streaming_equals_uvo_infer(odometry, micro_checkpoint, tmp_path, uvo_cli):
    frames = synthetic_frames(9, 24, 40)
    image_dir = tmp_path / "data" / "sequences" / "00" / "image_2"
    image_dir.mkdir(parents=True)
    for i, f in enumerate(frames):
        write_rgb(image_dir / f"{i:06d}.png", f)
    uvo_cli("infer", "--checkpoint", micro_checkpoint, "--data", tmp_path / "data",
            "--sequences", "00", "--out", tmp_path / "pred")
    poses = np.loadtxt(tmp_path / "pred" / "00.txt").reshape(-1, 3, 4)
    step_cov = read_covariances(tmp_path / "pred" / "00_cov.txt")
    global_cov = read_covariances(tmp_path / "pred" / "00_global_cov.txt")

    odometry.reset()
    assert odometry.step(frames[0]) is None
    for i in range(1, len(frames)):
        s = odometry.step(frames[i])
        for a, shape in ((s.relative, (4, 4)), (s.covariance, (6, 6)),
                         (s.global_pose, (4, 4)), (s.global_covariance, (6, 6))):
            assert a.shape == shape and a.dtype == np.float64
        expected_rel = np.linalg.inv(np.vstack([poses[i - 1], [0, 0, 0, 1]])) @ np.vstack([poses[i], [0, 0, 0, 1]])
        np.testing.assert_allclose(s.relative, expected_rel, atol=1e-4)
        np.testing.assert_allclose(s.covariance, step_cov[i - 1], rtol=1e-4, atol=1e-4 * np.abs(step_cov[i - 1]).max())
        np.testing.assert_allclose(s.global_pose[:3], poses[i], atol=1e-4 * (1 + np.abs(poses[i]).max()))
        g = global_cov[i]
        np.testing.assert_allclose(s.global_covariance, g, rtol=1e-4, atol=1e-4 * np.abs(g).max())
        assert np.all(np.linalg.eigvalsh(s.covariance) > 0)
    np.testing.assert_array_equal(odometry.global_pose, s.global_pose)
    np.testing.assert_array_equal(odometry.global_covariance, s.global_covariance)
    # The covariance compounds: it grows along the sequence.
    assert np.trace(odometry.global_covariance) > np.trace(global_cov[1])

    # A reset starts over at identity, and the first step repeats.
    odometry.reset()
    assert not odometry.global_covariance.any()
    np.testing.assert_array_equal(odometry.global_pose, np.eye(4))
    assert odometry.step(frames[0]) is None
    first = odometry.step(frames[1])
    np.testing.assert_allclose(first.relative, np.linalg.inv(np.vstack([poses[0], [0, 0, 0, 1]])) @ np.vstack([poses[1], [0, 0, 0, 1]]), atol=1e-4)


def test_a_strided_frame_is_read_in_order(odometry):
    frames = synthetic_frames(3, 24, 40)
    odometry.reset()
    odometry.step(frames[0])
    a = odometry.step(frames[1]).relative
    # The same pixels through a non-contiguous view (every other column of a wider array).
    wide = np.zeros((24, 80, 3), dtype=np.uint8)
    wide[:, ::2] = frames[1]
    odometry.reset()
    odometry.step(frames[0])
    b = odometry.step(wide[:, ::2]).relative
    np.testing.assert_array_equal(a, b)


def test_step_releases_the_gil(odometry):
    """With forced GIL switches turned off, a thread that yields after every
    tick runs only while the main thread gives the GIL up by itself: its
    ticks advance across steps only if a step releases the GIL."""
    frames = synthetic_frames(4, 24, 40)
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(1)
            time.sleep(1e-4)  # releases the GIL, then waits for it

    old = sys.getswitchinterval()
    sys.setswitchinterval(1000.0)
    try:
        counter = threading.Thread(target=count)
        counter.start()
        odometry.reset()
        before = len(ticks)
        for f in frames:
            odometry.step(f)
        during = len(ticks) - before
        stop.set()
        counter.join()
    finally:
        sys.setswitchinterval(old)
    assert during > 0, "no other thread ran while Odometry.step worked"
