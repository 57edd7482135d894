"""Benchmark of the engines side by side, in one run (prints, never asserts).

1. ``fig4_braced``, ``fig4_free``, ``ur5_table_braced`` (30 s): wall time of ``Simulation.run``
   (min and median of the repeats; the model built once) for
   - ``native``: the C++ core with its exact Jacobian (the default);
   - ``native fd``: the same core with the finite-difference Jacobian of the route before
     (``jacobian="fd"``), the baseline of issue 18 in the same run;
   - ``python``: the numpy reference engine (our Dormand-Prince 5(4));
   with steps, right-hand-side evaluations, µs per evaluation and the ratios to ``native``.
2. MuJoCo stepping the same 4-link arm (robots/planar4r.urdf, the same armature, viscous friction,
   gravity and start) with the same controller, Eq. 31 with the DC motors of Eq. 20-21 and 25,
   from Python, as a user would otherwise write it (``mj_step1``, the controller and the motor
   current in numpy, ``qfrc_applied = K_m i``, ``mj_step2``; the current integrated exactly over
   each step): fig4_free at 1 kHz and 5 kHz, and a bare ``mj_step`` loop for scale, with E(T)
   against the native run (MuJoCo's contacts are another model, so the braced arm is not
   compared). Skipped with a note when MuJoCo is missing.
3. Chains of n equal rods from ``bracing.arms.planar_arm_urdf`` (2 m and 4 kg in all, fig4's arm
   for n = 4) with fig4_braced's task, n = 4, 8, 16, 32, free and braced, 10 s simulated: the brace
   is the tip of link n/2 on the floor at y = 0.4 m, the start two circular arcs (links 1..n/2
   from the base to the brace point, the rest to the hand at (0.9, 0.5) m, each bulging up; for
   n = 4 fig4's pose). Steps, evaluations, engine ms, the growth from 16 to 32 joints and the
   exponent of the cost per step, for the exact and the finite-difference Jacobian.

The issue's targets (2-core machine, medians): fig4_braced and fig4_free <= 15 ms, ur5_table_braced
<= 40 ms; chain growth 16 -> 32 <= 4.5x at equal simulated time.

Run: ``.venv/bin/python benchmarks/bench_engines.py [--repeat 5] [--no-python] [--no-mujoco]
[--no-chains] [--chains 4,8,16,32]``
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from timing import time_runs

from bracing.arms import planar_arm_urdf
from bracing.engines import native, native_available
from bracing.metrics import hand_error
from bracing.problem import Problem
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

SCENARIOS = ("fig4_braced", "fig4_free", "ur5_table_braced")
TARGET_MS = {"fig4_braced": 15.0, "fig4_free": 15.0, "ur5_table_braced": 40.0}
REPO = Path(__file__).resolve().parent.parent



def _row(label: str, walls: list[float], steps: int, evals: int, ref: float | None) -> str:
    med = statistics.median(walls)
    ratio = f"{med / ref:7.2f}x" if ref else "      - "
    return (f"  {label:10s} {min(walls) * 1e3:9.1f} {med * 1e3:9.1f} {steps:7d} {evals:8d} "
            f"{evals / max(steps, 1):6.1f} {med / max(evals, 1) * 1e6:8.2f} {ratio}")


# ------------------------------------------------------------------------------ 1. the engines
def bench_scenarios(names: list[str], repeat: int, python: bool) -> None:
    print("\n1. The engines on the paper's runs (Simulation.run, wall [ms])")
    for name in names:
        sim = Simulation(load_scenario(name))
        pb = sim.problem()
        print(f"\n{name} ({pb.t_out[-1]:g} s simulated, n = {pb.n}, p = {pb.p}, "
              f"{'braced' if pb.braced else 'free'}); target {TARGET_MS.get(name, 0):g} ms")
        print("  engine      min [ms]  med [ms]   steps    evals  ev/st  µs/eval  vs native")
        sim.run(engine="native")                                   # warm-up (model load)
        walls, r = time_runs(functools.partial(sim.run, engine="native"), repeat)
        ref = statistics.median(walls)
        print(_row("native", walls, r.stats.steps, r.stats.evaluations, None))
        e_native = float(r.energy_in[-1].sum())
        fd_walls, fd = time_runs(functools.partial(native.run, pb, jacobian="fd"), repeat)
        print(_row("native fd", fd_walls, fd.steps, fd.evaluations, ref))
        print(f"             (engine only: exact {r.wall_time_s * 1e3:.1f} ms, fd "
              f"{fd.wall_time_s * 1e3:.1f} ms; E(T) {e_native:.9g} J, fd relative "
              f"{float(fd.energy_in[-1].sum()) / e_native - 1:+.1e})")
        if python:
            walls, r = time_runs(functools.partial(sim.run, engine="python"),
                                 max(1, min(repeat, 2)))
            print(_row("python", walls, r.stats.steps, r.stats.evaluations, ref))


# ------------------------------------------------------------------------------ 2. MuJoCo
def _mujoco_model(pb: Problem, dt: float) -> tuple[Any, Any, int]:
    import mujoco

    text = (REPO / "robots" / "planar4r.urdf").read_text()
    xml = text.replace('<robot name="planar4r">', '<robot name="planar4r"><mujoco><compiler '
                       'fusestatic="false" discardvisual="true"/></mujoco>', 1)
    m = mujoco.MjModel.from_xml_string(xml)
    m.opt.timestep = dt
    m.opt.gravity[:] = pb.model.gravity.linear
    m.dof_armature[:] = pb.model.armature       # J_m of Eq. 20
    m.dof_damping[:] = pb.D                      # D + D_m, implicit in MuJoCo's Euler
    m.jnt_limited[:] = 0
    payload = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload")
    m.body_mass[payload] = float(pb.payload_schedule_kg[0])
    m.body_inertia[payload] = 0.0
    d = mujoco.MjData(m)
    d.qpos[:] = pb.theta0
    return m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand")


def mujoco_free(pb: Problem, dt: float) -> dict[str, float]:
    """fig4_free's run on MuJoCo with Eq. 31, 25 and the motors in numpy; E(T) [J] = int v.i dt."""
    import mujoco

    m, d, hand = _mujoco_model(pb, dt)
    Kp, Kd = pb.hand_Kp, pb.hand_Kd
    c, u, w, om = pb.circle_center_m, pb.circle_u_m, pb.circle_v_m, pb.circle_omega
    Km, R, L, Kv = pb.Km, pb.R, pb.L, pb.Kv
    decay = np.exp(-R * dt / L)
    cur = np.zeros(m.nv)
    jac = np.zeros((3, m.nv))
    steps = round(float(pb.t_out[-1]) / dt)
    energy = err2 = 0.0
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * dt
        mujoco.mj_step1(m, d)
        mujoco.mj_jacBody(m, d, jac, None, hand)
        r, qd = d.xpos[hand], d.qvel
        cs, sn = math.cos(om * t), math.sin(om * t)
        rd = c + cs * u + sn * w
        drd = om * (cs * w - sn * u)
        v = Kv * (jac.T @ (Kp @ (rd - r) + Kd @ (drd - jac @ qd)))   # Eq. 31, 25
        iss = (v - Km * qd) / R                                      # Eq. 21 over the step
        cur = iss + (cur - iss) * decay
        d.qfrc_applied[:] = Km * cur                                 # Eq. 20
        energy += float(v @ cur) * dt
        e = rd - r
        err2 += float(e[1] ** 2 + e[2] ** 2)
        mujoco.mj_step2(m, d)
    return {"wall": time.perf_counter() - t0, "steps": steps, "E": energy,
            "rms": math.sqrt(err2 / steps)}


