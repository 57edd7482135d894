"""The native core's exact Jacobian of the closed loop (src/linearize.cpp on src/derivatives.cpp)
against independent routes.

- The rigid-body derivatives against Pinocchio's own algorithms: computeRNEADerivatives,
  computeGeneralizedGravityDerivatives, and central differences of computeCoriolisMatrix; the
  point terms (d(J x)/dq, the drift's d a0/dq, d(J^T F)/dq) against central differences of the
  core's own J and a0.
- The whole Jacobian d f/dy, f_t and the outputs' dz/dy, dz/dt against central differences (a
  Richardson pair, error about 1e-10 of the scale) of the right-hand side, on EVERY scenario file
  in scenarios/ (a glob: a new scenario is covered without editing this file, so a term whose
  derivative is left out fails here) with the sets it starts with (and the free law for the braced
  ones), and on the variants the scenario files do not reach: a lifted brace still braced,
  saturation and the voltage clip, payload ramps, online placement without the estimator.
- Runs with the exact Jacobian against runs with the finite-difference one: the same steps (to a
  few), events and energies.
"""

from __future__ import annotations

import glob
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from bracing.engines import native, probes
from bracing.problem import Problem
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

SCENARIOS = sorted(os.path.basename(p)[:-5] for p in glob.glob(
    os.path.join(os.path.dirname(__file__), "..", "scenarios", "*.toml")))


def _build(name: str, *sets: str) -> tuple[Simulation, Problem]:
    sim = Simulation(load_scenario(name, list(sets)))
    return sim, sim.problem()


def _states(pb: Problem, count: int, seed: int) -> list[tuple[float, np.ndarray]]:
    """Random states near the initial pose: every dynamic state moved, the estimate inside its
    clip, the online targets near theirs, t anywhere in the run."""
    rng = np.random.default_rng(seed)
    n = pb.n
    nd, ny = probes.state_size(pb)
    online = np.flatnonzero(pb.online)
    out = []
    for _ in range(count):
        y = np.zeros(ny)
        y[:n] = pb.theta0 + rng.normal(scale=0.1, size=n)
        y[n:2 * n] = rng.normal(scale=0.3, size=n)
        y[2 * n:3 * n] = rng.normal(scale=1.0, size=n)
        if pb.estimator:
            y[3 * n:4 * n] = rng.normal(scale=0.5, size=n)
            y[4 * n] = abs(rng.normal(0.3, 0.2))
        b0 = nd - 3 * len(online)
        for j, k in enumerate(online):
            y[b0 + 3 * j:b0 + 3 * j + 3] = pb.brace_target_m[k] + rng.normal(scale=0.02, size=3)
        out.append((float(rng.uniform(0.0, pb.t_out[-1])), y))
    return out


