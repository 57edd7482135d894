"""Time and size of the static HTML replay of 30 s runs at 30 fps (901 frames).

Run: ``python benchmarks/bench_replay.py [--repeat N] [--duration S] [--skip-scenarios]``.

1. A synthetic planar4r run (a smooth joint trajectory sampled at 100 Hz, one brace with a
   varying normal force; no simulator needed): best and median wall time of ``write_html`` [s]
   and the page size [MB], for one run and for a run with its free twin. Budget: < 2 s and
   < 5 MB for one run. The first call (model loading, imports) is timed separately.
2. The page of ``bracing replay SCENARIO [--twin] --html FILE`` for the shipped scenarios
   (simulated for ``--duration`` s, default 30): UR5 alone, UR5 with its twin, Panda with its
   twin, the paper's planar arm (fig4_braced) with its twin. Each size is printed next to the
   baseline measured in the same run, the page with every mesh's arrays embedded in every
   command that draws it (meshcat's own layout). Budget: the UR5 twin page <= 8 MB. Measured
   before the meshes became vertices and faces (issue 14; the page then held the mesh files):
   UR5 4.53 MB, UR5 + twin 5.33 MB, Panda + twin 8.02 MB, planar4r + twin 2.36 MB.
3. Reading meshes (``--skip-scenarios`` skips it too): the safe loader
   (:func:`bracing.replay.meshes.load_mesh`, cold) on every visual mesh of the UR5, the Panda
   and the Z1, against coal's assimp loader (Pinocchio's) on the same files in the same run;
   and the time to refuse a 300 MB (sparse) STL, which is never read.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bracing.replay import ReplayRun, as_replay_run, replay_frames, write_html
from bracing.replay.html import scene_html

UR5_TWIN_BUDGET_MB = 8.0
SCENARIO_CASES = (  # (name, scenario, with its free twin)
    ("UR5 alone", "ur5_table_braced", False),
    ("UR5 + twin", "ur5_table_braced", True),
    ("Panda + twin", "panda_table_braced", True),
    ("planar4r + twin", "fig4_braced", True),
)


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


def bench_synthetic(repeat: int, fps: float) -> None:
    braced = synthetic_run("bench (braced)", True)
    free = synthetic_run("bench (free)", False, phase=0.5)
    frames = len(replay_frames(braced, fps).t)
    print(f"synthetic run: {braced.duration_s:.0f} s, {braced.t.size} samples -> {frames} frames "
          f"at {fps:g} fps, robot {braced.robot}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "replay.html"
        t0 = time.perf_counter()
        write_html(braced, out, fps)
        print(f"first call (after imports; model loading included): "
              f"{time.perf_counter() - t0:.3f} s")
        for name, runs in (("one run", [braced]), ("run + free twin", [braced, free])):
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                write_html(runs, out, fps)
                times.append(time.perf_counter() - t0)
            print(f"{name:16s} write_html: best {min(times):.3f} s, median "
                  f"{statistics.median(times):.3f} s; size {out.stat().st_size / 1e6:.2f} MB")


def _simulated(scenario: str, mode: str, duration_s: float) -> ReplayRun:
    from bracing.scenario import load_scenario
    from bracing.simulation import simulate

    result = simulate(load_scenario(scenario, [f"mode={mode}", f"duration_s={duration_s}"]))
    return as_replay_run(result)


def bench_scenarios(duration_s: float, fps: float) -> None:
    print(f"\nscenario pages ({duration_s:g} s runs, {fps:g} fps; 'inline' = every mesh in every "
          "command that draws it)")
    runs: dict[tuple[str, str], ReplayRun] = {}
    print(f"{'case':16s} {'page MB':>8s} {'inline MB':>10s} {'ratio':>6s} {'write s':>8s}")
    for name, scenario, twin in SCENARIO_CASES:
        for mode in ("braced", "free") if twin else ("braced",):
            if (scenario, mode) not in runs:
                runs[scenario, mode] = _simulated(scenario, mode, duration_s)
        case = [runs[scenario, "braced"]] + ([runs[scenario, "free"]] if twin else [])
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            size = write_html(case, Path(tmp) / "page.html", fps).stat().st_size / 1e6
            seconds = time.perf_counter() - t0
        inline = len(scene_html(case, fps, _inline_meshes=True).encode("utf-8")) / 1e6
        print(f"{name:16s} {size:8.2f} {inline:10.2f} {size / inline:6.2f} {seconds:8.2f}")
        if name == "UR5 + twin":
            verdict = "within" if size <= UR5_TWIN_BUDGET_MB else "OVER"
            print(f"{'':16s} UR5 twin page {size:.2f} MB: {verdict} the "
                  f"{UR5_TWIN_BUDGET_MB:g} MB budget")


def bench_meshes(robots: tuple[str, ...] = ("ur5", "panda", "z1")) -> None:
    import os

    import coal

    from bracing.replay import meshes
    from bracing.robots import resolve_robot

    print(f"\nmesh reading (cold; best of 3){'':6s} {'files':>5s} {'MB':>6s} {'safe s':>7s} "
          f"{'assimp s':>8s} {'ratio':>6s}")
    for name in robots:
        src = resolve_robot(name)
        found = {os.path.realpath(r.path): (r.path, r.where)
                 for r in meshes.visual_mesh_refs(src.urdf_path, src.package_dirs)
                 if r.path is not None}
        refs = list(found.values())
        size = sum(os.path.getsize(path) for path, _ in refs) / 1e6
        ours, theirs = [], []
        for _ in range(3):
            meshes._CACHE.clear()
            t0 = time.perf_counter()
            for path, where in refs:
                meshes.load_mesh(path, where)
            ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            for path, _ in refs:
                coal.MeshLoader().load(os.path.realpath(path), np.ones(3))
            theirs.append(time.perf_counter() - t0)
        print(f"{name:36s} {len(refs):5d} {size:6.2f} {min(ours):7.2f} {min(theirs):8.2f} "
              f"{min(ours) / min(theirs):6.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "big.stl"
        with open(big, "wb") as f:
            f.truncate(300_000_000)
        ref = meshes.MeshRef("link", "link_0", "big.stl", big)
        t0 = time.perf_counter()
        try:
            meshes.check_mesh_files([ref])
        except meshes.ReplayError as exc:
            print(f"300 MB STL refused in {1e3 * (time.perf_counter() - t0):.2f} ms: {exc}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--duration", type=float, default=30.0,
                        help="simulated duration of the scenario runs [s] (default 30)")
    parser.add_argument("--skip-scenarios", action="store_true",
                        help="only the synthetic run (no simulation)")
    args = parser.parse_args()
    bench_synthetic(args.repeat, args.fps)
    if not args.skip_scenarios:
        bench_scenarios(args.duration, args.fps)
        bench_meshes()


if __name__ == "__main__":
    main()
