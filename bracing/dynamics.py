"""The coupled constrained dynamics of robot and DC motors, Eq. 1 and 20-22 of the paper, and the
arm with its payload (the Python twin of ``src/dynamics.cpp``).

State (theta, theta_dot, i). With tau_m = K_m i, the mechanical rows of Eq. 22 read

    (M + J_m) theta_ddot - (J_c^T - J_t^T K) f_n = tau_m - h - g - (D + D_m) theta_dot  (Eq. 20)
    (dC/dq^T) theta_ddot = -drift - (2 alpha Cdot + beta^2 C)                 (Eq. 12, Baumgarte)

and the electrical rows L di/dt = v - R i - K_m theta_dot (Eq. 21, :mod:`bracing.motor`). The
saddle-point system is solved by its Schur complement, which is exactly Eq. 1:
f_n = A^{-1} (a - B tau_m), then theta_ddot = (M + J_m)^{-1} (tau_m - bias + (J_c^T - J_t^T K) f_n).
The Baumgarte term keeps the brace on its surface; the exact Eq. 12 is alpha = beta = 0. A brace
point that touches down takes a plastic impact (:meth:`CoupledDynamics.impact`).

The payload is a point mass m at its frame (:class:`PayloadArm`: the model's link inertia plus
the point, so that Pinocchio gives M(m), nle(m), g(m) of :mod:`bracing.problem`; the C++ core
adds m J_P^T J_P etc. to the payload-0 terms, the same numbers to rounding).

Names: q is Pinocchio's configuration, dtheta the joint rates theta_dot [rad/s], ddtheta
theta_ddot [rad/s^2] (the names of :mod:`bracing.problem` and of the C++ core).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from bracing.constraint import BraceConstraint, ConstraintTerms, ForceRelation, force_relation
from bracing.errors import InvalidParameter
from bracing.model import RobotModel
from bracing.motor import DriveParameters
from bracing.rigid_body import body_terms

#: f_n of a free arm (no brace point in contact) [N]
NO_FORCE = np.zeros(0)
NO_FORCE.flags.writeable = False


class PainleveStop(Exception):
    """Friction made A of Eq. 19 vanish or change sign: the brace force would grow without bound."""


class PayloadArm:
    """A copy of a Pinocchio model whose payload point mass can be set (4 µs, no reparse): the
    arm with the payload m [kg] at the frame ``payload_fid``, as M(m), nle(m), g(m) of
    :mod:`bracing.problem` (the C++ core's ``PayloadArm``).

    Args:
        model: the arm without payload, armature = J_m (copied).
        hand_fid: the hand frame id.
        payload_fid: the payload point's frame id.
    """

    def __init__(self, model: pin.Model, hand_fid: int, payload_fid: int) -> None:
        self.model = model.copy()
        self.hand_fid = int(hand_fid)
        frame = self.model.frames[int(payload_fid)]
        self._joint = int(frame.parentJoint)
        self._placement = frame.placement.copy()
        self._base = self.model.inertias[self._joint].copy()
        self.payload_kg = 0.0

    def set_payload(self, mass_kg: float) -> None:
        """Carry ``mass_kg`` [kg] from now on."""
        if mass_kg != self.payload_kg:
            point = pin.Inertia(float(mass_kg), np.zeros(3), np.zeros((3, 3)))
            self.model.inertias[self._joint] = self._base + self._placement.act(point)
            self.payload_kg = float(mass_kg)


class StateTerms(NamedTuple):
    """Model terms at one state (q, dtheta), shared by the controller and the dynamics.

    Attributes:
        Mbar: M + J_m (n, n) [kg·m^2].
        Minv: its inverse (n, n).
        nle: h + g (n,) [N·m].
        bias: (D + D_m) theta_dot + h + g (n,) [N·m].
        hand: hand position (3,) [m].
        hand_vel: hand velocity (3,) [m/s].
        J_hand: hand linear Jacobian (3, n) [m/rad].
        brace: constraint terms (None for a free arm).
        relation: A, a, B of Eq. 15-19 (None for a free arm).
        g: generalised gravity g(q) (n,) [N·m], when asked for.
    """

    Mbar: np.ndarray
    Minv: np.ndarray
    nle: np.ndarray
    bias: np.ndarray
    hand: np.ndarray
    hand_vel: np.ndarray
    J_hand: np.ndarray
    brace: ConstraintTerms | None
    relation: ForceRelation | None
    g: np.ndarray | None = None


class CoupledDynamics:
    """Eq. 20-22 for a robot, its drives and (optionally) its brace constraint.

    Args:
        robot: the robot model (its ``armature`` is set to J_m here).
        drive: per-joint motor parameters.
        constraint: the brace points, or ``None`` for the free arm.
        baumgarte_alpha: velocity gain alpha [1/s] of the constraint stabilisation, >= 0.
        baumgarte_beta: position gain beta [1/s], >= 0.
        painleve_ratio: the run stops when the smallest eigenvalue of A falls below this
            fraction of that of M_c P (A -> 0 is the Painlevé case), in (0, 1).
    """

    def __init__(
        self,
        robot: RobotModel,
        drive: DriveParameters,
        constraint: BraceConstraint | None = None,
        baumgarte_alpha: float = 20.0,
        baumgarte_beta: float = 20.0,
        painleve_ratio: float = 1e-3,
    ) -> None:
        if drive.n != robot.n:
            raise InvalidParameter(f"motor: {drive.n} joints given, robot has {robot.n}")
        for name, val in (("baumgarte_alpha", baumgarte_alpha), ("baumgarte_beta", baumgarte_beta)):
            if not (np.isfinite(val) and val >= 0):
                raise InvalidParameter(f"numerics.{name}: must be >= 0 1/s, got {val}")
        if not 0 < painleve_ratio < 1:
            raise InvalidParameter(
                f"numerics.painleve_ratio: must be in (0, 1), got {painleve_ratio}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.drive = drive
        self.constraint = constraint if constraint is not None and constraint.p > 0 else None
        self.alpha = float(baumgarte_alpha)
        self.beta2 = float(baumgarte_beta) ** 2
        self.painleve_ratio = float(painleve_ratio)
        self.model.armature = drive.Jm.copy()  # crba and aba then give M + J_m (Eq. 20)
        self._D_total = drive.D_total
        self.two_alpha = self.alpha * 2.0

    @property
    def braced(self) -> bool:
        return self.constraint is not None

    def terms(self, q: np.ndarray, dtheta: np.ndarray, braced: bool | None = None,
              gravity: bool = False) -> StateTerms:
        """Evaluate every model term at (q, dtheta): q Pinocchio's configuration, dtheta the
        joint rates theta_dot [rad/s].

        Args:
            braced: evaluate the brace terms (default: when there is a constraint).
            gravity: also evaluate g(q) [N·m] (``StateTerms.g``; else None).
        """
        use_brace = self.braced if braced is None else (braced and self.braced)
        cons = self.constraint if use_brace else None
        body = body_terms(self.model, self.data, q, dtheta, self.robot.hand_fid,
                          None if cons is None else cons.frame_ids, gravity)
        bias = body.nle + self._D_total * dtheta                       # (D + D_m) dtheta + h + g
        brace = relation = None
        if cons is not None:
            assert body.brace_r is not None and body.brace_J is not None
            assert body.brace_a0 is not None
            brace = cons.terms(body.brace_r, body.brace_J, body.brace_a0, dtheta)  # Eq. 2-13
            stab = self.two_alpha * brace.Cdot + self.beta2 * brace.C            # Baumgarte
            relation = force_relation(brace, body.Minv, bias, stab)              # Eq. 15-19
        return StateTerms(Mbar=body.M, Minv=body.Minv, nle=body.nle, bias=bias, hand=body.hand,
                          hand_vel=body.J_hand.dot(dtheta), J_hand=body.J_hand, brace=brace,
                          relation=relation, g=body.g)

    def check_painleve(self, st: StateTerms) -> None:
        """Raise :class:`PainleveStop` when friction drives A (Eq. 19) to zero or below."""
        assert st.relation is not None and st.brace is not None
        self.check_margin(*st.relation.painleve_margin(st.brace.P))

    def check_margin(self, a_min: float, r_min: float) -> None:
        """Stop when the smallest eigenvalue of A falls below ``painleve_ratio`` of M_c P's (a
        non-finite A or M_c P is a numerical overflow, reported as divergence)."""
        if not (math.isfinite(a_min) and math.isfinite(r_min)):
            raise FloatingPointError(f"the brace terms are not finite (A = {a_min:.3g}, "
                                     f"M_c P = {r_min:.3g})")
        if not a_min > self.painleve_ratio * r_min:
            raise PainleveStop(
                f"Painlevé: A of Eq. 19 fell to {a_min:.3g} (M_c P = {r_min:.3g}); friction "
                "would make the brace force grow without bound")

    def accelerations(self, st: StateTerms, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ddtheta [rad/s^2] and f_n [N] for joint torques tau [N·m] (the mechanical rows of
        Eq. 22: Eq. 1, then Eq. 20)."""
        tau = np.asarray(tau, dtype=float)
        if st.relation is None or st.brace is None:
            return st.Minv.dot(tau - st.bias), NO_FORCE
        self.check_painleve(st)
        fn = st.relation.force(tau)                                              # Eq. 1
        b = st.brace
        ddtheta = st.Minv.dot(tau - st.bias + (b.Jc_T - b.Jt_T * b.K).dot(fn))        # Eq. 20
        return ddtheta, fn

    def rates(
        self, st: StateTerms, dtheta: np.ndarray, i: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ddtheta [rad/s^2], f_n [N], di/dt [A/s]) of Eq. 22 for voltages v [V]."""
        ddtheta, fn = self.accelerations(st, self.drive.torque(i))
        return ddtheta, fn, self.drive.current_rate(v, i, dtheta)

    def impact(self, st: StateTerms, dtheta: np.ndarray) -> np.ndarray:
        """Plastic impact of the brace points of this constraint: the joint rates [rad/s] after
        it. The approach speed along each normal (Cq dtheta < 0) is removed by the impulse that
        the inertia M + J_m takes:
        dtheta+ = dtheta - M^-1 Cq^T (Cq M^-1 Cq^T)^-1 min(Cq dtheta, 0); a separating point
        keeps its speed (no bounce)."""
        assert st.brace is not None
        Cq = st.brace.Cq
        approach = np.minimum(Cq @ dtheta, 0.0)
        lam = np.linalg.solve(Cq @ st.Minv @ Cq.T, approach)
        return dtheta - st.Minv @ Cq.T @ lam