def mujoco_bare(pb: Problem, dt: float) -> float:
    import mujoco

    m, d, _ = _mujoco_model(pb, dt)
    steps = round(float(pb.t_out[-1]) / dt)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def bench_mujoco(repeat: int) -> None:
    print("\n2. MuJoCo stepping the same 4-link arm with the same controller (fig4_free, 30 s)")
    try:
        import mujoco
    except ImportError:
        print("  (MuJoCo is not installed: pip install mujoco)")
        return
    sim = Simulation(load_scenario("fig4_free"))
    pb = sim.problem()
    sim.run(engine="native")
    walls, r = time_runs(lambda: sim.run(engine="native"), repeat)
    ref = statistics.median(walls)
    e = hand_error(r)
    e_native = float(r.energy_in[-1].sum())
    print(f"  MuJoCo {mujoco.__version__}; native: median {ref * 1e3:.1f} ms, E(T) "
          f"{e_native:.6g} J, rms hand error {np.sqrt(np.mean(e * e)) * 1e3:.3f} mm")
    print("  route                         wall [ms]  steps   E(T) rel. to native  rms err [mm]"
          "  vs native")
    for dt in (1e-3, 2e-4):
        runs = [mujoco_free(pb, dt) for _ in range(max(1, min(repeat, 3) if dt >= 1e-3 else 1))]
        best = min(runs, key=lambda o: o["wall"])
        print(f"  mujoco + numpy law, {1e-3 / dt:g} kHz  {best['wall'] * 1e3:9.0f} "
              f"{best['steps']:6d}   {best['E'] / e_native - 1:+18.1e}  "
              f"{best['rms'] * 1e3:12.3f} {best['wall'] / ref:8.1f}x")
    bare = min(mujoco_bare(pb, 1e-3) for _ in range(max(1, min(repeat, 3))))
    print(f"  bare mj_step loop, 1 kHz (no law, no motors) {bare * 1e3:6.0f} ms "
          f"{bare / ref:19.1f}x")


