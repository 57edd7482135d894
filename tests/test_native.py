"""The native core (bracing.engines.native) against independent routes.

- Single right-hand sides at random states against the Python engine (``ClosedLoop.derivative``:
  numpy on Pinocchio's Python API, the payload inside the model's inertia, not a point mass), on
  arms where the drift of Eq. 12 is not zero (random states, the UR5, two braces).
- The new features (gravity-compensated free law, saturation, estimator, online placement,
  payload schedule, continuous joints) also against small numpy checks built here.
- Whole runs against the Python engine (our DP5 at rtol 1e-6, whose error against a DOP853
  1e-11 reference is 1e-8 rad in q and 1.2e-9 in E): every case of issue 8.
- The plastic impact against the closed form and a QP; the power balance over a lift-off run;
  E(T) against a quadrature of v i from the samples; the normal-force work where Baumgarte acts.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import simpson
from scipy.optimize import minimize

from bracing.engines import native, probes
from bracing.errors import InvalidParameter
from bracing.problem import Problem, Samples
from bracing.result import SimulationResult
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ROUND = {"fig4_braced": 30.0}

# the case of issue 8 that really stops with Painlevé: case A, y_d2 = 0.2 m, 1.0 kg
PAINLEVE = ("fig16_base", "braces.0.initial_m=[0.2,0.0]", "braces.0.target_m=[0.2,0.0]",
            "target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]", "payload_kg=1.0")
CURRENT_LOOP = "motor.current_loop_gain_V_per_A=20"
NORMAL2 = ("fig4_braced", "braces.0.normal=[0,0,2]", "numerics.baumgarte_alpha=10",
           "numerics.baumgarte_beta=35")


def _build(name: str, *sets: str) -> tuple[Simulation, Problem]:
    sim = Simulation(load_scenario(name, list(sets)))
    return sim, sim.problem()


def _python(sim: Simulation) -> SimulationResult:
    """The reference: the same scenario on the Python engine."""
    return sim.run(engine="python")


@pytest.fixture(scope="module")
def braced_python() -> SimulationResult:
    return _python(Simulation(load_scenario("fig4_braced")))


@pytest.fixture(scope="module")
def free_python() -> SimulationResult:
    return _python(Simulation(load_scenario("fig4_free")))


# ------------------------------------------------------------------------------ fallback
def test_unavailable_when_the_module_cannot_be_imported(monkeypatch: pytest.MonkeyPatch) -> None:
    _, pb = _build("fig4_free", "duration_s=0.1")
    monkeypatch.setitem(sys.modules, "bracing._native", None)   # import raises ImportError
    native._module.cache_clear()
    try:
        assert not native.available()
        assert "not built" in native.unavailable_reason()
        with pytest.raises(InvalidParameter, match="engine 'native'"):
            native.run(pb)
    finally:
        monkeypatch.undo()
        native._module.cache_clear()
    assert native.available()


def test_bad_arrays_get_a_one_line_error_naming_the_field() -> None:
    _, pb = _build("fig4_braced", "duration_s=0.1")
    with pytest.raises(InvalidParameter, match=r"^problem\.normals: shape \(2, 3\), expected "
                                               r"\(1, 3\)$"):
        native.run(dataclasses.replace(pb, normals=np.zeros((2, 3))))
    with pytest.raises(InvalidParameter, match=r"^problem\.D: shape \(3,\), expected \(4,\)$"):
        native.run(dataclasses.replace(pb, D=np.ones(3)))
    with pytest.raises(InvalidParameter, match=r"^problem\.hand_fid: frame id 999 "):
        native.run(dataclasses.replace(pb, hand_fid=999))
    with pytest.raises(InvalidParameter, match=r"^engine 'native': unknown options"):
        native.run(pb, order=5)


# ------------------------------------------------------------------ the binding's table
def test_the_binding_reads_every_problem_field_and_no_other_key() -> None:
    """src/module.cpp reads the Problem by one table: one row per dataclass field (no field
    unread, no row for a key the dataclass lacks), each row's key required by the parse and
    every other key refused, with one line naming it."""
    read = [name for name, _ in native.problem_fields()]
    declared = [f.name for f in dataclasses.fields(Problem)]
    assert len(read) == len(set(read))
    assert sorted(set(declared) - set(read)) == [], "fields the binding does not read"
    assert sorted(set(read) - set(declared)) == [], "keys the Problem does not have"
    _, pb = _build("fig4_braced", "duration_s=0.1")
    full = pb.to_native()
    run = native._native().run
    for name in read:                          # the parse needs every row of the table ...
        d = dict(full)
        del d[name]
        with pytest.raises(ValueError, match=rf"^problem\.{name}: missing$"):
            run(d)
    with pytest.raises(ValueError, match=r"^problem\.brace_width_m: not a field of "
                                         r"bracing\.problem\.Problem$"):
        run({**full, "brace_width_m": 0.01})   # ... and takes nothing else


@pytest.mark.parametrize("name", ["fig4_braced", "fig4_free", "planar6r_two_braces",
                                  "pickup_online", "ur5_table_braced"])
def test_the_binding_shape_rules_hold_for_real_problems(name: str) -> None:
    """Each row's shape rule (n, p, k, m, w, N, 3, 2, 4) is the shape Problem.to_native()
    gives, with the sizes of the module docstring of bracing.problem."""
    _, pb = _build(name, "duration_s=0.1")
    sizes = {"n": pb.n, "p": pb.p, "k": len(pb.payload_schedule_t_s),
             "m": len(pb.placement_payload_kg), "w": len(pb.target_t_s), "N": len(pb.t_out),
             "3": 3, "2": 2, "4": 4}
    d = pb.to_native()
    for key, rule in native.problem_fields():
        value = d[key]
        shape = value.shape if isinstance(value, np.ndarray) else ()
        assert shape == tuple(sizes[r] for r in rule), key


# ------------------------------------------------------------- single right-hand sides
def _random_states(sim: Simulation, pb: Problem, count: int, seed: int
                   ) -> list[tuple[float, np.ndarray]]:
    rng = np.random.default_rng(seed)
    n = pb.n
    ny = probes.state_size(pb)[1]
    out = []
    for _ in range(count):
        y = np.zeros(ny)
        y[:n] = pb.theta0 + rng.normal(scale=0.2, size=n)
        y[n:2 * n] = rng.normal(scale=0.5, size=n)
        y[2 * n:3 * n] = rng.normal(scale=2.0, size=n)
        out.append((float(rng.uniform(0.0, 10.0)), y))
    return out


RHS_CASES = {
    "fig4_braced payload 0.6": (("fig4_braced", "payload_kg=0.6"), None),
    "fig4_free payload 0.3": (("fig4_free", "payload_kg=0.3"), None),
    "normal [0,0,2], alpha != beta": (NORMAL2, None),
    "planar6r_two_braces": (("planar6r_two_braces",), None),
    "planar6r, brace 1 lifted, still braced": (("planar6r_two_braces",), ((0,), (0, 1))),
    "ur5_table_braced (inertia-weighted)": (("ur5_table_braced",), None),
    "current loop, saturated": (("fig4_braced", "motor.current_loop_gain_V_per_A=20",
                                 "limits=\"saturate\"", "motor.voltage_limit_V=12"), None),
    "pickup_online (estimator, online brace, current loop)": (("pickup_online",), None),
    "seek, noisy current sensors, the controller's friction (estimator, current loop)": (
        ("pickup_online", "braces.0.placement=seek", "sensors.current_noise_A=0.3",
         "braces.0.controller_friction_K=0.2"), None),
    "seek_case_a (estimator, Eq. 25), noise, another controller friction": (
        ("seek_case_a", "sensors.current_noise_A=0.2", "braces.0.controller_friction_K=0.3"),
        None),
}


@pytest.mark.parametrize("case", list(RHS_CASES))
def test_rhs_equals_the_python_engines_at_random_states(case: str) -> None:
    """dq, ddq, di/dt, the power terms, f_n and v at random states equal the Python engine's
    (a different arithmetic: numpy, Pinocchio's Python API, computeAllTerms + computeMinverse,
    the payload in the model's inertia) to ~1e-12."""
    args, sets = RHS_CASES[case]
    sim, pb = _build(*args)
    all_points = tuple(range(pb.p)) if sim.braced else ()
    contact, control = sets if sets is not None else (all_points, all_points)
    loop = sim.closed_loop()
    checked = 0
    for t, y in _random_states(sim, pb, 6, seed=len(case)):
        try:
            out, fn_ref, v_ref = loop.derivative(t, y, contact, control)
        except Exception as exc:   # the reference stops at Painlevé states; skip those
            if "Painlev" not in str(exc):
                raise
            continue
        got = probes.rhs(pb, t, y, contact, control)
        f = got["f"]
        scale = np.abs(out).max()
        assert f.shape == out.shape and np.abs(f - out).max() <= 1e-11 * scale, case
        assert np.abs(got["v"] - v_ref).max() <= 1e-11 * (1.0 + np.abs(v_ref).max())
        fn = got["fn"][list(contact)]
        assert np.abs(fn - fn_ref).max() <= 1e-11 * (1.0 + np.abs(fn_ref).max()) if len(
            contact) else fn.size == 0
        checked += 1
    assert checked >= 4


def _with_payload(model: pin.Model, fid: int, mass: float) -> pin.Model:
    """The model with a point mass [kg] at frame fid added to its parent joint's inertia."""
    m = model.copy()
    fr = m.frames[fid]
    m.inertias[fr.parentJoint] = m.inertias[fr.parentJoint] + fr.placement.act(
        pin.Inertia(mass, np.zeros(3), np.zeros((3, 3))))
    return m


def test_free_law_gravity_compensation_and_saturation() -> None:
    """Eq. 31 + g(q): v grows by K_v g(q) of the payload-carrying arm (Pinocchio with the point
    mass in the model, not the engine's formula); saturation clips tau, then v."""
    _, pb = _build("fig4_free", "payload_kg=0.5")
    y = _random_states(None, pb, 1, seed=3)[0][1]   # type: ignore[arg-type]
    base = probes.rhs(pb, 1.0, y, (), ())
    comp = probes.rhs(dataclasses.replace(pb, free_gravity_compensation=True), 1.0, y, (), ())
    model = _with_payload(pb.model, pb.payload_fid, 0.5)
    g = pin.computeGeneralizedGravity(model, model.createData(), pb.q_of(y[:pb.n]))
    assert np.abs(comp["v"] - base["v"] - pb.Kv * g).max() < 1e-11 * np.abs(g).max()
    tau = comp["v"] / pb.Kv
    limits = dict(effort_limit_Nm=np.abs(tau) * np.array([0.5, 2.0, 0.5, 2.0]),
                  voltage_limit_V=np.abs(comp["v"]) * np.array([2.0, 0.5, 0.25, 2.0]))
    sat = probes.rhs(dataclasses.replace(pb, free_gravity_compensation=True, saturate=True,
                                         **limits), 1.0, y, (), ())
    expected = np.clip(pb.Kv * np.clip(tau, -limits["effort_limit_Nm"],
                                       limits["effort_limit_Nm"]),
                       -limits["voltage_limit_V"], limits["voltage_limit_V"])
    assert np.abs(sat["v"] - expected).max() < 1e-12 * np.abs(expected).max()
    assert not np.allclose(sat["v"], comp["v"])


def test_estimator_rates_and_the_controllers_payload() -> None:
    """The momentum observer of problem.py, checked with Pinocchio's own M, C, g and frame
    Jacobians; with m_hat equal to the plant's payload the controller's voltage is the
    no-estimator one, with another m_hat it differs."""
    _, pb = _build("fig4_braced", "payload_kg=0.4")
    pb = dataclasses.replace(pb, estimator=True, observer_gain_per_s=15.0,
                             estimate_time_constant_s=0.3, estimate_max_kg=2.0)
    n = pb.n
    nd, ny = probes.state_size(pb)
    assert nd == 4 * n + 1
    rng = np.random.default_rng(7)
    y = np.zeros(ny)
    y[:n] = pb.theta0 + rng.normal(scale=0.1, size=n)
    y[n:2 * n] = rng.normal(scale=0.5, size=n)
    y[2 * n:3 * n] = rng.normal(scale=2.0, size=n)
    y[3 * n:4 * n] = rng.normal(scale=0.3, size=n)   # p_hat
    y[4 * n] = 0.4                                    # m_hat = the plant's payload
    got = probes.rhs(pb, 2.0, y, (0,), (0,))
    q, dq, cur, p_hat = pb.q_of(y[:n]), y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n]
    model, data = pb.model, pb.model.createData()
    M0 = pin.crba(model, data, q)
    C0 = pin.computeCoriolisMatrix(model, data, q, dq)
    g0 = pin.computeGeneralizedGravity(model, data, q)
    JP = pin.computeFrameJacobian(model, data, q, pb.payload_fid, LWA)[:3]
    Jb = pin.computeFrameJacobian(model, data, q, int(pb.brace_fids[0]), LWA)[:3]
    nrm = pb.normals[0]
    P = 1.0 / np.linalg.norm(nrm)
    u = nrm * P
    rdot = Jb @ dq
    vt = rdot - (u @ rdot) * u
    s = vt / np.sqrt(vt @ vt + pb.slip_width_mps**2)
    tau_c = (Jb.T @ nrm * P - Jb.T @ s * pb.friction_K[0]) * got["fn"][0]
    r = pb.observer_gain_per_s * (M0 @ dq - p_hat)
    dp_hat = pb.Km * cur + tau_c - pb.D * dq + C0.T @ dq - g0 + r
    phi = -JP.T @ model.gravity.linear
    m_raw = -(phi @ r) / (phi @ phi + 1e-12)
    lo = 0.5 * (m_raw + np.hypot(m_raw, 0.01))                # the smooth clip of problem.py
    dm_hat = (2.0 - 0.5 * ((2.0 - lo) + np.hypot(2.0 - lo, 0.01)) - 0.4) / 0.3
    f = got["f"]
    assert np.abs(f[3 * n:4 * n] - dp_hat).max() < 1e-10 * np.abs(dp_hat).max()
    assert abs(f[4 * n] - dm_hat) < 1e-10 * (1.0 + abs(dm_hat))
    plain = probes.rhs(dataclasses.replace(pb, estimator=False), 2.0,
                       np.r_[y[:3 * n], y[4 * n + 1:]], (0,), (0,))
    assert np.abs(got["v"] - plain["v"]).max() < 1e-12 * np.abs(plain["v"]).max()
    assert np.abs(got["f"][:3 * n] - plain["f"][:3 * n]).max() < 1e-12 * np.abs(plain["f"]).max()
    y[4 * n] = 1.0
    other = probes.rhs(pb, 2.0, y, (0,), (0,))
    assert np.abs(other["v"] - plain["v"]).max() > 1e-3
    assert np.array_equal(other["f"][n:2 * n], got["f"][n:2 * n])   # the plant does not change