def _check(pb: Problem, contact: tuple[int, ...], control: tuple[int, ...], count: int = 3,
           seed: int = 0, h: float = 1e-4) -> dict[str, Any]:
    """The exact Jacobian (with f_t and the outputs' rows below it) against central differences
    at ``count`` states; returns the worst relative errors per row block and what was seen."""
    d = pb.to_native()
    raw = native._native().probes
    nd, ny = probes.state_size(pb)
    n = pb.n
    seen: dict[str, Any] = {"clipped": 0, "states": 0, "linearizable": True}

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        o = raw.rhs(d, t, y, list(contact), list(control))
        return np.concatenate([o["f"], o["v"], o["fn"][list(contact)]])

    def central(t: float, y: np.ndarray, j: int, step: float) -> np.ndarray:
        """Column j of the central difference (j = nd: t) with the relative step ``step``."""
        yp, ym, tp, tm = y.copy(), y.copy(), t, t
        if j < nd:
            hj = step * max(abs(y[j]), 1.0)
            yp[j] += hj
            ym[j] -= hj
        else:
            hj = step * max(abs(t), 1.0)
            tp, tm = t + hj, t - hj
        return (rhs(tp, yp) - rhs(tm, ym)) / (2 * hj)

    blocks = {"theta'": slice(0, n), "theta''": slice(n, 2 * n), "di/dt": slice(2 * n, 3 * n),
              "estimator and placement": slice(3 * n, nd), "quadratures": slice(nd, ny),
              "outputs v, f_n": slice(ny, None)}
    worst: dict[str, float] = {}
    for t, y in _states(pb, count, seed):
        exact = raw.linearize(d, t, y, list(contact), list(control))
        if not exact["linearizable"]:   # its runs take finite differences (ClosedLoopOde)
            seen["linearizable"] = False
            break
        A = np.vstack([np.hstack([exact["J"], exact["ft"][:, None]]),
                       np.hstack([exact["Gz"], exact["dzdt"][:, None]])])
        # Richardson: (4 D(h/2) - D(h)) / 3 cancels the h^2 term of the central difference
        cols = [(4 * central(t, y, j, h / 2) - central(t, y, j, h)) / 3 for j in range(nd + 1)]
        B = np.array(cols).T
        assert A.shape == B.shape
        for name, rows in blocks.items():
            a, b = A[rows], B[rows]
            if b.size == 0:
                continue
            scale = np.abs(b).max()
            col_scale = np.abs(b).max(axis=0)
            # per column, so that a small column (f_t, a payload's) is held to its own size too,
            # above the differences' rounding noise (about 1e-11 of the block's scale)
            err = (np.abs(a - b) / (col_scale + 1e-3 * scale + 1e-300)).max()
            worst[name] = max(worst.get(name, 0.0), float(err))
        v = exact["z"][:n]
        at_limit = np.isclose(np.abs(v), pb.voltage_limit_V, rtol=0, atol=1e-12)
        seen["clipped"] += int(np.sum(at_limit))
        seen["states"] += 1
    seen["worst"] = worst
    return seen


def _sets(sim: Simulation, pb: Problem) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    braces = tuple(range(pb.p))
    return [(braces, braces), ((), ())] if sim.braced else [((), ())]


@pytest.mark.parametrize("name", SCENARIOS)
def test_exact_jacobian_equals_finite_differences_on_every_scenario(name: str) -> None:
    """Every scenario whose loop the exact Jacobian covers; the others are exactly those with
    the posture term of the joint limits or noisy current sensors (their runs difference)."""
    sim, pb = _build(name)
    uncovered = bool(pb.limit_avoidance) or pb.current_noise_A > 0
    for contact, control in _sets(sim, pb):
        seen = _check(pb, contact, control, count=2, seed=len(name))
        assert seen["linearizable"] is not uncovered, name
        if not uncovered:
            assert max(seen["worst"].values()) < 1e-6, (name, contact, seen["worst"])


VARIANTS = {
    "planar6r, brace 1 lifted, still braced": (("planar6r_two_braces",), ((0,), (0, 1))),
    "planar6r, both lifted, still braced": (("planar6r_two_braces",), ((), (0, 1))),
    "fig4 free, voltage clip at 40 V":
        (("fig4_free", 'limits="saturate"', "motor.voltage_limit_V=40"), None),
    "fig4 braced saturated, current loop (every voltage at its limit)":
        (("fig4_braced", 'limits="saturate"', "motor.voltage_limit_V=12",
          "motor.current_loop_gain_V_per_A=20"), None),
    "fig4 braced, a payload ramp": (("fig4_braced",
                                     "payload_schedule=[[0.0,0.2],[40.0,1.2]]"), None),
    "fig4 free with gravity compensation, a payload ramp":
        (("fig4_free_gc", "payload_schedule=[[0.0,0.3],[40.0,1.2]]"), None),
    "pickup_online without the estimator, a payload ramp":
        (("pickup_online", "estimator.enabled=false", "payload_schedule=[[0.0,0.2],[40.0,1.2]]"),
         None),
    "pickup_online, the estimator on a ramp": (("pickup_online",
                                                "payload_schedule=[[0.0,0.2],[40.0,1.2]]"), None),
    "|n| = 2, Baumgarte, payload": (("fig4_braced", "braces.0.normal=[0,0,2]",
                                     "numerics.baumgarte_alpha=10", "numerics.baumgarte_beta=35",
                                     "payload_kg=0.6"), None),
    "ur5 (inertia-weighted) with a payload": (("ur5_table_braced", "payload_kg=0.5"), None),
    "fig4 braced, the controller believes K = 0.3 (the plant's 0.1)":
        (("fig4_braced", "braces.0.controller_friction_K=0.3"), None),
    "the ur5 square (a waypoint path)": (("ur5_table_square",), None),
    "seek_case_a, the seek's goal away from its target":
        (("seek_case_a", "estimator.enabled=false", "payload_kg=0.6"), None),
}


