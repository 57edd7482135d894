"""The brace constraint (Eq. 2-13), the force relation (Eq. 1, 15-19) and the coupled solve (Eq. 22)
against independent routes.

* Jacobians and drift: finite differences of the analytic planar FK, and a second Pinocchio path.
* K = 0: the coupled solve against ``pin.forwardDynamics`` (Pinocchio's own KKT) on a model parsed
  from URDF text (not the package's model), given the same constraint rows and drift.
* K > 0: a dense ``np.linalg.solve`` of the full non-symmetric saddle-point matrix of Eq. 22,
  built here from Pinocchio terms, against the Schur-complement (Eq. 1) route of the package.

States are random (fixed seeds) and need not lie on the surface: the Baumgarte term of the package
(2 alpha dC/dt + beta^2 C, folded into the drift) is rebuilt here from its definition.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import (
    D_JOINT,
    DM,
    JM,
    LINK_L,
    LWA,
    analytic_point,
    analytic_point_velocity,
    frame_terms,
    reference_model,
)

from bracing.constraint import BraceConstraint, PlaneSurface
from bracing.dynamics import CoupledDynamics, PainleveStop
from bracing.model import BracePointSpec, RobotModel
from bracing.motor import DriveParameters

N_STATES = 50
PAYLOAD = 0.4
ALPHA, BETA = 20.0, 15.0  # Baumgarte gains [1/s] (distinct so a swap shows)
WIDTH = 0.005  # slip regularisation width [m/s]
D_TOTAL = D_JOINT + DM  # 3.8 N·m·s/rad, from the paper's constants

# brace points: (spec, analytic (link, distance), plane normal (any length), offset)
ELBOW = (BracePointSpec(frame="elbow"), (2, LINK_L), (0.0, 0.3, 2.0), 0.1)
LINK3 = (BracePointSpec(link="link3", point_m=(0.0, 0.0, 0.2)), (3, 0.2), (0.0, -1.0, 0.0), -1.2)


def _system(points, K: float | list[float] = 0.0):  # type: ignore[no-untyped-def]
    robot = RobotModel("planar4r", "hand", [pt[0] for pt in points], payload_frame="payload")
    robot.set_payload_mass(PAYLOAD)
    drive = DriveParameters.from_paper(4)
    Ks = [K] * len(points) if np.isscalar(K) else list(K)
    cons = BraceConstraint(
        robot.brace_fids, [PlaneSurface(pt[2], pt[3]) for pt in points], Ks, slip_width_mps=WIDTH
    )
    dyn = CoupledDynamics(robot, drive, cons, baumgarte_alpha=ALPHA, baumgarte_beta=BETA)
    return robot, dyn


def _states(seed: int, n: int = N_STATES):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-2.5, 2.5, 4), rng.normal(scale=1.5, size=4), rng.normal(scale=5, size=4)


class Reference:
    """Eq. 2-22 rebuilt from a Pinocchio model parsed from URDF text, with frames added here."""

    def __init__(self, points) -> None:  # type: ignore[no-untyped-def]
        self.model = reference_model(payload_kg=PAYLOAD, armature=JM)
        self.names = []
        for k, (spec, (link, s), _, _) in enumerate(points):
            if spec.frame is not None:
                self.names.append(spec.frame)
            else:
                j = self.model.getJointId(f"joint{link}")
                self.model.addFrame(
                    pin.Frame(
                        f"ref{k}",
                        j,
                        0,
                        pin.SE3(np.eye(3), np.array([0.0, 0.0, s])),
                        pin.FrameType.OP_FRAME,
                    )
                )
                self.names.append(f"ref{k}")
        self.data = self.model.createData()
        self.normals = np.array([pt[2] for pt in points], dtype=float)
        self.offsets = np.array([pt[3] for pt in points], dtype=float)

    def rows(self, q, dq):  # type: ignore[no-untyped-def]
        """(C, Cdot, Cq, drift, J list) with C = n · r - d, Cq = n^T J, drift = n · (dJ/dt dq)."""
        out = [frame_terms(self.model, self.data, q, dq, name) for name in self.names]
        C = np.array([n @ r for n, (r, _, _) in zip(self.normals, out, strict=True)]) - self.offsets
        Cq = np.array([n @ J for n, (_, J, _) in zip(self.normals, out, strict=True)])
        drift = np.array([n @ g for n, (_, _, g) in zip(self.normals, out, strict=True)])
        return C, Cq @ dq, Cq, drift, [J for _, J, _ in out]

    def saddle(self, q, dq, tau, K):  # type: ignore[no-untyped-def]
        """Dense solve of the mechanical rows of Eq. 22 (with the Baumgarte term)."""
        model, data = self.model, self.data
        M = pin.crba(model, data, q)  # M + J_m (armature)
        h = pin.nonLinearEffects(model, data, q, dq)  # h + g
        C, Cdot, Cq, drift, Js = self.rows(q, dq)
        p, n = Cq.shape
        unit = self.normals / np.linalg.norm(self.normals, axis=1)[:, None]
        Jc_T = (Cq / np.linalg.norm(self.normals, axis=1)[:, None]).T  # Eq. 5, 7
        Jt_T = np.zeros((n, p))
        for k, J in enumerate(Js):  # Eq. 6, 8
            rdot = J @ dq
            vt = rdot - (unit[k] @ rdot) * unit[k]
            Jt_T[:, k] = J.T @ (vt / np.sqrt(vt @ vt + WIDTH**2))
        G = Jc_T - Jt_T * np.asarray(K)[None, :]
        KKT = np.block([[M, -G], [Cq, np.zeros((p, p))]])
        rhs = np.concatenate([tau - h - D_TOTAL * dq, -(drift + 2 * ALPHA * Cdot + BETA**2 * C)])
        sol = np.linalg.solve(KKT, rhs)
        return sol[:n], sol[n:], dict(M=M, Cq=Cq, Jc_T=Jc_T, Jt_T=Jt_T, C=C, Cdot=Cdot)


# --------------------------------------------------------------------------- Jacobians, drift
@pytest.mark.parametrize(
    "points", [[ELBOW], [LINK3], [ELBOW, LINK3]], ids=["elbow", "link3", "both"]
)
def test_brace_jacobian_and_drift_by_finite_differences(points) -> None:  # type: ignore[no-untyped-def]
    _, dyn = _system(points)
    normals = np.array([pt[2] for pt in points], float)
    offsets = np.array([pt[3] for pt in points], float)

    def c_of(q):  # type: ignore[no-untyped-def]
        return np.array(
            [
                nk @ analytic_point(q, *pt[1]) - d
                for nk, pt, d in zip(normals, points, offsets, strict=True)
            ]
        )

    def r_of(q):  # type: ignore[no-untyped-def]
        return np.array([analytic_point(q, *pt[1]) for pt in points])

    eps, h2 = 1e-6, 1e-4
    err = dict(J=0.0, C=0.0, Cq=0.0, rdot=0.0, drift_dJ=0.0, drift_2nd=0.0)
    for q, dq, _ in _states(seed=10):
        b = dyn.terms(q, dq).brace
        assert b is not None
        J_fd = np.stack(
            [(r_of(q + eps * e) - r_of(q - eps * e)) / (2 * eps) for e in np.eye(4)], axis=-1
        )  # (p, 3, n)
        err["J"] = max(err["J"], np.abs(b.J - J_fd).max())
        err["C"] = max(err["C"], np.abs(b.C - c_of(q)).max())
        Cq_fd = np.stack(
            [(c_of(q + eps * e) - c_of(q - eps * e)) / (2 * eps) for e in np.eye(4)], axis=-1
        )
        err["Cq"] = max(err["Cq"], np.abs(b.Cq - Cq_fd).max())
        v_an = np.array([analytic_point_velocity(q, dq, *pt[1]) for pt in points])
        err["rdot"] = max(err["rdot"], np.abs(b.rdot - v_an).max())
        # drift = d/dt (Cq) dq along q + dq t (central difference of the package's own Cq)
        Cq_p = dyn.terms(q + eps * dq, dq).brace.Cq
        Cq_m = dyn.terms(q - eps * dq, dq).brace.Cq
        err["drift_dJ"] = max(
            err["drift_dJ"], np.abs(b.drift - (Cq_p - Cq_m) @ dq / (2 * eps)).max()
        )
        # drift = d^2/dt^2 C(q + dq t) at t = 0 (second difference of the analytic position)
        d2 = (c_of(q + h2 * dq) - 2 * c_of(q) + c_of(q - h2 * dq)) / h2**2
        err["drift_2nd"] = max(err["drift_2nd"], np.abs(b.drift - d2).max())
    print(f"max errors: {err}")
    assert err["J"] < 1e-8
    assert err["C"] < 1e-12
    assert err["Cq"] < 1e-8
    assert err["rdot"] < 1e-12
    assert err["drift_dJ"] < 1e-7
    assert err["drift_2nd"] < 1e-4  # second difference: ~h^2 truncation + eps/h^2 noise


def test_hand_jacobian_by_finite_differences() -> None:
    _, dyn = _system([ELBOW])
    eps = 1e-6
    err_J = err_r = err_v = 0.0
    for q, dq, _ in _states(seed=11):
        st = dyn.terms(q, dq)
        J_fd = np.column_stack(
            [
                (analytic_point(q + eps * e, 4) - analytic_point(q - eps * e, 4)) / (2 * eps)
                for e in np.eye(4)
            ]
        )
        err_J = max(err_J, np.abs(st.J_hand - J_fd).max())
        err_r = max(err_r, np.abs(st.hand - analytic_point(q, 4)).max())
        err_v = max(err_v, np.abs(st.hand_vel - analytic_point_velocity(q, dq, 4)).max())
    print(f"hand: |J - FD| {err_J:.2e}, |r - analytic| {err_r:.2e}, |v - analytic| {err_v:.2e}")
    assert err_J < 1e-8
    assert err_r < 1e-12
    assert err_v < 1e-12


def test_drift_from_compute_all_terms_equals_classical_acceleration() -> None:
    """The package's drift (read after computeAllTerms) vs forwardKinematics(q, dq, 0) +
    getFrameClassicalAcceleration, and vs dJ/dt dq of computeJointJacobiansTimeVariation."""
    points = [ELBOW, LINK3]
    _, dyn = _system(points)
    ref = Reference(points)
    err_cl = err_dj = 0.0
    for q, dq, _ in _states(seed=12):
        b = dyn.terms(q, dq).brace
        _, _, _, drift, _ = ref.rows(q, dq)
        err_cl = max(err_cl, np.abs(b.drift - drift).max())
        pin.computeJointJacobiansTimeVariation(ref.model, ref.data, q, dq)
        pin.updateFramePlacements(ref.model, ref.data)
        dJ = [
            pin.getFrameJacobianTimeVariation(ref.model, ref.data, ref.model.getFrameId(nm), LWA)[
                :3
            ]
            @ dq
            for nm in ref.names
        ]
        err_dj = max(err_dj, np.abs(b.drift - np.einsum("pi,pi->p", ref.normals, dJ)).max())
    print(f"drift vs classical acceleration {err_cl:.2e}, vs dJ/dt dq {err_dj:.2e}")
    assert err_cl < 1e-12
    assert err_dj < 1e-11


# -------------------------------------------------------------------------- the coupled solve
@pytest.mark.parametrize("points", [[ELBOW], [ELBOW, LINK3]], ids=["p1", "p2"])
def test_frictionless_solve_agrees_with_pinocchio_forward_dynamics(points) -> None:  # type: ignore[no-untyped-def]
    """K = 0: ddq and f_n against pin.forwardDynamics(model, data, q, v, tau, J, gamma, 0)."""
    _, dyn = _system(points, K=0.0)
    ref = Reference(points)
    fd_data = ref.model.createData()
    norms = np.linalg.norm(ref.normals, axis=1)
    err_a = err_f = 0.0
    for q, dq, tau in _states(seed=13):
        ddq, fn = dyn.accelerations(dyn.terms(q, dq), tau)
        C, Cdot, Cq, drift, _ = ref.rows(q, dq)
        gamma = drift + 2 * ALPHA * Cdot + BETA**2 * C
        # pinocchio: M ddq + h - Cq^T lambda = tau', Cq ddq = -gamma;  ours: Jc^T f = Cq^T P f
        ddq_pin = pin.forwardDynamics(ref.model, fd_data, q, dq, tau - D_TOTAL * dq, Cq, gamma, 0.0)
        fn_pin = fd_data.lambda_c * norms
        scale = max(1.0, np.abs(ddq_pin).max())
        err_a = max(err_a, np.abs(ddq - ddq_pin).max() / scale)
        err_f = max(err_f, np.abs(fn - fn_pin).max() / max(1.0, np.abs(fn_pin).max()))
    print(f"K = 0, p = {len(points)}: rel |ddq - pin| {err_a:.2e}, rel |fn - lambda_c| {err_f:.2e}")
    assert err_a < 1e-9
    assert err_f < 1e-9


@pytest.mark.parametrize(
    "points,K", [([ELBOW], 0.3), ([ELBOW, LINK3], [0.2, 0.4])], ids=["p1", "p2"]
)
def test_frictional_solve_agrees_with_dense_saddle_point_solve(points, K) -> None:  # type: ignore[no-untyped-def]
    """K > 0: the Schur complement (Eq. 1) route vs np.linalg.solve of Eq. 22's matrix
    [[M + J_m, -(J_c^T - J_t^T K)], [dC/dq^T, 0]]; f_n of Eq. 1 (ForceRelation.force) too."""
    _, dyn = _system(points, K=K)
    ref = Reference(points)
    err_a = err_f = err_eq1 = err_row = 0.0
    solved = stopped = 0
    for q, dq, tau in _states(seed=14, n=80):
        st = dyn.terms(q, dq)
        ddq_ref, fn_ref, parts = ref.saddle(q, dq, tau, np.broadcast_to(K, (len(points),)))
        # independent Eq. 19: A = Cq M^-1 (Jc^T - Jt^T K) (= M_c P - B J_t^T K)
        Minv = np.linalg.inv(parts["M"])
        A_ref = parts["Cq"] @ Minv @ (parts["Jc_T"] - parts["Jt_T"] * np.asarray(K))
        McP = parts["Cq"] @ Minv @ parts["Jc_T"]
        try:
            ddq, fn = dyn.accelerations(st, tau)
        except PainleveStop:
            stopped += 1
            # the stop must be justified: A lost (almost) all of its frictionless value
            a_min = np.linalg.eigvals(A_ref).real.min()
            assert a_min <= 1e-3 * np.linalg.eigvalsh(0.5 * (McP + McP.T)).min() + 1e-12
            continue
        solved += 1
        err_a = max(err_a, np.abs(ddq - ddq_ref).max() / max(1.0, np.abs(ddq_ref).max()))
        err_f = max(err_f, np.abs(fn - fn_ref).max() / max(1.0, np.abs(fn_ref).max()))
        fn_eq1 = st.relation.force(tau)
        err_eq1 = max(err_eq1, np.abs(fn_eq1 - fn_ref).max() / max(1.0, np.abs(fn_ref).max()))
        np.testing.assert_allclose(st.relation.A, A_ref, rtol=1e-9, atol=1e-12)
        # the constrained acceleration keeps Cq ddq + drift + stabilisation = 0
        _, _, Cq, drift, _ = ref.rows(q, dq)
        row = Cq @ ddq + drift + 2 * ALPHA * parts["Cdot"] + BETA**2 * parts["C"]
        err_row = max(err_row, np.abs(row).max() / max(1.0, np.abs(drift).max()))
    print(
        f"K = {K}: {solved} solved, {stopped} Painlevé stops; rel |ddq - dense| {err_a:.2e}, "
        f"|fn - dense| {err_f:.2e}, |fn(Eq. 1) - dense| {err_eq1:.2e}, "
        f"constraint row {err_row:.2e}"
    )
    assert solved >= 50
    assert err_a < 1e-9
    assert err_f < 1e-9
    assert err_eq1 < 1e-9
    assert err_row < 1e-9


def test_rates_add_the_motor_rows_of_eq22() -> None:
    """The third row of Eq. 22: L di/dt = v - R i - K_m dq, and torque = K_m i drives the rows."""
    _, dyn = _system([ELBOW], K=0.1)
    rng = np.random.default_rng(15)
    for q, dq, _ in _states(seed=15, n=10):
        i, v = rng.normal(size=4), rng.normal(scale=3, size=4)
        st = dyn.terms(q, dq)
        ddq, fn, di = dyn.rates(st, dq, i, v)
        ddq2, fn2 = dyn.accelerations(st, 0.6 * i)  # K_m = k K_t = 0.6 N·m/A
        np.testing.assert_allclose(ddq, ddq2, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(fn, fn2, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(di, (v - 0.6 * i - 0.6 * dq) / 0.1, rtol=1e-13, atol=1e-13)


# -------------------------------------------------------------------------------- the free arm
def test_free_arm_zero_gravity_torque_velocity_gives_zero_acceleration() -> None:
    robot = RobotModel("planar4r", "hand", [], payload_frame="payload")
    robot.set_payload_mass(PAYLOAD)
    dyn = CoupledDynamics(robot, DriveParameters.from_paper(4))
    assert not dyn.braced
    rng = np.random.default_rng(16)
    q = rng.uniform(-2.5, 2.5, 4)
    st = dyn.terms(q, np.zeros(4))
    ddq, fn = dyn.accelerations(st, np.zeros(4))
    assert fn.shape == (0,)
    assert np.abs(ddq).max() > 1.0  # with gravity the arm falls
    # holding torque = g(q) from an independent model: no acceleration
    g = pin.computeGeneralizedGravity(
        reference_model(PAYLOAD), pin.Data(reference_model(PAYLOAD)), q
    )
    ddq_hold, _ = dyn.accelerations(st, g)
    assert np.abs(ddq_hold).max() < 1e-11
    robot.model.gravity = pin.Motion.Zero()
    ddq0, _ = dyn.accelerations(dyn.terms(q, np.zeros(4)), np.zeros(4))
    assert np.abs(ddq0).max() < 1e-14


def test_free_arm_acceleration_agrees_with_aba() -> None:
    robot = RobotModel("planar4r", "hand", [], payload_frame="payload")
    robot.set_payload_mass(PAYLOAD)
    dyn = CoupledDynamics(robot, DriveParameters.from_paper(4))
    ref = reference_model(PAYLOAD, armature=JM)
    rd = ref.createData()
    err = 0.0
    for q, dq, tau in _states(seed=17):
        ddq, _ = dyn.accelerations(dyn.terms(q, dq), tau)
        ddq_aba = pin.aba(ref, rd, q, dq, tau - D_TOTAL * dq)
        err = max(err, np.abs(ddq - ddq_aba).max() / max(1.0, np.abs(ddq_aba).max()))
    print(f"free arm: rel |ddq - aba| {err:.2e}")
    assert err < 1e-10
