"""Gaps a mutation audit of the suite found (issue "A native core", section "What the tests must
show"): each test here fails when the physics is broken in the way its name says, on every engine
that is built (the numpy reference, and the C++ core where it is).

- the 1/|n| of P dropped from J_c: a surface written with a normal of length 2 is the same plane;
- Baumgarte's alpha and beta swapped: started 0.5 µm off its surface, the brace's residual must
  follow C'' + 2 alpha C' + beta^2 C = 0, whose solution is known;
- the normal-force work term zeroed: it is what closes the power balance while Baumgarte acts;
- the Painlevé check disabled: a real sweep point must stop there;
- a plastic impact without M^-1: the post-impact velocity must minimise the kinetic energy of the
  change in the M + J_m metric among the velocities with no approach speed (a closed form);
- the energy accounting during lift-off flights: the balance closes on every contact and flight
  interval, and only a touch-down (a plastic impact) loses energy;
- E*(T) replaced by E(T): E* against an independent quadrature of v . i from the time series;
- the sweep's "unreachable" and "flat" rules: on real grid points, against geometry done here;
- the drift of Eq. 12 is 0 in Fig. 4 (two equal links with the elbow on a floor at the shoulder's
  height: z'' = -L w1^2 (cos q1 + cos q12) = -w1^2 z = 0 whenever the elbow slides on it): the
  cross-checks also run with the floor 0.1 m up and the elbow sliding, where it is not zero.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from helpers import power_balance
from scipy.integrate import simpson

from bracing.engines import native_available
from bracing.experiments.optimum import evaluate_point
from bracing.integrate import dopri5
from bracing.scenario import load_scenario
from bracing.simulation import Simulation
from bracing.sweep import SweepPoint

ENGINES = ["python", *(["native"] if native_available() else [])]
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _run(name: str, overrides: list[str], engine: str):  # type: ignore[no-untyped-def]
    return Simulation(load_scenario(name, overrides)).run(engine=engine)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_normal_of_length_two_is_the_same_surface(engine: str) -> None:
    """n = (0, 0, 2) describes the floor as n = (0, 0, 1) does: with unequal Baumgarte gains the
    runs must agree (P = 1/|n| scales J_c, C and its rates consistently)."""
    common = ["duration_s=3", "numerics.baumgarte_alpha=10", "numerics.baumgarte_beta=30"]
    unit = _run("fig4_braced", common, engine)
    double = _run("fig4_braced", [*common, "braces.0.normal=[0.0,0.0,2.0]"], engine)
    assert np.max(np.abs(double.constraint)) < 1e-9
    for name in ("q", "dq", "i", "fn", "energy_in"):
        a, b = getattr(unit, name), getattr(double, name)
        assert np.allclose(a, b, rtol=1e-6, atol=1e-6 * np.abs(a).max()), name


def _started_below(engine: str, alpha: float, beta: float, depth: float = 5e-7):  # type: ignore[no-untyped-def]
    """fig4 with the floor raised by ``depth`` [m] after the pose is solved: the elbow starts
    that far below its surface, at rest."""
    q0 = Simulation(load_scenario("fig4_braced")).q0
    sets = ["duration_s=1", "output_dt_s=0.005", f"braces.0.surface_offset_m={depth}",
            f"initial_q_rad={list(map(float, q0))}", f"numerics.baumgarte_alpha={alpha}",
            f"numerics.baumgarte_beta={beta}", "numerics.rtol=1e-10", "numerics.atol=1e-13"]
    return _run("fig4_braced", sets, engine)


@pytest.mark.parametrize("engine", ENGINES)
def test_the_residual_follows_the_baumgarte_equation(engine: str) -> None:
    """C'' + 2 alpha C' + beta^2 C = 0 with C(0) = -5e-7 m, C'(0) = 0 (alpha = 5, beta = 20 1/s,
    underdamped): C(t) = C0 e^(-alpha t) (cos w t + alpha / w sin w t), w^2 = beta^2 - alpha^2.
    Swapping alpha and beta gives an overdamped curve far from this one."""
    alpha, beta, c0 = 5.0, 20.0, -5e-7
    res = _started_below(engine, alpha, beta)
    w = np.sqrt(beta**2 - alpha**2)
    t = res.t
    exact = c0 * np.exp(-alpha * t) * (np.cos(w * t) + alpha / w * np.sin(w * t))
    got = res.constraint[:, 0]
    assert abs(got[0] - c0) < 1e-12
    assert np.max(np.abs(got - exact)) < 0.01 * abs(c0), np.max(np.abs(got - exact))
    swapped = c0 * np.exp(-beta * t) * (np.cosh(np.sqrt(beta**2 - alpha**2) * t) + beta /
                                         np.sqrt(beta**2 - alpha**2) * np.sinh(
                                             np.sqrt(beta**2 - alpha**2) * t))
    assert np.max(np.abs(exact - swapped)) > 0.2 * abs(c0)   # the test tells them apart


@pytest.mark.parametrize("engine", ENGINES)
def test_the_normal_force_work_closes_the_balance_while_baumgarte_acts(engine: str) -> None:
    res = _started_below(engine, 5.0, 20.0, depth=8e-7)
    residual, e_in, parts = power_balance(res)
    assert np.abs(residual).max() < 1e-9 * max(1.0, e_in[-1]) + 1e-9
    # the term is what closes it: it is many times the balance's residual
    assert abs(parts["normal_work"]) > 100 * np.abs(residual).max()


@pytest.mark.parametrize("engine", ENGINES)
def test_a_real_sweep_point_stops_with_painleve(engine: str) -> None:
    """Case A, y_d2 = 0.2 m, 1.0 kg: friction drives A of Eq. 19 to 0; at the last sample the
    margin A / (M_c P), recomputed here from the recorded state, is nearly used up."""
    sets = ["braces.0.initial_m=[0.2,0.0]", "braces.0.target_m=[0.2,0.0]",
            "target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]", "payload_kg=1.0"]
    sim = Simulation(load_scenario("fig16_base", sets))
    res = sim.run(engine=engine)
    assert res.stop_reason == "painleve" and "Painlevé" in res.stop_message
    assert res.t[-1] < sim.scenario.duration_s - 1.0

    def margin(k: int) -> float:
        st = sim.terms_at(res.q[k], res.dq[k])
        A, McP = st.relation.A[0, 0], st.relation.Mc[0, 0] * st.brace.P[0]
        return float(A / McP)

    assert margin(0) > 0.5 and margin(len(res.t) - 1) < 0.05


def test_a_plastic_impact_minimises_the_kinetic_energy_of_the_change() -> None:
    """Two brace points approaching at once (the planar 6R arm): dq+ = argmin
    1/2 (v - dq)^T M (v - dq) subject to C_q v = 0, the KKT system solved densely here; every
    other velocity without approach speed changes the kinetic energy by more."""
    sim = Simulation(load_scenario("planar6r_two_braces"))
    dyn = sim.dynamics((0, 1))
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = sim.q0 + rng.normal(scale=0.05, size=6)
        st = dyn.terms(q, np.zeros(6))
        Cq, M = st.brace.Cq, st.Mbar
        dq = rng.normal(size=6)
        dq -= np.linalg.pinv(Cq) @ (Cq @ dq + np.array([0.2, 0.3]))   # both approach
        after = dyn.impact(st, dq)
        kkt = np.block([[M, Cq.T], [Cq, np.zeros((2, 2))]])
        ref = np.linalg.solve(kkt, np.concatenate([M @ dq, np.zeros(2)]))[:6]
        assert np.allclose(after, ref, atol=1e-12)
        loss = 0.5 * (after - dq) @ M @ (after - dq)
        null = np.linalg.svd(Cq)[2][2:].T           # velocities with C_q v = 0
        for _ in range(20):
            v = after + null @ rng.normal(scale=0.1, size=4)
            assert 0.5 * (v - dq) @ M @ (v - dq) > loss
    loop = sim.closed_loop()
    y = loop.initial_state()
    y[loop.layout.dtheta] = dq
    assert np.allclose(loop.impact(0.0, y, (0, 1))[loop.layout.dtheta],
                       dyn.impact(dyn.terms(sim.q0, dq), dq), atol=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_the_balance_closes_through_lift_off_flights(engine: str) -> None:
    """On every interval between contact events the balance residual stays put; it jumps only
    at touch-downs, and up: the plastic impact's loss of kinetic energy is not among the
    integrated losses, so the input exceeds what the flows account for by that loss."""
    res = _run("lift_off_fast_circle", ["duration_s=6"], engine)
    contact = [e for e in res.events if e["type"] in ("lift_off", "released", "touch_down")]
    assert any(e["type"] == "touch_down" for e in contact)
    residual, e_in, _ = power_balance(res)
    edges = [0.0, *[e["t_s"] for e in contact], float(res.t[-1]) + 1.0]
    for (a, b), kind in zip(itertools.pairwise(edges),
                            ["start", *[e["type"] for e in contact]], strict=True):
        inside = np.nonzero((res.t > a + 1e-9) & (res.t < b - 1e-9))[0]
        if len(inside) > 1:
            drift = np.ptp(residual[inside])
            assert drift < 1e-6 * e_in[-1], (kind, a, b, drift)
    for e in contact:
        before = residual[np.searchsorted(res.t, e["t_s"]) - 1]
        after = residual[np.searchsorted(res.t, e["t_s"])]
        if e["type"] == "touch_down":
            assert after - before > 0.0                     # the impact's loss
        else:
            assert abs(after - before) < 1e-6 * e_in[-1]


@pytest.mark.parametrize("engine", ENGINES)
def test_e_star_equals_an_independent_quadrature_of_v_i(engine: str) -> None:
    res = _run("fig4_braced", [], engine)
    summary = res.summary()
    after = res.t >= 3.0 - 1e-12
    power = np.sum(res.v * res.i, axis=1)
    quad = simpson(power[after], x=res.t[after])
    assert summary["energy_after_3s_J"] == pytest.approx(quad, rel=1e-6)
    assert summary["energy_after_3s_J"] < summary["energy_J"] - 50.0   # not E(T)


def test_the_sweep_rules_on_real_grid_points() -> None:
    """y_d2 = 1.0 m: links 1-2 (1.0 m) lie flat; y_d2 = 0.2 m with centre C (1.0, 0.5): the far
    side of the circle is |(0.8, 0.5)| + 0.2 = 1.143 m from the elbow, links 3-4 reach 1.0 m."""
    flat = evaluate_point(SweepPoint(1.0, (0.8, 0.5), 0.0), overrides=("duration_s=1",))
    assert flat["status"] == "flat"
    far = float(np.hypot(1.0 - 0.2, 0.5)) + 0.2
    assert far > 1.0
    out = evaluate_point(SweepPoint(0.2, (1.0, 0.5), 0.0), overrides=("duration_s=1",))
    assert out["status"] == "unreachable" and f"{far:.3f}" in out["reason"]
    near = evaluate_point(SweepPoint(0.4, (0.8, 0.5), 0.0), overrides=("duration_s=1",))
    assert near["status"] == "ok"


@pytest.mark.parametrize("engine", ENGINES)
def test_cross_checks_where_the_drift_is_not_zero(engine: str) -> None:
    """The floor 0.1 m up and the elbow sliding 0.19 m (target 0.6 m, start 0.4 m): the drift
    n . (dJ/dt dq) of Eq. 12 is far from zero, and the power balance still closes."""
    sets = ["duration_s=4", "braces.0.surface_offset_m=0.1", "braces.0.initial_m=[0.4,0.1]",
            "braces.0.target_m=[0.6,0.1]"]
    res = _run("fig4_braced", sets, engine)
    sim = Simulation(load_scenario("fig4_braced", sets))
    model, data, fid = sim.robot.model, sim.robot.model.createData(), sim.robot.brace_fids[0]
    drift = []
    for q, dq in zip(res.q, res.dq, strict=True):
        pin.forwardKinematics(model, data, q, dq, np.zeros(4))
        pin.updateFramePlacements(model, data)
        drift.append(pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear[2])
    assert np.max(np.abs(drift)) > 0.05                     # m/s^2
    assert np.ptp(res.brace[:, 0, 1]) > 0.15                # it really slides
    residual, e_in, _ = power_balance(res)
    assert np.abs(residual).max() < 1e-6 * e_in[-1]
    assert np.max(np.abs(res.constraint)) < 1e-9


def test_dopri5_without_samples_returns_the_end_state() -> None:
    y = dopri5(lambda t, y: -y, np.array([1.0]), np.array([0.0, 1.0]), rtol=1e-10, atol=1e-12)
    assert y[0] == pytest.approx(np.exp(-1.0), rel=1e-9)


# ------------------------------------------------------------------------------------------
# Issue 14, "What the tests do not catch": six mutants that changed behaviour and passed the
# whole suite. Each test below fails with its mutant (verified by applying it; the report of
# the branch lists which test kills which) and recomputes what it checks by its own route.

#: sliding friction K and slip width w of the paper's scenarios (docs/assumptions.md rows 1, 9)
FRICTION_K, SLIP_WIDTH = 0.1, 0.005
#: a sweep point of case A that friction drives into Painlevé (y_d2 = 0.2 m, 1.0 kg)
PAINLEVE_POINT = ["braces.0.initial_m=[0.2,0.0]", "braces.0.target_m=[0.2,0.0]",
                  "target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]", "payload_kg=1.0"]


def _painleve_margin(model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray) -> float:
    """A / (M_c P) of Eq. 15-19 for the elbow on the floor z = 0, straight from Pinocchio:
    M of crba (+ J_m), J of the elbow, the regularised sliding direction s of Eq. 6,
    M_c P = J_z M^-1 J_z^T, A = J_z M^-1 (J_z - K J^T s)^T (P = 1 for a unit normal)."""
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    J = pin.computeFrameJacobian(model, data, q, model.getFrameId("elbow"), LWA)[:3]
    n = np.array([0.0, 0.0, 1.0])
    rdot = J @ dq
    slide = rdot - n * (n @ rdot)
    s = slide / np.sqrt(slide @ slide + SLIP_WIDTH**2)
    row = n @ J
    Minv = np.linalg.inv(M)
    return float(row @ Minv @ (row - FRICTION_K * (J.T @ s)) / (row @ Minv @ row))


@pytest.mark.parametrize("engine", ENGINES)
def test_a_raised_painleve_ratio_stops_the_run_where_the_margin_crosses_it(engine: str) -> None:
    """Mutant: the Painlevé threshold ignored (``a_min > 0`` instead of ``a_min > ratio r_min``).
    With ``numerics.painleve_ratio = 0.6`` the run must stop as soon as A / (M_c P), recomputed
    here with Pinocchio from every recorded state, falls to 0.6 (10 s before the default
    1e-3 does): every sample is above 0.6 and the last within one output interval of it."""
    from helpers import JM, reference_model

    model = reference_model(payload_kg=1.0, armature=JM)
    data = model.createData()
    default = _run("fig16_base", PAINLEVE_POINT, engine)
    raised = _run("fig16_base", [*PAINLEVE_POINT, "numerics.painleve_ratio=0.6"], engine)
    assert default.stop_reason == raised.stop_reason == "painleve"
    assert raised.t[-1] < default.t[-1] - 5.0
    margin = np.array([_painleve_margin(model, data, q, dq)
                       for q, dq in zip(raised.q, raised.dq, strict=True)])
    assert margin[0] == pytest.approx(1.0, abs=1e-6)    # at rest: no friction term
    assert margin.min() > 0.6 and margin[-1] < 0.65, (margin.min(), margin[-1])
    found = re.search(r"fell to (\S+) \(M_c P = ([^)]+)\)", raised.stop_message)
    assert found is not None, raised.stop_message
    a, r = float(found.group(1)), float(found.group(2))
    assert 0.55 < a / r <= 0.6                           # the message's A / (M_c P) at the stop


def _weak_arm(tmp_path: Path) -> str:
    """The paper's arm with a 4 N m effort limit on every joint (the URDF's <limit effort>)."""
    from bracing.arms import planar_arm_urdf

    urdf = tmp_path / "weak.urdf"
    urdf.write_text(planar_arm_urdf().replace('effort="200"', 'effort="4"'))
    return f"robot={json.dumps(str(urdf))}"


CLIPPED_CURRENT_LOOP = ["duration_s=3", 'limits="saturate"', "motor.current_loop_gain_V_per_A=20"]


@pytest.mark.parametrize("engine", ENGINES)
def test_the_current_loop_follows_the_clipped_torque(engine: str, tmp_path: Path) -> None:
    """Mutant: the current loop computing from the unclipped tau (effort limit 4 N m, saturate,
    K_i = 20 V/A: E 182 -> 212 J, max |i| 6.7 -> 25 A). From the recorded v, i and dq the
    commanded torque is recovered exactly, v = K_v tau + K_m dq + K_i (tau / K_m - i) solved for
    tau: it never exceeds the limit and reaches it. And L di/dt = (R + K_i)(tau / K_m - i) (with
    K_v = R / K_m) makes i a first-order lag of tau / K_m from 0: |i| <= 4 / K_m."""
    from helpers import KM, KV

    res = _run("fig4_braced", [*CLIPPED_CURRENT_LOOP, _weak_arm(tmp_path)], engine)
    assert res.stop_reason is None
    ki = 20.0
    tau = (res.v - KM * res.dq + ki * res.i) / (KV + ki / KM)
    assert np.abs(tau).max() <= 4.0 + 1e-9
    assert np.abs(tau).max() > 4.0 - 1e-9                # the clip acts
    assert np.abs(res.i).max() <= 4.0 / KM + 1e-6


@pytest.mark.skipif(not native_available(), reason="the native core is not built")
def test_the_engines_agree_on_a_clipped_current_loop(tmp_path: Path) -> None:
    """The same case on both engines (the engines-agree check with the torque clipped), at
    rtol 1e-8: the clip's kinks cost both integrators accuracy, and at the default 1e-6 the
    currents agree to 2e-4 of their peak only (measured); here to 9e-7, E(3 s) to 7e-9."""
    sets = [*CLIPPED_CURRENT_LOOP, _weak_arm(tmp_path), "numerics.rtol=1e-8",
            "numerics.atol=1e-10"]
    nat, py = _run("fig4_braced", sets, "native"), _run("fig4_braced", sets, "python")
    assert nat.summary()["energy_J"] == pytest.approx(py.summary()["energy_J"], rel=1e-7)
    for name in ("q", "dq", "i", "v"):
        a, b = getattr(nat, name), getattr(py, name)
        assert np.abs(a - b).max() <= 1e-5 * np.abs(b).max(), name


@pytest.mark.parametrize("engine", ENGINES)
def test_rms_hand_error_is_the_root_mean_square_of_the_time_series(engine: str) -> None:
    """Mutant: ``rms_hand_error_m`` computed as mean |e|. Recomputed here from the recorded
    angles by the arm's trigonometry and from the circle of Eq. 26-27 (centre (0.9, 0.5) m,
    radius 0.2 m, period 10 s, in y-z): sqrt(mean e^2) over the samples."""
    from helpers import analytic_point

    res = _run("fig4_braced", ["duration_s=5"], engine)
    hand = np.array([analytic_point(q, 4) for q in res.q])[:, 1:]
    w = 2 * np.pi / 10.0
    target = np.c_[0.9 + 0.2 * np.cos(w * res.t), 0.5 + 0.2 * np.sin(w * res.t)]
    assert np.abs(res.hand_d[:, 1:] - target).max() < 1e-12    # the circle as Eq. 26-27 reads
    e = np.linalg.norm(hand - target, axis=1)
    rms = float(np.sqrt(np.mean(e**2)))
    assert res.summary()["rms_hand_error_m"] == pytest.approx(rms, rel=1e-9)
    assert rms > 1.2 * float(np.mean(e))              # the test tells it from the mean |e|


def _tight_limits_urdf(tmp_path: Path, q0: np.ndarray, half_range: np.ndarray,
                       speed: np.ndarray, effort: np.ndarray) -> str:
    """The paper's arm with per-joint limits: q0 +- half_range [rad], speed [rad/s], effort
    [N m] (each joint its own <limit>)."""
    from bracing.arms import planar_arm_urdf

    wide = '<limit lower="-6.28319" upper="6.28319" effort="200" velocity="20"/>'
    parts = planar_arm_urdf().split(wide)
    assert len(parts) == 5
    text = parts[0]
    for j in range(4):
        lo, hi = float(q0[j] - half_range[j]), float(q0[j] + half_range[j])
        text += (f'<limit lower="{lo!r}" upper="{hi!r}" effort="{float(effort[j])!r}" '
                 f'velocity="{float(speed[j])!r}"/>' + parts[j + 1])
    urdf = tmp_path / "tight.urdf"
    urdf.write_text(text)
    return f"robot={json.dumps(str(urdf))}"


def test_a_breach_on_every_joint_is_reported_for_every_joint_the_last_included(
        tmp_path: Path) -> None:
    """Mutant: the limit check skipping the last joint. Every limit is set at half of what each
    joint reaches in a first run (position around q(0), speed, torque K_m i, voltage), so every
    joint breaches every limit; the events name exactly the joints whose samples pass them,
    found here from the samples."""
    from helpers import KM

    base = ["duration_s=3", 'limits="report"']
    first = _run("fig4_braced", base, "native" if native_available() else "python")
    q0 = first.q[0]
    half = 0.5 * np.abs(first.q - q0).max(axis=0)
    speed, effort = (0.5 * np.abs(first.dq).max(axis=0),
                     0.5 * KM * np.abs(first.i).max(axis=0))
    volts = 0.5 * np.abs(first.v).max(axis=0)
    assert np.all(half > 1e-6) and np.all(speed > 0) and np.all(effort > 0)
    sets = [*base, _tight_limits_urdf(tmp_path, q0, half, speed, effort),
            f"initial_q_rad={json.dumps(q0.tolist())}",
            f"motor.voltage_limit_V={json.dumps(volts.tolist())}"]
    res = _run("fig4_braced", sets, "native" if native_available() else "python")
    names = res.joint_names
    beyond = {
        "joint_limit": np.abs(res.q - q0) > half,
        "velocity_limit": np.abs(res.dq) > speed,
        "effort_limit": KM * np.abs(res.i) > effort,
        "voltage_limit": np.abs(res.v) > volts,
    }
    for kind, outside in beyond.items():
        expected = {names[j] for j in range(4) if outside[:, j].any()}
        reported = {e["joint"] for e in res.events if e["type"] == kind}
        assert expected == set(names), (kind, expected)
        assert reported == expected, (kind, reported)


def test_an_infeasible_point_is_plus_infinity_to_the_optimisers() -> None:
    """Mutant: an infeasible optimisation point scored 0 instead of +inf (a minimiser would walk
    into it). The evaluator that scipy's methods call, on real runs in this process: a flat
    brace (y_d2 = 1.0 m: links 1-2 lie on the floor), an unreachable circle, a run too short for
    E* (no value) are +inf, in both coordinate systems; a feasible point is its E*."""
    from bracing.optimize import Executor, Objective, Variable
    from bracing.optimize.evaluator import Evaluator

    var = Variable(("braces.0.target_m.0", "braces.0.initial_m.0"), 0.3, 1.0)
    centre = ["target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]"]
    with Evaluator("fig16_base", [var], Objective(), overrides=(*centre, "duration_s=3.5"),
                   executor=Executor(workers=1)) as ev:
        assert ev([1.0]) == math.inf and ev.unit_objective([1.0]) == math.inf
        assert ev.history[-1].status == "flat" and ev.history[-1].objective is None
        ok = ev([0.45])
        assert math.isfinite(ok) and ok > 0 and ev.history[-1].status == "ok"
        assert ev.best() is ev.history[-1]
    far = ["target.center_m=[1.6,0.5]", "hand.initial_m=[0.9,0.5]"]
    with Evaluator("fig16_base", [var], Objective(), overrides=(*far, "duration_s=3.5"),
                   executor=Executor(workers=1)) as ev:
        assert ev([0.3]) == math.inf and ev.history[-1].status == "unreachable"
        assert ev.best() is None
    with Evaluator("fig16_base", [var], Objective(), overrides=(*centre, "duration_s=1"),
                   executor=Executor(workers=1)) as ev:
        assert ev([0.45]) == math.inf and ev.history[-1].status == "no_value"


@pytest.mark.parametrize("engine", ENGINES)
def test_the_viscous_loss_is_d_plus_dm_times_the_recorded_rates(engine: str) -> None:
    """Mutant (a weak guard): D_m dropped from D + D_m (Eq. 20). The recorded viscous loss must
    equal int (D + D_m) sum dq^2 dt with the paper's D = 2.9 and D_m = k^2 d_m = 0.9 N m s/rad
    (typed in conftest), by Simpson's rule over the recorded rates (its error falls as h^4:
    1.6e-5, 1.3e-6, 4.6e-8, 4e-9 relative at 10, 5, 2, 1 ms samples); D alone is 24 % less."""
    from helpers import D_JOINT, DM

    res = _run("fig4_braced", ["duration_s=10", "output_dt_s=0.001"], engine)
    rates = np.sum(res.dq**2, axis=1)
    quad = float(simpson((D_JOINT + DM) * rates, x=res.t))
    assert res.losses[-1, 1] == pytest.approx(quad, rel=1e-7)
    assert abs(D_JOINT * float(simpson(rates, x=res.t)) - quad) > 0.2 * quad


def _controller_response(step_times: np.ndarray) -> tuple[float, float]:
    """(the step-size change of the first step after the initial growth, the ratio of the next
    change to it) on y' = y with a relative tolerance: there the error estimate is a function of
    lambda h alone, err ~ c h^(q+1), and a controller h_new = 0.9 h err^-alpha lands on its
    step size in one step when alpha (q + 1) = 1 (the contraction 1 - alpha (q + 1) is 0)."""
    h = np.diff(np.r_[0.0, step_times])
    ratios = h[1:] / h[:-1]
    k = int(np.argmax(ratios < 4.999))      # the first step not capped by the growth limit 5
    d1, d2 = ratios[k + 1] - 1.0, ratios[k + 2] - 1.0
    return float(d1), float(d2 / d1)


def test_the_python_integrators_step_control_has_the_error_estimates_exponent() -> None:
    """Mutant (a weak guard): the step-size exponent of Dormand-Prince 5(4) (its error estimate
    is of order 5: alpha = 1/5). A wrong exponent (1/4, 1/6) overshoots or creeps: the first
    change after the growth is 6 % or 13 % instead of 1 %, and the next one shrinks by a factor
    -0.22 or 0.17 (1 - 5 alpha) instead of 0.02."""
    times: list[float] = []

    def record(t: float, y: np.ndarray) -> None:
        times.append(t)

    y = dopri5(lambda t, y: y, np.array([1.0]), np.array([0.0, 5.0]), rtol=1e-9, atol=1e-300,
               on_step=record)
    assert y[0] == pytest.approx(np.exp(5.0), rel=1e-7)
    change, contraction = _controller_response(np.array(times))
    assert abs(change) < 0.03 and abs(contraction) < 0.08, (change, contraction)


@pytest.mark.skipif(not native_available(), reason="the native core is not built")
def test_the_native_integrators_step_control_has_the_error_estimates_exponent() -> None:
    """The same for RODAS4 (its embedded solution is of order 3: alpha = 1/4), on the C++
    integrator alone (``ode_test`` records the accepted steps' end times; the quadrature
    q' = y^2 is left out of the error norm, whose relative error is not a function of h alone
    while q is small)."""
    from bracing.engines import probes

    out = probes.ode_test(np.array([[1.0]]), np.array([0.0]), 0.0, np.array([1.0]),
                          np.array([0.0, 5.0]), method="rodas4", jac="exact", rtol=1e-9,
                          atol=1e-300, control_quadratures=False)
    assert out["y"][-1, 0] == pytest.approx(np.exp(5.0), rel=1e-7)
    change, contraction = _controller_response(np.asarray(out["step_times"]))
    assert abs(change) < 0.03 and abs(contraction) < 0.08, (change, contraction)


@pytest.mark.parametrize("branch", ["up", "down"])
def test_the_ik_branch_is_the_side_of_each_chord_it_names(branch: str) -> None:
    """Mutant (a weak guard): the IK branch sign. The pose of fig4_braced, checked by the arm's
    trigonometry: 'up' puts joint 2 above the floor (counter-clockwise of the chord from the
    base to the elbow in y-z) and joint 4 counter-clockwise of the chord from the elbow to the
    hand (Fig. 2); 'down' puts both on the other side. The elbow and the hand are where the
    scenario asks either way."""
    from helpers import analytic_point

    q0 = Simulation(load_scenario("fig4_braced", [f'ik_branch="{branch}"'])).q0
    base = np.zeros(2)
    joint2, elbow, joint4, hand = (analytic_point(q0, k)[1:] for k in (1, 2, 3, 4))
    assert np.allclose(elbow, [0.4, 0.0], atol=1e-9) and np.allclose(hand, [0.9, 0.5], atol=1e-9)

    def side(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
        (u0, u1), (v0, v1) = b - a, p - a
        return float(u0 * v1 - u1 * v0)

    sign = 1.0 if branch == "up" else -1.0
    assert sign * side(base, elbow, joint2) > 0.05 and sign * joint2[1] > 0.05
    assert sign * side(elbow, hand, joint4) > 0.05
