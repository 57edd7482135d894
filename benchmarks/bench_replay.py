"""Time and size of the static HTML replay of a 30 s run at 30 fps (901 frames), default arm.

Run: ``python benchmarks/bench_replay.py [--repeat N]``. The run is synthetic (a smooth planar4r
joint trajectory sampled at 100 Hz, one brace with a varying normal force), so no simulator is
needed. Prints, per case, the best and median wall time of ``write_html`` [s] and the file size
[MB]; the budget is < 2 s and < 5 MB for one run. The first call (model loading, imports) is
timed separately.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bracing.replay import ReplayRun, replay_frames, write_html


def synthetic_run(label: str, braced: bool, duration_s: float = 30.0, rate_hz: float = 100.0,
                  phase: float = 0.0) -> ReplayRun:
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    q = np.array([0.4, -0.9, 1.1, 0.6]) + 0.2 * np.sin(
        2 * np.pi * np.outer(t, [0.1, 0.17, 0.13, 0.19]) + phase + np.arange(4))
    fn = (30.0 + 10.0 * np.sin(2 * np.pi * 0.1 * t))[:, None] if braced else np.zeros((t.size, 0))
    return ReplayRun(label=label, robot="planar4r", payload_kg=0.5, t=t, q=q, fn=fn,
                     brace_frames=("elbow",), surfaces=((np.array([0.0, 0.0, 1.0]), 0.0),),
                     hand_frame="hand", target_center=np.array([0.0, 0.9, 0.5]),
                     target_radius_m=0.2, mode="braced" if braced else "free")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--fps", type=float, default=30.0)
    args = parser.parse_args()
    braced = synthetic_run("bench (braced)", True)
    free = synthetic_run("bench (free)", False, phase=0.5)
    frames = len(replay_frames(braced, args.fps).t)
    print(f"run: {braced.duration_s:.0f} s, {braced.t.size} samples -> {frames} frames at "
          f"{args.fps:g} fps, robot {braced.robot}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "replay.html"
        t0 = time.perf_counter()
        write_html(braced, out, args.fps)
        first = time.perf_counter() - t0
        print(f"first call (after imports; model loading included): {first:.3f} s")
        for name, runs in (("one run", [braced]), ("run + free twin", [braced, free])):
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                write_html(runs, out, args.fps)
                times.append(time.perf_counter() - t0)
            size = out.stat().st_size
            print(f"{name:16s} write_html: best {min(times):.3f} s, median "
                  f"{statistics.median(times):.3f} s; size {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
