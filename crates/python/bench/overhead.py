"""Per-frame overhead of the Python binding over the Rust tracker.

Simulates a 12-box 640×480 sequence (tracked at 80×60, downsample 8) and
alternates, ROUNDS times in one run:

* the CLI: `cpf-tracker track` on the sequence, its ms/frame from
  summary.csv (the filter step, as the Rust tracker counts it);
* Python: `Tracker.step` over the same frames (decoded beforehand, so
  reading PNGs is not counted), timed around each call (wall clock), and
  the tracker's own `tracking_seconds` over the same steps.

The overhead is Python's wall ms/frame over the Rust tracker's ms/frame:
against the CLI's figure, and against the same run's `tracking_seconds`
(the part of each call outside the filter step: the depth conversion, the
downsampling, the estimate's arrays, the GIL). Not a test: run it by hand.

    python crates/python/bench/overhead.py [--cli target/release/cpf-tracker]
"""

import argparse
import csv
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import cpf_tracker as ct

REPO = Path(__file__).resolve().parents[3]


def cli_ms(cli, seq_dir, out, evals, seed):
    subprocess.run(
        [cli, "track", seq_dir, "--out", out, "--quiet", "--evals", str(evals),
         "--seed", str(seed)],
        check=True,
    )
    with open(Path(out) / "summary.csv", newline="") as f:
        return float(next(csv.DictReader(f))["ms_per_frame"])


def python_ms(seq, frames, evals, seed):
    t = ct.Tracker(seq.camera, boxes=seq.boxes, initial_poses=seq.initial_poses,
                   evals=evals, seed=seed)
    wall = 0.0
    for time_s, depth in frames:
        t0 = time.perf_counter()
        t.step(depth, time_s)
        wall += time.perf_counter() - t0
    n = len(frames)
    return 1e3 * wall / n, 1e3 * t.tracking_seconds / n


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default_cli = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "release" / "cpf-tracker"
    ap.add_argument("--cli", default=str(default_cli), help="the cpf-tracker binary (release)")
    ap.add_argument("--boxes", type=int, default=12)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--evals", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        seq_dir = Path(tmp) / "seq"
        seq = ct.simulate(seq_dir, boxes=args.boxes, frames=args.frames, seed=args.seed)
        frames = list(seq.frames())
        cam = seq.camera
        print(f"{args.boxes} boxes, {len(frames)} frames of {cam.width}×{cam.height} "
              f"(tracked at {cam.width // 8}×{cam.height // 8}), {args.evals} evaluations per frame")
        cli_runs, py_wall, py_track = [], [], []
        for r in range(args.rounds):
            c = cli_ms(args.cli, seq_dir, Path(tmp) / f"out{r}", args.evals, args.seed)
            w, t = python_ms(seq, frames, args.evals, args.seed)
            cli_runs.append(c)
            py_wall.append(w)
            py_track.append(t)
            print(f"round {r + 1}: CLI {c:.3f} ms/frame; Python step {w:.3f} ms/frame "
                  f"(tracker's own count {t:.3f})")
        c, w, t = (statistics.median(x) for x in (cli_runs, py_wall, py_track))
        print(f"median: CLI {c:.3f}, Python step {w:.3f}, Python's tracker {t:.3f} ms/frame")
        print(f"overhead over the CLI's ms/frame: {100 * (w - c) / c:+.2f} %")
        print(f"overhead over the same run's tracking time: {100 * (w - t) / t:+.2f} % "
              f"({w - t:.3f} ms/frame)")


if __name__ == "__main__":
    main()
