"""The bindings' tracks against the CLI's, to every digit poses.csv prints:
the sample sequence, a simulated 3-box sequence (stepped frame by frame),
and the settings keywords against the CLI's flags."""

import filecmp
from pathlib import Path

import numpy as np
import pytest

import cpf_tracker as ct
from conftest import REPO, cli_fields, pose_fields, read_poses_csv

SAMPLE = REPO / "datasets" / "sample-1box"


def cli_track(cli, seq_dir, out, *flags):
    cli("track", seq_dir, "--out", out, "--quiet", *flags)
    return read_poses_csv(Path(out) / "poses.csv")


def assert_same_tracks(rows, poses, confidence, lost, names, times=None):
    """`rows` (poses.csv) hold exactly the frames × boxes of the arrays."""
    frames, n = poses.shape[:2]
    assert len(rows) == frames * n
    for f in range(frames):
        for i in range(n):
            row = rows[f * n + i]
            assert int(row["frame"]) == f
            assert row["object"] == names[i]
            assert cli_fields(row) == pose_fields(poses[f, i]), f"frame {f} box {i}"
            c = confidence[f, i]
            assert row["confidence"] == ("" if np.isnan(c) else f"{c:.4f}")
            assert row["lost"] == str(int(lost[f, i]))
            if times is not None:
                assert float(row["time"]) == times[f]


def step_all(seq, **settings):
    """Steps a Tracker over every frame of `seq`; the stacked estimates."""
    t = ct.Tracker(
        seq.camera, boxes=seq.boxes, initial_poses=seq.initial_poses, **settings
    )
    est = [t.step(depth, time) for time, depth in seq.frames()]
    assert [e.frame for e in est] == list(range(len(seq)))
    return (
        np.stack([e.poses for e in est]),
        np.stack([e.confidence for e in est]),
        np.stack([e.lost for e in est]),
    )


def test_sample_sequence_tracks_as_the_cli(cli, tmp_path):
    rows = cli_track(cli, SAMPLE, tmp_path / "cli")
    seq = ct.read_sequence(SAMPLE)
    names = [b.name for b in seq.boxes]
    run = ct.track(SAMPLE)
    assert run["poses"].shape == (len(seq), 1, 7)
    assert_same_tracks(rows, run["poses"], run["confidence"], run["lost"], names, run["times"])
    # Stepping frame by frame gives the same numbers, bit for bit.
    poses, conf, lost = step_all(seq)
    np.testing.assert_array_equal(poses, run["poses"])
    np.testing.assert_array_equal(conf, run["confidence"])
    np.testing.assert_array_equal(lost, run["lost"])
    # And they track: within 2 cm of the ground truth throughout.
    gt = seq.ground_truth
    assert np.abs(poses[:, :, :3] - gt[:, :, :3]).max() < 0.02


