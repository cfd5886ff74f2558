"""Rendering and the Kinect simulator against `cpf-tracker render`, and the
shapes, dtypes and error messages of the array interface."""

import threading

import numpy as np
import pytest

import cpf_tracker as ct
from conftest import REPO

CAM = ct.Camera(160, 120, 145.0, 145.0, 80.0, 60.0)
BOXES = [ct.Box((0.10, 0.15, 0.20)), ct.Box((0.3, 0.08, 0.12))]
# Camera-from-box rows tx, ty, tz, qx, qy, qz, qw (the second turned 45° about y).
POSES = np.array(
    [
        [0.05, -0.02, 1.2, 0.0, 0.0, 0.0, 1.0],
        [-0.1, 0.05, 1.6, 0.0, 0.3826834, 0.0, 0.9238795],
    ]
)


def scene_file(path, poses=POSES):
    def tup(vs):
        return "(" + ", ".join(repr(float(v)) for v in vs) + ")"

    objects = ",\n".join(
        f"(shape: Box(size: {tup(b.size)}), "
        f"pose: (translation: {tup(p[:3])}, rotation: {tup(p[3:])}))"
        for b, p in zip(BOXES, poses)
    )
    c = CAM
    path.write_text(
        f"(camera: (width: {c.width}, height: {c.height}, fx: {c.fx!r}, fy: {c.fy!r}, "
        f"cx: {c.cx!r}, cy: {c.cy!r}), objects: [{objects}])"
    )
    return path


def millimetres(depth):
    """Metres as the CLI writes them at depth scale 0.001: round half away
    from zero, 0 for no surface."""
    mm = np.floor(depth.astype(np.float64) * (1.0 / 0.001) + 0.5)
    mm[np.isnan(depth)] = 0
    mm[mm > 65535] = 0
    return mm.astype(np.uint16)


def quat_to_matrix(p):
    x, y, z, w = p[3:]
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, 3] = p[:3]
    return m


def test_render_depth_is_the_cli_render(cli, tmp_path):
    scene = scene_file(tmp_path / "scene.ron")
    cli("render", scene, "--out", tmp_path / "d.png", "--backend", "cpu")
    png = ct.read_png(tmp_path / "d.png")
    depth = ct.render_depth(CAM, BOXES, POSES)
    assert depth.shape == (120, 160) and depth.dtype == np.float32
    assert (png > 0).sum() > 300
    np.testing.assert_array_equal(millimetres(depth), png)


def test_kinect_is_the_cli_kinect(cli, tmp_path):
    scene = scene_file(tmp_path / "scene.ron")
    cli("render", scene, "--out", tmp_path / "k.png", "--backend", "cpu", "--kinect", "--seed", 7)
    png = ct.read_png(tmp_path / "k.png")
    depth = ct.render_depth(CAM, BOXES, POSES)
    out = ct.kinect(depth, CAM, seed=7)
    assert out.dtype == np.uint16 and out.shape == (120, 160)
    np.testing.assert_array_equal(out, png)
    # A different seed gives different noise; the same seed the same image.
    assert not np.array_equal(ct.kinect(depth, CAM, seed=8), png)
    np.testing.assert_array_equal(ct.kinect(depth, CAM, seed=7), png)


def test_render_batches_and_matrices():
    batch = np.stack([POSES, POSES + [0.02, 0, 0.1, 0, 0, 0, 0]])
    out = ct.render_depth(CAM, BOXES, batch)
    assert out.shape == (2, 120, 160) and out.dtype == np.float32
    np.testing.assert_array_equal(out[0], ct.render_depth(CAM, BOXES, POSES))
    assert not np.array_equal(out[0], out[1])
    # The background is NaN; the boxes are at their depths.
    assert np.isnan(out[0, 0, 0])
    assert abs(np.nanmin(out[0]) - (1.2 - 0.1)) < 0.01
    mats = np.stack([quat_to_matrix(p) for p in POSES])
    np.testing.assert_allclose(ct.render_depth(CAM, BOXES, mats), out[0], atol=1e-6)
    np.testing.assert_allclose(ct.render_depth(CAM, BOXES, mats[None]), out[:1], atol=1e-6)


