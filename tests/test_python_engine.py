"""The Python engine's fast path against its own reference.

The closed loop of a pair of contact/control sets with at most one brace point each is written
out as one function, its fast copy (``bracing.closed_loop_fused.FusedPointLoop``: every run with
one brace point, the free arm, a lifted point still braced). It must give the numbers of the
classes of the equations (``ClosedLoop(problem, fused=False)``: BraceConstraint, force_relation,
CoupledDynamics, BracingController, FreeController, VoltageLaw) bit for bit, because the
integrator's step sequence follows the last bits of the rates: at random states, for every
feature the fused loop covers, and over whole runs with events, the estimator and online
placement. Also the two facts
of numpy the float arithmetic relies on, and the placement map against np.interp.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from bracing.closed_loop import ClosedLoop
from bracing.dynamics import PainleveStop
from bracing.engines import python as engine
from bracing.placement import PlacementMap
from bracing.problem import Problem
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

Points = tuple[int, ...]


def _problem(name: str, *sets: str) -> Problem:
    return Simulation(load_scenario(name, list(sets))).problem()


def _limits(pb: Problem, effort: float, voltage: float) -> Problem:
    """Saturation at limits low enough to clip at the random states."""
    return dataclasses.replace(pb, saturate=True, effort_limit_Nm=np.full(pb.n, effort),
                               voltage_limit_V=np.r_[np.full(pb.n - 1, voltage), np.inf])


def _continuous(pb: Problem) -> Problem:
    """The paper's arm with joint 1 continuous (Pinocchio q = cos, sin: nq = n + 1)."""
    from bracing.arms import planar_arm_urdf

    xml = planar_arm_urdf(payload_kg=0.0).replace('name="joint1" type="revolute"',
                                                  'name="joint1" type="continuous"', 1)
    model = pin.buildModelFromXML(xml)
    model.armature = pb.model.armature.copy()
    fid = {f.name: k for k, f in enumerate(model.frames)}
    name = [f.name for f in pb.model.frames]
    return dataclasses.replace(
        pb, model=model,
        joint_q_index=np.array([model.joints[k].idx_q for k in range(1, model.njoints)]),
        joint_unbounded=np.array([True] + [False] * (pb.n - 1)),
        hand_fid=fid[name[pb.hand_fid]], payload_fid=fid[name[pb.payload_fid]],
        brace_fids=np.array([fid[name[int(k)]] for k in pb.brace_fids]))


def _eight_joints(tmp: Path, mode: str) -> Problem:
    """A planar arm of 8 joints (n >= 8: numpy's sums are pairwise there)."""
    from bracing.arms import planar_arm_urdf

    path = tmp / "planar8r.urdf"
    path.write_text(planar_arm_urdf(masses=[0.5] * 8, lengths=[0.2] * 8, payload_kg=0.2,
                                    name="planar8r"))
    return _problem(f"fig4_{mode}", f'robot="{path}"', "duration_s=1")


#: name -> (problem builder, (contact, control) sets)
CASES: dict[str, tuple[Callable[[Path], Problem], tuple[Points, Points]]] = {
    "fig4_braced, 0.6 kg": (lambda _: _problem("fig4_braced", "payload_kg=0.6"), ((0,), (0,))),
    "fig4_free, 0.3 kg": (lambda _: _problem("fig4_free", "payload_kg=0.3"), ((), ())),
    "free, gravity compensation, saturation": (
        lambda _: _limits(_problem("fig4_free_gc", "payload_kg=0.3"), 3.0, 8.0), ((), ())),
    "braced, saturation, current loop": (
        lambda _: _limits(_problem("fig4_braced", "motor.current_loop_gain_V_per_A=5.0"),
                          4.0, 10.0), ((0,), (0,))),
    "braced, tilted surface, |n| = 2": (
        lambda _: _problem("fig4_braced", "braces.0.normal=[0,0.2,2]",
                           "braces.0.surface_offset_m=0.08"), ((0,), (0,))),
    "ur5, inertia-weighted, tilted table, turned circle": (
        lambda _: _problem("ur5_table_braced", "braces.0.normal=[0.05,0.02,1]",
                           "braces.0.surface_offset_m=0.3504", "target.u=[0.8,0.6,0]",
                           "target.v=[-0.6,0.8,0]"), ((0,), (0,))),
    "lifted point still braced": (lambda _: _problem("lift_off_fast_circle"), ((), (0,))),
    "estimator, online placement, payload ramp": (
        lambda _: _problem("pickup_online", "payload_schedule=[[0,0],[1,0],[3,1.0]]"),
        ((0,), (0,))),
    "estimator, seeking brace, noisy current sensors, the controller's friction": (
        lambda _: _problem("pickup_online", "braces.0.placement=seek",
                           "sensors.current_noise_A=0.3", "braces.0.controller_friction_K=0.2"),
        ((0,), (0,))),
    "estimator, lifted point still braced": (
        lambda _: dataclasses.replace(_problem("lift_off_fast_circle", "payload_kg=0.2"),
                                      estimator=True), ((), (0,))),
    "continuous joint": (lambda _: _continuous(_problem("fig4_braced")), ((0,), (0,))),
    "8 joints, braced": (lambda tmp: _eight_joints(tmp, "braced"), ((0,), (0,))),
    "8 joints, free": (lambda tmp: _eight_joints(tmp, "free"), ((), ())),
}