def test_online_placement_rate() -> None:
    """b_k follows T(m) (linear in the payload grid, clamped) at rate u min(1, v_max / |u|)."""
    _, pb = _build("fig4_braced", "payload_kg=0.5")
    grid = np.array([0.0, 0.4, 1.0])
    targets = pb.brace_target_m[0] + np.array([[0.0, 0.0, 0.0], [0.0, -0.1, 0.0],
                                               [0.0, -0.3, 0.0]])
    pb = dataclasses.replace(pb, online=np.array([True]), placement_payload_kg=grid,
                             placement_target_m=targets[None], placement_time_constant_s=0.5,
                             placement_speed_mps=0.05)
    n = pb.n
    nd, ny = probes.state_size(pb)
    assert nd == 3 * n + 3
    for b_off, expect_clipped in ((np.array([0.0, 0.05, 0.0]), True),
                                  (np.array([0.0, -0.12, 0.0]), False)):
        y = np.zeros(ny)
        y[:n] = pb.theta0
        b = pb.brace_target_m[0] + b_off
        y[3 * n:3 * n + 3] = b
        got = probes.rhs(pb, 1.0, y, (0,), (0,))
        T = targets[1] + (0.5 - 0.4) / (1.0 - 0.4) * (targets[2] - targets[1])
        u = (T - b) / 0.5
        bdot = u * min(1.0, 0.05 / np.linalg.norm(u))
        assert np.abs(got["f"][3 * n:3 * n + 3] - bdot).max() < 1e-15
        assert (np.linalg.norm(u) > 0.05) == expect_clipped


