"""Benchmark of the full ``bracing reproduce`` (every experiment of the paper, 357 sweep points):
wall time per stage, and the parallel speed-up of the sweep against a serial baseline measured in
the same run (one payload of the grid, 51 points, with 1 process and with every core).

Run: ``.venv/bin/python benchmarks/bench_reproduce.py [--out DIR] [--skip-baseline]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from bracing.experiments.optimum import FIELDS, evaluate_point
from bracing.paper import CENTERS, YD2_M
from bracing.reproduce import ReproduceSettings, reproduce
from bracing.sweep import grid, run_sweep


def sweep_seconds(workers: int, folder: Path) -> float:
    points = grid(YD2_M, tuple(CENTERS.values()), (0.6,))
    store = folder / f"bench-{workers}.csv"
    t0 = time.perf_counter()
    run_sweep(points, evaluate_point, store, workers=workers, fields=FIELDS, progress=False,
              extra_args={"scenario": "fig16_base", "overrides": ()})
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    ap.add_argument("--skip-baseline", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp) / "results"
        t0 = time.perf_counter()
        results = reproduce(out, ReproduceSettings.full(), progress=False)
        total = time.perf_counter() - t0
        walls = results["settings"]["wall_times_s"]
        print(f"cores                        {os.cpu_count()}")
        print(f"full reproduce               {total:.1f} s (limit 300 s)")
        for key in ("energy_s", "tracking_s", "sweep_s", "figures_s"):
            print(f"  {key:26s} {walls[key]:.1f} s")
        ok = sum(1 for r in results["sweep_grid"] if r["status"] == "ok")
        print(f"sweep points run / kept      {ok} / {len(results['sweep_grid'])}")
        if not args.skip_baseline:
            serial = sweep_seconds(1, Path(tmp))
            parallel = sweep_seconds(os.cpu_count() or 1, Path(tmp))
            print(f"baseline: 51-point sweep     {serial:.1f} s with 1 process, {parallel:.1f} s "
                  f"with {os.cpu_count()} ({serial / parallel:.2f}x)")


if __name__ == "__main__":
    main()