def _states(loop: ClosedLoop, count: int, seed: int) -> list[tuple[float, np.ndarray]]:
    pr, lay = loop.problem, loop.layout
    rng = np.random.default_rng(seed)
    t_end = float(pr.t_out[-1])
    out = []
    for _ in range(count):
        y = loop.initial_state()
        y[lay.theta] += rng.normal(scale=0.05, size=pr.n)
        y[lay.dtheta] = rng.normal(scale=0.4, size=pr.n)
        y[lay.i] = rng.normal(scale=3.0, size=pr.n)
        y[lay.energy] = rng.uniform(0.0, 10.0, size=pr.n)
        if pr.estimator:
            y[lay.p_hat] = rng.normal(scale=0.3, size=pr.n)
            y[lay.m_hat] = rng.uniform(0.0, 1.2)
        for k in lay.online:
            y[lay.b[k]] += [0.0, rng.uniform(-0.1, 0.1), 0.0]
        out.append((float(rng.uniform(0.0, t_end)), y))
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_the_fused_loop_gives_the_classes_numbers_bit_for_bit(case: str, tmp_path: Path) -> None:
    build, (contact, control) = CASES[case]
    pb = build(tmp_path)
    fused, classes = ClosedLoop(pb), ClosedLoop(pb, fused=False)
    assert fused.plan(contact, control).point is not None       # the fused loop runs ...
    assert classes.plan(contact, control).point is None         # ... and is compared
    checked = 0
    for t, y in _states(fused, 40, seed=sum(map(ord, case))):
        for loop in (fused, classes):                            # the payload of t's segment
            loop.segment = next(s for s in pb.segments() if s[0] <= t <= s[1])
        try:
            out_c, fn_c, v_c = classes.derivative(t, y, contact, control)
        except PainleveStop:
            with pytest.raises(PainleveStop):
                fused.derivative(t, y, contact, control)
            continue
        out_f, fn_f, v_f = fused.derivative(t, y, contact, control)
        assert np.array_equal(out_f, out_c), np.flatnonzero(out_f != out_c)
        assert np.array_equal(fn_f, fn_c) and np.array_equal(v_f, v_c)
        fn_s, v_s, hand_s, r_s = fused.outputs(t, y, contact, control)   # a sample's outputs
        fn_r, v_r, hand_r, r_r = classes.outputs(t, y, contact, control)
        assert np.array_equal(fn_s, fn_r) and np.array_equal(fn_s, fn_c)
        assert np.array_equal(v_s, v_r) and np.array_equal(v_s, v_c)
        assert np.array_equal(hand_s, hand_r)
        assert (r_s is None) == (r_r is None) and (r_s is None or np.array_equal(r_s, r_r))
        checked += 1
    assert checked >= 30


RUNS = {
    "lift-off, flights and touch-downs": ("lift_off_fast_circle", "duration_s=4"),
    "estimator, online placement, payload ramp": (
        "pickup_online", "payload_schedule=[[0,0],[0.5,0],[1.0,1.0]]", "duration_s=2"),
}


@pytest.mark.parametrize("case", list(RUNS))
def test_whole_runs_are_the_same_bit_for_bit(case: str) -> None:
    pb = _problem(*RUNS[case])
    fused, classes = engine.run(pb), engine.run(pb, fused=False)
    assert (fused.steps, fused.rejected, fused.evaluations) == (
        classes.steps, classes.rejected, classes.evaluations)
    assert fused.events == classes.events and fused.stop_reason == classes.stop_reason
    for f in dataclasses.fields(fused):
        a, b = getattr(fused, f.name), getattr(classes, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b, equal_nan=True), f.name
    if case.startswith("lift-off"):
        assert {e["type"] for e in fused.events} >= {"lift_off", "touch_down"}
    else:
        assert np.isfinite(fused.payload_est_kg).all() and fused.brace_target[-1, 0, 1] > 0.45


def test_numpy_sums_of_fewer_than_8_terms_are_left_to_right() -> None:
    """The fused loop adds the joint-wise loss terms as Python floats, left to right, for
    n < 8 (and with numpy from 8 terms on, where numpy's sum is pairwise)."""
    rng = np.random.default_rng(0)
    for n in range(1, 8):
        x = rng.normal(size=(500, n)) * 10.0 ** rng.uniform(-8, 8, size=(500, n))
        assert all(row.sum() == sum(row.tolist()) for row in x), n
    x = rng.normal(size=(500, 9)) * 10.0 ** rng.uniform(-8, 8, size=(500, 9))
    assert not all(row.sum() == sum(row.tolist()) for row in x)   # a different order at 9