def test_payload_schedule() -> None:
    """m(t) of problem.py (linear, a step, constant outside) in the right-hand side and in a run's
    samples; the plant uses it (M of the schedule's payload)."""
    _, pb = _build("fig4_braced", "duration_s=3", "payload_kg=0.0")
    pb = dataclasses.replace(pb, payload_schedule_t_s=np.array([0.5, 1.5, 1.5, 2.5]),
                             payload_schedule_kg=np.array([0.0, 0.8, 0.2, 0.6]))
    y = np.zeros(probes.state_size(pb)[1])
    y[:pb.n] = pb.theta0
    for t in (0.0, 0.5, 1.0, 1.49, 1.5, 2.0, 2.7):
        assert probes.rhs(pb, t, y, (0,), (0,))["m_plant"] == pytest.approx(pb.payload_at(t),
                                                                              abs=1e-14)
    s = native.run(pb)
    assert s.stop_reason is None
    expected = np.array([pb.payload_at(t) for t in s.t])
    off = ~np.isin(s.t, [1.5])      # at the step the sample belongs to the segment before it
    assert np.abs(s.payload_kg[off] - expected[off]).max() < 1e-12
    assert np.all(np.isnan(s.payload_est_kg))


def test_continuous_joint_gives_the_same_dynamics() -> None:
    """A continuous joint (q = cos, sin of theta in Pinocchio) is the same arm as a revolute one:
    the right-hand side at the same theta is the same."""
    from bracing.arms import planar_arm_urdf

    sim, pb = _build("fig4_braced")
    xml = planar_arm_urdf(payload_kg=0.0)
    cont_xml = xml.replace('name="joint1" type="revolute"', 'name="joint1" type="continuous"', 1)
    assert cont_xml != xml

    def problem(text: str, unbounded: bool) -> Problem:
        model = pin.buildModelFromXML(text)
        model.armature = pb.model.armature.copy()
        fid = {f.name: k for k, f in enumerate(model.frames)}
        name = [f.name for f in pb.model.frames]
        idx = np.array([model.joints[k].idx_q for k in range(1, model.njoints)])
        return dataclasses.replace(
            pb, model=model, joint_q_index=idx,
            joint_unbounded=np.array([unbounded] + [False] * (pb.n - 1)),
            hand_fid=fid[name[pb.hand_fid]], payload_fid=fid[name[pb.payload_fid]],
            brace_fids=np.array([fid[name[int(k)]] for k in pb.brace_fids]))

    cont, ref = problem(cont_xml, True), problem(xml, False)
    assert cont.model.nq == pb.n + 1 and ref.model.nq == pb.n
    for t, y in _random_states(sim, pb, 3, seed=11):
        a = probes.rhs(cont, t, y, (0,), (0,))["f"]
        b = probes.rhs(ref, t, y, (0,), (0,))["f"]
        assert np.abs(a - b).max() < 1e-11 * np.abs(b).max()