# ------------------------------------------------------------------------------ 3. chains
def _arc(m: int, length: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Direction angles (from +z towards -y) of m links of ``length`` from a to b on a regular
    arc bulging up."""
    from scipy.optimize import brentq

    d = b - a
    c = float(np.linalg.norm(d))
    delta = brentq(lambda x: length * math.sin(m * x / 2) / math.sin(x / 2) - c, 1e-9,
                   2 * math.pi / m - 1e-9)
    psi = math.atan2(-d[0], d[1])
    best = None
    for sign in (1.0, -1.0):
        phis = psi - sign * (m - 1) * delta / 2 + sign * delta * np.arange(m)
        top = float(np.max(np.cumsum(length * np.cos(phis))) + a[1])
        if best is None or top > best[0]:
            best = (top, phis)
    assert best is not None
    return best[1]


def chain_pose(n: int) -> np.ndarray:
    """theta(0) [rad] of the n-link chain: two arcs, base -> brace (0.4, 0) -> hand (0.9, 0.5)."""
    length = 2.0 / n
    phis = np.concatenate([_arc(n // 2, length, np.zeros(2), np.array([0.4, 0.0])),
                           _arc(n - n // 2, length, np.array([0.4, 0.0]), np.array([0.9, 0.5]))])
    theta = np.diff(np.concatenate([[0.0], phis]))
    return (theta + math.pi) % (2 * math.pi) - math.pi


def chain_problem(n: int, braced: bool, folder: Path, duration_s: float = 10.0) -> Problem:
    path = folder / f"chain{n}.urdf"
    path.write_text(planar_arm_urdf(masses=[4.0 / n] * n, lengths=[2.0 / n] * n,
                                    name=f"chain{n}"))
    sets = [f"robot={json.dumps(str(path))}", f'braces.0.frame="tip{n // 2}"',
            f"duration_s={duration_s}",
            "initial_q_rad=[" + ",".join(f"{x:.15g}" for x in chain_pose(n)) + "]"]
    if not braced:
        sets.append('mode="free"')
    return Simulation(load_scenario("fig4_braced", sets)).problem()


def bench_chains(sizes: list[int], repeat: int) -> None:
    print("\n3. Chains of n equal rods, fig4's task, 10 s simulated (engine time [ms], median)")
    print("   mode    n   jacobian  steps    evals  ev/st   ms/run   µs/step  E(T) [J]")
    with tempfile.TemporaryDirectory() as tmp:
        for braced in (False, True):
            per_step: dict[str, dict[int, float]] = {"analytic": {}, "fd": {}}
            total: dict[str, dict[int, float]] = {"analytic": {}, "fd": {}}
            for n in sizes:
                pb = chain_problem(n, braced, Path(tmp))
                for jac in ("analytic", "fd"):
                    reps = repeat if jac == "analytic" or n <= 16 else 1
                    runs = [native.run(pb, jacobian=jac) for _ in range(reps)]
                    ms = statistics.median(s.wall_time_s for s in runs) * 1e3
                    s = runs[-1]
                    steps = s.steps + s.rejected
                    per_step[jac][n], total[jac][n] = ms * 1e3 / steps, ms
                    print(f"   {'braced' if braced else 'free  '} {n:3d}   {jac:8s} {s.steps:6d} "
                          f"{s.evaluations:8d} {s.evaluations / steps:6.1f} {ms:8.1f} "
                          f"{ms * 1e3 / steps:9.1f}  {float(s.energy_in[-1].sum()):.6g}"
                          f"{'' if s.stop_reason is None else '  ' + s.stop_reason}")
            for jac in ("analytic", "fd"):
                if 16 in total[jac] and 32 in total[jac]:
                    g = total[jac][32] / total[jac][16]
                    k = math.log(per_step[jac][32] / per_step[jac][16]) / math.log(2.0)
                    print(f"   {'braced' if braced else 'free'}, {jac}: 16 -> 32 joints x{g:.2f} "
                          f"(target <= 4.5), cost per step ~ n^{k:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--no-python", action="store_true", help="skip the python engine")
    ap.add_argument("--no-mujoco", action="store_true", help="skip MuJoCo")
    ap.add_argument("--no-chains", action="store_true", help="skip the chains")
    ap.add_argument("--chains", default="4,8,16,32", help="chain sizes")
    args = ap.parse_args()
    if not native_available():
        print("the native core is not built: nothing to compare")
        return
    bench_scenarios(args.scenarios.split(","), args.repeat, not args.no_python)
    if not args.no_mujoco:
        bench_mujoco(args.repeat)
    if not args.no_chains:
        bench_chains([int(x) for x in args.chains.split(",")], max(1, min(args.repeat, 3)))


if __name__ == "__main__":
    main()