@pytest.fixture(scope="module")
def three_boxes(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "three"
    seq = ct.simulate(out, boxes=3, frames=10, seed=3, width=160, height=120)
    return out, seq


def test_simulate_writes_what_the_cli_writes(cli, three_boxes, tmp_path):
    out, seq = three_boxes
    ref = tmp_path / "cli-sim"
    cli("simulate", "--boxes", 3, "--frames", 10, "--seed", 3, "--width", 160,
        "--height", 120, "--out", ref, "--quiet")
    assert (out / "sequence.ron").read_text() == (ref / "sequence.ron").read_text()
    pngs = sorted(p.name for p in (ref / "depth").iterdir())
    assert len(pngs) == 10
    match, mismatch, errors = filecmp.cmpfiles(out / "depth", ref / "depth", pngs, shallow=False)
    assert mismatch == [] and errors == []
    assert len(seq) == 10 and len(seq.boxes) == 3


def test_three_boxes_stepped_track_as_the_cli(cli, three_boxes, tmp_path):
    out, _ = three_boxes
    rows = cli_track(cli, out, tmp_path / "cli", "--evals", 600, "--downsample", 4)
    seq = ct.read_sequence(out)
    poses, conf, lost = step_all(seq, evals=600, downsample=4)
    assert poses.shape == (10, 3, 7)
    assert_same_tracks(rows, poses, conf, lost, [b.name for b in seq.boxes])


# Settings keywords and the CLI flags they stand for.
SETTINGS = [
    {},
    {"paper": True},
    {"filter": "pf", "seed": 5},
    {"blocks": "object", "scheme": "multinomial", "resample_when": "always", "order": "random"},
    {"blocks": "split", "order": "auto", "resample_when": "ess:0.7", "scheme": "residual"},
    {"process": "paper", "noise_scale": 1.5, "p_occlude": 0.2, "p_stay_occluded": 0.8},
    {"likelihood": "full", "init_iterations": 2, "renderer": "cpu"},
    {"paper": True, "scheme": "systematic", "order": "model"},
    {"recover": True, "recover_below": 0.3, "recover_after": 2, "recover_spread_mm": 20,
     "recover_spread_deg": 10, "recover_widen": True, "recover_hidden": False,
     "recover_max_speed": 1.5, "recover_margin_mm": 30, "recover_region_share": 0.4},
    {"camera_motion": True, "blocks": "object", "recover": True, "recover_search": "detect"},
    {"init": "detect"},
    {"pixel_sigma": 0.005, "pixel_sigma_quad": 0.001, "tail_weight": 0.02},
]


def flags_of(settings):
    flags = []
    for k, v in settings.items():
        flag = "--" + k.replace("_", "-")
        if k == "paper":
            flags += [flag] if v else []
        elif isinstance(v, bool):
            flags += [flag, "on" if v else "off"]
        else:
            flags += [flag, v]
    return flags


@pytest.mark.parametrize("settings", SETTINGS, ids=lambda s: ",".join(s) or "defaults")
def test_settings_give_the_cli_tracks(cli, three_boxes, tmp_path, settings):
    out, seq = three_boxes
    base = {"evals": 300, "downsample": 4}
    rows = cli_track(cli, out, tmp_path / "cli", *flags_of({**base, **settings}))
    run = ct.track(out, **base, **settings)
    assert_same_tracks(rows, run["poses"], run["confidence"], run["lost"],
                       [b.name for b in seq.boxes])


def test_settings_change_the_tracks(three_boxes):
    # The comparison above can fail: the settings do reach the tracker.
    out, _ = three_boxes
    a = ct.track(out, evals=300, downsample=4)["poses"]
    b = ct.track(out, evals=300, downsample=4, paper=True)["poses"]
    c = ct.track(out, evals=300, downsample=4, seed=1)["poses"]
    assert not np.array_equal(a, b) and not np.array_equal(a, c)


def test_uint16_and_float_depth_track_alike(three_boxes):
    out, seq = three_boxes
    t_float = ct.Tracker(seq.camera, boxes=seq.boxes, initial_poses=seq.initial_poses, evals=200)
    t_raw = ct.Tracker(seq.camera, boxes=seq.boxes, initial_poses=seq.initial_poses, evals=200)
    for f in range(3):
        time, depth = seq.frame(f)
        raw = ct.read_png(out / "depth" / f"{f:06}.png")
        a = t_float.step(depth, time)
        b = t_raw.step(raw, time, depth_scale=seq.depth_scale)
        np.testing.assert_array_equal(a.poses, b.poses)


def test_frames_are_the_pngs_in_metres(three_boxes):
    out, seq = three_boxes
    frames = list(seq.frames())
    assert len(frames) == 10
    np.testing.assert_array_equal([t for t, _ in frames], seq.times)
    for f, (_, depth) in enumerate(frames):
        raw = ct.read_png(out / "depth" / f"{f:06}.png")
        assert depth.dtype == np.float32 and depth.shape == (120, 160)
        want = (raw.astype(np.float64) * seq.depth_scale).astype(np.float32)
        want[raw == 0] = np.nan
        np.testing.assert_array_equal(depth, want)
        assert np.isnan(depth).any() == (raw == 0).any()


def test_more_recovery_settings_give_the_cli_tracks(cli, three_boxes, tmp_path):
    out, seq = three_boxes
    settings = {"evals": 300, "downsample": 4, "recover": True, "recover_found": 0.6,
                "recover_sigmas": 2.5, "recover_min_pixels": 5, "recover_max_spread_mm": 80,
                "recover_max_spread_deg": 40, "metrics_from": 2}
    rows = cli_track(cli, out, tmp_path / "cli", *flags_of(settings))
    run = ct.track(out, **settings)
    assert_same_tracks(rows, run["poses"], run["confidence"], run["lost"],
                       [b.name for b in seq.boxes])


@pytest.mark.parametrize("settings", [{}, {"blocks": "limb", "joint_sigma": 0.3},
                                      {"joint_process": "velocity", "pixel_sigma": 0.015,
                                       "pixel_sigma_quad": 0.0, "tail_weight": 0.05},
                                      {"fine": "auto", "fine_weight": 0.1, "fine_max_area": 20}],
                         ids=["defaults", "limb,joint_sigma", "velocity,pixel model",
                              "fine regions"])
def test_robot_tracks_as_the_cli(cli, tmp_path, settings):
    seq_dir = tmp_path / "robot"
    cli("simulate", "--robot", REPO / "assets" / "robots" / "two_arm.ron", "--frames", 4,
        "--width", 160, "--height", 120, "--out", seq_dir, "--quiet")
    base = {"evals": 120, "downsample": 4, **settings}
    cli_track(cli, seq_dir, tmp_path / "cli", *flags_of(base))
    joints = read_poses_csv(tmp_path / "cli" / "joints.csv")
    seq = ct.read_sequence(seq_dir)
    (robot,) = seq.robots
    run = ct.track(seq_dir, **base)
    assert run["joints"].shape == (4, robot.dof)
    assert len(joints) == 4 * robot.dof
    for k, row in enumerate(joints):
        f, j = divmod(k, robot.dof)
        assert row["joint"] == robot.joint_names[j]
        assert row["value"] == f"{run['joints'][f, j]:.6f}"
    links = read_poses_csv(tmp_path / "cli" / "poses.csv")
    nl = len(robot.link_names)
    assert len(links) == 4 * nl
    for k, row in enumerate(links):
        f, i = divmod(k, nl)
        assert row["object"] == f"{robot.name}/{robot.link_names[i]}"
        assert cli_fields(row) == pose_fields(run["links"][f, i])
    # Stepped frame by frame: the same joints and links, bit for bit.
    t = ct.Tracker(seq.camera, robots=seq.robots, **base)
    est = [t.step(d, time) for time, d in seq.frames()]
    np.testing.assert_array_equal(np.stack([e.joints for e in est]), run["joints"])
    np.testing.assert_array_equal(np.stack([e.links for e in est]), run["links"])
    assert run["links"].shape == (4, len(robot.link_names), 7)