# ------------------------------------------------------------------------------ whole runs
#: tolerances of the run comparisons, relative to each quantity's largest magnitude; measured
#: native - python (rtol 1e-6 both) on these runs: q 1e-8, dq 7e-7, i 2e-6, v 5e-6, f_n 3e-7,
#: energies 1e-8 (the native samples are cubic Hermite between its steps, DP5's are 4th-order
#: dense output: that sets the v and i differences)
REL = {"theta": 1e-6, "dtheta": 1e-5, "i": 1e-5, "v": 3e-5, "fn": 3e-5, "hand": 1e-6,
       "energy_in": 1e-6, "losses": 1e-6}


def _compare(s: Samples, r: SimulationResult, upto: int | None = None,
             rel: dict[str, float] | None = None, loss_rel: float = 1e-6) -> None:
    assert len(s.t) == len(r.t)
    N = len(s.t) if upto is None else upto
    pairs = {"theta": r.q, "dtheta": r.dq, "i": r.i, "v": r.v, "fn": r.fn, "hand": r.hand,
             "energy_in": r.energy_in, "losses": r.losses}
    for name, ref in pairs.items():
        got = getattr(s, name)
        assert got.shape == ref.shape, name
        if ref.size == 0:
            continue
        err = np.abs(got[:N] - ref[:N]).max()
        scale = np.abs(ref[:N]).max()
        tol = {**REL, **(rel or {})}[name]
        assert err <= tol * scale, f"{name}: {err:.3e} > {tol:.0e} * {scale:.3e}"
    # E(T) and every energy term at the end, to 1e-6 relative (issue 8)
    for k in range(r.losses.shape[1] - 1):      # the normal-force work is ~1e-11 J in both
        assert s.losses[N - 1, k] == pytest.approx(r.losses[N - 1, k], rel=loss_rel, abs=1e-9)
    assert s.energy_in[N - 1].sum() == pytest.approx(r.energy_in[N - 1].sum(), rel=1e-6)
    if not np.all(np.isnan(s.constraint)):
        assert np.nanmax(np.abs(s.constraint)) <= 1e-9      # residual of Eq. 2 [m]