@pytest.mark.parametrize("case", list(VARIANTS))
def test_exact_jacobian_equals_finite_differences_on_the_variants(case: str) -> None:
    args, sets = VARIANTS[case]
    sim, pb = _build(*args)
    for contact, control in [sets] if sets is not None else _sets(sim, pb)[:1]:
        seen = _check(pb, contact, control, count=3, seed=7)
        assert max(seen["worst"].values()) < 1e-6, (case, seen)
        if "voltage clip" in case:
            assert 0 < seen["clipped"] < seen["states"] * pb.n   # both branches seen
        if "every voltage at its limit" in case:
            assert seen["clipped"] == seen["states"] * pb.n


def test_exact_jacobian_with_the_torque_clip(tmp_path: Path) -> None:
    """Saturation of the torque at the URDF's effort limits (10 N m here): the clipped joints'
    rows of the voltage are 0, the others Eq. 25's; both seen."""
    text = (Path(__file__).parent.parent / "robots" / "planar4r.urdf").read_text()
    urdf = tmp_path / "weak.urdf"
    urdf.write_text(text.replace('effort="200"', 'effort="10"'))
    _, pb = _build("fig4_free", f"robot={json.dumps(str(urdf))}", 'limits="saturate"')
    assert np.all(pb.effort_limit_Nm == 10.0)
    seen = _check(pb, (), (), count=4, seed=11)
    assert max(seen["worst"].values()) < 1e-6, seen
    d, raw, clipped = pb.to_native(), native._native().probes, 0
    for t, y in _states(pb, 4, 11):
        J = raw.linearize(d, t, y, [], [])["J"]
        clipped += int(np.sum(np.all(J[2 * pb.n:3 * pb.n, :pb.n] == 0.0, axis=1)))
    assert 0 < clipped < 4 * pb.n


def _with_payload(model: pin.Model, fid: int, mass: float) -> pin.Model:
    m = model.copy()
    fr = m.frames[fid]
    m.inertias[fr.parentJoint] = m.inertias[fr.parentJoint] + fr.placement.act(
        pin.Inertia(mass, np.zeros(3), np.zeros((3, 3))))
    return m


@pytest.mark.parametrize("name", ["fig4_braced", "ur5_table_braced", "planar6r_two_braces",
                                  "panda_table_braced"])