def test_bad_poses_are_named():
    with pytest.raises(ValueError, match=r"poses: expected shape \(N, 7\).*got \[2, 6\]"):
        ct.render_depth(CAM, BOXES, POSES[:, :6])
    bad = POSES.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"poses\[1\]\.translation: must be finite"):
        ct.render_depth(CAM, BOXES, bad)
    bad = POSES.copy()
    bad[0, 6] = 2.0
    with pytest.raises(ValueError, match=r"poses\[0\]\.rotation: must be a unit quaternion"):
        ct.render_depth(CAM, BOXES, bad)
    with pytest.raises(ValueError, match="poses: 1 poses per hypothesis for 2 boxes"):
        ct.render_depth(CAM, BOXES, POSES[:1])
    m = quat_to_matrix(POSES[0])
    m[0, 0] = 2
    with pytest.raises(ValueError, match=r"poses\[0\]: the upper-left 3×3 block must be a rotation"):
        ct.render_depth(CAM, BOXES[:1], m[None])
    with pytest.raises(ValueError, match="poses: not an array of numbers"):
        ct.render_depth(CAM, BOXES, "x")


def test_bad_shapes_and_cameras_are_named():
    with pytest.raises(ValueError, match=r"Box\.size: box edges must be finite and > 0"):
        ct.Box((0.1, -1.0, 0.1))
    with pytest.raises(ValueError, match="camera"):
        ct.Camera(0, 120, 145.0, 145.0, 80.0, 60.0)
    with pytest.raises(ValueError, match=r"boxes\[1\]: expected a Box"):
        ct.render_depth(CAM, [BOXES[0], 3], POSES)


def tracker(**settings):
    return ct.Tracker(CAM, boxes=BOXES, initial_poses=POSES, evals=120, **settings)


def test_step_checks_the_depth_image():
    t = tracker()
    depth = ct.render_depth(CAM, BOXES, POSES)
    with pytest.raises(ValueError, match=r"depth: expected shape \(120, 160\).*got \[60, 80\]"):
        t.step(depth[::2, ::2], 0.0)
    with pytest.raises(ValueError, match="depth: dtype int32 is not a depth image"):
        t.step(np.nan_to_num(depth).astype(np.int32), 0.0)
    with pytest.raises(ValueError, match="depth: expected a numpy array"):
        t.step(depth.tolist(), 0.0)
    neg = depth.copy()
    neg[3, 4] = -1.0
    with pytest.raises(ValueError, match=r"depth\[3, 4\]: depth must be ≥ 0 metres"):
        t.step(neg, 0.0)
    assert t.frames == 0
    e = t.step(depth, 0.0)
    assert e.frame == 0 and e.poses.shape == (2, 7) and e.poses.dtype == np.float64
    assert e.confidence.shape == (2,) and e.lost.dtype == np.bool_
    assert e.joints.shape == (0,) and e.links.shape == (0, 7)
    with pytest.raises(ValueError, match="time: frame 1: 0 is not finite and after"):
        t.step(depth, 0.0)
    # float64, NaN and 0 for no reading all track alike.
    a = tracker().step(depth, 0.0).poses
    d64 = depth.astype(np.float64)
    d64[np.isnan(d64)] = 0.0
    np.testing.assert_array_equal(tracker().step(d64, 0.0).poses, a)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match=r"filter: unknown value \"kf\" \(expected one of cpf, pf\)"):
        tracker(filter="kf")
    with pytest.raises(ValueError, match="^evals: must be ≥ 1$"):
        ct.Tracker(CAM, boxes=BOXES, initial_poses=POSES, evals=0)
    with pytest.raises(ValueError, match="^downsample: must be ≥ 1$"):
        tracker(downsample=0)
    with pytest.raises(ValueError, match="scheme: unknown resampling scheme"):
        tracker(scheme="best")
    with pytest.raises(ValueError, match="noise_scale:"):
        tracker(noise_scale=-1.0)
    with pytest.raises(ValueError, match="^blocks: limb blocks need a robot"):
        tracker(blocks="limb")
    with pytest.raises(ValueError, match="^blocks: coupled blocks need a robot"):
        tracker(blocks="coupled")
    with pytest.raises(ValueError, match="^fine_weight: 0 is not a finite number > 0"):
        tracker(fine="auto", fine_weight=0.0)
    with pytest.raises(ValueError, match="^evals: 5 evaluations per frame is fewer than the 12"):
        ct.Tracker(CAM, boxes=BOXES, initial_poses=POSES, evals=5)
    with pytest.raises(ValueError, match="^recover_below:"):
        tracker(recover=True, recover_below=2.0)
    with pytest.raises(ValueError, match="evals: must be ≥ 0, got -3"):
        ct.Tracker(CAM, boxes=BOXES, initial_poses=POSES, evals=-3)
    with pytest.raises(ValueError, match="wgpu renderer scores with the full likelihood only"):
        tracker(renderer="wgpu", likelihood="incremental")
    with pytest.raises(TypeError, match="unknown setting \"evels\""):
        tracker(evels=3)


