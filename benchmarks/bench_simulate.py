"""Benchmark of one run per engine, in the same run (prints, never asserts).

For ``fig4_braced``, ``fig4_free`` and ``ur5_table_braced``: wall time of ``Simulation.run``
(min and median of the repeats; the scenario and the model are built once), the engine's own
time, steps, right-hand-side evaluations, Jacobians and µs per evaluation, for

- ``native``: the C++ core (bracing.engines.native: RODAS4 with the closed loop's exact Jacobian);
- ``python``: the numpy reference engine (bracing.engines.python: our Dormand-Prince 5(4));
- ``before``: the simulator before the native core (DP5 on a numba kernel), run from a temporary
  git worktree of commit ``BEFORE`` in a subprocess of this interpreter (needs numba; skipped
  with a note when it is missing or the commit is not in this clone),

with the ratios to the native engine. Then the time of ``bracing simulate fig4_braced --json`` as
a subprocess (start-up included). The targets (2-core machine, issue 18): fig4_braced and
fig4_free <= 15 ms median of 5, ur5_table_braced <= 40 ms, the CLI command <= 1 s.
(benchmarks/bench_engines.py puts the exact and the finite-difference Jacobian, MuJoCo and the
chains side by side.)

Run: ``.venv/bin/python benchmarks/bench_simulate.py [--repeat 5] [--scenarios a,b] [--no-cli]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from timing import time_runs

from bracing.engines import native_available
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

SCENARIOS = ("fig4_braced", "fig4_free", "ur5_table_braced")
TARGET_MS = {"fig4_braced": 15.0, "fig4_free": 15.0, "ur5_table_braced": 40.0}
#: the last landed commit before the native core and the numpy engine
BEFORE = "a1dfcac"
REPO = Path(__file__).resolve().parent.parent

_BEFORE_CODE = """
import json, statistics, sys, time
# the editable install's finder would import this checkout's bracing: let the worktree's win
sys.meta_path = [f for f in sys.meta_path if "Redirecting" not in type(f).__name__]
from bracing.scenario import load_scenario
from bracing.simulate import Simulation
out = {}
for name in sys.argv[2].split(","):
    sim = Simulation(load_scenario(name)); sim.run()           # numba's cache
    walls = []
    for _ in range(int(sys.argv[1])):
        t0 = time.perf_counter(); r = Simulation(sim.scenario, robot=sim.robot).run()
        walls.append(time.perf_counter() - t0)
    out[name] = dict(walls=walls, steps=r.stats.steps, evals=r.stats.evaluations,
                     energy=float(r.energy_in[-1].sum()))
print(json.dumps(out))
"""



def _row(label: str, walls: list[float], engine_s: float | None, steps: int, evals: int,
         jacs: int | str, ref_median: float | None) -> str:
    med = statistics.median(walls)
    ratio = f"{med / ref_median:7.1f}x" if ref_median else "      - "
    eng = f"{engine_s * 1e3:9.1f}" if engine_s is not None else "        -"
    return (f"  {label:8s} {min(walls) * 1e3:9.1f} {med * 1e3:9.1f} {eng} {steps:7d} "
            f"{evals:8d} {jacs!s:>6} {med / max(evals, 1) * 1e6:8.2f} {ratio}")


def before_runs(names: list[str], repeat: int) -> dict[str, Any] | str:
    """The pre-native simulator's timings, or why they could not be measured."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return "numba is not installed (pip install numba to measure the code before the core)"
    tmp = Path(tempfile.mkdtemp(prefix="bracing-before-"))
    try:
        made = subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tmp),
                               BEFORE], capture_output=True, text=True)
        if made.returncode:
            return f"commit {BEFORE} is not in this clone ({made.stderr.strip()[:80]})"
        proc = subprocess.run([sys.executable, "-c", _BEFORE_CODE, str(repeat), ",".join(names)],
                              cwd=tmp, capture_output=True, text=True,
                              env={"PYTHONPATH": str(tmp), "PATH": "/usr/bin:/bin",
                                   "NUMBA_CACHE_DIR": str(tmp / ".numba")})
        if proc.returncode:
            return f"the run failed: {proc.stderr.strip().splitlines()[-1][:120]}"
        return json.loads(proc.stdout.strip().splitlines()[-1])
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tmp)],
                       capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


def bench(name: str, repeat: int, before: dict[str, Any] | str) -> None:
    sim = Simulation(load_scenario(name))
    pb = sim.problem()
    print(f"\n{name} ({pb.t_out[-1]:g} s simulated, {len(pb.t_out)} samples, n = {pb.n}, "
          f"p = {pb.p}, {'braced' if pb.braced else 'free'}); target {TARGET_MS[name]:g} ms")
    print("  engine    min [ms]  med [ms] engine[ms]  steps    evals   jacs  µs/eval  vs native")
    ref = None
    if native_available():
        sim.run(engine="native")                                  # warm-up (model load)
        walls, r = time_runs(lambda: sim.run(engine="native"), repeat)
        ref = statistics.median(walls)
        print(_row("native", walls, r.wall_time_s, r.stats.steps, r.stats.evaluations,
                   r.stats.jacobians, None))
        e_native = float(r.energy_in[-1].sum())
    else:
        print("  native   (not built: no C++ compiler at install)")
    walls, r = time_runs(lambda: sim.run(engine="python"), max(1, min(repeat, 3)))
    print(_row("python", walls, r.wall_time_s, r.stats.steps, r.stats.evaluations, "-", ref))
    if isinstance(before, str):
        print(f"  before   ({before})")
    elif name in before:
        b = before[name]
        print(_row("before", b["walls"], None, b["steps"], b["evals"], "-", ref))
        if ref is not None:
            print(f"  E(T): native {e_native:.9g} J, before {b['energy']:.9g} J, relative "
                  f"{e_native / b['energy'] - 1:+.1e}")


def bench_cli(repeat: int) -> None:
    exe = [str(Path(sys.executable).with_name("bracing")), "simulate", "fig4_braced", "--json"]
    walls, _ = time_runs(lambda: subprocess.run(exe, check=True, capture_output=True), repeat)
    print(f"\n`bracing simulate fig4_braced --json` (subprocess, start-up included): min "
          f"{min(walls):.2f} s, median {statistics.median(walls):.2f} s (target 1 s)")
    walls, _ = time_runs(lambda: subprocess.run([sys.executable, "-c", "import bracing.simulation"],
                                            check=True, capture_output=True), repeat)
    print(f"  of which the Python start-up and imports (`import bracing.simulation`): median "
          f"{statistics.median(walls):.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--no-cli", action="store_true", help="skip the subprocess timings")
    ap.add_argument("--no-before", action="store_true", help="skip the code before the core")
    args = ap.parse_args()
    names = args.scenarios.split(",")
    before = ("skipped (--no-before)" if args.no_before
              else before_runs(names, max(1, min(args.repeat, 3))))
    for name in names:
        bench(name, args.repeat, before)
    if not args.no_cli:
        bench_cli(max(1, min(args.repeat, 3)))


if __name__ == "__main__":
    main()
