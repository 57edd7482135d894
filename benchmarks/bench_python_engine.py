"""Benchmark of the Python engine against its own baseline, in the same run (prints, never asserts).

The baseline is the Python engine of an earlier commit (``--baseline``, default ``BASELINE``: the
engine before its speed-up), unpacked from git into a temporary folder; the current one is this
checkout's. Each round runs every scenario once in a fresh subprocess per engine, the two engines
alternating, so that both see the same load of a noisy machine. Printed per scenario: wall time of
``bracing.engines.python.run`` (min and median over the rounds), the process's CPU time (median;
steadier than the wall time when other processes share the cores), steps, right-hand-side
evaluations, µs per evaluation (wall median; the output samples' evaluations included), the
speed-ups (wall medians, wall minima, CPU medians), and whether the samples (t, theta, dtheta, i,
v, f_n, energies) are the same bit for bit (else the largest difference relative to each
quantity's largest magnitude). The issue's target: at least 3x on fig4_braced and
ur5_table_braced, the same samples.

Run: ``.venv/bin/python benchmarks/bench_python_engine.py [--rounds 5] [--scenarios a,b]
[--baseline COMMIT]``
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

SCENARIOS = ("fig4_braced", "fig4_free", "ur5_table_braced")
#: the last commit before the Python engine's speed-up
BASELINE = "7064dc2"
REPO = Path(__file__).resolve().parent.parent
FIELDS = ("t", "theta", "dtheta", "i", "v", "fn", "energy_in", "losses")

_CHILD = """
import json, sys, time
import numpy as np
if sys.argv[3] == "baseline":   # the editable install's finder would import this checkout's bracing
    sys.meta_path = [f for f in sys.meta_path if "Redirecting" not in type(f).__name__]
from bracing.engines import python as engine
from bracing.scenario import load_scenario
from bracing.simulation import Simulation
out = {}
for name in sys.argv[1].split(","):
    problem = Simulation(load_scenario(name)).problem()
    t0, c0 = time.perf_counter(), time.process_time()
    s = engine.run(problem)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    np.savez(f"{sys.argv[2]}/{name}.npz", **{f: getattr(s, f) for f in sys.argv[4].split(",")})
    out[name] = dict(wall=wall, cpu=cpu, steps=s.steps, rejected=s.rejected, evals=s.evaluations,
                     samples=len(s.t), engine_file=engine.__file__)
print(json.dumps(out))
"""


def unpack(commit: str, folder: Path) -> str | None:
    """The package, scenarios, robots and maps of ``commit`` into ``folder``; None, or why not."""
    proc = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", commit, "bracing",
                           "scenarios", "robots", "maps"], capture_output=True)
    if proc.returncode:
        return f"commit {commit} is not in this clone ({proc.stderr.decode().strip()[:80]})"
    with tarfile.open(fileobj=io.BytesIO(proc.stdout)) as tar:
        tar.extractall(folder, filter="data")
    return None


def run_once(which: str, root: Path, names: list[str], out: Path) -> dict[str, Any]:
    env = {"PATH": "/usr/bin:/bin", "BRACING_ENGINE": "python"}
    if which == "baseline":
        env["PYTHONPATH"] = str(root)
    proc = subprocess.run([sys.executable, "-c", _CHILD, ",".join(names), str(out), which,
                           ",".join(FIELDS)],
                          cwd=root, capture_output=True, text=True, env=env)
    if proc.returncode:
        raise RuntimeError(f"the {which} run failed: {proc.stderr.strip()[-400:]}")
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def compare(a: Path, b: Path) -> str:
    """'bit for bit' or the largest relative difference of the samples of two runs."""
    ra, rb = np.load(a), np.load(b)
    worst, field = 0.0, ""
    for f in FIELDS:
        x, y = ra[f], rb[f]
        if x.shape != y.shape:
            return f"different shapes of {f}: {x.shape} vs {y.shape}"
        if x.size == 0 or np.array_equal(x, y):
            continue
        err = float(np.abs(x - y).max() / max(np.abs(y).max(), 1e-300))
        if err > worst:
            worst, field = err, f
    return "the same bit for bit" if not field else f"differ: max {worst:.1e} relative ({field})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--baseline", default=BASELINE)
    args = ap.parse_args()
    names = args.scenarios.split(",")
    with tempfile.TemporaryDirectory(prefix="bracing-bench-") as tmp:
        base_root = Path(tmp) / "baseline"
        why = unpack(args.baseline, base_root)
        if why is not None:
            print(f"no baseline: {why}")
            return
        runs: dict[str, list[dict[str, Any]]] = {"baseline": [], "current": []}
        for k in range(args.rounds):
            for which, root in (("baseline", base_root), ("current", REPO)):
                out = Path(tmp) / f"{which}-{k}"
                out.mkdir()
                runs[which].append(run_once(which, root, names, out))
        print(f"Python engine, baseline {args.baseline} vs this checkout; {args.rounds} rounds, "
              "engines alternating")
        print(f"  {'scenario':18s} {'engine':9s} {'min [s]':>8s} {'med [s]':>8s} "
              f"{'cpu [s]':>8s} {'steps':>6s} {'evals':>7s} {'µs/eval':>8s}  speed-up (wall "
              "median, min; cpu median)")
        for name in names:
            med, low, cpu = {}, {}, {}
            for which in ("baseline", "current"):
                rows = [r[name] for r in runs[which]]
                walls = [r["wall"] for r in rows]
                med[which], low[which] = statistics.median(walls), min(walls)
                cpu[which] = statistics.median(r["cpu"] for r in rows)
                last = rows[-1]
                speed = "" if which == "baseline" else (
                    f"{med['baseline'] / med[which]:5.2f}x {low['baseline'] / low[which]:5.2f}x "
                    f"{cpu['baseline'] / cpu[which]:5.2f}x")
                print(f"  {name:18s} {which:9s} {low[which]:8.2f} {med[which]:8.2f} "
                      f"{cpu[which]:8.2f} {last['steps']:6d} {last['evals']:7d} "
                      f"{med[which] / last['evals'] * 1e6:8.1f}  {speed}")
            same = compare(Path(tmp) / f"current-{args.rounds - 1}" / f"{name}.npz",
                           Path(tmp) / f"baseline-{args.rounds - 1}" / f"{name}.npz")
            print(f"  {'':18s} samples: {same}")


if __name__ == "__main__":
    main()