def test_without_initial_poses_the_boxes_are_detected():
    depth = ct.render_depth(CAM, BOXES, POSES[None])[0]
    t = ct.Tracker(CAM, boxes=BOXES, evals=600, downsample=2)
    est = t.step(depth, 0.0)
    assert est.poses.shape == (2, 7)
    # Positions within 2 cm (a box's orientation is only defined up to its
    # symmetries, so it is not compared here).
    err = np.linalg.norm(est.poses[:, :3] - POSES[:, :3], axis=1)
    assert (err < 0.02).all(), err


def test_initial_poses_must_match_the_boxes():
    with pytest.raises(ValueError, match="initial_poses: 1 poses for 2 boxes"):
        ct.Tracker(CAM, boxes=BOXES, initial_poses=POSES[:1])
    with pytest.raises(ValueError, match="objects: the scene has neither boxes nor robots"):
        ct.Tracker(CAM)


def test_file_errors_are_oserrors(tmp_path):
    with pytest.raises(OSError, match="sequence.ron"):
        ct.read_sequence(tmp_path / "missing")
    with pytest.raises(OSError, match="missing.png"):
        ct.read_png(tmp_path / "missing.png")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "sequence.ron").write_text("(camera: 3)")
    with pytest.raises(ValueError, match="not a valid sequence"):
        ct.read_sequence(tmp_path / "bad")
    with pytest.raises(ValueError, match="metrics_from: 99 is not below the sequence's 10 frames"):
        ct.track(REPO / "datasets" / "sample-1box", metrics_from=99)


def test_robots_track_joints(tmp_path):
    robot = ct.Robot(REPO / "assets" / "robots" / "two_arm.ron")
    assert robot.dof == len(robot.joint_names) == robot.initial_joints.shape[0]
    assert robot.root_pose.shape == (7,)
    cam = ct.Camera.kinect_v1()
    t = ct.Tracker(cam, robots=[robot], evals=2 * robot.dof, blocks="coordinate")
    depth = np.full((480, 640), 2.0, dtype=np.float32)
    e = t.step(depth, 0.0)
    assert e.joints.shape == (robot.dof,)
    assert e.links.shape == (len(robot.link_names), 7)
    assert e.poses.shape == (0, 7)
    with pytest.raises(ValueError, match="initial_joints: expected"):
        ct.Robot(REPO / "assets" / "robots" / "two_arm.ron", initial_joints=[0.0])
    with pytest.raises(OSError):
        ct.Robot(tmp_path / "none.ron")


def test_step_releases_the_gil():
    # While one thread is inside a step, another runs Python code: ticks
    # stamped in the middle half of the step (a step holding the GIL would
    # leave none there).
    import time

    t = ct.Tracker(CAM, boxes=BOXES, initial_poses=POSES, evals=20000)
    depth = ct.render_depth(CAM, BOXES, POSES)
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(time.perf_counter())

    th = threading.Thread(target=count)
    th.start()
    try:
        time.sleep(0.01)
        t0 = time.perf_counter()
        t.step(depth, 0.0)
        t1 = time.perf_counter()
    finally:
        done.set()
        th.join()
    lo, hi = t0 + 0.25 * (t1 - t0), t0 + 0.75 * (t1 - t0)
    assert sum(lo <= s <= hi for s in ticks) > 100
