"""Joint-limit avoidance in the null space of the task (issue 15, item 13).

The arm is a user's redundant arm written here by hand (not by :mod:`bracing.arms`): five joints
in the y-z plane, the third a prismatic joint that telescopes link 2 (travel 0 to 0.3 m), so a
braced run has one self-motion (5 joints, 4 task rows: the brace force, the brace point's y, the
hand's y and z) and a free run three. Without ``limit_avoidance`` its self-motion winds past the
URDF limits; with it no joint passes them, and the hand error and the brace force stay within
the bounds stated in each test.

The projection is checked by an independent route: the change the posture term makes to the
command (read from the engines' voltage v = K_v tau of Eq. 25 at one state, on minus off) must
be the M^-1-weighted projection of -grad U onto the null space of the task rows, computed here
from Pinocchio's M and Jacobians with scipy's SVD null spaces (no pseudo-inverse), and U's
gradient by finite differences of U itself.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import null_space

from bracing.closed_loop import ClosedLoop
from bracing.engines import native_available, probes
from bracing.problem import Problem
from bracing.scenario import load_scenario, scenario_names
from bracing.simulation import Simulation

EXE = Path(sys.executable).with_name("bracing")
ENGINE = "native" if native_available() else "python"
REV = '<limit lower="-3.14" upper="3.14" effort="80" velocity="8"/>'
LIMITS = np.array([[-3.14, 3.14], [-3.14, 3.14], [0.0, 0.3], [-3.14, 3.14], [-3.14, 3.14]])


def _rod(name: str, length: float) -> str:
    """A uniform rod of 1 kg per metre along its link's z [m]."""
    m = length
    i = m * length**2 / 12.0
    return (f'<link name="{name}"><inertial><origin xyz="0 0 {length / 2}"/><mass value="{m}"/>'
            f'<inertia ixx="{i}" iyy="{i}" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>'
            "</link>")


def _joint(name: str, kind: str, parent: str, child: str, z: float, axis: str,
           limit: str) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 {z}"/><axis xyz="{axis}"/>{limit}</joint>')


def telescope_urdf() -> str:
    """R R P R R about +x: link 1 0.4 m, link 2 0.3 m with a 0.3 m slider that moves out along
    it by 0 to 0.3 m (the ``elbow`` frame at its tip), link 3 0.4 m, link 4 0.3 m (``tool``)."""
    parts = ['<?xml version="1.0"?><robot name="telescope"><link name="base_link"/>',
             _rod("link1", 0.4), _joint("shoulder", "revolute", "base_link", "link1", 0.0,
                                        "1 0 0", REV),
             _rod("link2", 0.3), _joint("elbow_pitch", "revolute", "link1", "link2", 0.4,
                                        "1 0 0", REV),
             _rod("slider", 0.3), _joint("slide", "prismatic", "link2", "slider", 0.0, "0 0 1",
                                         '<limit lower="0" upper="0.3" effort="200" '
                                         'velocity="1"/>'),
             '<link name="elbow"/>', _joint("elbow_fixed", "fixed", "slider", "elbow", 0.3,
                                            "1 0 0", ""),
             _rod("link3", 0.4), _joint("wrist_pitch", "revolute", "slider", "link3", 0.3,
                                        "1 0 0", REV),
             _rod("link4", 0.3), _joint("tool_pitch", "revolute", "link3", "link4", 0.4,
                                        "1 0 0", REV),
             '<link name="tool"/>', _joint("tool_fixed", "fixed", "link4", "tool", 0.3,
                                           "1 0 0", ""),
             "</robot>\n"]
    return "".join(parts)


@pytest.fixture(scope="module")
def urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("arm") / "telescope.urdf"
    path.write_text(telescope_urdf())
    return path