def test_the_placement_map_is_np_interp_per_coordinate() -> None:
    rng = np.random.default_rng(1)
    m = np.sort(rng.uniform(0.0, 2.0, 6))
    targets = rng.normal(size=(6, 3))
    pm = PlacementMap(m, targets)
    for x in [*rng.uniform(-1.0, 3.0, 300), *m, np.nan]:
        expected = [np.interp(x, m, targets[:, c]) for c in range(3)]
        assert np.array_equal(pm.target(float(x)), expected, equal_nan=True), x


def _textbook_dopri5(f: Callable[[float, np.ndarray], np.ndarray], y0: np.ndarray,
                     t_out: np.ndarray, rtol: float, atol: float, max_step: float,
                     on_step: Callable[[float, np.ndarray], np.ndarray | None]
                     ) -> tuple[list[np.ndarray], int, int]:
    """Dormand-Prince 5(4) as first written (the tableau by matmul, the RMS norm by np.mean,
    a copied first-same-as-last stage): the samples, accepted and rejected steps."""
    from bracing.integrate import _A, _C, _D, _E

    t, t_final, y = float(t_out[0]), float(t_out[-1]), np.array(y0, dtype=float)
    samples, steps, rejected = [y.copy()], 0, 0
    k1 = f(t, y)
    h = min(max_step, 1e-3 * max(t_final - t, 1e-3))
    K = np.empty((7, y.size))
    nxt, eps = 1, 1e-12 * max(1.0, abs(t_final))
    while t < t_final - eps:
        last = h >= t_final - t - eps
        h_try = t_final - t if last else h
        K[0] = k1
        for s in range(1, 7):
            K[s] = f(t + _C[s] * h_try, y + h_try * (_A[s, :s] @ K[:s]))
        y_new = y + h_try * (_A[6, :6] @ K[:6])
        scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        err = float(np.sqrt(np.mean((h_try * (_E @ K) / scale) ** 2)))
        if err <= 1.0:
            t_new = t_final if last else t + h_try
            ydiff = y_new - y
            bspl = h_try * K[0] - ydiff
            r4 = ydiff - h_try * K[6] - bspl
            r5 = h_try * (_D @ K)
            while nxt < len(t_out) and t_out[nxt] <= t_new + eps:
                th = (float(t_out[nxt]) - t) / h_try
                th1 = 1.0 - th
                samples.append(y + th * (ydiff + th1 * (bspl + th * (r4 + th1 * r5))))
                nxt += 1
            t, y, k1 = t_new, y_new, K[6].copy()
            steps += 1
            replaced = on_step(t, y)
            if replaced is not None:
                y = replaced
                k1 = f(t, y)
            h = h_try * min(5.0, max(0.2, 0.9 * err ** -0.2 if err > 1e-10 else 5.0))
        else:
            rejected += 1
            h = h_try * max(0.2, 0.9 * err ** -0.2)
        h = min(h, max_step)
    return samples, steps, rejected


def test_dopri5_takes_the_textbook_steps_bit_for_bit() -> None:
    """A forced pendulum with friction and a velocity kick at every 40th step (a replaced
    state): the same accepted and rejected steps and the same dense-output samples."""
    from bracing.integrate import IntegratorStats, dopri5

    def f(t: float, y: np.ndarray) -> np.ndarray:
        return np.array([y[1], -9.81 * np.sin(y[0]) - 0.3 * y[1] + 2.0 * np.cos(1.7 * t),
                         y[1] ** 2])

    def kick(count: list[int]) -> Callable[[float, np.ndarray], np.ndarray | None]:
        def on_step(t: float, y: np.ndarray) -> np.ndarray | None:
            count[0] += 1
            return y * np.array([1.0, -0.5, 1.0]) if count[0] % 40 == 0 else None
        return on_step

    t_out = np.linspace(0.0, 12.0, 601)
    y0 = np.array([1.2, 0.0, 0.0])
    ref, steps, rejected = _textbook_dopri5(f, y0, t_out, 1e-7, 1e-9, 0.05, kick([0]))
    got: list[np.ndarray] = []
    stats = IntegratorStats()
    dopri5(f, y0, t_out, rtol=1e-7, atol=1e-9, max_step=0.05, stats=stats,
           on_sample=lambda k, t, y: got.append(y.copy()), on_step=kick([0]))
    assert (stats.steps, stats.rejected) == (steps, rejected) and rejected > 0
    assert len(got) == len(ref) == len(t_out)
    assert all(np.array_equal(a, b) for a, b in zip(got, ref, strict=True))
