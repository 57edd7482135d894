"""Benchmark of a spatial arm's brace map (``bracing brace-map --scenario ur5_table_braced``):
runs and wall time per payload cell, against the baseline of one plain run of the scenario and
one refused initial pose measured in the same process, and how the runs of a cell split into
simulated points and points refused at build.

Run: ``.venv/bin/python benchmarks/bench_brace_map_spatial.py [--payloads 0,0.5,1] [--workers 2]
[--duration 30]``
"""

from __future__ import annotations

import argparse
import json
import time

from bracing.evaluate import evaluate
from bracing.optimize import Executor
from bracing.optimize.brace_map import compute_map

SCENARIO = "ur5_table_braced"


def _timed(overrides: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = evaluate(SCENARIO, overrides)
    return time.perf_counter() - t0, out.status.value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--payloads", default="0,0.5,1", help="payloads [kg], comma-separated")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=30.0, help="duration_s of every run")
    args = ap.parse_args()
    payloads = [float(x) for x in args.payloads.split(",")]
    sets = [f"duration_s={args.duration}"]

    _timed(sets)                                   # parse and warm the robot once
    t_run, s_run = _timed(sets)
    far = ["braces.0.target_m=[0.45,0.12,0.32]", "braces.0.initial_m=[0.45,0.12,0.32]"]
    t_refused, s_refused = _timed([*sets, *far])

    t0 = time.perf_counter()
    bmap = compute_map(scenario=SCENARIO, payloads_kg=payloads, overrides=sets,
                       executor=Executor(workers=args.workers))
    wall = time.perf_counter() - t0

    print(f"{SCENARIO}, {args.duration:g} s runs, {args.workers} workers")
    print(f"baseline: one run {t_run:.3f} s ({s_run}), one refused pose {t_refused:.3f} s "
          f"({s_refused})")
    print(f"{'payload [kg]':>12} {'runs':>5} {'refused':>8} {'brace x, y [m]':>18} "
          f"{'E* [J]':>9}  at_bound")
    for r in bmap.frame.to_dict("records"):
        history = json.loads(r["history"])
        refused = sum(1 for h in history if h["status"] not in ("ok", "no_value"))
        where = (f"{r['brace_x_m']:.4f}, {r['brace_y_m']:.4f}" if r["status"] == "ok"
                 else r["status"])
        e = f"{r['E_star_min_J']:.3f}" if r["status"] == "ok" else "-"
        print(f"{r['payload_kg']:>12.2f} {int(r['evaluations']):>5} {refused:>8} {where:>18} "
              f"{e:>9}  {r['at_bound'] or '-'}")
    runs = int(bmap.provenance["runs"])
    print(f"map: {len(bmap.frame)} cells, {runs} runs in {wall:.1f} s; "
          f"{wall * args.workers / runs:.3f} s per run and worker = "
          f"{wall * args.workers / runs / t_run:.1f} x one plain run")


if __name__ == "__main__":
    main()