def _sets(urdf: Path, q1: float, slide: float, q4: float, q5: float, mode: str,
          radius: float, on: bool) -> list[str]:
    """Overrides of fig4_braced for this arm: joint 2 puts the elbow on the floor z = 0, the
    circle (radius [m]) is centred at the hand; the pose given, both points where it puts
    them (Pinocchio's forward kinematics)."""
    q2 = -np.arccos(-0.4 * np.cos(q1) / (0.3 + slide)) - q1
    q = [float(x) for x in (q1, q2, slide, q4, q5)]
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.array(q))
    elbow, tool = (data.oMf[model.getFrameId(f)].translation for f in ("elbow", "tool"))
    assert abs(elbow[2]) < 1e-12
    e, h = [float(elbow[1]), 0.0], [float(tool[1]), float(tool[2])]
    return [f'robot="{urdf}"', 'braces.0.frame="elbow"', 'hand_frame="tool"', f'mode="{mode}"',
            f"initial_q_rad={q}", f"braces.0.initial_m={e}", f"braces.0.target_m={e}",
            f"hand.initial_m={h}", f"target.center_m={h}", f"target.radius_m={radius}",
            f"limit_avoidance.enabled={'true' if on else 'false'}"]


#: (q1 [rad], slide [m], q4, q5 [rad], mode, circle radius [m])
CASES = {"braced": (-0.8, 0.2, 2.7, -1.4, "braced", 0.12),
         "free": (-0.9, 0.15, 2.4, -1.0, "free", 0.15)}


def _beyond(q: np.ndarray) -> np.ndarray:
    """How far each joint went past its limits over the run [rad or m] (<= 0: never)."""
    return np.maximum(q.max(axis=0) - LIMITS[:, 1], LIMITS[:, 0] - q.min(axis=0))


@pytest.mark.parametrize("case", list(CASES))
def test_the_self_motion_stays_within_the_limits(urdf: Path, case: str) -> None:
    """30 s of the circle. Without avoidance the self-motion winds past the limits (the slider
    out to 0.64 m braced, 0.66 m free, of 0.3 m; the free shoulder to -3.142 rad); with it no
    joint passes its limits at any sample, and: the RMS hand error e of Eq. 32 at most 10 %
    above the run without (measured: 0.056 against 0.063 m braced, 0.0385 against 0.0388 m
    free), the largest |f_n - f_nd| after 1 s at most 1 N above it (7.9 against 7.6 N: the
    posture term leaves f_n of Eq. 1 alone, B N tau_U = 0, but the motor current lags the
    command by L/R = 0.17 s under Eq. 25), the brace on the floor."""
    runs = {on: Simulation(load_scenario("fig4_braced", _sets(urdf, *CASES[case], on))).run(
        engine=ENGINE) for on in (False, True)}
    off, on = runs[False], runs[True]
    assert off.stop_reason is None and on.stop_reason is None
    assert _beyond(off.q).max() > 0.3                    # the wind-up of the issue
    assert np.all(_beyond(on.q) <= 0.0), _beyond(on.q)   # no joint passes a limit
    assert not [e for e in on.events if e["type"] == "joint_limit"]
    s_off, s_on = off.summary(), on.summary()
    assert s_on["rms_hand_error_m"] <= 1.1 * s_off["rms_hand_error_m"]
    if case == "braced":
        assert s_on["max_fn_error_after_1s_N"] <= s_off["max_fn_error_after_1s_N"] + 1.0
        assert s_on["max_constraint_violation_m"] < 1e-9
        assert not [e for e in on.events if e["type"] == "lift_off"]


def test_the_free_panda_keeps_its_joints_within_their_limits() -> None:
    """A spatial arm of example-robot-data: the Panda's free twin (6 joints, a 3-D hand task)
    sags and bends joint 4 past its range (to +0.43 rad of -0.07) and joint 2 past 1.76 rad
    (scenarios/panda_table_free.toml); with the posture term neither passes, and the stylus
    tracks at least as well (RMS 6.1 against 7.2 mm)."""
    runs = {on: Simulation(load_scenario("panda_table_free", [
        f"limit_avoidance.enabled={'true' if on else 'false'}"])).run(engine=ENGINE)
        for on in (False, True)}
    passed = {on: sorted({e["joint"] for e in r.events if e["type"] == "joint_limit"})
              for on, r in runs.items()}
    assert passed[False] == ["panda_joint2", "panda_joint4"] and passed[True] == []
    assert runs[True].stop_reason is None
    assert (runs[True].summary()["rms_hand_error_m"]
            <= 1.1 * runs[False].summary()["rms_hand_error_m"])