def test_fig4_braced_run(braced_python: SimulationResult) -> None:
    braced_run = braced_python
    _, pb = _build("fig4_braced")
    s = native.run(pb)
    assert s.stop_reason is None and s.engine == "native" and s.t[-1] == 30.0
    print(f"\nfig4_braced native: {s.steps} steps, {s.rejected} rejected, {s.evaluations} "
          f"evaluations, {s.jacobians} Jacobians, {s.wall_time_s * 1e3:.1f} ms")
    _compare(s, braced_run)
    assert np.array_equal(s.hand_d, braced_run.hand_d) or np.abs(
        s.hand_d - braced_run.hand_d).max() < 1e-14
    assert np.abs(s.brace - braced_run.brace).max() < 1e-6
    # E(T) of Eq. 30 against Simpson's rule on the sampled v i: the 10 ms samples miss the
    # first milliseconds' transient (4e-6 of E, the same for today's samples)
    simpson_E = simpson(np.sum(s.v * s.i, axis=1), x=s.t)
    assert s.energy_in[-1].sum() == pytest.approx(simpson_E, rel=2e-5)
    assert simpson_E == pytest.approx(simpson(np.sum(braced_run.v * braced_run.i, axis=1),
                                              x=braced_run.t), rel=1e-7)


def test_fig4_free_run(free_python: SimulationResult) -> None:
    free_run = free_python
    _, pb = _build("fig4_free")
    s = native.run(pb)
    assert s.stop_reason is None and s.fn.shape == (len(s.t), 0)
    _compare(s, free_run)
    assert np.all(np.isnan(s.constraint))


@pytest.mark.parametrize("args", [
    (*NORMAL2, "duration_s=10"),
    ("planar6r_two_braces", "duration_s=10"),
    ("ur5_table_braced", "duration_s=10"),
    ("pickup_online", "duration_s=15"),
], ids=["normal [0,0,2] alpha 10 beta 35", "planar6r_two_braces", "ur5_table_braced",
        "pickup_online"])
def test_runs_equal_the_python_engines(args: tuple[str, ...]) -> None:
    sim, pb = _build(*args)
    s = native.run(pb)
    r = _python(sim)
    assert s.stop_reason is None and r.stop_reason is None
    # pickup_online: the observer (K_O = 50 1/s) and the current loop (L / (R + K_i) = 5 ms)
    # make the rates faster, and the brace target's speed limit puts a kink in them while the
    # elbow slides (10.5-11 s): measured dq 3.2e-5, i 3.6e-5, a joint's E_j 6.2e-6 of their
    # scales; E(T) 2.3e-7. Its v differs by 0.04 V at 10.69 s (as before its 48 V supply, when
    # the scale of v was the 862 V of its start, 1e-4 of it 0.086 V): 8.6e-4 of today's 48 V;
    # the clip at 48 V in the first 0.13 s puts kinks in v that the native samples interpolate
    # across (cubic Hermite between step ends): v 1.2e-3, f_n 4.1e-5 there (3.3e-6 after 0.2 s),
    # and the viscous loss of that start (8.99 J at the end) 1.02e-6
    pickup = args[0] == "pickup_online"
    _compare(s, r, rel={"dtheta": 5e-5, "i": 1e-4, "v": 2e-3, "fn": 1e-4, "energy_in": 1e-5}
             if pickup else None, loss_rel=2e-6 if pickup else 1e-6)
    if args[0] == "pickup_online":
        late = s.t > 0.2
        assert np.abs(s.fn[late] - r.fn[late]).max() <= 3e-5 * np.abs(r.fn).max()
    if pb.estimator:
        assert np.abs(s.payload_est_kg - r.payload_est_kg).max() < 1e-5


