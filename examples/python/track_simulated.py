"""Track a simulated 3-box sequence frame by frame and plot the error.

    pip install ./crates/python matplotlib
    python examples/python/track_simulated.py --out error.png

Simulates a sequence (Kinect v1 noise, ground truth), steps a Tracker over
its frames as a camera loop would, and plots each box's translation error
against the ground truth per frame.
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

import cpf_tracker as ct


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boxes", type=int, default=3)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="error.png", help="the plot (PNG)")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        seq = ct.simulate(Path(tmp) / "seq", boxes=args.boxes, frames=args.frames,
                          seed=args.seed)
        tracker = ct.Tracker(seq.camera, boxes=seq.boxes,
                             initial_poses=seq.initial_poses, seed=args.seed)
        poses = []
        for time, depth in seq.frames():  # (H, W) float32 metres, NaN = no reading
            est = tracker.step(depth, time)
            poses.append(est.poses)
        poses = np.stack(poses)  # (frames, boxes, 7)
        truth = seq.ground_truth
        names = [b.name for b in seq.boxes]

    err_mm = 1e3 * np.linalg.norm(poses[:, :, :3] - truth[:, :, :3], axis=2)
    ms = 1e3 * tracker.tracking_seconds / tracker.frames
    print(f"{tracker.frames} frames, {tracker.particles} particles, {ms:.1f} ms/frame; "
          f"translation RMSE {np.sqrt((err_mm ** 2).mean()):.2f} mm")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i, name in enumerate(names):
        ax.plot(err_mm[:, i], label=name)
    ax.set_xlabel("frame")
    ax.set_ylabel("translation error (mm)")
    ax.set_title("CPF tracking a simulated sequence")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