@pytest.mark.skipif(not native_available(), reason="the native core is not built")
def test_both_engines_agree_with_the_posture_term(urdf: Path) -> None:
    """4 s of the braced case, in the bands from the start: the same run on both engines."""
    sim = Simulation(load_scenario("fig4_braced", [*_sets(urdf, *CASES["braced"], True),
                                                   "duration_s=4"]))
    a, b = sim.run(engine="native"), sim.run(engine="python")
    assert a.stop_reason is None and b.stop_reason is None
    assert np.abs(a.q - b.q).max() < 1e-6
    assert np.abs(a.hand - b.hand).max() < 1e-6
    assert np.abs(a.fn - b.fn).max() < 3e-5 * np.abs(b.fn).max()
    assert a.energy_in[-1].sum() == pytest.approx(b.energy_in[-1].sum(), rel=1e-6)


# ------------------------------------------------------------------ the projection itself
def _barrier_torque(pb: Problem, theta: np.ndarray) -> np.ndarray:
    """-grad U by central differences of U = sum_j K_j delta_j s_+^3 / 3 (s of each limit's
    band, problem.py), written here from its definition."""
    def potential(x: np.ndarray) -> float:
        total = 0.0
        for j in range(pb.n):
            lo, hi, dlt, k = (pb.limit_lower[j], pb.limit_upper[j], pb.limit_margin[j],
                              pb.limit_gain[j])
            for s in ((x[j] - (hi - dlt)) / dlt, ((lo + dlt) - x[j]) / dlt):
                total += k * dlt * max(s, 0.0) ** 3 / 3.0
        return total

    h = 1e-7
    return np.array([-(potential(theta + h * e) - potential(theta - h * e)) / (2 * h)
                     for e in np.eye(pb.n)])


def _projected(pb: Problem, theta: np.ndarray, tau_u: np.ndarray, braced: bool) -> np.ndarray:
    """The torque d with X M^-1 d = 0 and d - tau_U in the row space of X (the dynamically
    consistent null-space projection), from Pinocchio's M + J_m and Jacobians and scipy's null
    spaces: d = Z c with W^T (Z c - tau_U) = 0, Z = null(X M^-1), W = null(X)."""
    model = pb.model.copy()
    data = model.createData()
    q = pb.q_of(theta)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    J_h = pin.getFrameJacobian(model, data, pb.hand_fid, LWA)[:3]
    rows = [J_h[1:3]]                                       # the hand's y and z
    if braced:
        J_e = pin.getFrameJacobian(model, data, int(pb.brace_fids[0]), LWA)[:3]
        rows += [J_e[1:2], J_e[2:3]]                         # the brace's y, the floor's z
    X = np.vstack(rows)
    Z, W = null_space(X @ np.linalg.inv(M)), null_space(X)
    c = np.linalg.solve(W.T @ Z, W.T @ tau_u)
    return Z @ c