def test_lift_off_continue_has_the_same_events() -> None:
    sim, pb = _build("lift_off_fast_circle", "lift_off=continue")
    s = native.run(pb)
    r = _python(sim)
    r.events = [e for e in r.events if "brace" in e]   # the contact events (no limit events)
    assert len(r.events) >= 10
    assert [(e["type"], e["brace"]) for e in s.events] == [(e["type"], e["brace"])
                                                           for e in r.events]
    assert max(abs(a["t_s"] - b["t_s"]) for a, b in zip(s.events, r.events, strict=True)) < 1e-6
    _compare(s, r)


def test_lift_off_stop() -> None:
    sim, pb = _build("lift_off_fast_circle", "lift_off=stop", "duration_s=3")
    s = native.run(pb)
    r = _python(sim)
    assert s.stop_reason == r.stop_reason == "lift_off"
    assert s.stop_message == r.stop_message
    assert len(s.t) == len(r.t)


def test_painleve_stop() -> None:
    """The sweep point of issue 8 (case A, y_d2 = 0.2 m, 1.0 kg) stops with Painlevé in both, at
    the same sample, with the message of problem.py."""
    sim, pb = _build(*PAINLEVE)
    s = native.run(pb)
    r = _python(sim)
    assert s.stop_reason == r.stop_reason == "painleve"
    assert s.t[-1] == r.t[-1] and 20.0 < s.t[-1] < 30.0
    head, tail = s.stop_message.split(" fell to ")
    assert head == "Painlevé: A of Eq. 19"
    assert tail.endswith("friction would make the brace force grow without bound "
                         f"(stopped at t = {s.t[-1]:.2f} s)")
    assert s.stop_message.split("(M_c P")[1] == r.stop_message.split("(M_c P")[1]
    # f_n grows without bound towards the stop; compare up to 1 s before it
    _compare(s, r, upto=len(s.t) - round(1.0 / (s.t[1] - s.t[0])))


@pytest.mark.parametrize("stiff", ["numerics.slip_width_mps=1e-12", "motor.Kv=1e12"])
def test_absurdly_stiff_inputs_end_at_the_work_bound(stiff: str) -> None:
    """More than problem.step_budget steps (accepted + rejected) end the run as diverged, with
    the Python engine's message (its steps were unbounded before: 9.4 million in 276 s for the
    first input)."""
    from bracing.problem import step_budget

    _, pb = _build("fig4_braced", "duration_s=0.1", stiff)
    s = native.run(pb)
    budget = step_budget(0.1)
    assert s.stop_reason == "diverged"
    assert s.stop_message.startswith(f"diverged: more than {budget} steps by t = ")
    assert "(the inputs make the run too stiff) (stopped at t = 0.00 s)" in s.stop_message
    assert budget < s.steps + s.rejected <= budget + 1


# ---------------------------------------------------------------- impact, power balance
def test_plastic_impact_minimises_the_kinetic_energy_distance() -> None:
    """After the impact the approach speeds are 0 and the velocity is the one closest to the one
    before in the M + J_m metric (the QP of Gauss's principle, solved by SLSQP, and its closed
    form), with M from Pinocchio with the payload inside the model."""
    _, pb = _build("planar6r_two_braces", "payload_kg=0.3")
    n = pb.n
    model = _with_payload(pb.model, pb.payload_fid, 0.3)
    data = model.createData()
    rng = np.random.default_rng(5)
    y = np.zeros(probes.state_size(pb)[1])
    y[:n] = pb.theta0 + rng.normal(scale=0.05, size=n)
    q = pb.q_of(y[:n])
    Cq = np.array([pb.normals[k] @ pin.computeFrameJacobian(model, data, q, int(fid), LWA)[:3]
                   for k, fid in enumerate(pb.brace_fids)])
    # both points approach their surfaces
    dq = -np.linalg.pinv(Cq) @ np.array([0.3, 0.2]) + (np.eye(n) - np.linalg.pinv(Cq) @ Cq) @ \
        rng.normal(size=n)
    y[n:2 * n] = dq
    assert np.all(Cq @ dq < 0)
    after = probes.impact(pb, 1.0, y, (0, 1))[n:2 * n]
    M = pin.crba(model, data, q)
    assert np.abs(Cq @ after).max() < 1e-12
    Minv_CqT = np.linalg.solve(M, Cq.T)
    closed = dq - Minv_CqT @ np.linalg.solve(Cq @ Minv_CqT, Cq @ dq)
    assert np.abs(after - closed).max() < 1e-12 * np.abs(dq).max()
    qp = minimize(lambda w: 0.5 * (w - dq) @ M @ (w - dq), dq, jac=lambda w: M @ (w - dq),
                  constraints=[{"type": "ineq", "fun": lambda w: Cq @ w, "jac": lambda w: Cq}],
                  method="SLSQP", options={"ftol": 1e-15, "maxiter": 200})
    assert qp.success
    assert np.abs(after - qp.x).max() < 1e-6
    # one point separating: its normal speed stays, the other's approach speed goes to 0
    y2 = y.copy()
    y2[n:2 * n] = -np.linalg.pinv(Cq) @ np.array([0.3, -0.2])
    after2 = probes.impact(pb, 1.0, y2, (0, 1))[n:2 * n]
    assert Cq[0] @ after2 == pytest.approx(0.0, abs=1e-12)
    assert Cq[1] @ after2 == pytest.approx(0.2, rel=1e-10)