def test_rigid_body_derivatives_equal_pinocchios(name: str) -> None:
    """RNEA's d tau/dq, d tau/dqd, d(M a)/dq and dg/dq with a 0.7 kg point payload equal
    Pinocchio's computeRNEADerivatives (on the model with the point mass in its inertia) and
    computeGeneralizedGravityDerivatives; C_0^T qd equals computeCoriolisMatrix's and its
    derivatives its central differences; the point terms the central differences of J and a0."""
    _, pb = _build(name)
    d = pb.to_native()
    raw = native._native().probes
    rng = np.random.default_rng(3)
    mass, eps = 0.7, 1e-6
    model = _with_payload(pb.model, int(pb.payload_fid), mass)
    data = model.createData()
    m0 = model.copy()
    m0.gravity.linear = np.zeros(3)
    d0 = m0.createData()
    arm, arm_data = pb.model, pb.model.createData()

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))

    def ctv(theta: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pin.computeCoriolisMatrix(arm, arm_data, pb.q_of(theta), v).T @ v

    for _ in range(3):
        theta = pb.theta0 + rng.normal(scale=0.5, size=pb.n)
        q, v, a = pb.q_of(theta), rng.normal(scale=2.0, size=pb.n), rng.normal(scale=3.0, size=pb.n)
        got = raw.derivative_terms(d, q, v, a, mass)
        dq, dv, _ = pin.computeRNEADerivatives(model, data, q, v, a)
        assert rel(got["dtau_dq"], dq) < 1e-12 and rel(got["dtau_dv"], dv) < 1e-12
        assert rel(got["dMa_dq"], pin.computeRNEADerivatives(m0, d0, q, 0 * v, a)[0]) < 1e-12
        assert rel(got["dg_dq"], pin.computeGeneralizedGravityDerivatives(model, data, q)) < 1e-12
        assert rel(got["CTv"], ctv(theta, v)) < 1e-12
        E = np.eye(pb.n)
        fq = np.array([ctv(theta + eps * e, v) - ctv(theta - eps * e, v) for e in E]).T / (2 * eps)
        fv = np.array([ctv(theta, v + eps * e) - ctv(theta, v - eps * e) for e in E]).T / (2 * eps)
        assert rel(got["CTv_dq"], fq) < 1e-7 and rel(got["CTv_dv"], fv) < 1e-7
        # the point terms, against central differences of the core's own J and a0
        F = np.array([1.0, 2.0, 3.0])
        plus = [raw.body_terms(d, pb.q_of(theta + eps * e), v) for e in E]
        minus = [raw.body_terms(d, pb.q_of(theta - eps * e), v) for e in E]
        for key in ["payload", *[("brace", k) for k in range(pb.p)]]:
            def pick(terms: dict[str, Any], key: Any = key) -> dict[str, Any]:
                return terms[key] if isinstance(key, str) else terms[key[0]][key[1]]
            P = pick(got)
            fd = {"Jv_dq": [], "Ja_dq": [], "a0_dq": [], "JtF_dq": []}
            for tp, tm in zip(plus, minus, strict=True):
                Jp, Jm = pick(tp)["J"], pick(tm)["J"]
                fd["Jv_dq"].append((Jp - Jm) @ v / (2 * eps))
                fd["Ja_dq"].append((Jp - Jm) @ a / (2 * eps))
                fd["a0_dq"].append((pick(tp)["a0"] - pick(tm)["a0"]) / (2 * eps))
                fd["JtF_dq"].append((Jp - Jm).T @ F / (2 * eps))
            for k, cols in fd.items():
                assert rel(P[k], np.array(cols).T) < 1e-7, (name, key, k)


@pytest.mark.parametrize("args", [("fig4_braced",), ("ur5_table_braced", "duration_s=10"),
                                  ("pickup_online", "duration_s=15"),
                                  ("lift_off_fast_circle", "lift_off=continue", "duration_s=8")],
                         ids=["fig4_braced", "ur5_table_braced", "pickup_online", "lift-off"])
def test_runs_with_the_exact_jacobian_equal_runs_with_finite_differences(
        args: tuple[str, ...]) -> None:
    """The same steps to 1 %, the same events, energies to 1e-8; the exact Jacobian takes no
    evaluation (8 per step instead of 17)."""
    _, pb = _build(*args)
    exact, fd = native.run(pb), native.run(pb, jacobian="fd")
    assert exact.stop_reason == fd.stop_reason is None
    assert abs(exact.steps - fd.steps) <= max(3, 0.01 * fd.steps)
    assert [(e["type"], e["brace"]) for e in exact.events] == [(e["type"], e["brace"])
                                                               for e in fd.events]
    e1, e2 = exact.energy_in[-1].sum(), fd.energy_in[-1].sum()
    assert abs(e1 / e2 - 1) < 1e-8
    assert exact.evaluations < 0.6 * fd.evaluations


@pytest.mark.parametrize("args", [("panda_table_free", "limit_avoidance.enabled=true",
                                   "duration_s=2"),
                                  ("fig4_braced", "sensors.current_noise_A=0.5", "duration_s=2")],
                         ids=["limit avoidance", "sensor noise"])
def test_loops_the_exact_jacobian_does_not_cover_run_on_finite_differences(
        args: tuple[str, ...]) -> None:
    """The posture term and the sensors' noise are not in ClosedLoop::linearize: their runs take
    the finite-difference route whatever the option, the same numbers bit for bit."""
    _, pb = _build(*args)
    exact, fd = native.run(pb), native.run(pb, jacobian="fd")
    assert exact.steps == fd.steps and exact.evaluations == fd.evaluations
    np.testing.assert_array_equal(exact.energy_in, fd.energy_in)
