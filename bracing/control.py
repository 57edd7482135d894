"""Controllers of the paper: the bracing controller (Eq. 23-25), the free-arm Jacobian-transpose
controller (Eq. 31) and the circular hand target (Eq. 26-27)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bracing import kernel
from bracing.dynamics import StateTerms
from bracing.errors import InvalidParameter


@dataclass(frozen=True)
class CircleTarget:
    """Hand target on a circle, Eq. 26-27: r_d(t) = c + rho (cos(w t) u + sin(w t) v), w = 2 pi / T.

    Attributes:
        center_m: circle centre c (3,) in the world [m].
        radius_m: rho [m], >= 0.
        period_s: T [s], > 0.
        u, v: orthonormal in-plane axes (3,) [-]; (y, z) for the paper's arm.
    """

    center_m: tuple[float, float, float]
    radius_m: float = 0.2
    period_s: float = 10.0
    u: tuple[float, float, float] = (0.0, 1.0, 0.0)
    v: tuple[float, float, float] = (0.0, 0.0, 1.0)
    _c: np.ndarray = field(init=False, repr=False, compare=False)
    _ru: np.ndarray = field(init=False, repr=False, compare=False)
    _rv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius_m) and self.radius_m >= 0):
            raise InvalidParameter(f"target.radius_m: must be >= 0 m, got {self.radius_m}")
        if not (np.isfinite(self.period_s) and self.period_s > 0):
            raise InvalidParameter(f"target.period_s: must be > 0 s, got {self.period_s}")
        object.__setattr__(self, "_c", np.asarray(self.center_m, dtype=float))
        object.__setattr__(self, "_ru", self.radius_m * np.asarray(self.u, dtype=float))
        object.__setattr__(self, "_rv", self.radius_m * np.asarray(self.v, dtype=float))

    @property
    def omega(self) -> float:
        """w = 2 pi / T [rad/s]."""
        return 2.0 * math.pi / self.period_s

    def position(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(r_d [m], dr_d/dt [m/s]) at time t [s] (the compiled Eq. 26-27 the simulator uses)."""
        return kernel.circle_target(self._c, self._ru, self._rv, self.omega, float(t))


@dataclass(frozen=True)
class PDGains:
    """Cartesian PD gains: kp [N/m], kd [N·s/m], each a scalar or one value per task axis."""

    kp: float
    kd: float

    def __post_init__(self) -> None:
        for name, val in (("kp", self.kp), ("kd", self.kd)):
            if not (np.isfinite(val) and val >= 0):
                raise InvalidParameter(f"gains.{name}: must be >= 0, got {val}")


class HandTask:
    """The hand term of Eq. 24: J_4^T [K_p4 (r_d4 - r_4) + K_d4 (dr_d4 - dr_4)].

    Args:
        target: the circle to track.
        gains: K_p4, K_d4.
        axes: world axes of the task (indices into x, y, z); (1, 2) for the paper's planar arm.
    """

    def __init__(self, target: CircleTarget, gains: PDGains, axes: tuple[int, ...]) -> None:
        self.target = target
        self.gains = gains
        sel = np.zeros(3)
        sel[list(axes)] = 1.0
        self.axes = tuple(axes)
        self._kp = gains.kp * sel   # K_p4 on the task axes, 0 elsewhere
        self._kd = gains.kd * sel

    def torque(self, t: float, st: StateTerms) -> np.ndarray:
        """The hand term of Eq. 24 [N·m] at time t [s]."""
        rd, drd = self.target.position(t)
        return kernel.hand_torque(self._kp, self._kd, rd, drd, st.hand, st.hand_vel, st.J_hand)


class BracingController:
    """Eq. 23-25: v = K_v [B^+ (a - A f_nd) + (I - B^+ B) p], p of Eq. 24.

    The brace term of Eq. 24 generalises J~_2y^T [K_p2y (y_d2 - y_2) + K_d2y (dy_d2 - dy_2)] to
    every brace point: the error of its position within the surface plane (and within the task
    plane for planar arms), pulled through its position Jacobian.

    Args:
        hand: the hand task.
        fn_desired: f_nd (p,) [N] (Eq. 28).
        brace_targets: r_d of every brace point (p, 3) [m] (y_d2 in the paper).
        brace_gains: K_p2y, K_d2y per point.
        brace_projectors: (p, 3, 3) projection onto the controlled brace directions.
        Kv: torque-to-voltage gain (n,) [V/(N·m)].
        weighted: use the inertia-weighted inverse C_q^T M_c^-1 of B instead of the paper's
            Moore-Penrose B^+ (see :func:`bracing.kernel.bracing_torque_weighted`).
    """

    def __init__(
        self,
        hand: HandTask,
        fn_desired: np.ndarray,
        brace_targets: np.ndarray,
        brace_gains: list[PDGains],
        brace_projectors: np.ndarray,
        Kv: np.ndarray,
        weighted: bool = False,
    ) -> None:
        self.hand = hand
        self.weighted = bool(weighted)
        self.fn_desired = np.asarray(fn_desired, dtype=float)
        self.brace_targets = np.asarray(brace_targets, dtype=float)
        self.brace_gains = brace_gains
        proj = np.asarray(brace_projectors, dtype=float)
        self.Kv = np.asarray(Kv, dtype=float)
        # K_p2y, K_d2y folded into the projections onto the controlled brace directions
        self._kp_proj = np.array([g.kp * P for g, P in zip(brace_gains, proj, strict=True)])
        self._kd_proj = np.array([g.kd * P for g, P in zip(brace_gains, proj, strict=True)])

    def p_term(self, t: float, st: StateTerms) -> np.ndarray:
        """p of Eq. 24 [N·m]."""
        b = st.brace
        assert b is not None
        return self.hand.torque(t, st) + kernel.brace_torque(
            self._kp_proj, self._kd_proj, self.brace_targets, b.r, b.rdot, b.J)

    def torque(self, t: float, st: StateTerms) -> np.ndarray:
        """tau of Eq. 23 [N·m]."""
        rel = st.relation
        assert rel is not None and st.brace is not None
        if self.weighted:
            return kernel.bracing_torque_weighted(rel.B, st.brace.Cq, rel.Mc, rel.a, rel.A,
                                                  self.fn_desired, self.p_term(t, st))
        return kernel.bracing_torque(rel.B, rel.a, rel.A, self.fn_desired, self.p_term(t, st))

    def voltage(self, t: float, st: StateTerms) -> np.ndarray:
        """v of Eq. 25 [V]."""
        return self.Kv * self.torque(t, st)


class FreeController:
    """Eq. 31: v = K_v J_4^T [K_p4 (r_d4 - r_4) + K_d4 (dr_d4 - dr_4)], the Jacobian-transpose
    law the bracing controller reduces to when B = 0."""

    def __init__(self, hand: HandTask, Kv: np.ndarray) -> None:
        self.hand = hand
        self.Kv = np.asarray(Kv, dtype=float)

    def torque(self, t: float, st: StateTerms) -> np.ndarray:
        return self.hand.torque(t, st)

    def voltage(self, t: float, st: StateTerms) -> np.ndarray:
        return self.Kv * self.torque(t, st)