@pytest.mark.parametrize("case", list(CASES))
def test_the_posture_torque_is_minus_grad_u_in_the_tasks_null_space(urdf: Path,
                                                                     case: str) -> None:
    """At random states with joints inside their bands: the change of the command tau (from v =
    K_v tau at the state, avoidance on minus off) is the projection of -grad U computed
    independently, on both engines; it is not zero, and B of Eq. 16 sends it to 0 (the brace
    force of Eq. 1 does not see it)."""
    braced = case == "braced"
    on = Simulation(load_scenario("fig4_braced", _sets(urdf, *CASES[case], True))).problem()
    off = Simulation(load_scenario("fig4_braced", _sets(urdf, *CASES[case], False))).problem()
    sets = (0,) if braced else ()
    rng = np.random.default_rng(5)
    loops = {"on": ClosedLoop(on, fused=False), "off": ClosedLoop(off, fused=False)}
    for _ in range(4):
        y = loops["on"].initial_state()
        theta = on.theta0 + rng.normal(scale=0.05, size=on.n)
        theta[2] = rng.choice([rng.uniform(0.0, 0.025), rng.uniform(0.275, 0.3)])  # in a band
        y[:on.n] = theta
        y[on.n:2 * on.n] = rng.normal(scale=0.3, size=on.n)
        t = float(rng.uniform(0.0, 10.0))
        tau_u = _barrier_torque(on, theta)
        assert abs(tau_u[2]) > 0.1
        want = _projected(on, theta, tau_u, braced)
        assert np.abs(want).max() > 1e-3
        assert np.abs(want - tau_u).max() > 0.05 * np.abs(tau_u).max()   # it does project
        v = {"python": {k: loops[k].derivative(t, y, sets, sets)[2] for k in loops}}
        if native_available():
            v["native"] = {k: probes.rhs(pb, t, y, sets, sets)["v"]
                           for k, pb in (("on", on), ("off", off))}
        for name, vs in v.items():
            d_tau = (vs["on"] - vs["off"]) / on.Kv
            assert np.abs(d_tau - want).max() < 1e-6 * np.abs(tau_u).max(), name
        if braced:
            st = ClosedLoop(on, fused=False).plan(sets, sets).plant.terms(on.q_of(theta),
                                                                          y[on.n:2 * on.n])
            assert st.relation is not None
            assert abs(float(st.relation.B.dot(want)[0])) < 1e-9 * np.abs(st.relation.B).max() \
                * np.abs(want).max()


def test_no_shipped_scenario_turns_it_on_and_bad_values_get_one_line(tmp_path: Path) -> None:
    """Off by default (the paper's runs as they were), and its fields checked at the door."""
    for name in scenario_names():
        assert not load_scenario(name).limit_avoidance.enabled, name
    for sets, message in (
            (["limit_avoidance.gain=-1"], "limit_avoidance.gain: must be > 0 (N·m or N)"),
            (["limit_avoidance.margin=0.7"], "limit_avoidance.margin: a fraction of the joint "
                                             "range in (0, 0.5]"),
            (["limit_avoidance.gain=[1,2]"], "limit_avoidance.gain: 2 values each, but robot "
                                             "'planar4r' has 4 joints")):
        argv = [str(EXE), "simulate", "fig4_braced", "--quiet", "--set",
                "limit_avoidance.enabled=true", *[x for s in sets for x in ("--set", s)]]
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert message in proc.stderr, proc.stderr


@pytest.mark.parametrize("case", list(CASES))
def test_the_fused_closed_loop_gives_the_classes_numbers_with_the_posture_term(
        urdf: Path, case: str) -> None:
    """The Python engine's fast copy adds the same posture term: the same rates, bit for bit,
    at random states inside the bands."""
    pb = Simulation(load_scenario("fig4_braced", _sets(urdf, *CASES[case], True))).problem()
    fused, classes = ClosedLoop(pb, fused=True), ClosedLoop(pb, fused=False)
    sets = (0,) if case == "braced" else ()
    rng = np.random.default_rng(11)
    for _ in range(5):
        y = classes.initial_state()
        y[:pb.n] += rng.normal(scale=0.05, size=pb.n)
        y[2] = rng.uniform(0.0, 0.3)
        y[pb.n:3 * pb.n] = rng.normal(size=2 * pb.n)
        t = float(rng.uniform(0.0, 10.0))
        for g, w in zip(fused.derivative(t, y, sets, sets), classes.derivative(t, y, sets, sets),
                        strict=True):
            assert np.array_equal(g, w)