def _stored_energy(pb: Problem, s: Samples) -> np.ndarray:
    """Kinetic (M + J_m) + potential + magnetic energy [J] along the samples (Pinocchio, payload
    mass in the model)."""
    model = _with_payload(pb.model, pb.payload_fid, float(pb.payload_schedule_kg[0]))
    data = model.createData()
    out = []
    for th, dth, cur in zip(s.theta, s.dtheta, s.i, strict=True):
        q = pb.q_of(th)
        out.append(0.5 * dth @ pin.crba(model, data, q) @ dth
                   + pin.computePotentialEnergy(model, data, q) + 0.5 * np.sum(pb.L * cur**2))
    return np.array(out)


def test_power_balance_over_a_lift_off_run() -> None:
    """E_in = R i^2 + viscous + friction - normal work + stored energy, sample by sample, over a
    run with flights; it jumps only at the touch-downs, by the kinetic energy the plastic impact
    takes (>= 0)."""
    _, pb = _build("lift_off_fast_circle", "lift_off=continue", "duration_s=6")
    s = native.run(pb)
    assert s.stop_reason is None and len(s.events) >= 6
    stored = _stored_energy(pb, s)
    e_in = s.energy_in.sum(axis=1)
    resistive, viscous, friction, normal = s.losses.T
    residual = e_in - (resistive + viscous + friction - normal + stored - stored[0])
    jumps = np.diff(residual)
    touch = [e["t_s"] for e in s.events if e["type"] == "touch_down"]
    at_touch = np.zeros(len(jumps), dtype=bool)
    for t in touch:
        at_touch[np.searchsorted(s.t, t) - 1] = True
    flows = np.abs(viscous[-1]) + np.abs(friction[-1]) + np.abs(stored - stored[0]).max()
    assert np.abs(jumps[~at_touch]).max() < 1e-6 * flows
    assert np.all(jumps[at_touch] > -1e-6 * flows)
    assert jumps[at_touch].max() > 1e-4                       # the impacts do take energy


def test_normal_force_work_where_baumgarte_acts() -> None:
    """Started 1 mm off the surface (non-unit normal), Baumgarte pulls the brace back: the
    normal-force work is no longer ~0 and equals the quadrature of f_n P dC/dt from the
    samples, and the power balance closes."""
    _, pb = _build("fig4_braced", "braces.0.normal=[0,0,2]", "duration_s=2",
                     "output_dt_s=0.001")
    model, data = pb.model, pb.model.createData()
    fid = int(pb.brace_fids[0])
    J = pin.computeFrameJacobian(model, data, pb.q_of(pb.theta0), fid, LWA)[:3]
    nrm = pb.normals[0]
    dtheta = np.linalg.pinv((nrm @ J)[None]) @ np.array([0.002])   # C = 1 mm |n| above
    s = native.run(dataclasses.replace(pb, theta0=pb.theta0 + dtheta[:, 0] if dtheta.ndim > 1
                                       else pb.theta0 + dtheta))
    assert s.stop_reason is None
    work = s.losses[:, 3]
    assert abs(work[-1]) > 1e-3
    cdot = []
    for th, dth in zip(s.theta, s.dtheta, strict=True):
        Jb = pin.computeFrameJacobian(model, data, pb.q_of(th), fid, LWA)[:3]
        cdot.append(nrm @ Jb @ dth)
    integrand = s.fn[:, 0] / np.linalg.norm(nrm) * np.array(cdot)
    assert work[-1] == pytest.approx(simpson(integrand, x=s.t), rel=1e-3)
    assert abs(s.constraint[-1, 0]) < 1e-6 and abs(s.constraint[0, 0]) > 5e-4
    stored = _stored_energy(pb, s)
    resistive, viscous, friction, normal = s.losses.T
    residual = s.energy_in.sum(axis=1) - (resistive + viscous + friction - normal + stored
                                          - stored[0])
    assert np.abs(residual).max() < 1e-5 * (abs(work[-1]) + viscous[-1] + friction[-1])


