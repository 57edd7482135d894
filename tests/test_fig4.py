"""The paper's Fig. 3/4 runs (Sec. 4.2), checked against the paper's claims and against the control
laws recomputed here from the recorded states with an independent Pinocchio model.

Braced (Eq. 25): f_n stays at f_nd = 30 N after the first second, the elbow stays on the floor,
the recorded f_n is the f_n of Eq. 22 and the recorded voltage is Eq. 25. Free (Eq. 31): no brace
force, no constraint rows (B = 0), and the voltage is v = K_v J_4^T [K_p4 (r_d - r) + K_d4 (dr_d -
dr)] with r_d from Eq. 26-27.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import D_JOINT, DM, JM, KM, KV, LINK_L, analytic_point, frame_terms, reference_model

from bracing.scenario import load_scenario
from bracing.simulation import Simulation

pytestmark = pytest.mark.slow

FND = 30.0                          # f_nd [N], Eq. 28
KP4, KD4 = 300.0, 100.0             # hand gains [N/m], [N·s/m] (Sec. 4.3)
KP2Y, KD2Y, YD2 = 150.0, 75.0, 0.4  # brace gains and y_d2 [m]
YC, ZC, RHO, PERIOD = 0.9, 0.5, 0.2, 10.0
FRICTION_K = 0.1
ALPHA = BETA = 20.0                 # the scenario's (default) Baumgarte gains [1/s]
WIDTH = 0.005                       # default slip regularisation width [m/s]
SAMPLES = [0, 1, 37, 100, 555, 1000, 1733, 2000, 2999, 3000]


def target(t: float) -> tuple[np.ndarray, np.ndarray]:
    """r_d, dr_d of Eq. 26-27 in (y, z) [m], [m/s]."""
    w = 2 * np.pi / PERIOD
    r = np.array([RHO * np.cos(w * t) + YC, RHO * np.sin(w * t) + ZC])
    dr = np.array([-RHO * w * np.sin(w * t), RHO * w * np.cos(w * t)])
    return r, dr


def hand_torque(model, data, q, dq, t):  # type: ignore[no-untyped-def]
    """J_4^T [K_p4 (r_d4 - r_4) + K_d4 (dr_d4 - dr_4)] over (y, z) [N·m]."""
    r, J, _ = frame_terms(model, data, q, dq, "hand")
    rd, drd = target(t)
    return J[1:3].T @ (KP4 * (rd - r[1:3]) + KD4 * (drd - (J @ dq)[1:3]))


def braced_terms(model, data, q, dq):  # type: ignore[no-untyped-def]
    """M + J_m, bias, and the elbow-on-floor rows (normal +z, z = 0)."""
    M = pin.crba(model, data, q)
    bias = pin.nonLinearEffects(model, data, q, dq) + (D_JOINT + DM) * dq
    r, J, acc = frame_terms(model, data, q, dq, "elbow")
    Cq = J[2:3]                                   # n^T J with n = e_z, |n| = 1 (P = 1)
    C, Cdot = r[2], (J @ dq)[2]
    gamma = acc[2] + 2 * ALPHA * Cdot + BETA**2 * C
    rdot = J @ dq
    vt = rdot - rdot[2] * np.array([0, 0, 1.0])
    Jt_T = (J.T @ (vt / np.sqrt(vt @ vt + WIDTH**2)))[:, None]
    return M, bias, Cq, gamma, Jt_T, r, J


# ------------------------------------------------------------------------------------ braced
def test_braced_force_and_constraint(braced_run) -> None:  # type: ignore[no-untyped-def]
    res = braced_run
    assert res.stop_reason is None and res.t[-1] == pytest.approx(30.0)
    after = res.t >= 1.0
    fn_err = np.abs(res.fn[after, 0] - FND).max()
    # the elbow height computed from the recorded q with the analytic FK (surface z = 0)
    z_elbow = np.array([analytic_point(q, 2)[2] for q in res.q])
    y_elbow = np.array([analytic_point(q, 2)[1] for q in res.q])
    print(f"\nbraced: max |f_n - 30| after 1 s = {fn_err:.3f} N, max |C| = "
          f"{np.abs(z_elbow).max():.2e} m (recorded {np.nanmax(np.abs(res.constraint)):.2e} m), "
          f"elbow y in [{y_elbow.min():.3f}, {y_elbow.max():.3f}] m")
    assert fn_err < 1.0
    assert np.abs(z_elbow).max() < 1e-6
    assert np.nanmax(np.abs(res.constraint)) < 1e-6
    np.testing.assert_allclose(res.brace[:, 0, 2], z_elbow, atol=1e-12)
    np.testing.assert_allclose(res.brace[:, 0, 1], y_elbow, atol=1e-12)
    assert np.all(res.fn[:, 0] > 0.0)          # pushing on the floor throughout


def test_braced_recorded_force_is_eq22_and_voltage_is_eq25(braced_run) -> None:  # type: ignore[no-untyped-def]
    res = braced_run
    model = reference_model(payload_kg=0.0, armature=JM)
    data = model.createData()
    err_f = err_v = 0.0
    for k in SAMPLES:
        q, dq, i, t = res.q[k], res.dq[k], res.i[k], res.t[k]
        M, bias, Cq, gamma, Jt_T, r, J = braced_terms(model, data, q, dq)
        # f_n from the dense Eq. 22 with the recorded currents
        G = Cq.T - Jt_T * FRICTION_K
        KKT = np.block([[M, -G], [Cq, np.zeros((1, 1))]])
        sol = np.linalg.solve(KKT, np.concatenate([KM * i - bias, [-gamma]]))
        err_f = max(err_f, abs(sol[4] - res.fn[k, 0]))
        # Eq. 23-25
        Minv = np.linalg.inv(M)
        B = Cq @ Minv                                     # Eq. 16
        a = B @ bias - gamma                              # Eq. 17 (drift + stabilisation)
        A = B @ Cq.T - B @ Jt_T * FRICTION_K              # Eq. 19 (P = 1)
        Bp = B.T / (B @ B.T)                              # B^+
        p = hand_torque(model, data, q, dq, t)
        p = p + J[1] * (KP2Y * (YD2 - r[1]) - KD2Y * (J @ dq)[1])   # Eq. 24, brace term
        tau = Bp @ (a - A @ [FND]) + (np.eye(4) - Bp @ B) @ p      # Eq. 23
        v = KV * tau                                                 # Eq. 25
        err_v = max(err_v, np.abs(v - res.v[k]).max() / max(1.0, np.abs(v).max()))
    print(f"\nbraced: |f_n - Eq. 22| {err_f:.2e} N, rel |v - Eq. 25| {err_v:.2e}")
    assert err_f < 1e-8
    assert err_v < 1e-9


# -------------------------------------------------------------------------------------- free
def test_free_run_has_no_brace_and_voltage_is_eq31(free_run) -> None:  # type: ignore[no-untyped-def]
    res = free_run
    assert res.stop_reason is None and res.t[-1] == pytest.approx(30.0)
    assert res.fn.shape == (len(res.t), 0)
    sim = Simulation(load_scenario("fig4_free"))
    assert not sim.braced
    st = sim.terms_at(res.q[500], res.dq[500])
    assert st.brace is None and st.relation is None       # B = 0: no constraint rows
    model = reference_model(payload_kg=0.0, armature=JM)
    data = model.createData()
    err = 0.0
    for k in SAMPLES:
        v = KV * hand_torque(model, data, res.q[k], res.dq[k], res.t[k])   # Eq. 31
        err = max(err, np.abs(v - res.v[k]).max() / max(1.0, np.abs(v).max()))
    # the elbow is not held: it leaves the floor
    z_elbow = np.array([analytic_point(q, 2)[2] for q in res.q])
    print(f"\nfree: rel |v - Eq. 31| {err:.2e}; elbow z in [{z_elbow.min():.3f}, "
          f"{z_elbow.max():.3f}] m")
    assert err < 1e-9
    assert np.abs(z_elbow).max() > 0.05 * LINK_L


def test_free_run_accelerations_are_unconstrained(free_run) -> None:  # type: ignore[no-untyped-def]
    """Central differences of the recorded dq agree with aba(q, dq, K_m i - (D + D_m) dq): no
    constraint force acts on the free arm."""
    res = free_run
    model = reference_model(payload_kg=0.0, armature=JM)
    data = model.createData()
    dt = res.t[1] - res.t[0]
    err = 0.0
    for k in [50, 333, 1000, 2500]:
        fd = (res.dq[k + 1] - res.dq[k - 1]) / (2 * dt)
        ddq = pin.aba(model, data, res.q[k], res.dq[k], KM * res.i[k] - (D_JOINT + DM) * res.dq[k])
        err = max(err, np.abs(fd - ddq).max() / max(1.0, np.abs(ddq).max()))
    print(f"\nfree: rel |FD(dq) - aba| {err:.2e} (dt = {dt} s)")
    assert err < 1e-2
