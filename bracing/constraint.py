"""Brace points on plane surfaces: the constraint of Eq. 2-13, the algebraic force relation
A f_n = a - B tau of Eq. 1 and 15-19 and the Painlevé margin (the Python twin of
``src/constraint.cpp``).

Brace point i sits at r_i(q) (Eq. 3) on the plane C_i(r) = n_i · r - d_i = 0 (Eq. 2). Then
dC_i/dr = n_i, dC_i/dq = n_i^T J_i (J_i the linear world Jacobian of Eq. 4),
j_ci = J_i^T n_i / |n_i| (Eq. 5) and the drift of Eq. 12 is
theta_dot^T [d/dq (dC_i/dq)] theta_dot = n_i · (dJ_i/dt theta_dot), the classical acceleration of
the point at zero joint acceleration. The sliding direction of Eq. 6, rdot_i / |rdot_i|, is
regularised near zero sliding speed as rdot_t / sqrt(|rdot_t|^2 + w^2) with rdot_t the velocity
in the surface plane and w the regularisation width [m/s].
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from bracing.errors import InvalidParameter


@dataclass(frozen=True)
class PlaneSurface:
    """The plane n · r = d on which a brace point must stay.

    Attributes:
        normal: n (3,), pointing out of the surface towards the robot [-]; any length > 0
            (P of Eq. 15 holds 1/|n|).
        offset_m: d [m].
    """

    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    offset_m: float = 0.0

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)):
            raise InvalidParameter(f"normal: need 3 finite numbers, got {self.normal}")
        if np.linalg.norm(n) < 1e-12:
            raise InvalidParameter(f"normal: surface normal has zero length: {list(self.normal)}")
        if not np.isfinite(self.offset_m):
            raise InvalidParameter(f"surface_offset_m: must be finite, got {self.offset_m}")

    @property
    def n(self) -> np.ndarray:
        return np.asarray(self.normal, dtype=float)

    @property
    def unit_normal(self) -> np.ndarray:
        n = self.n
        return n / np.linalg.norm(n)

    def residual(self, r: np.ndarray) -> float:
        """C_i(r) = n · r - d [m · |n|] of Eq. 2."""
        return float(self.n @ r - self.offset_m)


class ConstraintTerms(NamedTuple):
    """Everything Eq. 2-13 give at one state, for p brace points and n joints.

    Attributes:
        r: brace point positions (p, 3) [m].
        J: their linear world Jacobians (p, 3, n) [m/rad] (Eq. 4).
        rdot: brace point velocities (p, 3) [m/s].
        C: constraint values (p,) of Eq. 2 [m · |n|].
        Cdot: their rates (p,) [m/s · |n|].
        Cq: dC/dq^T (p, n) [m/rad · |n|].
        Jc_T: J_c^T of Eq. 5, 7 (n, p) [m/rad].
        Jt_T: J_t^T of Eq. 6, 8 with the regularised sliding direction (n, p) [m/rad].
        drift: theta_dot^T [d/dq (dC/dq^T)] theta_dot of Eq. 12 (p,) [m/s^2 · |n|].
        slip: sliding speed |rdot_t| (p,) [m/s].
        slip_dir: regularised sliding direction (p, 3) [-], magnitude < 1.
        P: diag entries 1/|dC_i/dr| (p,) of Eq. 15 [1/|n|].
        K: sliding friction coefficients (p,) of Eq. 13 [-].
    """

    r: np.ndarray
    J: np.ndarray
    rdot: np.ndarray
    C: np.ndarray
    Cdot: np.ndarray
    Cq: np.ndarray
    Jc_T: np.ndarray
    Jt_T: np.ndarray
    drift: np.ndarray
    slip: np.ndarray
    slip_dir: np.ndarray
    P: np.ndarray
    K: np.ndarray


class BraceConstraint:
    """p brace points, each on its plane, with sliding friction (Eq. 2-13).

    Args:
        frame_ids: Pinocchio frame ids of the brace points (p,).
        surfaces: one plane per brace point.
        friction: sliding friction coefficient K_i per point (Eq. 13), 0 <= K_i < 1.
        slip_width_mps: regularisation width w [m/s] of the sliding direction, > 0.
    """

    def __init__(
        self,
        frame_ids: list[int],
        surfaces: list[PlaneSurface],
        friction: list[float],
        slip_width_mps: float = 0.005,
    ) -> None:
        if not (len(frame_ids) == len(surfaces) == len(friction)):
            raise InvalidParameter("braces: need one surface and one friction value per point")
        for k, K in enumerate(friction):
            if not (np.isfinite(K) and 0.0 <= K < 1.0):
                raise InvalidParameter(f"braces[{k}].friction_K: must be in [0, 1), got {K}")
        if not (np.isfinite(slip_width_mps) and slip_width_mps > 0):
            raise InvalidParameter(
                f"numerics.slip_width_mps: must be > 0 m/s, got {slip_width_mps}")
        self.frame_ids = list(frame_ids)
        self.surfaces = list(surfaces)
        self.K = np.asarray(friction, dtype=float)
        self.width2 = float(slip_width_mps) ** 2
        self.normals = np.array([s.n for s in surfaces]).reshape(-1, 3)  # (p, 3)
        self.unit_normals = np.array([s.unit_normal for s in surfaces]).reshape(-1, 3)
        self.offsets = np.array([s.offset_m for s in surfaces], dtype=float)
        self.P = 1.0 / np.linalg.norm(self.normals, axis=1) if surfaces else np.zeros(0)

    @property
    def p(self) -> int:
        return len(self.frame_ids)

    def subset(self, indices: list[int]) -> BraceConstraint:
        """The constraint of the brace points ``indices`` only (the ones in contact)."""
        return BraceConstraint([self.frame_ids[k] for k in indices],
                               [self.surfaces[k] for k in indices],
                               [float(self.K[k]) for k in indices],
                               float(np.sqrt(self.width2)))

    def terms(self, r: np.ndarray, J: np.ndarray, drift_vec: np.ndarray,
              dtheta: np.ndarray) -> ConstraintTerms:
        """Evaluate Eq. 2-13 at one state.

        Args:
            r: brace point positions (p, 3) [m].
            J: their linear world Jacobians (p, 3, n) [m/rad] (Eq. 4).
            drift_vec: their classical accelerations at zero joint acceleration (p, 3) [m/s^2].
            dtheta: joint rates (n,) [rad/s].
        """
        nrm, un = self.normals, self.unit_normals
        rdot = J @ dtheta                                             # (p, 3)
        C = (nrm * r).sum(axis=1) - self.offsets                   # Eq. 2
        Cdot = (nrm * rdot).sum(axis=1)
        drift = (nrm * drift_vec).sum(axis=1)                     # Eq. 12
        Cq = (nrm[:, None, :] @ J)[:, 0, :]                        # dC/dq^T (p, n)
        vt = rdot - (un * rdot).sum(axis=1)[:, None] * un          # sliding velocity
        slip = np.sqrt((vt * vt).sum(axis=1))
        slip_dir = vt / np.sqrt(slip**2 + self.width2)[:, None]   # regularised Eq. 6
        Jt_T = (slip_dir[:, None, :] @ J)[:, 0, :].T               # Eq. 6, 8
        return ConstraintTerms(r=r, J=J, rdot=rdot, C=C, Cdot=Cdot, Cq=Cq, Jc_T=Cq.T * self.P,
                               Jt_T=Jt_T, drift=drift, slip=slip, slip_dir=slip_dir,
                               P=self.P, K=self.K)                 # Jc: Eq. 5, 7


class ForceRelation(NamedTuple):
    """The algebraic relation A f_n = a - B tau of Eq. 1 (Eq. 15-19).

    Attributes:
        B: (dC/dq^T) M^{-1} (p, n) of Eq. 16 [m/(rad·kg·m^2)].
        a: B (D theta_dot + h + g) - drift of Eq. 17 (p,) [m/s^2] (drift includes stabilisation).
        A: M_c P - B J_t^T K of Eq. 19 (p, p) [m/(kg·m^2) per N·m... i.e. 1/kg].
        Mc: (dC/dq^T) M^{-1} (dC/dq^T)^T (p, p) of Eq. 15.
    """

    B: np.ndarray
    a: np.ndarray
    A: np.ndarray
    Mc: np.ndarray

    def force(self, tau: np.ndarray) -> np.ndarray:
        """f_n [N] from Eq. 1 for joint torques tau [N·m]: A f_n = a - B tau."""
        rhs = self.a - self.B.dot(tau)
        return rhs / self.A[0, 0] if len(rhs) == 1 else np.linalg.solve(self.A, rhs)

    def painleve_margin(self, P: np.ndarray) -> tuple[float, float]:
        """(smallest real part of the eigenvalues of A, smallest eigenvalue of sym(M_c P)):
        A -> 0 while M_c P stays positive is the Painlevé case."""
        if len(P) == 1:
            return float(self.A[0, 0]), float(self.Mc[0, 0] * P[0])
        McP = self.Mc * P
        return (float(np.min(np.linalg.eigvals(self.A).real)),
                float(np.min(np.linalg.eigvalsh(0.5 * (McP + McP.T)))))


def force_relation(
    terms: ConstraintTerms,
    Minv: np.ndarray,
    bias: np.ndarray,
    stabilisation: np.ndarray | None = None,
) -> ForceRelation:
    """A, a, B and M_c of Eq. 15-19.

    Args:
        terms: the constraint terms at this state.
        Minv: inverse of the joint-space inertia (n, n) [1/(kg·m^2)]; M + J_m with motors (Eq. 20).
        bias: D theta_dot + h + g (n,) [N·m]; (D + D_m) theta_dot + h + g with motors.
        stabilisation: extra constraint-acceleration term (p,) [m/s^2] added to the drift
            (Baumgarte: 2 alpha Cdot + beta^2 C), ``None`` for the exact Eq. 12.
    """
    drift = terms.drift if stabilisation is None else terms.drift + stabilisation
    B = terms.Cq.dot(Minv)                                # Eq. 16
    Mc = B.dot(terms.Cq.T)                                # Eq. 15
    A = Mc * terms.P - B.dot(terms.Jt_T) * terms.K        # Eq. 19 (P, K scale the columns)
    a = B.dot(bias) - drift                               # Eq. 17
    return ForceRelation(B=B, a=a, A=A, Mc=Mc)