def test_progress_is_called_a_few_times_per_simulated_second() -> None:
    _, pb = _build("fig4_free", "duration_s=5")
    seen: list[float] = []
    s = native.run(pb, seen.append)
    assert s.stop_reason is None
    assert seen[-1] == 5.0 and np.all(np.diff(seen) > 0)
    assert 5 <= len(seen) <= 3 * 5 + 1


@pytest.mark.parametrize("args", [("fig4_braced", "payload_kg=0.4"), ("planar6r_two_braces",),
                                  ("fig4_free",), ("fig4_braced", CURRENT_LOOP),
                                  ("fig4_free", CURRENT_LOOP, 'limits="saturate"',
                                   "motor.voltage_limit_V=8.0")])
def test_analytic_current_columns_equal_finite_differences(args: tuple[str, ...]) -> None:
    """The integrator's Jacobian takes d f / d i analytically at a step's end: it equals the
    finite-difference columns (every row: dynamics, estimator-free quadratures)."""
    sim, pb = _build(*args)
    n = pb.n
    sets = tuple(range(pb.p)) if sim.braced else ()
    for t, y in _random_states(sim, pb, 3, seed=2):
        J = probes.jacobian(pb, t, y, sets, sets)
        fd, cur = J["fd"][:, 2 * n:3 * n], J["current"]
        assert cur.shape == fd.shape
        assert np.abs(cur - fd).max() < 1e-5 * np.abs(fd).max()   # the FD roundoff


def test_current_controlled_drive_equals_the_python_engine() -> None:
    """v = K_v tau + K_m dq + K_i (tau / K_m - i) (clipped at 8 V with ``saturate``) at random
    states, and a 3 s run with the current loop (main's RHS case "current loop, saturated"
    covers the same; this one keeps it covered on this branch)."""
    for args in (("fig4_braced", CURRENT_LOOP),
                 ("fig4_free", CURRENT_LOOP, 'limits="saturate"', "motor.voltage_limit_V=8.0")):
        sim, pb = _build(*args)
        sets = tuple(range(pb.p)) if sim.braced else ()
        loop = sim.closed_loop()
        for t, y in _random_states(sim, pb, 4, seed=9):
            out, _, v_ref = loop.derivative(t, y, sets, sets)
            got = probes.rhs(pb, t, y, sets, sets)
            assert np.abs(got["f"] - out).max() <= 1e-11 * np.abs(out).max()
            assert np.abs(got["v"] - v_ref).max() <= 1e-11 * (1.0 + np.abs(v_ref).max())
    sim, pb = _build("fig4_braced", CURRENT_LOOP, "duration_s=3")
    s = native.run(pb)
    r = _python(sim)
    assert s.stop_reason is None and r.stop_reason is None
    _compare(s, r)


@pytest.mark.parametrize("args", [("fig4_braced",), ("fig4_free", "duration_s=10"),
                                  ("lift_off_fast_circle", "lift_off=continue", "duration_s=6")])
def test_interpolated_outputs_equal_evaluations_at_the_samples(args: tuple[str, ...]) -> None:
    """The samples take v and f_n from their cubic Hermite between the steps (the derivatives from
    the Jacobians at both ends): the same steps and states as a run that evaluates the right-hand
    side at every sampled state, and v, f_n within 1e-6 of their scale of it (across lift-offs
    and touch-downs too)."""
    _, pb = _build(*args)
    dense = native.run(pb, interpolate_outputs=True)
    exact = native.run(pb)
    assert dense.steps == exact.steps and dense.events == exact.events
    assert dense.evaluations < exact.evaluations
    for name in ("theta", "dtheta", "i", "energy_in", "losses", "hand", "brace", "constraint"):
        assert np.array_equal(getattr(dense, name), getattr(exact, name), equal_nan=True), name
    for name in ("v", "fn"):
        a, b = getattr(dense, name), getattr(exact, name)
        if b.size:
            assert np.abs(a - b).max() <= 1e-6 * np.abs(b).max(), name


def test_runs_in_threads_equal_serial_runs() -> None:
    """The GIL is released inside a run and each run owns its state: two runs in two threads give
    bit for bit the serial results (Dask's threads)."""
    from concurrent.futures import ThreadPoolExecutor

    problems = [_build("fig4_braced", "duration_s=3")[1], _build("fig4_free", "duration_s=3")[1]]
    serial = [native.run(p) for p in problems]
    with ThreadPoolExecutor(2) as pool:
        threaded = list(pool.map(native.run, problems))
    for a, b in zip(serial, threaded, strict=True):
        assert np.array_equal(a.theta, b.theta) and np.array_equal(a.energy_in, b.energy_in)


def test_an_exception_in_progress_ends_the_run_with_it() -> None:
    _, pb = _build("fig4_free", "duration_s=3")

    class Stop(Exception):
        pass

    def progress(t: float) -> None:
        if t > 1.0:
            raise Stop(f"stopped at {t}")

    with pytest.raises(Stop, match="stopped at"):
        native.run(pb, progress)
    assert native.run(pb).stop_reason is None    # the module is still usable
